"""A model's roof put on its footprint (o3d_building.reconstruction.extrude): closed solids whose
plan is the footprint, with analytic volumes."""

import numpy as np
import pytest

shapely = pytest.importorskip("shapely")

from o3d_building.geometry.polygons import Polygon  # noqa: E402
from o3d_building.reconstruction.extrude import ExtrudeConfig, extrude_on_footprint, result_on_footprint  # noqa: E402


def _gable(x0=0.0, length=10.0, width=6.0, eave=5.0, ridge=7.0, y0=0.0):
    """Two roof faces of a gable over [x0, x0 + length] x [y0, y0 + width], ridge along x."""
    rise, half = ridge - eave, width / 2
    south = np.array([0.0, -rise, half]) / np.hypot(rise, half)
    north = np.array([0.0, rise, half]) / np.hypot(rise, half)
    x1, ym, y1 = x0 + length, y0 + half, y0 + width
    return [Polygon(np.array([[x0, y0, eave], [x1, y0, eave], [x1, ym, ridge], [x0, ym, ridge]]), [], south, "roof"),
            Polygon(np.array([[x0, ym, ridge], [x1, ym, ridge], [x1, y1, eave], [x0, y1, eave]]), [], north, "roof")]


def _plan(extruded):
    """The union of the solid's ground polygons, in plan."""
    return shapely.union_all([shapely.Polygon(p.outer[:, :2], [h[:, :2] for h in p.holes])
                              for p in extruded.polygons if p.label == "ground"])


def _labels(extruded):
    return sorted(p.label for p in extruded.polygons)


def test_a_gable_on_its_own_footprint_is_the_gable():
    out = extrude_on_footprint(_gable(), shapely.box(0, 0, 10, 6), 0.0)
    assert out.closed
    assert out.volume == pytest.approx(10 * 6 * 5 + 10 * 6 * 2 / 2)
    assert _labels(out) == ["ground", "roof", "roof", "wall", "wall", "wall", "wall"]
    assert out.filled == pytest.approx(0.0) and out.cut == pytest.approx(0.0)


def test_a_slit_to_the_footprint_is_closed_by_the_roof_planes_carried_on():
    # The model stands 0.1-0.3 m inside its footprint on every side.
    footprint = shapely.box(-0.3, -0.2, 10.2, 6.1)
    out = extrude_on_footprint(_gable(), footprint, 0.0)
    assert out.closed
    assert _plan(out).symmetric_difference(footprint).area < 1e-6
    assert out.filled == pytest.approx(footprint.area - 60.0)
    # Each plane carried over its own side, the ridge carried to the gable walls: the same
    # seven faces, the volume of the planes over the larger plan.
    south = 5 * 3.2 + (9 - 0.04) / 3
    north = 7 * 3.1 - 3.1**2 / 3
    assert out.volume == pytest.approx(10.5 * (south + north), rel=1e-6)
    assert _labels(out) == ["ground", "roof", "roof", "wall", "wall", "wall", "wall"]


def test_a_roof_beyond_the_footprint_is_cut_at_it():
    footprint = shapely.box(0.5, 0.4, 9.5, 5.5)
    out = extrude_on_footprint(_gable(), footprint, 0.0)
    assert out.closed and out.cut == pytest.approx(60.0 - footprint.area)
    south = 5 * 2.6 + (9 - 0.16) / 3
    north = 7 * 2.5 - 2.5**2 / 3
    assert out.volume == pytest.approx(9 * (south + north), rel=1e-6)


def test_neighbours_on_footprints_that_share_an_edge_share_the_wall():
    # Two row houses whose models stop short of their shared edge, and past it.
    left = extrude_on_footprint(_gable(0.0, 9.8), shapely.box(0, 0, 10, 6), 0.0)
    right = extrude_on_footprint(_gable(9.7, 10.3), shapely.box(10, 0, 20, 6), 0.0)
    assert left.closed and right.closed
    a, b = _plan(left), _plan(right)
    assert a.intersection(b).area < 1e-9
    assert shapely.box(0, 0, 20, 6).difference(a.union(b)).area < 1e-6


def test_a_step_and_a_courtyard_hole_give_the_analytic_volume():
    annex = Polygon(np.array([[10, 0, 3], [14, 0, 3], [14, 6, 3], [10, 6, 3]], float), [], np.array([0, 0, 1.0]), "roof")
    footprint = shapely.Polygon([(0, 0), (14, 0), (14, 6), (0, 6)], [[(2, 2), (3, 2), (3, 2.5), (2, 2.5)]])
    out = extrude_on_footprint(_gable() + [annex], footprint, 0.0)
    assert out.closed
    # The hole's 0.5 m^2 under the south roof, at a height of 6.5 m at its centre.
    assert out.volume == pytest.approx(360 + 4 * 6 * 3 - 0.5 * 6.5, rel=1e-6)
    assert len(_plan(out).interiors) == 1


def test_two_roofs_that_cross_over_their_shared_edge_meet_at_the_crossing():
    tilted = np.array([0.0, -0.5, 1.0]) / np.hypot(0.5, 1.0)
    west = Polygon(np.array([[0, 0, 3], [5, 0, 3], [5, 6, 6], [0, 6, 6]], float), [], tilted, "roof")
    east = Polygon(np.array([[5, 0, 4.5], [9, 0, 4.5], [9, 6, 4.5], [5, 6, 4.5]], float), [], np.array([0, 0, 1.0]), "roof")
    out = extrude_on_footprint([west, east], shapely.box(0, 0, 9, 6), 0.0)
    assert out.closed
    assert out.volume == pytest.approx(9 * 6 * 4.5, rel=1e-6)
    # The wall between them is two triangles, one facing each way, meeting at y = 3.
    inner = [p for p in out.polygons if p.label == "wall" and np.allclose(p.outer[:, 0], 5.0)]
    assert sorted(len(p.outer) for p in inner) == [3, 3]


def test_no_roof_over_the_footprint_gives_nothing_closed():
    out = extrude_on_footprint(_gable(), shapely.box(50, 50, 60, 56), 0.0)
    assert not out.closed and out.polygons == []


def test_a_reconstructed_model_goes_on_its_footprint_unless_that_fills_too_much():
    import o3d_building as ob
    from o3d_building import synthetic

    building = synthetic.make_building("gable", seed=0)
    scan = synthetic.sample_surface(building, 15000, seed=1, noise=0.02)
    result = ob.reconstruct(scan.points, return_result=True)
    assert result.watertight
    plan = shapely.union_all([shapely.Polygon(p.outer[:, :2]) for p in result.polygons if p.label == "ground"])
    near, _ = result_on_footprint(result, plan.buffer(0.2, join_style="mitre"))
    assert near is not result and near.watertight
    assert near.volume == pytest.approx(result.volume, rel=0.05)
    assert len(near.polygons) == len(result.polygons)
    # A footprint 2 m wider all round: two in five of it beyond the roof, whose planes carried
    # that far are a guess.
    wide = plan.buffer(2.0, join_style="mitre")
    far, extruded = result_on_footprint(result, wide)
    assert far is result and extruded.closed and extruded.filled > 0.2 * wide.area
    unlimited, _ = result_on_footprint(result, wide, ExtrudeConfig(max_filled=None))
    assert unlimited is not result and unlimited.watertight and unlimited.volume > 1.2 * result.volume


def test_a_slit_whose_points_lie_off_the_plane_carried_over_it_gets_their_height():
    # A lower annex north of the gable that the model left out: its points at 3 m.
    footprint = shapely.box(0, 0, 10, 9)
    x, y = np.meshgrid(np.arange(0.25, 10, 0.5), np.arange(6.25, 9, 0.5))
    annex = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, 3.0)])
    carried = extrude_on_footprint(_gable(), footprint, 0.0)
    assert carried.closed and carried.volume == pytest.approx(360 + 10 * 3 * 4, rel=1e-6)
    flat = extrude_on_footprint(_gable(), footprint, 0.0, points=annex)
    assert flat.closed and flat.volume == pytest.approx(360 + 10 * 3 * 3, rel=1e-6)
    assert sorted(np.round([p.outer[:, 2].mean() for p in flat.polygons if p.label == "roof"], 3))[0] == 3.0
    # Points that follow the carried plane leave it so.
    along = annex.copy()
    along[:, 2] = 7 - (2 / 3) * (along[:, 1] - 3)
    assert extrude_on_footprint(_gable(), footprint, 0.0, points=along).volume == pytest.approx(carried.volume)


def test_where_two_roofs_overlap_in_plan_the_points_seen_from_above_choose():
    # A model that is not 2.5D: a flat part at 8 m hangs over the east half of a flat roof at
    # 5 m, under which the points lie.
    flat = lambda x0, x1, z: Polygon(np.array([[x0, 0, z], [x1, 0, z], [x1, 6, z], [x0, 6, z]], float), [],  # noqa: E731
                                     np.array([0, 0, 1.0]), "roof")
    roofs = [flat(0, 10, 5.0), flat(5, 10, 8.0)]
    footprint = shapely.box(0, 0, 10, 6)
    assert extrude_on_footprint(roofs, footprint, 0.0).volume == pytest.approx(30 * 5 + 30 * 8)
    x, y = np.meshgrid(np.arange(0.25, 10, 0.5), np.arange(0.25, 6, 0.5))
    low = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, 5.0)])
    assert extrude_on_footprint(roofs, footprint, 0.0, points=low).volume == pytest.approx(60 * 5)
    high = low.copy()
    high[high[:, 0] > 5, 2] = 8.0
    assert extrude_on_footprint(roofs, footprint, 0.0, points=high).volume == pytest.approx(30 * 5 + 30 * 8)


def test_a_model_geos_cannot_put_on_its_footprint_stays_as_it_is(monkeypatch):
    from o3d_building.reconstruction import extrude

    class Model:
        polygons = _gable()

    def refuse(*args, **kwargs):
        raise shapely.errors.GEOSException("TopologyException: side location conflict")

    monkeypatch.setattr(extrude, "_cells", refuse)
    model = Model()
    kept, out = result_on_footprint(model, shapely.box(0, 0, 10, 6))
    assert kept is model and not out.closed and out.status.startswith("GEOSException")


def test_a_model_on_its_footprint_has_its_plan_measured_again():
    """The plan flags judge the footprint the model now stands on: a model said to leave part
    of its outline out covers it there; a footprint wider than the scan stands partly over no
    point."""
    from dataclasses import replace

    import o3d_building as ob
    from o3d_building import synthetic

    building = synthetic.make_building("gable", seed=0)
    scan = synthetic.sample_surface(building, 15000, seed=1, noise=0.02)
    result = ob.reconstruct(scan.points, return_result=True)
    assert result.watertight and result.flags == []
    plan = shapely.union_all([shapely.Polygon(p.outer[:, :2]) for p in result.polygons if p.label == "ground"])
    unfilled = replace(result, flags=["outline_unfilled", "roof_guessed"], outline_fill=0.5)
    near, _ = result_on_footprint(unfilled, plan.buffer(0.2, join_style="mitre"), points=scan.points)
    assert near.flags == ["roof_guessed"] and 0.9 < near.outline_fill < 1.1 and near.unobserved < 0.05
    # Taken for an airborne scan's model (no walls seen), the strip 2 m wide has no point over it.
    airborne = replace(result, wall_share=0.0)
    wide, _ = result_on_footprint(airborne, plan.buffer(2.0, join_style="mitre"), ExtrudeConfig(max_filled=None),
                                  points=scan.points)
    assert wide.flags == ["plan_unobserved"] and wide.unobserved > 0.2
    assert result.wall_share > 0.25
    walled, _ = result_on_footprint(result, plan.buffer(2.0, join_style="mitre"), ExtrudeConfig(max_filled=None),
                                    points=scan.points)
    # Seen walls bound the plan (no plan flag), but the model's walls now stand 2 m off them:
    # the fit is taken again on the model returned, and it misses the wall points.
    assert walled.flags == ["misses_points"] and walled.unobserved > 0.2
    assert walled.fit.within < 0.9 <= result.fit.within
    unmeasured, _ = result_on_footprint(result, plan.buffer(2.0, join_style="mitre"), ExtrudeConfig(max_filled=None))
    assert unmeasured.flags == [] and np.isnan(unmeasured.unobserved) and unmeasured.fit is result.fit
