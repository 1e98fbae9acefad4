"""The door for predicted points: drop, snap, densify, and the faces they carry."""

import numpy as np
import pytest

import o3d_building as ob
from o3d_building import synthetic
from o3d_building.completion.network import farthest_point_sample
from o3d_building.errors import NonFiniteInputError, PredictedPointsError
from o3d_building.reconstruction.planes import Plane
from o3d_building.reconstruction.predicted import PredictedConfig, predicted_share, predicted_support

OFFSET = (5e5, 6.5e6, 30.0)


def _cropped(kind, seed, fraction=0.25):
    building = synthetic.make_building(kind, seed=seed, offset=OFFSET)
    scan = synthetic.sample_surface(building, 12000, seed=seed, noise=0.02, include_ground=False)
    kept, removed = synthetic.crop_viewpoint(scan, fraction, seed=seed)
    return building, kept.points, removed.points


def test_predictions_on_seen_surfaces_are_dropped_and_holes_are_densified():
    rng = np.random.default_rng(0)
    # An observed half plane z = 0 (x < 0) at 0.1 m spacing, and predictions over both halves.
    gx, gy = np.meshgrid(np.arange(-5, 0, 0.1), np.arange(-5, 5, 0.1))
    observed = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    plane = Plane(np.array([0.0, 0.0, 1.0]), 0.0, np.arange(len(observed)))
    predicted = np.column_stack([rng.uniform(-5, 5, 200), rng.uniform(-5, 5, 200), rng.normal(0, 0.05, 200)])
    support = predicted_support(predicted, observed, 0.1, [plane], PredictedConfig())
    assert support.n_kept < 130  # about half lie on the seen half
    assert (support.points[:, 0] > -0.2).all()  # nothing left on the seen half
    assert support.n_snapped == support.n_kept  # all within snap distance of the extended plane
    assert np.abs(support.points[:, 2]).max() < 1e-9  # snapped exactly onto it
    # The hole (5 m x 10 m) is filled at about the observed density (0.01 m^2 a point).
    assert 0.6 * 5000 < len(support.points) < 1.4 * 5000


def test_true_missing_points_of_a_wall_under_a_lower_wing_leave_the_ground_where_it_was_scanned():
    """256 true points of an L's missing long wall: the lower wing's roof plane takes some of
    them in where it cuts that wall, 4 m down. Its height is its scanned points' (they had made
    it a low roof, the scan roof-only and the ground 3 m too low: 31% too much volume)."""
    building = synthetic.make_building("L", seed=3_000_502, offset=OFFSET)
    scan = synthetic.sample_surface(building, 15000, seed=3_000_502, noise=0.02, include_ground=False)
    kept, removed = synthetic.crop_pattern(scan, building, "wall", seed=3_000_502)
    oracle = removed.points[farthest_point_sample(removed.points, 256, 3_000_502)]
    result = ob.reconstruct(kept.points, ob.ReconstructionConfig(complete=False), return_result=True, predicted=oracle)
    assert result.watertight
    assert abs(result.volume / building.volume - 1) < 0.03
    assert np.asarray(result.mesh.vertices)[:, 2].min() == pytest.approx(kept.points[:, 2].min(), abs=0.1)


@pytest.mark.parametrize("kind,seed", [("flat", 3_000_001), ("L", 3_000_001), ("L", 3_000_002)])
def test_true_missing_points_at_generator_size_close_a_cropped_corner(kind, seed):
    """PF-Net's 25% crop takes a roof edge with the walls' tops: these three come back 17-66%
    too small without completion (the roof plane's or a wing's points are gone); 256 true
    missing points through the door restore them."""
    building, kept, removed = _cropped(kind, seed)
    plain = ob.reconstruct(kept, ob.ReconstructionConfig(complete=False), return_result=True)
    assert abs(plain.volume / building.volume - 1) > 0.1
    oracle = removed[farthest_point_sample(removed, 256, 0)]
    result = ob.reconstruct(kept, return_result=True, predicted=oracle)
    assert result.watertight
    assert abs(result.volume / building.volume - 1) < 0.03
    assert len(result.polygons) == building.n_polygons
    assert result.n_predicted > 0
    # Some faces rest mainly on predicted points, most on observed ones.
    assert 1 <= result.predicted_faces < len(result.polygons)


def test_complete_scan_with_predictions_on_it_is_unchanged():
    building = synthetic.make_building("gable", seed=3_000_002, offset=OFFSET)
    scan = synthetic.sample_surface(building, 12000, seed=1, noise=0.02, include_ground=False)
    plain = ob.reconstruct(scan.points, return_result=True)
    on_surface = scan.points[farthest_point_sample(scan.points, 256, 0)]
    result = ob.reconstruct(scan.points, return_result=True, predicted=on_surface)
    # Nearly all dropped (a noisy scan point the outlier filter took may stand alone), and the
    # model is the same.
    assert result.n_predicted <= 0.01 * result.n_points
    assert len(result.polygons) == len(plain.polygons)
    assert result.volume == pytest.approx(plain.volume, rel=1e-3)


def test_bad_predicted_points_get_typed_errors():
    _, kept, removed = _cropped("gable", 3_000_001)
    with pytest.raises(PredictedPointsError, match="shape"):
        ob.reconstruct(kept, predicted=np.zeros((10, 2)))
    nan = removed[:20].copy()
    nan[3, 1] = np.nan
    with pytest.raises(NonFiniteInputError):
        ob.reconstruct(kept, predicted=nan)
    with pytest.raises(PredictedPointsError, match="another frame"):
        ob.reconstruct(kept, predicted=removed[:50] - np.array(OFFSET))  # a local frame, not the cloud's
    empty = ob.reconstruct(kept, return_result=True, predicted=np.zeros((0, 3)))
    assert empty.n_predicted == 0


def test_predicted_share_counts_supporting_points_per_polygon():
    from o3d_building.geometry.polygons import Polygon

    square = Polygon(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]]), normal=np.array([0, 0, 1.0]))
    points = np.array([[0.2, 0.2, 0], [0.5, 0.5, 0.01], [0.8, 0.2, 0], [0.5, 0.5, 2.0], [3, 3, 0]])
    predicted = np.array([True, True, False, True, True])
    # Two of the three points on the square are predicted; the far ones support nothing.
    assert predicted_share([square], points, predicted, 0.05)[0] == pytest.approx(2 / 3)


def test_height_over_roof_is_measured_from_the_roof_point_nearest_in_plan():
    from o3d_building.reconstruction.predicted import height_over_roof

    # A roof z = 5 + 0.5 x over the plan [0, 10] x [0, 6] on a 0.25 m grid.
    gx, gy = np.meshgrid(np.arange(0.125, 10, 0.25), np.arange(0.125, 6, 0.25))
    roof = np.column_stack([gx.ravel(), gy.ravel(), 5 + 0.5 * gx.ravel()])
    predicted = np.array([[2.125, 3.125, 7.0625], [2.125, 3.125, 4.0625], [12.0, 3.125, 5.0]])
    # 6.0625 under the first two; beyond the plan, the edge's 9.9375.
    np.testing.assert_allclose(height_over_roof(predicted, roof), [1.0, -2.0, 5.0 - 9.9375])
    assert height_over_roof(predicted[:0], roof).shape == (0,)


@pytest.mark.parametrize("kind,seed", [("gable", 3_000_201), ("shed", 3_000_101)])
def test_a_roof_the_walls_show_wins_over_predicted_roof_points(kind, seed):
    """A terrestrial scan (roof unseen) whose gable ends or sloped sides show the roof: a
    network's roof points, scattered about the true roof and most of a metre above it as ours
    are (median 0.4-1.6 m on the tuning scans), used to give a higher roof (the door took them
    as the roof). The roof the walls show is kept now."""
    building = synthetic.make_building(kind, seed=seed, offset=OFFSET)
    scan = synthetic.sample_surface(building, 15000, seed=seed, noise=0.02, include_ground=False)
    kept, removed = synthetic.crop_pattern(scan, building, "roof", seed=seed)
    rng = np.random.default_rng(seed)
    guess = removed.points[farthest_point_sample(removed.points, 256, 0)] + np.array([0.0, 0.0, 0.8])
    guess += rng.normal(0.0, 0.3, guess.shape)
    shown = ob.reconstruct(kept.points, return_result=True, predicted=guess)
    assert shown.watertight and abs(shown.volume / building.volume - 1) < 0.03
    assert shown.roof.from_walls == "sloped"
    taken = ob.reconstruct(kept.points, ob.ReconstructionConfig(predicted=PredictedConfig(shown_roof_band=None)),
                           return_result=True, predicted=guess)
    assert not taken.watertight or abs(taken.volume / building.volume - 1) > 0.05
    # Points as precise as a scan's (the true missing ones) are trusted: they give the roof.
    exact = ob.reconstruct(kept.points, return_result=True, predicted=removed.points[farthest_point_sample(removed.points, 256, 0)])
    assert exact.watertight and abs(exact.volume / building.volume - 1) < 0.008
    assert not exact.roof.lacks_roof


def test_predictions_far_above_the_walls_tops_mean_a_cut_not_a_roof():
    """A shed cropped 40% from above (tuning scan 3 000 151): the cut wall tops look like a
    sloped roof, but the network's points lie metres above them: they are kept, and the model
    reaches the true roof (with the walls' roof it comes back 30% too small)."""
    seed = 3_000_151
    building = synthetic.make_building("shed", seed=seed, offset=OFFSET)
    scan = synthetic.sample_surface(building, 15000, seed=seed, noise=0.02, include_ground=False)
    kept, removed = synthetic.crop_pattern(scan, building, "viewpoint", seed=seed, fraction=0.4)
    # The true missing points with a network's scatter (as precise as a scan, they are trusted
    # whatever the walls show).
    guess = removed.points[farthest_point_sample(removed.points, 256, 0)]
    guess = guess + np.random.default_rng(seed).normal(0.0, 0.3, guess.shape)
    result = ob.reconstruct(kept.points, return_result=True, predicted=guess)
    assert result.roof.cut_top
    assert result.watertight and abs(result.volume / building.volume - 1) < 0.05
    # Points as precise as a scan's are trusted, and still tell the cut (which is what
    # complete="auto" keeps a completion of this scan for).
    exact = ob.reconstruct(kept.points, return_result=True, predicted=removed.points[farthest_point_sample(removed.points, 256, 0)])
    assert exact.roof.cut_top
    assert exact.watertight and abs(exact.volume / building.volume - 1) < 0.01
    never = PredictedConfig(cut_top_share=1.0)
    walls_roof = ob.reconstruct(kept.points, ob.ReconstructionConfig(predicted=never), return_result=True, predicted=guess)
    assert not walls_roof.watertight or walls_roof.volume / building.volume - 1 < -0.1


def test_prediction_scatter_tells_a_scan_like_completion_from_a_network_s():
    from o3d_building.reconstruction.predicted import prediction_scatter

    rng = np.random.default_rng(0)
    plane = np.column_stack([rng.uniform(0, 10, 256), rng.uniform(0, 10, 256), np.zeros(256)])
    assert prediction_scatter(plane + rng.normal(0, 0.02, plane.shape)) < 0.03
    assert prediction_scatter(plane + rng.normal(0, 0.3, plane.shape)) > PredictedConfig().trusted_scatter
    assert prediction_scatter(plane[:5]) == float("inf")


def test_faces_on_a_network_s_scattered_predictions_are_flagged_and_scan_like_ones_are_not():
    """A gable cropped 25%: the true missing points give two faces of their own and no flag
    (as precise as a scan); the same points scattered as a network's are (0.1-0.3 m) give the
    same model, flagged ``rests_on_predictions``: no scanned point checks those faces."""
    building = synthetic.make_building("gable", seed=3_000_001, offset=OFFSET)
    scan = synthetic.sample_surface(building, 12000, seed=1, noise=0.02, include_ground=False)
    kept, removed = synthetic.crop_viewpoint(scan, 0.25, seed=1)
    exact = removed.points[farthest_point_sample(removed.points, 256, 0)]
    trusted = ob.reconstruct(kept.points, return_result=True, predicted=exact)
    assert trusted.predicted_faces >= 1 and "rests_on_predictions" not in trusted.flags
    guess = exact + np.random.default_rng(0).normal(0.0, 0.2, exact.shape)
    scattered = ob.reconstruct(kept.points, return_result=True, predicted=guess)
    assert scattered.predicted_faces >= 1 and "rests_on_predictions" in scattered.flags
    assert scattered.volume == pytest.approx(building.volume, rel=0.02)
    quiet = ob.ReconstructionConfig(quality=ob.QualityGate(flag_predicted_faces=False))
    assert "rests_on_predictions" not in ob.reconstruct(kept.points, quiet, return_result=True, predicted=guess).flags


def _scattered_wall(seed, shift=1.0):
    """A gable house without one wall, and 256 points of that wall pushed out by a network-like
    scatter (``shift`` +- 0.4 m along the wall's outward normal, 0.3 m along it): most lie
    beyond the roof's edge."""
    building = synthetic.make_building("gable", seed=seed, offset=OFFSET)
    scan = synthetic.sample_surface(building, 12000, seed=seed, noise=0.02, include_ground=False)
    kept, removed = synthetic.crop_pattern(scan, building, "wall", seed=seed)
    wall = removed.points[farthest_point_sample(removed.points, 256, 0)]
    centred = wall - wall.mean(axis=0)
    normal = np.linalg.svd(centred, full_matrices=False)[2][-1]
    normal[2] = 0.0
    normal /= np.linalg.norm(normal)
    if normal @ (wall.mean(axis=0) - kept.points.mean(axis=0)) < 0:
        normal = -normal
    rng = np.random.default_rng(seed)
    predicted = wall + normal * rng.normal(shift, 0.4, (len(wall), 1)) + rng.normal(0.0, 0.3, wall.shape)
    return building, kept.points, predicted


@pytest.mark.parametrize("seed, shift", [(3_000_201, 1.0), (3_000_202, 2.5)])
def test_predicted_walls_beyond_a_roof_the_scan_saw_whole_are_dropped(seed, shift):
    """A wall under a roof the scan saw whole stands at the roof's edge (the outline gives it):
    scattered predictions of it, mostly beyond the roof, are all dropped (`roofless_walls`),
    and the model is the plain one's; taken in, they push that wall out. 3 000 202 lacks a
    gable end, and its predictions lie 2.5 m beyond it (as the bundled network's do): along the
    gable end the roof neither rises nor falls, though it does from the far side of their
    neighbourhood, which had counted them as roof."""
    building, kept, predicted = _scattered_wall(seed, shift)
    plain = ob.reconstruct(kept, ob.ReconstructionConfig(complete=False), return_result=True)
    result = ob.reconstruct(kept, ob.ReconstructionConfig(complete=False), return_result=True, predicted=predicted)
    taken = ob.reconstruct(kept, ob.ReconstructionConfig(complete=False, predicted=PredictedConfig(roofless_margin=None)),
                           return_result=True, predicted=predicted)
    assert abs(plain.volume / building.volume - 1) < 0.03
    assert result.watertight and abs(result.volume / building.volume - 1) < 0.03
    assert len(result.polygons) == building.n_polygons
    assert result.predictions_kept < 20
    assert result.predictions_as_walls > 200 and taken.predictions_as_walls == 0
    assert taken.volume / building.volume - 1 > 0.03


def test_predictions_at_roof_height_beyond_the_scan_are_a_crop_and_kept():
    """The same rule leaves a crop's predictions alone: beyond the scan, they rise to the roof."""
    from o3d_building.reconstruction.predicted import roofless_walls

    rng = np.random.default_rng(0)
    # A flat roof at z = 6 over x in [0, 10] (seen up to x = 6) and its wall at x = 0 (a third of the points).
    gx, gy = np.meshgrid(np.arange(0, 6, 0.2), np.arange(0, 8, 0.2))
    roof = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, 6.0)])
    observed = np.concatenate([roof, np.column_stack([np.zeros(600), rng.uniform(0, 8, 600), rng.uniform(0, 6, 600)])])
    cut_roof = np.column_stack([rng.uniform(6, 10, 150), rng.uniform(0, 8, 150), rng.normal(6, 0.2, 150)])
    cut_wall = np.column_stack([rng.normal(10, 0.2, 100), rng.uniform(0, 8, 100), rng.uniform(0, 6, 100)])
    assert not roofless_walls(np.concatenate([cut_roof, cut_wall]), observed).any()
    # A wall alone beyond the roof's edge: dropped, and so is the wall-height scatter under the roof.
    stray = np.column_stack([rng.normal(6.8, 0.3, 100), rng.uniform(0, 8, 100), rng.uniform(0, 5, 100)])
    assert roofless_walls(stray, observed).all()
    # In the door it is for scans with walls: an airborne roof's (no wall plane) keeps them.
    roof_plane = Plane(np.array([0.0, 0.0, 1.0]), -6.0, np.arange(len(roof)))
    wall_plane = Plane(np.array([1.0, 0.0, 0.0]), 0.0, np.arange(len(roof), len(observed)))
    walled = predicted_support(stray, observed, 0.2, [roof_plane, wall_plane])
    airborne = predicted_support(stray, roof, 0.2, [roof_plane])
    assert walled.n_kept == 0
    assert airborne.n_kept > 50
    # ... and for a network's scatter: points as precise as a scan (a wall 1 m beyond) are kept.
    gy, gz = np.meshgrid(np.arange(0, 8, 0.5), np.arange(0, 5, 0.5))
    precise = np.column_stack([np.full(gy.size, 6.8), gy.ravel(), gz.ravel()])
    assert predicted_support(precise, observed, 0.2, [roof_plane, wall_plane]).n_kept == len(precise)


def test_scatter_of_a_wall_missing_in_a_notch_is_dropped_though_inside_the_convex_hull():
    """An L's inner wall is inside the plan convex hull of the scan: the outline tells that its
    scatter lies beyond the roof (`roofless_walls`); a scan without its roof keeps them."""
    from o3d_building.reconstruction.predicted import roofless_walls

    rng = np.random.default_rng(1)
    gx, gy = np.meshgrid(np.arange(0, 10, 0.2), np.arange(0, 10, 0.2))
    in_l = (gx.ravel() <= 4) | (gy.ravel() <= 4)
    roof = np.column_stack([gx.ravel()[in_l], gy.ravel()[in_l], np.full(in_l.sum(), 6.0)])
    # Walls on the outer edges; the notch's wall at x = 4 (y from 4 to 10) was not scanned.
    edges = [((0, 0), (10, 0)), ((10, 0), (10, 4)), ((10, 4), (4, 4)), ((4, 10), (0, 10)), ((0, 10), (0, 0))]
    walls = []
    for (ax, ay), (bx, by) in edges:
        t, z = rng.uniform(0, 1, 400), rng.uniform(0, 6, 400)
        walls.append(np.column_stack([ax + t * (bx - ax), ay + t * (by - ay), z]))
    observed = np.concatenate([roof, *walls])
    stray = np.column_stack([rng.normal(4.8, 0.3, 120), rng.uniform(5, 8, 120), rng.uniform(0, 5, 120)])
    from scipy.spatial import ConvexHull

    equations = ConvexHull(observed[:, :2]).equations
    assert np.all(stray[:, :2] @ equations[:, :2].T + equations[:, 2] < 0)  # all inside the convex hull
    assert roofless_walls(stray, observed).mean() > 0.95
    # The roof unseen: walls hold nearly all the points and the predictions fill the roof.
    roof_plane = Plane(np.array([0.0, 0.0, 1.0]), -6.0, np.arange(len(roof)))
    wall_plane = Plane(np.array([1.0, 0.0, 0.0]), 0.0, np.arange(len(roof), len(observed)))
    walls_only = observed[len(roof):]
    kept = predicted_support(stray, walls_only, 0.2, [Plane(np.array([1.0, 0.0, 0.0]), 0.0, np.arange(len(walls_only)))])
    assert kept.n_kept > 100
    assert predicted_support(stray, observed, 0.2, [roof_plane, wall_plane]).n_kept < 10
