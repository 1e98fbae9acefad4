"""reconstruction.steps: the method's steps for one building, each with a named result."""

import numpy as np
import pytest

import o3d_building as ob
from o3d_building import synthetic
from o3d_building.reconstruction.steps import infer_roof_and_walls, join_predictions, prepare, reconstruct_prepared

CONFIG = ob.ReconstructionConfig(complete=False)


def test_prepare_refuses_too_few_points_and_points_on_a_line():
    with pytest.raises(ob.EmptyInputError):
        prepare(np.zeros((5, 3)), CONFIG)
    line = np.column_stack([np.linspace(0, 10, 500), np.linspace(0, 5, 500), np.linspace(0, 2, 500)])
    with pytest.raises(ob.NotEnoughPlanesError, match="line"):
        prepare(line, CONFIG)


def test_prepare_recentres_optimises_and_finds_the_planes():
    truth = synthetic.make_building("gable", seed=0, offset=(5e5, 6.5e6, 30.0))
    scan = synthetic.sample_surface(truth, 8000, seed=0, noise=0.01)
    prepared = prepare(scan.points, CONFIG)
    assert np.abs(prepared.local.mean(axis=0)).max() < 20 and len(prepared.local) == len(scan.points)
    assert len(prepared.planes) >= truth.n_polygons and set(prepared.timings) == {"optimize", "planes"}
    assert len(prepared.points) == len(prepared.normals)


def test_no_predictions_leave_the_scan_as_it_is():
    scan = synthetic.sample_surface(synthetic.make_building("gable", seed=0), 5000, seed=0)
    prepared = prepare(scan.points, CONFIG)
    joined = join_predictions(prepared, np.zeros((0, 3)), CONFIG.roof, CONFIG)
    assert joined.points is prepared.points and joined.planes is prepared.planes
    assert joined.n_observed == len(prepared.points) and joined.given == joined.kept == 0


def test_an_airborne_scan_gets_walls_and_ground_as_virtual_support():
    truth = synthetic.make_building("gable", seed=1)
    scan = synthetic.scan_airborne(truth, 8000, seed=1, noise=0.03, wall_density=0.0)
    prepared = prepare(scan.points, CONFIG)
    joined = join_predictions(prepared, np.zeros((0, 3)), CONFIG.roof, CONFIG)
    inferred, seconds = infer_roof_and_walls(joined, prepared, None, CONFIG.roof, CONFIG)
    assert inferred.walls.lacks_walls and inferred.walls.inferred_walls >= 4 and inferred.walls.inferred_ground
    assert inferred.n_scanned == len(joined.points) < len(inferred.points)
    assert set(seconds) == {"roof", "walls"}


def test_the_steps_after_prepare_give_reconstruct_s_model():
    truth = synthetic.make_building("L", seed=2)
    points = synthetic.sample_surface(truth, 20000, seed=2, noise=0.02).points
    result = reconstruct_prepared(prepare(points, CONFIG), CONFIG)
    whole = ob.reconstruct(points, CONFIG, return_result=True)
    assert result.watertight and len(result.polygons) == len(whole.polygons)
    assert result.volume == pytest.approx(whole.volume, rel=1e-12)
    assert result.flags == whole.flags and len(result.inferred_share) == len(result.polygons)
