import numpy as np
import pytest

from o3d_building import synthetic
from o3d_building.evaluate import planar_roof_points, surface_distance, topology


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
