"""Several buildings in one cloud: split_buildings, and reconstruct's refusal."""

import re

import numpy as np
import pytest

import o3d_building as ob
from o3d_building import synthetic
from o3d_building.errors import SeveralBuildingsError
from o3d_building.reconstruction.split import SplitConfig, building_parts, check_one_building


def _street(offsets, n=6000, seed=0):
    clouds, truths = [], []
    for k, offset in enumerate(offsets):
        truth = synthetic.make_building("gable", seed=seed + k, offset=offset)
        clouds.append(synthetic.sample_surface(truth, n, seed=seed + k, noise=0.02).points)
        truths.append(truth)
    return np.concatenate(clouds), truths


def test_two_houses_are_split_and_each_reconstructs_to_its_truth():
    offset = (538000.0, 6584000.0, 30.0)
    points, truths = _street([offset, (offset[0] + 40.0, offset[1] + 5.0, offset[2])])
    parts = ob.split_buildings(points)
    assert len(parts) == 2 and sum(len(p) for p in parts) == len(points)
    for part in parts:
        truth = min(truths, key=lambda t: np.linalg.norm(t.vertices.mean(axis=0)[:2] - part.mean(axis=0)[:2]))
        result = ob.reconstruct(part, return_result=True)
        assert result.watertight and len(result.polygons) == truth.n_polygons
        assert result.volume == pytest.approx(truth.volume, rel=0.02)


def test_reconstruct_refuses_a_cloud_of_several_buildings_by_name():
    points, _ = _street([(0.0, 0.0, 0.0), (45.0, 0.0, 0.0)], n=4000)
    with pytest.raises(ob.SeveralBuildingsError, match="split_buildings") as refused:
        ob.reconstruct(points)
    # The message gives the gap between the two largest parts, and the remedy for one building
    # whose scan left a band unseen: its footprint.
    gap = float(re.search(r"the two largest ([0-9.]+) m", str(refused.value)).group(1))
    first, second = points[:4000, :2], points[4000:, :2]  # _street's houses, in order
    nearest = np.min(np.linalg.norm(first[::7, None] - second[None, ::7], axis=2))
    assert gap <= nearest + 0.05 and gap > 0.8 * nearest
    assert "pass its footprint" in str(refused.value)


def test_one_house_with_a_tree_and_strays_is_reconstructed_not_refused():
    points, truths = _street([(0.0, 0.0, 0.0)])
    rng = np.random.default_rng(1)
    tree = rng.normal((25.0, 0.0, 4.0), 1.0, size=(300, 3))  # 5 % of the points, apart
    strays = rng.uniform(-60, 60, size=(5, 3))
    cloud = np.concatenate([points, tree, strays])
    parts = building_parts(cloud)
    # In plan a tree is a part like a small building; the strays are too small to be any.
    assert [len(p) for p in parts] == [len(points), len(tree)]
    result = ob.reconstruct(cloud, return_result=True)  # no refusal: the tree is under the share
    assert result.watertight


def test_parts_closer_than_the_gap_are_one():
    a = np.column_stack([np.random.default_rng(0).uniform(0, 10, (2000, 2)), np.zeros(2000)])
    b = a + [10.6, 0, 0]  # 0.6 m apart: one part at a 1 m gap, two at a 0.2 m gap
    assert len(building_parts(np.concatenate([a, b]))) == 1
    assert len(building_parts(np.concatenate([a, b]), SplitConfig(gap=0.2))) == 2


def test_open3d_cloud_in_open3d_clouds_out_with_colours():
    import open3d as o3d

    points, _ = _street([(0.0, 0.0, 0.0), (40.0, 0.0, 0.0)], n=2000)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    cloud.colors = o3d.utility.Vector3dVector(np.tile([0.2, 0.4, 0.6], (len(points), 1)))
    parts = ob.split_buildings(cloud)
    assert len(parts) == 2 and all(isinstance(p, o3d.geometry.PointCloud) and p.has_colors() for p in parts)


def test_empty_and_tiny_clouds():
    with pytest.raises(ob.EmptyInputError):
        ob.split_buildings(np.zeros((0, 3)))
    assert ob.split_buildings(np.random.default_rng(0).normal(size=(10, 3))) == []


def test_a_roofless_courtyard_building_is_one_building():
    # Walls only (a terrestrial scan): the courtyard's walls stand metres apart from the outer
    # ones in plan, inside them. One building, not two.
    truth = synthetic.make_building("courtyard", seed=3_000_800)
    scan = synthetic.sample_surface(truth, 12000, seed=1, noise=0.02, include_ground=False)
    walls, _ = synthetic.crop_roof(scan, truth)
    assert len(building_parts(walls.points)) == 1
    ob.reconstruct(walls.points, return_result=True)  # not refused as several buildings


def test_a_cloud_too_wide_for_the_grid_is_a_typed_error():
    wide = np.array([[0.0, 0.0, 0.0], [30_000.0, 30_000.0, 0.0]] * 60)
    with pytest.raises(ob.BuildingError, match="tiles"):
        ob.split_buildings(wide)


def test_a_roofed_neighbour_in_an_l_houses_corner_is_a_building_of_its_own():
    # Airborne roofs: an L (two slabs) and a square in its corner, 5 m from both legs: inside the
    # L's convex hull, yet two buildings (only a hollow part, walls without their roof, joins a
    # part whose hull it overlaps).
    rng = np.random.default_rng(0)

    def slab(x0, x1, y0, y1, z, n):
        return np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n), np.full(n, z) + rng.normal(0, 0.02, n)])

    house = np.concatenate([slab(0, 30, 0, 10, 6.0, 1200), slab(0, 10, 10, 30, 6.0, 800)])
    neighbour = slab(15, 25, 15, 25, 5.0, 400)
    parts = building_parts(np.concatenate([house, neighbour]))
    assert [len(p) for p in parts] == [2000, 400]
    with pytest.raises(SeveralBuildingsError):
        check_one_building(np.concatenate([house, neighbour]))
