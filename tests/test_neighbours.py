"""geometry.neighbours: the k-nearest-neighbour covariance of each point."""

import numpy as np

from o3d_building.geometry.neighbours import local_covariances


def test_points_on_a_plane_have_no_variance_across_it_and_a_corner_has_some():
    rng = np.random.default_rng(0)
    plane = np.column_stack([rng.uniform(0, 5, (500, 2)), np.zeros(500)])
    covariances = local_covariances(plane, k=16)
    assert covariances.shape == (500, 3, 3)
    np.testing.assert_allclose(covariances[:, 2, :], 0.0, atol=1e-12)  # nothing along z
    assert np.all(np.linalg.eigvalsh(covariances)[:, 1] > 0)  # a spread in the plane
    fold = np.concatenate([plane, np.column_stack([rng.uniform(0, 5, 500), np.zeros(500), rng.uniform(0, 5, 500)])])
    smallest = np.linalg.eigvalsh(local_covariances(fold, k=16))[:, 0]
    near_the_crease = np.flatnonzero((fold[:, 1] < 0.2) & (fold[:, 2] < 0.2))
    assert smallest[near_the_crease].max() > 1e-4 > smallest[np.flatnonzero(fold[:, 1] > 2.0)].max()


def test_fewer_points_than_neighbours_take_them_all():
    points = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    assert local_covariances(points, k=16).shape == (3, 3, 3)
