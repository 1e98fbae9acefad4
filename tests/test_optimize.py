"""Stage 1: the first thinning and the optimisation of the cloud."""

import numpy as np
import pytest

from o3d_building import synthetic
from o3d_building.reconstruction.optimize import OptimizeConfig, optimize_cloud, point_spacing, thin_cloud, working_spacing


@pytest.fixture(scope="module")
def dense_gable():
    building = synthetic.make_building("gable", seed=0)
    points = synthetic.sample_surface(building, 300_000, seed=0, noise=0.02).points
    return building, points - points.mean(axis=0)


def test_small_cloud_is_not_thinned():
    points = np.random.default_rng(0).normal(size=(1000, 3))
    assert thin_cloud(points) is points


def test_dense_cloud_thinned_to_working_spacing(dense_gable):
    _, points = dense_gable
    config = OptimizeConfig()
    thinned = thin_cloud(points, config)
    spacing = working_spacing(points, config)
    # At most one point a grid cell of the working spacing, and the box area bounds the count.
    assert len(thinned) < len(points) / 2
    cells = np.unique(np.floor((thinned - thinned.min(axis=0)) / spacing).astype(np.int64), axis=0)
    assert len(thinned) <= 8 * len(cells)
    assert len(thinned) <= 9 * config.max_points * 1.05
    # The extent is kept: the thinning moves points by at most a cell's diagonal.
    np.testing.assert_allclose(np.ptp(thinned, axis=0), np.ptp(points, axis=0), atol=2 * np.sqrt(3) * spacing)


def test_working_spacing_ignores_far_strays(dense_gable):
    _, points = dense_gable
    strays = np.array([[0.0, 0.0, 500.0], [800.0, -900.0, 0.0]])
    assert working_spacing(np.concatenate([points, strays])) == pytest.approx(working_spacing(points), rel=0.02)


def test_working_spacing_from_parameter(dense_gable):
    _, points = dense_gable
    thinned = thin_cloud(points, OptimizeConfig(thin_spacing=0.5))
    assert point_spacing(thinned) > 0.3


def test_sparse_points_survive_thinning(dense_gable):
    # A few wall returns among a dense roof (airborne) keep a cell each.
    _, points = dense_gable
    lonely = np.array([[30.0, 30.0, 1.0], [31.0, 30.0, 1.5], [30.0, 31.0, 2.0]])
    thinned = thin_cloud(np.concatenate([points, lonely]))
    assert all(np.min(np.linalg.norm(thinned - p, axis=1)) < 1e-9 for p in lonely)


def test_thinned_density_does_not_follow_the_scanner():
    # Without the first thinning, the voxel grid of the down-sampling is filled more and more
    # as the density grows (measured: 11 k points out of 17 k, 27 k out of 300 k), and the
    # model with it. Thinned first, four times the points give nearly the same working cloud.
    building = synthetic.make_building("gable", seed=0)
    outs = []
    for n in (150_000, 600_000):
        points = synthetic.sample_surface(building, n, seed=0, noise=0.02).points
        points = points - points.mean(axis=0)
        outs.append(optimize_cloud(thin_cloud(points)))
    (few, few_normals, few_spacing), (many, _, many_spacing) = outs
    assert len(many) == pytest.approx(len(few), rel=0.1)
    assert many_spacing == pytest.approx(few_spacing, rel=0.1)
    np.testing.assert_allclose(np.linalg.norm(few_normals, axis=1), 1.0, atol=1e-6)
