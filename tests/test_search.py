"""reconstruction.search: the arrangement search, widened and retried until a closed model."""


import numpy as np
import pytest

import o3d_building as ob
from o3d_building import synthetic
from o3d_building.reconstruction.search import SearchConfig, _same_arrangement, search_arrangements
from o3d_building.reconstruction.steps import infer_roof_and_walls, join_predictions, prepare


def _inferred(points, config):
    prepared = prepare(points, config)
    joined = join_predictions(prepared, np.zeros((0, 3)), config.roof, config)
    inferred, _ = infer_roof_and_walls(joined, prepared, None, config.roof, config)
    return prepared, inferred


@pytest.mark.parametrize("widenings", [(), (1.0, 0.0), (1.0, -2.0)])
def test_widenings_must_be_positive_factors(widenings):
    with pytest.raises(ValueError, match="widenings"):
        SearchConfig(widenings=widenings)


def test_the_first_closed_model_that_explains_enough_ends_the_search():
    truth = synthetic.make_building("L", seed=0)
    config = ob.ReconstructionConfig(complete=False)
    prepared, inferred = _inferred(synthetic.sample_surface(truth, 20000, seed=0, noise=0.02).points, config)
    timings = {}
    selection = search_arrangements(inferred.planes, inferred.points, inferred.n_scanned, prepared.spacing, config.energy,
                                    config, timings)
    assert selection.closed and selection.report.attempts == 1 and selection.explained > config.search.min_explained
    assert len(selection.model.polygons) == truth.n_polygons
    assert set(timings) == {"candidates", "energy", "select", "mesh"}


def test_a_search_that_accepts_nothing_tries_every_widening_and_keeps_the_best_closed_model():
    truth = synthetic.make_building("L", seed=3)
    config = ob.ReconstructionConfig(complete=False, search=SearchConfig(min_explained=1.01))
    prepared, inferred = _inferred(synthetic.sample_surface(truth, 8000, seed=3, noise=0.02).points, config)
    selection = search_arrangements(inferred.planes, inferred.points, inferred.n_scanned, prepared.spacing, config.energy,
                                    config, {})
    assert selection.report.attempts == len(config.search.widenings)
    assert selection.closed and len(selection.model.polygons) == truth.n_polygons


def test_each_selection_s_time_limit_follows_the_attempt(monkeypatch):
    """Restricted arrangements get `early_seconds`; the full one `improve_seconds` once a closed
    model is in hand, even one that explains under `min_explained` (here every model does): it
    can only improve on it."""
    from o3d_building.reconstruction import search

    limits = []
    real = search.select_faces
    monkeypatch.setattr(search, "select_faces", lambda c, e, w, s, x0=None: limits.append(s.time_limit) or real(c, e, w, s, x0))
    truth = synthetic.make_building("L", seed=3)
    config = ob.ReconstructionConfig(complete=False, search=SearchConfig(min_explained=0.99, early_seconds=1.5, improve_seconds=0.7))
    prepared, inferred = _inferred(synthetic.sample_surface(truth, 8000, seed=3, noise=0.02).points, config)
    selection = search_arrangements(inferred.planes, inferred.points, inferred.n_scanned, prepared.spacing, config.energy,
                                    config, {})
    # The second arrangement admitted no new cut: three attempts, two selections.
    assert selection.report.attempts == 3 and limits == [1.5, 0.7]


def test_the_same_arrangement_is_told_apart_from_another():
    from o3d_building.reconstruction.candidates import generate_candidates

    normals = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    offsets = np.array([0.0, 0.0, 0.0, -2.0, -2.0, -2.0])
    support = [np.array([[0, 0.5, 0.5], [0, 1.5, 1.5]]), np.array([[0.5, 0, 0.5], [1.5, 0, 1.5]]),
               np.array([[0.5, 0.5, 0], [1.5, 1.5, 0]]), np.array([[2, 0.5, 0.5], [2, 1.5, 1.5]]),
               np.array([[0.5, 2, 0.5], [1.5, 2, 1.5]]), np.array([[0.5, 0.5, 2], [1.5, 1.5, 2]])]
    box = np.array([[0.0, 0, 0], [2, 2, 2]])
    cube = generate_candidates(normals, offsets, support, box)
    assert _same_arrangement(cube, cube) and not _same_arrangement(cube, None)
    taller = generate_candidates(normals, replace_last(offsets, -3.0), support[:5] + [support[5] + [0, 0, 1]], box + [0, 0, 1])
    assert not _same_arrangement(taller, cube)


def replace_last(values, value):
    out = values.copy()
    out[-1] = value
    return out
