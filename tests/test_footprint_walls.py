"""A closed model's walls put on its footprint's edges."""

import numpy as np
import pytest

from o3d_building import synthetic
from o3d_building.geometry.polygons import manifold_check
from o3d_building.reconstruction.footprint_walls import _manifold, _on_plane, _plan, polygon_shares, walls_on_footprint


def _house(kind="gable", seed=1):
    return synthetic.make_building(kind, seed=seed, offset=(85000.0, 446000.0, 2.0))


@pytest.mark.parametrize("kind", ["gable", "hip", "L", "flat", "multi"])
@pytest.mark.parametrize("change", ["grown", "shrunk", "shifted"])
def test_the_model_comes_back_closed_on_exactly_its_footprint(kind, change):
    import shapely.affinity

    house = _house(kind)
    plan = _plan(house.vertices, house.triangles)
    footprint = {"grown": plan.buffer(0.5, join_style="mitre"), "shrunk": plan.buffer(-0.5, join_style="mitre"),
                 "shifted": shapely.affinity.translate(plan, 0.4, 0.3)}[change]
    moved = walls_on_footprint(house.polygons, footprint)
    status, volume = manifold_check(moved.vertices, moved.triangles)
    assert status == "NoError" and volume == pytest.approx(moved.volume, rel=1e-6)
    assert _plan(moved.vertices, moved.triangles).symmetric_difference(footprint).area < 1e-3
    labels = [p.label for p in moved.polygons]
    assert labels.count("ground") == 1 and "roof" in labels and "wall" in labels
    assert moved.vertices[:, 2].min() == pytest.approx(house.vertices[:, 2].min(), abs=1e-6)
    assert moved.vertices[:, 2].max() <= house.vertices[:, 2].max() + 1e-6  # nothing rises above the model
    if change == "shrunk":
        assert moved.filled == 0 and moved.cut > 0 and moved.volume < house.volume
    if change == "grown":
        assert moved.cut == 0 and moved.filled > 0 and moved.volume > house.volume


def test_a_gable_end_carried_out_continues_its_roof_planes():
    """Grown by half a metre, a gable house keeps its two roof planes (each only longer), gains
    a flat ledge at each eave, and its walls stay four."""
    house = _house("gable")
    plan = _plan(house.vertices, house.triangles)
    moved = walls_on_footprint(house.polygons, plan.buffer(0.5, join_style="mitre"))
    roofs = [p for p in house.polygons if p.label == "roof"]
    new_roofs = [p for p in moved.polygons if p.label == "roof"]
    for roof in roofs:
        same = [p for p in new_roofs if _on_plane(p, roof)]
        assert len(same) == 1 and same[0].area > roof.area
    flat = [p for p in new_roofs if p.normal[2] > 1 - 1e-6]
    assert len(flat) == 2 and len([p for p in moved.polygons if p.label == "wall"]) == 4
    assert moved.vertices[:, 2].max() == pytest.approx(house.vertices[:, 2].max(), abs=1e-6)  # the ridge, carried out


def test_two_neighbours_share_their_wall_without_gap_or_overlap():
    """Two houses on footprints that share an edge, one model reaching 0.4 m past it and the other
    stopping 0.4 m short of it: put on their footprints, they meet on the edge, overlapping nowhere."""
    import shapely

    left = synthetic.make_building("flat", seed=1, rotation_deg=0.0)
    right = synthetic.make_building("gable", seed=2, rotation_deg=0.0)
    x0, y0, x1, y1 = _plan(left.vertices, left.triangles).bounds
    edge = x1 - 0.4
    shift = np.array([x1 - right.vertices[:, 0].min(), (y0 + y1) / 2 - right.vertices[:, 1].mean(), 0.0])
    one = walls_on_footprint(left.polygons, shapely.box(x0, y0, edge, y1))
    two = walls_on_footprint([p.translated(shift) for p in right.polygons], shapely.box(edge, y0, edge + 30, y1))
    assert (_manifold(one.vertices, one.triangles) ^ _manifold(two.vertices, two.triangles)).volume() < 1e-6
    covered = _plan(one.vertices, one.triangles).union(_plan(two.vertices, two.triangles))
    assert shapely.box(edge - 0.8, y0, edge + 0.8, y1).difference(covered).area < 1e-3


def test_a_model_already_on_its_footprint_is_unchanged():
    house = _house("hip")
    plan = _plan(house.vertices, house.triangles)
    moved = walls_on_footprint(house.polygons, plan)
    assert moved.volume == pytest.approx(house.volume, abs=1e-3)  # m^3: a millimetre-scale fold at most
    assert moved.filled == 0 and moved.cut == pytest.approx(0, abs=1e-6)


def test_shares_follow_the_faces_on_the_same_plane():
    house = _house("gable")
    plan = _plan(house.vertices, house.triangles)
    moved = walls_on_footprint(house.polygons, plan.buffer(0.5, join_style="mitre"))
    shares = np.arange(len(house.polygons), dtype=float) / 10
    got = polygon_shares(house.polygons, moved.polygons, shares, default=-1.0)
    for polygon, share in zip(moved.polygons, got):
        same = [k for k, p in enumerate(house.polygons) if _on_plane(polygon, p)]
        assert share == (shares[same[0]] if same else -1.0)
