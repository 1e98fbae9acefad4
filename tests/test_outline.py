import pytest
import numpy as np

from o3d_building.errors import DegenerateInputError
from o3d_building.reconstruction.outline import OutlineConfig, oblique_edges, oblique_share, regularise, roof_outline


def _l_shape_points(rng, angle_deg):
    pts = rng.uniform([0, 0], [30, 10], size=(3000, 2))
    wing = rng.uniform([0, 10], [10, 25], size=(1500, 2))
    xy = np.concatenate([pts, wing])
    a = np.radians(angle_deg)
    return xy @ np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])


def test_l_outline_regularises_to_six_perpendicular_segments():
    xy = _l_shape_points(np.random.default_rng(0), 27.0)
    segments = regularise(roof_outline(xy), OutlineConfig())
    assert len(segments) == 6
    directions = np.array([s.direction for s in segments])
    # All segments are parallel or perpendicular to one another.
    dots = np.abs(directions @ directions.T)
    assert np.all((dots < 1e-9) | (dots > 1 - 1e-9))
    assert sum(s.length for s in segments) == np.float64(sum(s.length for s in segments))
    assert abs(sum(s.length for s in segments) - 110.0) < 3.0


def test_a_flat_outline_is_a_degenerate_input():
    # Points on a line in plan (a wall seen edge-on) have no outline.
    line = np.stack([np.linspace(0, 10, 200), np.linspace(0, 5, 200)], axis=1)
    with pytest.raises(DegenerateInputError, match="no area"):
        roof_outline(line)


def test_a_ring_of_wall_points_fills_to_the_whole_outline():
    """Walls seen from outside ring the interior: with ``fill_holes`` it is filled before the
    closing (a low wing's thin ring could vanish in it: see test_roof's T-shaped building),
    without it the interiors stay holes."""
    rng = np.random.default_rng(0)

    def ring(x0, y0, x1, y1, n):
        t = rng.uniform(0, 1, n)
        side = rng.integers(0, 4, n)
        x = np.where(side == 0, x0 + t * (x1 - x0), np.where(side == 1, x1, np.where(side == 2, x1 - t * (x1 - x0), x0)))
        y = np.where(side == 0, y0, np.where(side == 1, y0 + t * (y1 - y0), np.where(side == 2, y1, y1 - t * (y1 - y0))))
        return np.column_stack([x, y]) + rng.normal(0, 0.02, (n, 2))

    walls = np.concatenate([ring(0, 0, 27, 9.5, 2400), ring(8.5, 9.5, 18.5, 21.5, 600)])
    filled = roof_outline(walls, fill_holes=True)
    assert len(filled.interiors) == 0 and filled.area == pytest.approx(27 * 9.5 + 10 * 12, rel=0.05)
    assert roof_outline(walls).area < 0.2 * filled.area


def test_oblique_share_is_the_perimeter_off_the_main_axes_whatever_the_rotation():
    # A 20 x 10 m rectangle with one corner cut by a 45-degree edge of length 3 sqrt(2).
    ring = np.array([[0, 0], [20, 0], [20, 7], [17, 10], [0, 10]], dtype=float)
    perimeter = 20 + 7 + 3 * np.sqrt(2) + 17 + 10
    for angle in (0.0, 33.0, 90.0):
        c, s = np.cos(np.radians(angle)), np.sin(np.radians(angle))
        turned = ring @ np.array([[c, s], [-s, c]]) + [5e5, 6.5e6]
        assert oblique_share([turned], 10.0) == pytest.approx(3 * np.sqrt(2) / perimeter)
        assert oblique_share([turned[::-1]], 50.0) == 0.0
        cut = oblique_edges([turned], 10.0)
        assert cut.shape == (1, 2, 2)
        assert np.allclose(sorted(map(tuple, cut[0])), sorted(map(tuple, turned[2:4])))
    square = np.array([[0, 0], [4, 0], [4, 4], [0, 4]], dtype=float)
    assert oblique_share([square * 5, square + 6], 10.0) == 0.0  # a courtyard's hole, axis-parallel
    assert oblique_share([], 10.0) == 0.0


def test_a_piece_whose_neighbours_meet_on_it_is_left_out_of_the_closed_ring():
    # Three lines through one corner (10, 0): the piece between them closes to a point, and a
    # wall through a zero-length segment would have no direction (NaN normal).
    from o3d_building.reconstruction.outline import _close_corners

    diagonal = np.array([-1.0, 1.0]) / np.sqrt(2.0)
    pieces = [[np.array([0.0, 0.0]), np.array([10.0, 0.0]), np.array([1.0, 0.0])],
              [np.array([10.0, 0.2]), np.array([10.0, 1.0]), np.array([0.0, 1.0])],
              [np.array([9.5, 0.5]), np.array([8.0, 2.0]), diagonal],
              [np.array([0.0, 9.0]), np.array([0.0, 1.0]), np.array([0.0, -1.0])]]
    ring = _close_corners(pieces)
    assert len(ring) == 3
    assert all(np.linalg.norm(b - a) > 1.0 for a, b in ring)
    corners = np.array([a for a, _ in ring])
    assert np.allclose(corners, [[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    # The ring stays closed: each segment ends where the next starts.
    assert all(np.allclose(ring[k][1], ring[(k + 1) % 3][0]) for k in range(3))
