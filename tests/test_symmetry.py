"""completion.symmetry: predicted points from a scan's own mirror symmetry."""

import numpy as np
import pytest

pytest.importorskip("shapely")

from o3d_building.completion.symmetry import SymmetryConfig, find_mirror, mirror_missing  # noqa: E402


def _roof(height, seed=0):
    """An airborne roof over a 20 x 10 m rectangle, ridge along x: points every 0.4 m, 2 cm noise."""
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.arange(-10.0, 10.0, 0.4) + 0.2, np.arange(-5.0, 5.0, 0.4) + 0.2)
    x, y = x.ravel(), y.ravel()
    return np.column_stack([x, y, height(x, y)]) + rng.normal(0.0, 0.02, (len(x), 3))


def test_a_gable_missing_part_of_one_slope_gets_the_other_slope_s_mirror_image():
    points = _roof(lambda x, y: 8.0 - 0.5 * np.abs(y))
    gone = (points[:, 0] > 3.0) & (points[:, 1] > 1.0)
    predicted = mirror_missing(points[~gone], SymmetryConfig(across_length=False))
    assert len(predicted) > 0.7 * gone.sum()
    # On the missing part: each prediction near a point that was removed, and the removed part covered.
    from scipy.spatial import cKDTree

    assert np.percentile(cKDTree(points[gone]).query(predicted)[0], 90) < 0.3
    assert np.percentile(cKDTree(np.r_[points[~gone], predicted]).query(points[gone])[0], 90) < 0.7
    assert np.percentile(cKDTree(points[~gone]).query(points[gone])[0], 90) > 1.5


def test_the_plane_across_the_ridge_is_found_where_it_is():
    points = _roof(lambda x, y: 8.0 - 0.5 * np.abs(y)) + [0.0, 1.5, 0.0]
    mirror = find_mirror(points, np.array([0.0, 1.0]), 0.3)
    assert mirror.offset == pytest.approx(1.5, abs=0.2) and mirror.score > 0.9


def test_a_shed_roof_has_no_mirror_plane_along_its_length():
    points = _roof(lambda x, y: 8.0 - 0.3 * y)
    gone = (points[:, 0] > 3.0) & (points[:, 1] > 1.0)
    assert len(mirror_missing(points[~gone], SymmetryConfig(across_length=False))) == 0


def test_the_mirror_image_is_seeded_and_follows_the_cloud_s_frame():
    points = _roof(lambda x, y: 8.0 - 0.5 * np.abs(y))
    kept = points[~((points[:, 0] > 3.0) & (points[:, 1] > 1.0))]
    first = mirror_missing(kept, seed=3)
    np.testing.assert_array_equal(first, mirror_missing(kept, seed=3))
    offset = np.array([5e5, 6.5e6, 30.0])
    np.testing.assert_allclose(mirror_missing(kept + offset, seed=3), first + offset, atol=1e-6)
