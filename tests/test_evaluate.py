import numpy as np
import pytest

from o3d_building import synthetic
from o3d_building.evaluate import surface_distance, topology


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
