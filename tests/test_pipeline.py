import time

import numpy as np
import pytest

import o3d_building as ob
from o3d_building import synthetic
from o3d_building.errors import EmptyInputError, NonFiniteInputError, NotEnoughPlanesError
from o3d_building.geometry.polygons import manifold_check


@pytest.mark.parametrize("kind", ["flat", "shed", "gable", "hip", "pyramid", "L", "multi"])
def test_each_roof_type_reconstructs_to_truth_faces_and_volume(kind):
    truth = synthetic.make_building(kind, seed=1)
    scan = synthetic.sample_surface(truth, 15000, seed=1, noise=0.02)
    result = ob.reconstruct(scan.points, return_result=True)
    assert result.watertight
    assert len(result.polygons) == truth.n_polygons
    assert result.volume == pytest.approx(truth.volume, rel=0.02)
    labels = sorted(p.label for p in result.polygons)
    assert labels == sorted(p.label for p in truth.polygons)


def test_open3d_in_open3d_out_in_projected_coordinates():
    import open3d as o3d

    offset = (538000.0, 6584000.0, 30.0)
    truth = synthetic.make_building("gable", seed=2, offset=offset)
    scan = synthetic.sample_surface(truth, 12000, seed=2, noise=0.02)
    mesh = ob.reconstruct(scan.to_open3d())
    assert isinstance(mesh, o3d.geometry.TriangleMesh)
    vertices = np.asarray(mesh.vertices)
    # Output in the input's frame: the truth's corners are matched within centimetres.
    assert np.abs(vertices.min(axis=0) - truth.vertices.min(axis=0)).max() < 0.1
    # Open3D's is_watertight() adds a self-intersection test that flags some exact truth meshes.
    assert mesh.is_edge_manifold(allow_boundary_edges=False) and mesh.is_vertex_manifold()
    status, volume = manifold_check(vertices, np.asarray(mesh.triangles))
    assert status == "NoError" and volume == pytest.approx(truth.volume, rel=0.02)


def test_tensor_cloud_is_accepted_and_result_reports_stages():
    import open3d as o3d

    truth = synthetic.make_building("flat", seed=3)
    scan = synthetic.sample_surface(truth, 8000, seed=3, noise=0.01)
    result = ob.reconstruct(o3d.t.geometry.PointCloud(o3d.core.Tensor(scan.points)), return_result=True)
    assert set(result.timings) >= {"optimize", "planes", "candidates", "energy", "select", "mesh"}
    assert result.solver.status == "optimal"
    assert result.n_candidates >= len(result.polygons)
    assert "watertight" in result.summary()


def test_a_dense_scan_is_thinned_once_and_gives_the_sparse_scan_s_model():
    # A terrestrial-like density (a hundred times the points) of the same house: the same faces
    # and volume, in projected coordinates, and the thinning is a timed step of its own.
    truth = synthetic.make_building("gable", seed=1, offset=(538000.0, 6584000.0, 30.0))
    sparse = ob.reconstruct(synthetic.sample_surface(truth, 15000, seed=1, noise=0.02).points, return_result=True)
    dense = ob.reconstruct(synthetic.sample_surface(truth, 1_500_000, seed=1, noise=0.02).points, return_result=True)
    for result in (sparse, dense):
        assert result.watertight and len(result.polygons) == truth.n_polygons
        assert result.volume == pytest.approx(truth.volume, rel=0.01)
    assert "input" in dense.timings
    # The later stages see a cloud of the sparse scan's order, not 1.5 M points.
    assert dense.n_points < 3 * sparse.n_points


def test_city3d_large_block_with_its_footprint_is_closed_and_fits():
    # The real block (57 k AHN points, neighbours included) with City3D's own footprint: only the
    # points over it are modelled. Without the crop the model was closed with RMS 14 m.
    from .conftest import shared_folder

    folder = shared_folder("city3d_large")
    points = np.asarray(ob.read_point_cloud(folder / "001.ply").points)
    result = ob.reconstruct(points, return_result=True, footprint=folder / "001_footprint.obj")
    assert result.watertight and not result.flags
    assert result.fit.rms <= 0.5 and result.fit.within >= 0.9
    # Within the footprint's area and the points' heights.
    assert 993 * 5 < result.volume < 993 * 20
    # Without it, the block (several buildings) is closed but flagged, never a plain success.
    alone = ob.reconstruct(points, return_result=True)
    assert alone.flags or not alone.watertight


def test_with_a_footprint_the_model_stands_on_it_unless_switched_off():
    """The roof put on the footprint given (`extrude.result_on_footprint`): the model's plan is
    the footprint, in projected coordinates; ``on_footprint=None`` keeps the reconstructed walls."""
    import shapely

    offset = (538000.0, 6584000.0, 30.0)
    truth = synthetic.make_building("gable", seed=1, offset=offset)
    points = synthetic.sample_surface(truth, 8000, seed=1, noise=0.02).points
    bottom = truth.vertices[truth.vertices[:, 2] < truth.vertices[:, 2].min() + 1e-6]
    footprint = shapely.MultiPoint(bottom[:, :2]).convex_hull.buffer(0.3, join_style="mitre")
    on = ob.reconstruct(points, return_result=True, footprint=footprint)
    off = ob.reconstruct(points, ob.ReconstructionConfig(on_footprint=None), return_result=True, footprint=footprint)

    def plan(result):
        return shapely.union_all([shapely.Polygon(p.outer[:, :2]) for p in result.polygons if p.label == "ground"])

    assert on.watertight and off.watertight and "on_footprint" in on.timings
    assert plan(on).symmetric_difference(footprint).area < 1e-3 * footprint.area
    assert plan(off).symmetric_difference(footprint).area > 0.05 * footprint.area
    assert on.volume > off.volume


def test_a_footprint_in_another_frame_is_a_typed_error():
    truth = synthetic.make_building("gable", seed=1, offset=(538000.0, 6584000.0, 30.0))
    points = synthetic.sample_surface(truth, 5000, seed=1, noise=0.02).points
    far = np.array([[0, 0], [10, 0], [10, 10], [0, 10.0]])
    with pytest.raises(EmptyInputError, match="coordinate reference system"):
        ob.reconstruct(points, footprint=far)


def test_polyfit_energy_without_geometry_term_also_closes():
    truth = synthetic.make_building("hip", seed=1)
    scan = synthetic.sample_surface(truth, 15000, seed=1, noise=0.02)
    polyfit = ob.reconstruct(scan.points, ob.ReconstructionConfig(energy=ob.EnergyConfig(geometry=0.0)), return_result=True)
    assert polyfit.watertight and len(polyfit.polygons) == truth.n_polygons


def test_seeded_runs_are_identical():
    truth = synthetic.make_building("T", seed=5)
    scan = synthetic.sample_surface(truth, 12000, seed=5, noise=0.02)
    a = ob.reconstruct(scan.points)
    b = ob.reconstruct(scan.points)
    np.testing.assert_array_equal(np.asarray(a.vertices), np.asarray(b.vertices))


def _timed_raise(error, points):
    start = time.perf_counter()
    with pytest.raises(error):
        ob.reconstruct(points)
    assert time.perf_counter() - start < 5.0


def test_one_plane_raises_quickly():
    rng = np.random.default_rng(0)
    wall = np.column_stack([rng.uniform(0, 10, 3000), np.zeros(3000), rng.uniform(0, 5, 3000)])
    _timed_raise(NotEnoughPlanesError, wall + rng.normal(0, 0.005, wall.shape))


def test_collinear_points_raise_quickly():
    t = np.linspace(0, 10, 500)
    _timed_raise(NotEnoughPlanesError, np.column_stack([t, 2 * t, 0.5 * t]))


def test_three_planes_raise_quickly():
    rng = np.random.default_rng(1)
    u, v = rng.uniform(0, 5, (2, 1500))
    corner = np.concatenate([
        np.column_stack([u, v, np.zeros_like(u)]),
        np.column_stack([u, np.zeros_like(u), v]),
        np.column_stack([np.zeros_like(u), u, v]),
    ])
    # up="z": three perpendicular faces look alike from every axis, so "auto" cannot tell up
    # (UpAxisError, tested in test_frame); this test is about the planes.
    config = ob.ReconstructionConfig(walls=ob.WallConfig(mode="never"), up="z")
    start = time.perf_counter()
    with pytest.raises(NotEnoughPlanesError, match="need at least 4"):
        ob.reconstruct(corner, config)
    assert time.perf_counter() - start < 5.0


@pytest.mark.parametrize("bad, error", [
    (np.zeros((0, 3)), EmptyInputError),
    (np.ones((5, 3)), EmptyInputError),
    (np.array([[0, 0, 0], [1, np.inf, 0], [0, 1, 0]] * 20, dtype=float), NonFiniteInputError),
])
def test_bad_input_is_a_typed_error(bad, error):
    with pytest.raises(error):
        ob.reconstruct(bad)


def test_a_sliver_from_the_restricted_arrangement_sends_the_search_on_to_the_full_one():
    # T-shaped building, seed 1, 20000 points: the restricted arrangements close only a sliver
    # (21% of the support); the search used to stop there (7 faces, volume -79%).
    truth = synthetic.make_building("T", seed=1)
    scan = synthetic.sample_surface(truth, 20000, seed=1, noise=0.02)
    result = ob.reconstruct(scan.points, return_result=True)
    assert result.watertight and len(result.polygons) == truth.n_polygons
    assert abs(result.volume - truth.volume) / truth.volume < 0.01


@pytest.mark.parametrize("complete", [False, "auto"])
def test_a_model_that_explains_little_is_an_error_unless_the_result_is_asked_for(complete):
    """A gate every model fails (no model explains more than all of its points) stands in for a
    near-empty box: the mesh alone is refused, the result says it is not usable."""
    from o3d_building.errors import ReconstructionFailed
    from o3d_building.reconstruction.quality import QualityGate

    truth = synthetic.make_building("gable", seed=3)
    scan = synthetic.sample_surface(truth, 3000, seed=0)
    config = ob.ReconstructionConfig(complete=complete, quality=QualityGate(min_explained=1.01))
    with pytest.raises(ReconstructionFailed, match="explains only 100%"):
        ob.reconstruct(scan.points, config)
    result = ob.reconstruct(scan.points, config, return_result=True)
    assert result.watertight and not result.usable and "explains_little" in result.flags
    assert result.unusable_reason == "the closed model explains too few of its points"
    normal = ob.reconstruct(scan.points, return_result=True)
    assert normal.usable and normal.unusable_reason == ""


@pytest.mark.parametrize("draws", [0, -2, 2.5, True])
def test_bad_completion_draws_are_refused(draws):
    with pytest.raises(ValueError, match="completion_draws"):
        ob.ReconstructionConfig(completion_draws=draws)


@pytest.fixture()
def select_limits(monkeypatch):
    """The time limit of every face selection `reconstruct` runs, in order."""
    from o3d_building.reconstruction import search

    limits = []
    real_select = search.select_faces

    def recording(candidates, energy, weights, config, start=None):
        limits.append(config.time_limit)
        return real_select(candidates, energy, weights, config, start)

    monkeypatch.setattr(search, "select_faces", recording)
    return limits


def test_after_a_sliver_the_full_arrangement_gets_improve_seconds_and_finds_the_building(select_limits):
    """The T of `test_a_sliver_from_the_restricted_arrangement_sends_the_search_on_to_the_full_one`:
    the restricted arrangements close only a sliver; the full one, with a closed model in hand,
    gets `SearchConfig.improve_seconds` (not the caller's 7 s) and still finds the building."""
    limits = select_limits
    truth = synthetic.make_building("T", seed=1)
    scan = synthetic.sample_surface(truth, 20000, seed=1, noise=0.02)
    result = ob.reconstruct(scan.points, ob.ReconstructionConfig(select=ob.SelectConfig(time_limit=7.0)), return_result=True)
    assert result.solver.attempts == 3 and len(result.polygons) == truth.n_polygons
    assert limits[:-1] == [3.0] * (len(limits) - 1) and limits[-1] == ob.SearchConfig().improve_seconds


@pytest.mark.parametrize("weights", [(0.5, 0.5), (0.7, -0.1, 0.4), (0.7, float("nan"), 0.3)])
def test_bad_roof_only_weights_are_refused(weights):
    with pytest.raises(ValueError, match="roof_only_weights"):
        ob.ReconstructionConfig(roof_only_weights=weights)


def test_a_dependency_error_inside_a_stage_leaves_as_a_typed_error_naming_the_stage(monkeypatch):
    from o3d_building.reconstruction import energy

    def broken(*args, **kwargs):
        raise IndexError("index 7 is out of bounds")  # what a numpy bug in a stage looks like

    monkeypatch.setattr(energy, "_plane_samples", broken)
    cloud = ob.samples.load("gable")
    with pytest.raises(ob.ReconstructionFailed, match="internal error in the energy stage: IndexError"):
        ob.reconstruct(cloud)


def test_an_oversized_arrangement_fails_typed_or_keeps_the_closed_model_in_hand(monkeypatch):
    from o3d_building.reconstruction.candidates import ArrangementTooLarge, CandidateConfig

    truth = synthetic.make_building("L", seed=3)
    cloud = synthetic.sample_surface(truth, 8000, seed=3, noise=0.02).points
    with pytest.raises(ArrangementTooLarge):
        ob.reconstruct(cloud, ob.ReconstructionConfig(complete=False, candidates=CandidateConfig(max_faces=10)))

    # complete="auto" does not try a completion: predicted points would only add planes.
    def no_completion(*args, **kwargs):
        raise AssertionError("completed an arrangement already too large")

    import importlib

    monkeypatch.setattr(importlib.import_module("o3d_building.completion.network"), "predict_missing", no_completion)
    with pytest.raises(ArrangementTooLarge):
        ob.reconstruct(cloud, ob.ReconstructionConfig(complete="auto", candidates=CandidateConfig(max_faces=10)))
    # Every arrangement widened (no model explains enough): the restricted ones have 96 faces,
    # PolyFit's full one 133. With room for the first two only, their closed model is kept.
    from o3d_building.reconstruction.search import SearchConfig

    widen = SearchConfig(min_explained=1.01)
    full = ob.reconstruct(cloud, ob.ReconstructionConfig(complete=False, search=widen), return_result=True)
    kept = ob.reconstruct(cloud, ob.ReconstructionConfig(complete=False, search=widen, candidates=CandidateConfig(max_faces=110)),
                          return_result=True)
    assert full.n_candidates == 133 and kept.n_candidates == 96
    assert kept.watertight and len(kept.polygons) == truth.n_polygons


def test_a_widening_that_adds_no_cut_is_not_solved_again(monkeypatch):
    """City3D #36: every plane already cuts every other where they meet, so the wider margins
    give the same arrangement; its optimal selection (which drops a roof plane, so the margin is
    widened) is made once, not three times, and the model is the same."""
    from o3d_building.reconstruction import search

    from .conftest import shared_folder

    path = shared_folder("city3d") / "36.ply"
    if not path.exists():
        pytest.skip(f"{path} is absent")
    points = np.asarray(ob.read_point_cloud(path).points)
    calls = []
    solve = search.select_faces
    monkeypatch.setattr(search, "select_faces", lambda *args: calls.append(1) or solve(*args))
    result = ob.reconstruct(points, ob.ReconstructionConfig(complete=False), return_result=True)
    assert result.watertight and result.solver.attempts == 3 and len(result.polygons) == 7
    assert len(calls) == 1


def test_the_completed_reconstruction_s_selections_get_the_policy_s_time_limit(select_limits):
    """``complete="auto"``: the scan's own model's selections may take the early-attempt limit,
    the completed one's only `CompletionPolicy.select_seconds` (a network's points add planes;
    a real roof's completed arrangement took the solver to its limit on every attempt)."""
    limits = select_limits
    building = synthetic.make_building("gable", seed=3_000_250, offset=(5e5, 6.5e6, 30.0))
    scan = synthetic.sample_surface(building, 15000, seed=3_000_250, noise=0.02, include_ground=False)
    kept, _ = synthetic.crop_viewpoint(scan, 0.25, seed=3_000_250)
    ob.reconstruct(kept.points, ob.ReconstructionConfig(complete=False), return_result=True)
    n_plain = len(limits)
    policy = ob.CompletionPolicy(select_seconds=0.7)
    result = ob.reconstruct(kept.points, ob.ReconstructionConfig(completion_policy=policy), return_result=True)
    assert "hole" in result.completion  # the completion ran
    plain, completed = limits[n_plain:2 * n_plain], limits[2 * n_plain:]
    assert plain == limits[:n_plain] and all(limit > 0.7 for limit in plain)
    assert completed and all(limit <= 0.7 for limit in completed)


def test_complete_auto_optimises_and_finds_planes_once_for_both_passes(monkeypatch):
    """The completion joins after the planes: ``complete="auto"``'s second pass takes the first
    pass's optimised cloud and planes instead of redoing them, and gives the model it gave
    when it redid them (the same seed, the same steps)."""
    from o3d_building.reconstruction import steps

    building = synthetic.make_building("flat", seed=3_000_001, offset=(5e5, 6.5e6, 30.0))
    scan = synthetic.sample_surface(building, 15000, seed=3_000_001, noise=0.02, include_ground=False)
    kept, _ = synthetic.crop_pattern(scan, building, "viewpoint", seed=3_000_001, fraction=0.25)
    calls = []
    optimize = steps.optimize_cloud
    monkeypatch.setattr(steps, "optimize_cloud", lambda *a, **k: calls.append(1) or optimize(*a, **k))
    result = ob.reconstruct(kept.points, return_result=True)
    assert "hole" in result.completion and "not kept" not in result.completion  # completed, and kept
    assert len(calls) == 1
    # What the second pass would have made of its own optimisation.
    from o3d_building.reconstruction.predicted import PredictedConfig

    second = ob.ReconstructionConfig(complete=True, select=ob.SelectConfig(time_limit=2.0), predicted=PredictedConfig(roofless_margin=None))
    redone = ob.reconstruct(kept.points, second, return_result=True)
    assert len(calls) == 2
    assert len(redone.polygons) == len(result.polygons) and redone.volume == pytest.approx(result.volume, rel=1e-9)


def test_the_sliver_an_l_house_s_selection_keeps_by_a_hair_is_left_out():
    """Complete L seed 2: the optimal selection holds a 0.33 m^2 triangle of roof between a
    wall and the wing's two roof faces (11 faces against the truth's 10); the model without it
    costs under 1e-4 of the objective and explains the same points."""
    truth = synthetic.make_building("L", seed=2)
    scan = synthetic.sample_surface(truth, 20000, seed=2, noise=0.02)
    kept = ob.reconstruct(scan.points, ob.ReconstructionConfig(select=ob.SelectConfig(sliver_width=None)), return_result=True)
    result = ob.reconstruct(scan.points, return_result=True)
    assert len(kept.polygons) == truth.n_polygons + 1 and kept.solver.slivers_removed == 0
    assert result.watertight and len(result.polygons) == truth.n_polygons and result.solver.slivers_removed == 1
    assert "1 sliver face(s) left out" in result.summary()
    assert result.volume == pytest.approx(truth.volume, rel=0.005)
    assert result.fit.within >= kept.fit.within - 1e-3 and result.fit.rms <= kept.fit.rms + 1e-3


def test_a_selection_without_its_sliver_that_does_not_mesh_closed_gives_way_to_the_one_with_it(monkeypatch):
    """The MILP rules out open edges, not two parts of the surface touching at a vertex: where the
    selection without a sliver meshes into no closed surface, the one with it is kept."""
    from dataclasses import replace

    from o3d_building.reconstruction import search

    truth = synthetic.make_building("L", seed=2)
    scan = synthetic.sample_surface(truth, 20000, seed=2, noise=0.02)
    meshed = []
    assemble = search.assemble_mesh

    def touching_where_the_sliver_is_gone(candidates, selected):
        model = assemble(candidates, selected)
        meshed.append(len(model.polygons))
        # Stand in for a non-manifold vertex: the sliver-free L (10 faces) does not mesh closed.
        return replace(model, status="NotManifold") if len(model.polygons) == truth.n_polygons else model

    monkeypatch.setattr(search, "assemble_mesh", touching_where_the_sliver_is_gone)
    result = ob.reconstruct(scan.points, return_result=True)
    assert meshed[-2:] == [truth.n_polygons, truth.n_polygons + 1]
    assert result.watertight and len(result.polygons) == truth.n_polygons + 1 and result.solver.slivers_removed == 0
