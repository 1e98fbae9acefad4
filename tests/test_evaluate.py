import numpy as np
import pytest

from o3d_building import synthetic
from o3d_building.geometry.evaluate import planar_roof_points, roof_distances, surface_distance, topology


def test_identical_meshes_are_at_zero_distance_and_a_shift_is_measured():
    truth = synthetic.make_building("gable", seed=1)
    mesh = (truth.vertices, truth.triangles)
    same = surface_distance(mesh, mesh, n_samples=5000)
    assert same.hausdorff < 1e-4
    shifted = surface_distance(mesh, (truth.vertices + [0, 0, 0.5], truth.triangles), n_samples=5000)
    assert shifted.hausdorff == pytest.approx(0.5, abs=0.01)


def test_pymeshlab_topology_of_a_truth_mesh():
    pytest.importorskip("pymeshlab", reason="the eval extra is not installed")
    truth = synthetic.make_building("L", seed=1)
    measures = topology((truth.vertices, truth.triangles))
    assert measures["boundary_edges"] == 0 and measures["non_two_manifold_edges"] == 0
    assert measures["genus"] == 0


def test_planar_roof_points_keep_roofs_and_drop_walls_and_scatter():
    rng = np.random.default_rng(0)
    gx, gy = np.meshgrid(np.arange(0.0, 10.0, 0.3), np.arange(0.0, 8.0, 0.3))
    roof = np.column_stack([gx.ravel(), gy.ravel(), 5.0 + 0.3 * gx.ravel() + rng.normal(0, 0.01, gx.size)])
    wz, wy = np.meshgrid(np.arange(0.0, 4.0, 0.3), np.arange(0.0, 8.0, 0.3))
    wall = np.column_stack([np.full(wz.size, -3.0), wy.ravel(), wz.ravel()])
    tree = rng.normal([15.0, 4.0, 8.0], 1.0, (150, 3))
    points = np.concatenate([roof, wall, tree]) + np.array([5.4e5, 6.6e6, 0.0])  # projected frame
    keep = planar_roof_points(points)
    n_roof, n_wall = len(roof), len(wall)
    assert keep[:n_roof].mean() > 0.95
    assert keep[n_roof:n_roof + n_wall].mean() < 0.05
    assert keep[n_roof + n_wall:].mean() < 0.2


def test_roof_distances_measure_points_above_the_model_ground_only():
    # A 10 x 10 x 6 m box; points 0.2 m above its roof, a tree 1 m above it, ground points.
    vertices = np.array([[x, y, z] for x in (0.0, 10.0) for y in (0.0, 10.0) for z in (0.0, 6.0)]) + [5.4e5, 6.6e6, 0.0]
    triangles = np.array([[0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3], [0, 4, 5], [0, 5, 1],
                          [2, 3, 7], [2, 7, 6], [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5]])
    gx, gy = np.meshgrid(np.arange(1.0, 9.0, 0.25), np.arange(1.0, 9.0, 0.25))
    roof = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, 6.2)])
    rng = np.random.default_rng(0)
    tree = rng.normal([5.0, 5.0, 8.0], 0.7, (120, 3))
    ground = np.column_stack([rng.uniform(-5, 15, (200, 2)), np.full(200, 0.1)])
    points = np.concatenate([roof, tree, ground]) + [5.4e5, 6.6e6, 0.0]
    distances, planar = roof_distances(points, vertices, triangles)
    assert len(distances) == len(roof) + int((tree[:, 2] > 1.5).sum())  # no ground point
    assert np.allclose(distances[: len(roof)], 0.2, atol=1e-3)
    assert planar[: len(roof)].mean() > 0.95 and planar[len(roof):].mean() < 0.2
    assert np.sqrt(np.mean(distances[planar] ** 2)) < np.sqrt(np.mean(distances**2))
