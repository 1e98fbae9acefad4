import numpy as np
import pytest

from o3d_building.reconstruction.candidates import CandidateConfig, generate_candidates
from o3d_building.reconstruction.energy import EnergyConfig, compute_energy


def _square_roof(normal):
    normal = np.asarray(normal, float) / np.linalg.norm(normal)
    others = [np.array([1.0, 0, 0]), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 1.0, 0])]
    offsets = [0.0, -10.0, 0.0, -10.0]
    normals = np.array([normal] + others)
    return normals, np.array([0.0] + offsets)


def test_support_and_coverage_of_a_fully_sampled_face():
    normals, offsets = _square_roof([0, 0, 1])
    g = np.stack(np.meshgrid(np.arange(0.05, 10, 0.1), np.arange(0.05, 10, 0.1)), -1).reshape(-1, 2)
    roof = np.column_stack([g, np.zeros(len(g))])
    walls = [np.array([[0, 0, -1], [0, 10, 1]]), np.array([[10, 0, -1], [10, 10, 1]]),
             np.array([[0, 0, -1], [10, 0, 1]]), np.array([[0, 10, -1], [10, 10, 1]])]
    support = [roof] + [np.asarray(w, float) for w in walls]
    candidates = generate_candidates(normals, offsets, support, np.array([[0, 0, -1], [10, 10, 1.0]]), CandidateConfig(margin=0.5))
    inliers = [np.arange(len(roof))] + [np.zeros(0, dtype=np.int64)] * 4
    energy = compute_energy(candidates, roof, inliers, spacing=0.1, distance=0.05)
    roof_faces = [k for k, f in enumerate(candidates.faces) if f.plane == 0]
    inner = max(roof_faces, key=lambda k: energy.support[k])
    assert energy.support[inner] == pytest.approx(len(roof))
    assert energy.area[inner] == pytest.approx(100.0)
    assert energy.covered[inner] == pytest.approx(100.0, rel=0.05)
    assert energy.geometry[inner] == pytest.approx(0.0)


@pytest.mark.parametrize("tilt_deg, expected", [(0, 0.0), (90, 0.0), (45, 1 - np.sqrt(0.5)), (30, 1 - np.cos(np.radians(30)))])
def test_geometry_penalty_favours_vertical_and_horizontal(tilt_deg, expected):
    t = np.radians(tilt_deg)
    normals, offsets = _square_roof([np.sin(t), 0, np.cos(t)])
    support = [np.array([[1, 1, 0], [9, 9, 0.0]])] + [np.array([[0, 0, -20], [10, 10, 20.0]])] * 4
    candidates = generate_candidates(normals, offsets, support, np.array([[0, 0, -20], [10, 10, 20.0]]), CandidateConfig(margin=1))
    energy = compute_energy(candidates, np.zeros((1, 3)), [np.zeros(0, dtype=int)] * 5, 0.1, 0.05, EnergyConfig())
    penalties = energy.geometry[[k for k, f in enumerate(candidates.faces) if f.plane == 0]]
    assert np.allclose(penalties, expected, atol=1e-9)
