import numpy as np
import pytest

from o3d_building.geometry.polygons import _plane_basis
from o3d_building.reconstruction.arrangement import TooManyCells, arrangement, codes_of, triplets_of


def _planes(normals, offsets, lo=-3.0, hi=3.0):
    """Unit normals and offsets with the box's six planes after them, and each plane's basis."""
    normals = np.asarray(normals, dtype=float)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    box_normals = np.repeat(np.eye(3), 2, axis=0)
    box_offsets = np.array([-lo, -hi] * 3)
    return (np.concatenate([normals, box_normals]), np.concatenate([np.asarray(offsets, float), box_offsets]),
            [_plane_basis(n) for n in normals], (np.full(3, lo), np.full(3, hi)))


def _every_line(normals, n_planes, reach=1e9):
    """Each pair's line (point, direction, (-reach, reach)): every plane cuts every other."""
    lines = {}
    for i in range(n_planes):
        for j in range(i + 1, n_planes):
            direction = np.cross(normals[i], normals[j])
            if np.linalg.norm(direction) < 1e-6:
                continue
            direction /= np.linalg.norm(direction)
            lines[(i, j)] = ([0.0, 0.0, 0.0], direction.tolist(), (-reach, reach))
    return lines


def _rings(cells):
    """(plane, slice of its entries) of each cell."""
    ends = np.cumsum(cells.length)
    return [(int(p), slice(e - n, e)) for p, e, n in zip(cells.plane, ends, cells.length)]


def _area(xyz, normal):
    """Signed area of a planar ring about ``normal`` (positive: counter-clockwise)."""
    return 0.5 * float(np.dot(np.cross(xyz, np.roll(xyz, -1, axis=0)).sum(axis=0), normal))


def test_three_axis_planes_cut_each_other_into_quarters_that_tile_the_box_section():
    # Planes x = 0, y = 0, z = 0.5 in a box of side 6: each is cut by the two others into four.
    normals, offsets, bases, box = _planes([[1, 0, 0], [0, 1, 0], [0, 0, 1]], [0.0, 0.0, -0.5])
    cells, codes, vertices = arrangement(normals, offsets, 3, bases, _every_line(normals, 3), box, 100)
    assert np.bincount(cells.plane).tolist() == [4, 4, 4]
    assert all(_area(cells.xyz[r], normals[p]) > 1.0 for p, r in _rings(cells))
    for plane in range(3):
        total = sum(_area(cells.xyz[r], normals[plane]) for p, r in _rings(cells) if p == plane)
        assert total == pytest.approx(36.0, rel=1e-12)  # the 6 x 6 section, counter-clockwise
    # Every vertex is the meeting point of its three planes, and each entry's position its vertex's.
    triplets = triplets_of(codes, len(normals))
    for k in range(3):
        assert np.allclose(np.einsum("ij,ij->i", normals[triplets[:, k]], vertices) + offsets[triplets[:, k]], 0, atol=1e-12)
    position = dict(zip(codes.tolist(), vertices))
    for code, xyz in zip(codes_of(cells.triplet, len(normals)).tolist(), cells.xyz):
        assert np.array_equal(position[code], xyz)


def test_a_cut_applies_only_where_its_chord_meets_the_allowed_interval():
    # x = 0 cut by y = 0 only for t in [1, 2] along their line (the z axis): the chord spans
    # z in [-3, 3], which meets [1, 2], so x = 0 is split; with [4, 5] it is not.
    normals, offsets, bases, box = _planes([[1, 0, 0], [0, 1, 0]], [0.0, 0.0])
    direction = np.cross(normals[0], normals[1])
    for interval, pieces in (((1.0, 2.0), 2), ((4.0, 5.0), 1)):
        lines = {(0, 1): ([0.0, 0.0, 0.0], direction.tolist(), interval)}
        cells, _, _ = arrangement(normals, offsets, 2, bases, lines, box, 100)
        assert np.bincount(cells.plane).tolist() == [pieces, pieces]


def test_edges_name_the_plane_they_lie_on():
    rng = np.random.default_rng(0)
    normals, offsets, bases, box = _planes(rng.normal(size=(6, 3)), rng.uniform(-1, 1, 6))
    cells, _, _ = arrangement(normals, offsets, 6, bases, _every_line(normals, 6), box, 1000)
    following = np.concatenate([np.roll(np.arange(r.start, r.stop), -1) for _, r in _rings(cells)])
    for xyz in (cells.xyz, cells.xyz[following]):  # both ends of each edge lie on its plane
        assert np.allclose(np.einsum("ij,ij->i", normals[cells.edge], xyz) + offsets[cells.edge], 0, atol=1e-9)
    for plane, ring in _rings(cells):  # convex and counter-clockwise about the plane's normal
        xyz, normal = cells.xyz[ring], normals[plane]
        turns = np.einsum("ij,j->i", np.cross(np.roll(xyz, -1, axis=0) - xyz, np.roll(xyz, -2, axis=0) - np.roll(xyz, -1, axis=0)), normal)
        assert np.all(turns >= -1e-9)


def test_too_many_cells_stops_the_cutting():
    rng = np.random.default_rng(1)
    normals, offsets, bases, box = _planes(rng.normal(size=(12, 3)), rng.uniform(-1, 1, 12))
    with pytest.raises(TooManyCells):
        arrangement(normals, offsets, 12, bases, _every_line(normals, 12), box, 50)
