from dataclasses import replace

import numpy as np
import pytest

import o3d_building as ob
from o3d_building import synthetic
from o3d_building.geometry.polygons import manifold_check
from o3d_building.reconstruction.walls import WallConfig

from .conftest import shared_folder


@pytest.mark.parametrize("kind, seed", [("gable", 0), ("hip", 1), ("L", 1)])
def test_airborne_scan_reconstructs_closed_with_truth_faces(kind, seed):
    truth = synthetic.make_building(kind, seed=seed)
    scan = synthetic.scan_airborne(truth, 8000, seed=seed)
    result = ob.reconstruct(scan.points, return_result=True)
    assert result.walls.lacks_walls and result.walls.inferred_ground
    assert result.walls.seen_share < 0.2
    assert result.watertight
    if (kind, seed) == ("L", 1):
        # Borderline (issue 18): the step-wall search at the L's inner corner finds either the
        # two legs or one leg and a chord across the corner, depending on the last bits of
        # floating point (12 polygons on some machines, 11 on others, the solver optimal on
        # both). What is robust is asserted: closed, the volume, and the count to one face.
        assert abs(len(result.polygons) - truth.n_polygons) <= 1
    else:
        assert len(result.polygons) == truth.n_polygons
    assert result.volume == pytest.approx(truth.volume, rel=0.06)


def test_complete_scan_infers_nothing():
    truth = synthetic.make_building("gable", seed=1)
    result = ob.reconstruct(synthetic.sample_surface(truth, 15000, seed=1, noise=0.02).points, return_result=True)
    assert not result.walls.lacks_walls
    assert result.walls.inferred_walls == result.walls.step_walls == 0 and not result.walls.inferred_ground
    assert result.walls.seen_share > 0.95 and result.walls.hole_edges == 0 and result.walls.hole_share == 0.0
    # The outline is the points' (grown by the edge margin): the model's footprint nearly fills it.
    ground = sum(p.area for p in result.polygons if p.label == "ground")
    assert 0.9 * result.walls.outline_area < ground <= result.walls.outline_area


def test_a_crop_s_hole_edges_are_measured_along_the_outline():
    """A 25% viewpoint crop of a walled scan: part of the outline shows no wall, and the
    unseen edges the seen walls close count as a hole's, their length a share of the outline."""
    truth = synthetic.make_building("gable", seed=3_000_250, offset=(5e5, 6.5e6, 30.0))
    scan = synthetic.sample_surface(truth, 15000, seed=3_000_250, noise=0.02, include_ground=False)
    kept, _ = synthetic.crop_viewpoint(scan, 0.25, seed=3_000_250)
    walls = ob.reconstruct(kept.points, ob.ReconstructionConfig(complete=False), return_result=True).walls
    assert 0.5 < walls.seen_share < 0.95
    assert walls.hole_edges >= 1 and 0.0 < walls.hole_share < 0.5


def test_one_occluded_wall_is_inferred():
    truth = synthetic.make_building("flat", seed=2)
    scan = synthetic.sample_surface(truth, 15000, seed=2, noise=0.02)
    kept, _ = synthetic.crop_occlusion(scan, truth, "wall", seed=0)
    result = ob.reconstruct(kept.points, return_result=True)
    assert result.walls.inferred_walls == 1
    assert result.watertight and len(result.polygons) == truth.n_polygons


@pytest.mark.parametrize("seed", [3000900, 3000902])
def test_unseen_step_wall_of_a_walled_scan_is_inferred(seed):
    # A two-height building whose one unseen wall is the step between its parts: the outline is
    # whole, so only the step search inside the roof finds it (without it 8% and 22% too large).
    truth = synthetic.make_building("multi", seed=seed, offset=(5e5, 6.5e6, 30.0))
    scan = synthetic.sample_surface(truth, 15000, seed=seed, noise=0.02, include_ground=False)
    kept, removed = synthetic.crop_walls(scan, truth, 1, seed=seed)
    assert {truth.polygons[i].label for i in np.unique(removed.polygon_ids)} == {"wall"}
    result = ob.reconstruct(kept.points, ob.ReconstructionConfig(complete=False), return_result=True)
    assert not result.walls.lacks_walls and result.walls.step_walls == 1
    assert result.watertight and len(result.polygons) == truth.n_polygons
    assert result.volume == pytest.approx(truth.volume, rel=0.03)


def test_complete_walled_steps_are_left_to_the_scan():
    # The step search runs on walled scans too; a step wall the scan saw is not inferred again.
    truth = synthetic.make_building("multi", seed=3000900)
    result = ob.reconstruct(synthetic.sample_surface(truth, 15000, seed=1, noise=0.02).points,
                            ob.ReconstructionConfig(complete=False), return_result=True)
    assert result.walls.step_walls == 0 and result.watertight and len(result.polygons) == truth.n_polygons


def test_given_ground_height_and_footprint_are_used():
    offset = (538000.0, 6584000.0, 20.0)
    truth = synthetic.make_building("hip", seed=3, offset=offset)
    scan = synthetic.scan_airborne(truth, 8000, seed=3, wall_density=0.0)
    ground = [p for p in truth.polygons if p.label == "ground"][0]
    config = ob.ReconstructionConfig(walls=WallConfig(ground_z=20.0))
    result = ob.reconstruct(scan.points, config, return_result=True, footprint=ground.outer[:, :2])
    assert result.watertight
    assert np.asarray(result.mesh.vertices)[:, 2].min() == pytest.approx(20.0, abs=1e-6)
    assert result.volume == pytest.approx(truth.volume, rel=0.03)


def test_never_mode_is_polyfit_and_fails_typed_on_roof_only_scans():
    truth = synthetic.make_building("gable", seed=0)
    scan = synthetic.scan_airborne(truth, 6000, seed=0, wall_density=0.0)
    config = ob.ReconstructionConfig(walls=WallConfig(mode="never"))
    with pytest.raises(ob.BuildingError):
        ob.reconstruct(scan.points, config)


def test_real_city3d_building_reconstructs_closed():
    folder = shared_folder("city3d")
    points = np.asarray(ob.read_point_cloud(folder / "24.ply").points)
    result = ob.reconstruct(points, return_result=True)
    assert result.watertight and result.walls.lacks_walls
    assert len(result.polygons) >= 6


def test_real_building3d_roof_reconstructs_closed_in_projected_coordinates():
    folder = shared_folder("building3d")
    points = np.asarray(ob.read_point_cloud(folder / "xyz" / "10004.xyz").points)
    mesh = ob.reconstruct(points)
    vertices = np.asarray(mesh.vertices)
    assert mesh.is_edge_manifold(allow_boundary_edges=False) and mesh.is_vertex_manifold()
    assert manifold_check(vertices, np.asarray(mesh.triangles))[0] == "NoError"
    assert vertices[:, 0].min() > 5e5 and vertices[:, 1].min() > 6e6
    assert np.abs(vertices[:, :2].max(axis=0) - points[:, :2].max(axis=0)).max() < 3.0


def test_step_wall_found_where_the_higher_part_is_on_no_plane():
    # A low flat roof (plane 0, z = 3 m) beside a higher part (z = 6 m) that RANSAC left
    # unassigned (-1): the jump between them is a step wall along x = 5.
    from o3d_building.reconstruction.planes import Plane
    from o3d_building.reconstruction.walls import _step_segments

    gx, gy = np.meshgrid(np.arange(0.0, 10.0, 0.3), np.arange(0.0, 6.0, 0.3))
    xy = np.column_stack([gx.ravel(), gy.ravel()])
    z = np.where(xy[:, 0] < 5.0, 3.0, 6.0)
    points = np.column_stack([xy, z])
    labels = np.where(xy[:, 0] < 5.0, 0, -1)
    planes = [Plane(np.array([0.0, 0.0, 1.0]), -3.0, np.flatnonzero(labels == 0))]
    found = _step_segments(points, labels, planes, 0.6, WallConfig(), seed=0)
    assert len(found) == 1
    segment, low, high = found[0]
    assert abs(segment.direction[0]) < 0.05  # runs along y
    assert abs(segment.start[0] - 5.0) < 0.61 and abs(segment.end[0] - 5.0) < 0.61
    assert segment.length > 4.0
    assert abs(low - 3.0) < 1e-6 and abs(high - 6.0) < 1e-6


def test_outline_reaches_the_roof_edge_beyond_the_outermost_points():
    # A flat 10 m x 6 m roof sampled at 0.5 m cell centres: the outermost points lie 0.25 m
    # inside the edge. The hull runs through them; grown by half a spacing it is the edge.
    gx, gy = np.meshgrid(np.arange(0.25, 10.0, 0.5), np.arange(0.25, 6.0, 0.5))
    roof = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, 5.0)])
    rng = np.random.default_rng(0)
    roof[:, 2] += rng.normal(0.0, 0.01, len(roof))
    extents = {}
    for margin in (0.0, 0.5):
        config = ob.ReconstructionConfig(walls=WallConfig(outline=replace(WallConfig().outline, edge_margin=margin)))
        result = ob.reconstruct(roof, config, return_result=True)
        assert result.watertight and result.walls.lacks_walls
        vertices = np.asarray(result.mesh.vertices)
        extents[margin] = np.ptp(vertices[:, :2], axis=0)
    np.testing.assert_allclose(extents[0.5], [10.0, 6.0], atol=0.1)
    assert np.all(extents[0.0] < extents[0.5] - 0.3)


def test_higher_roof_part_kept_by_widening_the_arrangement():
    # City3D #76: a flat part at the eaves' height that the restricted arrangement cannot close;
    # accepted as is, the model leaves it out and its points lie 0.3 m off.
    from o3d_building.geometry.evaluate import planar_roof_points, points_to_mesh

    points = np.asarray(ob.read_point_cloud(shared_folder("city3d") / "76.ply").points)
    rms = {}
    for widen in (True, False):
        search = ob.ReconstructionConfig().search if widen else replace(ob.ReconstructionConfig().search, dropped_roof=None)
        result = ob.reconstruct(points, ob.ReconstructionConfig(search=search), return_result=True)
        assert result.watertight
        vertices = np.asarray(result.mesh.vertices)
        above = points[:, 2] > vertices[:, 2].min() + 1.5
        roof = points[above][planar_roof_points(points)[above]]
        rms[widen] = float(np.sqrt(np.mean(points_to_mesh(roof, vertices, np.asarray(result.mesh.triangles)) ** 2)))
    assert rms[True] < 0.15 < 0.25 < rms[False]


def test_roof_only_weights_apply_only_where_walls_are_inferred(monkeypatch):
    from o3d_building.reconstruction import search

    seen = []
    real_select = search.select_faces

    def spy(candidates, energy, weights, config, start=None):
        seen.append((weights.fitting, weights.coverage, weights.complexity))
        return real_select(candidates, energy, weights, config, start)

    monkeypatch.setattr(search, "select_faces", spy)
    truth = synthetic.make_building("gable", seed=0)
    config = replace(ob.ReconstructionConfig(), roof_only_weights=(0.6, 0.3, 0.1))
    ob.reconstruct(synthetic.sample_surface(truth, 8000, seed=0, noise=0.01).points, config)
    assert seen and set(seen) == {(0.43, 0.27, 0.30)}
    seen.clear()
    ob.reconstruct(synthetic.scan_airborne(truth, 8000, seed=0, noise=0.03, wall_density=0.02).points, config)
    assert seen and set(seen) == {(0.6, 0.3, 0.1)}


def test_a_completions_points_below_the_floor_make_no_step_walls():
    # Predictions below a complete scan's floor pull the ground estimate down; the scanned floor
    # must not then count as a roof beside the real one (the bundled completion did this to this
    # L: 10 spurious step walls, 663 candidates instead of 138, the MILP at its time limit).
    truth = synthetic.make_building("L", seed=0)
    cloud = synthetic.sample_surface(truth, 20000, seed=0, noise=0.02).points
    below = cloud[:200] - np.array([0.0, 0.0, 4.0])
    result = ob.reconstruct(cloud, ob.ReconstructionConfig(complete=False), return_result=True, predicted=below)
    assert result.walls.step_walls == 0 and result.watertight


def test_a_plane_of_predictions_alone_does_not_move_the_ground():
    from o3d_building.reconstruction.planes import Plane
    from o3d_building.reconstruction.walls import estimate_ground

    rng = np.random.default_rng(0)
    # Four scanned walls, 0 to 6 m high, and a flat roof; then a completion's tilted patch 1 m up.
    side = np.linspace(-5, 5, 40)
    height = np.linspace(0, 6, 25)
    s, h = (a.ravel() for a in np.meshgrid(side, height))
    walls = [np.column_stack([np.full_like(s, x), s, h]) for x in (-5, 5)] + [np.column_stack([s, np.full_like(s, y), h]) for y in (-5, 5)]
    gx, gy = (a.ravel() for a in np.meshgrid(side, side))
    roof = np.column_stack([gx, gy, np.full_like(gx, 6.0)])
    observed = np.concatenate(walls + [roof])
    patch = np.column_stack([rng.uniform(-3, 3, 300), rng.uniform(-3, 3, 300), np.zeros(300)])
    patch[:, 2] = 1.0 + 0.15 * patch[:, 0]
    points = np.concatenate([observed, patch])
    n_observed = len(observed)
    planes = [Plane(np.array([1.0, 0.0, 0.0]), 5.0, np.arange(len(walls[0]))),
              Plane(np.array([0.0, 0.0, 1.0]), -6.0, n_observed - len(roof) + np.arange(len(roof))),
              Plane(np.array([-0.148, 0.0, 0.989]), -0.989, n_observed + np.arange(300))]
    config = WallConfig()
    # Taken for a low roof, the patch would make the scan roof-only and the ground sink.
    assert estimate_ground(points, planes, config) == pytest.approx(-config.default_wall_height)
    assert estimate_ground(points, planes, config, n_observed=n_observed) == pytest.approx(0.0)
    # Without a scanned roof, a completion's roof is the roof: the walls were scanned to the ground.
    walls_only = np.concatenate(walls)
    predicted_roof = Plane(np.array([0.0, 0.0, 1.0]), -6.0, len(walls_only) + np.arange(len(roof)))
    points = np.concatenate([walls_only, roof])
    assert estimate_ground(points, [planes[0], predicted_roof], config, n_observed=len(walls_only)) == pytest.approx(0.0)


def test_a_scanned_roof_plane_s_height_is_its_scanned_points_not_its_predicted_ones():
    from o3d_building.reconstruction.planes import Plane
    from o3d_building.reconstruction.walls import estimate_ground

    # Scanned walls 0-6 m and a flat roof at 6 m; the roof plane also holds a completion's
    # points near the ground (where it cuts a predicted wall, in a real case).
    side = np.linspace(-5, 5, 40)
    s, h = (a.ravel() for a in np.meshgrid(side, np.linspace(0, 6, 25)))
    walls = np.concatenate([np.column_stack([np.full_like(s, x), s, h]) for x in (-5, 5)])
    gx, gy = (a.ravel() for a in np.meshgrid(side, side))
    roof = np.column_stack([gx, gy, np.full_like(gx, 6.0)])
    low = np.column_stack([np.resize(gx, 2000), np.resize(gy, 2000), np.full(2000, 0.5)])
    points = np.concatenate([walls, roof, low])
    n_observed = len(walls) + len(roof)
    planes = [Plane(np.array([1.0, 0.0, 0.0]), 5.0, np.arange(len(walls))),
              Plane(np.array([0.0, 0.0, 1.0]), -6.0, np.arange(len(walls), len(points)))]
    config = WallConfig()
    assert estimate_ground(points, planes, config) == pytest.approx(-config.default_wall_height)
    assert estimate_ground(points, planes, config, n_observed=n_observed) == pytest.approx(0.0)


def test_predictions_that_pull_a_roof_plane_by_centimetres_leave_its_height_as_it_was():
    from o3d_building.reconstruction.planes import Plane
    from o3d_building.reconstruction.walls import estimate_ground

    # An airborne crop's lowest roof at about ground_gap (2 m) over its lowest point: its scanned
    # points just under, with a completion's roof points on it just over. Taking the scanned
    # median alone would move the ground 3 m on a centimetre (Building3D 10035, 10044 crops).
    side = np.linspace(-5, 5, 30)
    gx, gy = (a.ravel() for a in np.meshgrid(side, side))
    floor = np.column_stack([gx[:60], gy[:60], np.zeros(60)])
    scanned_roof = np.column_stack([gx, gy, np.full_like(gx, 1.99)])
    predicted_roof = np.column_stack([gx, gy, np.full_like(gx, 2.03)])
    points = np.concatenate([floor, scanned_roof, predicted_roof])
    n_observed = len(floor) + len(scanned_roof)
    planes = [Plane(np.array([0.0, 0.0, 1.0]), -2.0, np.arange(len(floor), len(points)))]
    config = WallConfig()
    assert estimate_ground(points, planes, config, n_observed=n_observed) == pytest.approx(0.0)


def test_the_scan_s_outline_area_leaves_a_completion_s_points_out():
    """`WallReport.outline_area` is what the quality gate holds the model's footprint to: the
    same for a cropped scan with and without predicted points (a network's scatter would grow
    it), while the walls stand on the outline of all of them."""
    from o3d_building.completion.network import farthest_point_sample

    truth = synthetic.make_building("L", seed=3_000_501, offset=(5e5, 6.5e6, 30.0))
    scan = synthetic.sample_surface(truth, 15000, seed=3_000_501, noise=0.02, include_ground=False)
    kept, removed = synthetic.crop_viewpoint(scan, 0.25, seed=3_000_501)
    config = ob.ReconstructionConfig(complete=False)
    plain = ob.reconstruct(kept.points, config, return_result=True)
    scatter = removed.points[farthest_point_sample(removed.points, 256, 0)] + np.random.default_rng(0).normal(0, 1.0, (256, 3))
    completed = ob.reconstruct(kept.points, config, return_result=True, predicted=scatter)
    assert completed.n_predicted > 0
    assert completed.walls.outline_area == pytest.approx(plain.walls.outline_area, rel=1e-9)
