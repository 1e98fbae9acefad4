"""reconstruction.quality: a model's fit to its points, and the checks that flag it doubtful."""

import numpy as np
import pytest

from o3d_building import synthetic
from o3d_building.reconstruction.quality import FitReport, footprint_faces, model_fit


def test_model_fit_measures_points_against_the_surface():
    building = synthetic.make_building("gable", seed=3)
    scan = synthetic.sample_surface(building, 3000, seed=0)
    on = model_fit(scan.points, building.vertices, building.triangles, 0.1)
    assert on.within == 1.0 and on.rms < 1e-6
    off = model_fit(scan.points + [0, 0, 1.0], building.vertices, building.triangles, 0.1)
    assert off.within < 0.7 and off.rms > 0.3


def test_a_model_doubtful_against_its_points_is_flagged():
    from o3d_building.reconstruction.quality import QualityGate

    building = synthetic.make_building("gable", seed=3)
    points = synthetic.sample_surface(building, 3000, seed=0).points
    gate = QualityGate()
    good = model_fit(points, building.vertices, building.triangles, 0.2)
    assert gate.flags(good) == []
    # A sliver a quarter of the building's height: most points far from it.
    sliver = building.vertices.copy()
    sliver[:, 2] = sliver[:, 2].min() + 0.25 * (sliver[:, 2] - sliver[:, 2].min())
    fit = model_fit(points, sliver, building.triangles, 0.2)
    assert "misses_points" in gate.flags(fit)
    # It still explains a third of the points (the ground and the walls' feet): doubtful, not empty.
    assert "explains_little" not in gate.flags(fit)


def test_a_near_empty_closed_model_explains_little():
    """A closed box a tenth of the building's size in each axis, in one corner (what a face
    selection stopped at its time limit can leave on a huge arrangement): it explains under
    0.15 of the points."""
    from o3d_building.reconstruction.quality import QualityGate

    building = synthetic.make_building("gable", seed=3)
    points = synthetic.sample_surface(building, 3000, seed=0).points
    corner = building.vertices.min(axis=0)
    box = corner + 0.1 * (building.vertices - corner)
    fit = model_fit(points, box, building.triangles, 0.2)
    assert fit.within < 0.15
    assert "explains_little" in QualityGate().flags(fit)


def test_a_walled_scan_whose_model_leaves_a_tenth_of_its_points_is_flagged():
    """A scan that saw its walls saw the whole surface but a part: its model misses points
    below 0.9 of them explained; an airborne roof's (trees, chimneys) only below 0.8."""
    from o3d_building.reconstruction.quality import QualityGate

    building = synthetic.make_building("gable", seed=3)
    points = synthetic.sample_surface(building, 3000, seed=0).points
    # A part the model left out: 450 points 20 m away (0.87 of the points explained).
    cloud = np.concatenate([points, points[:450] + [20.0, 0.0, 0.0]])
    fit = model_fit(cloud, building.vertices, building.triangles, 0.2)
    assert 0.85 < fit.within < 0.9
    gate = QualityGate()
    assert "misses_points" in gate.flags(fit, wall_share=0.5)
    assert "misses_points" not in gate.flags(fit, wall_share=0.1)


def test_the_oblique_outline_check_takes_a_footprint_split_in_faces_and_a_self_touching_ring():
    from o3d_building.reconstruction.quality import QualityGate

    gate = QualityGate()
    fit = FitReport(rms=0.05, within=1.0, tolerance=0.2)
    halves = [np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float), np.array([[1, 0], [2, 0], [2, 1], [1, 1]], float)]
    assert "outline_oblique" not in gate.flags(fit, ground_rings=halves)
    chamfered = [np.array([[0, 0], [2, 0], [2, 0.2], [1.2, 1], [0, 1]], float)]  # 20% of the perimeter at 45 degrees
    assert "outline_oblique" in gate.flags(fit, ground_rings=chamfered)
    bow_tie = [np.array([[0, 0], [2, 1], [2, 0], [0, 1]], float)]
    gate.flags(fit, ground_rings=bow_tie)  # no exception from shapely
    assert "outline_oblique" not in gate.flags(fit, ground_rings=None)


def test_the_footprint_is_the_ground_faces_or_else_the_downward_ones():
    from o3d_building.geometry.polygons import Polygon

    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    ground = Polygon(square, [], np.array([0.0, 0.0, -1.0]), "ground")
    bottom = Polygon(square, [], np.array([0.0, 0.0, -1.0]), "roof")
    top = Polygon(square + [0, 0, 3], [], np.array([0.0, 0.0, 1.0]), "roof")
    assert footprint_faces([top, ground]) == [ground]
    assert footprint_faces([top, bottom]) == [bottom]  # no ground face: the faces facing down
    assert footprint_faces([top]) == []


def test_the_fit_of_no_points_is_not_a_number():
    fit = model_fit(np.zeros((0, 3)), np.eye(3), np.array([[0, 1, 2]]), 0.2)
    assert isinstance(fit, FitReport) and np.isnan(fit.rms) and np.isnan(fit.within) and fit.tolerance == 0.2


def test_the_unobserved_share_is_the_plan_over_no_point():
    import shapely

    from o3d_building.reconstruction.quality import unobserved_share

    plan = shapely.box(0.0, 0.0, 20.0, 10.0)
    grid = np.stack(np.meshgrid(np.arange(0.25, 20.0, 0.5), np.arange(0.25, 10.0, 0.5)), axis=-1).reshape(-1, 2)
    points = np.column_stack([grid, np.full(len(grid), 5.0)])
    assert unobserved_share(plan, points, 1.0) == 0.0
    # The points over the plan's west quarter gone: that quarter, less the tolerance's strip.
    east = points[points[:, 0] > 5.0]
    assert 0.2 <= unobserved_share(plan, east, 1.0) <= 0.25
    # A courtyard is not part of the plan: a ring of points around it leaves nothing unobserved.
    yard = shapely.box(0.0, 0.0, 20.0, 10.0).difference(shapely.box(6.0, 3.0, 14.0, 7.0))
    ring = points[shapely.contains_xy(yard.buffer(0.3), points[:, 0], points[:, 1])]
    assert unobserved_share(yard, ring, 1.0) == 0.0
    assert unobserved_share(plan, ring, 1.0) > 0.05  # (8 - 2) x (4 - 2) m of 200 m^2
    assert np.isnan(unobserved_share(shapely.Polygon(), points, 1.0))


def test_a_model_whose_plan_is_partly_over_no_point_is_flagged_unless_switched_off():
    from o3d_building.reconstruction.quality import QualityGate

    building = synthetic.make_building("gable", seed=3)
    points = synthetic.sample_surface(building, 3000, seed=0).points
    fit = model_fit(points, building.vertices, building.triangles, 0.2)
    assert "plan_unobserved" in QualityGate().flags(fit, unobserved=0.2)
    assert "plan_unobserved" not in QualityGate().flags(fit, unobserved=0.05)
    assert "plan_unobserved" not in QualityGate(max_unobserved=1.0).flags(fit, unobserved=0.2)
    # A scan that saw its walls: they bound the plan.
    assert "plan_unobserved" not in QualityGate().flags(fit, unobserved=0.2, wall_share=0.5)


def test_a_roof_with_a_hole_the_model_bridges_is_flagged_unobserved_and_the_whole_one_is_not():
    """An airborne flat roof, 20 x 10 m, with no point over a disc 7 m across (a tree, dark
    roofing): the model bridges it, and says that a part of its plan stands over no point."""
    import o3d_building as ob

    rng = np.random.default_rng(0)
    x, y = np.meshgrid(np.arange(-10.0, 10.0, 0.3) + 0.15, np.arange(-5.0, 5.0, 0.3) + 0.15)
    roof = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, 8.0)]) + rng.normal(0.0, 0.02, (x.size, 3))
    whole = ob.reconstruct(roof, ob.ReconstructionConfig(complete=False), return_result=True)
    assert whole.watertight and whole.unobserved < 0.01 and "plan_unobserved" not in whole.flags
    holed = ob.reconstruct(roof[np.hypot(roof[:, 0], roof[:, 1]) > 3.5], ob.ReconstructionConfig(complete=False),
                           return_result=True)
    assert holed.watertight and holed.volume == pytest.approx(whole.volume, rel=0.03)
    assert holed.unobserved > 0.1 and "plan_unobserved" in holed.flags
