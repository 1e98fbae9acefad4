import numpy as np
import pytest

from o3d_building import synthetic
from o3d_building.io.clouds import read_point_cloud
from o3d_building.reconstruction.optimize import OptimizeConfig, optimize_cloud
from o3d_building.reconstruction.planes import PlaneConfig, detect_planes

from .conftest import shared_folder


def _planes_of(kind, seed, n=15000, noise=0.02):
    truth = synthetic.make_building(kind, seed=seed)
    scan = synthetic.sample_surface(truth, n, seed=seed, noise=noise)
    local = scan.points - scan.points.mean(axis=0)
    points, normals, spacing = optimize_cloud(local, OptimizeConfig())
    return truth, detect_planes(points, normals, spacing, PlaneConfig(), seed=0)


def test_box_planes_are_found_snapped_and_disjoint():
    truth, planes = _planes_of("flat", 0)
    assert len(planes) == 6
    for plane in planes:
        nz = abs(plane.normal[2])
        assert nz == 1.0 or nz == 0.0  # snapped exactly
    ids = np.concatenate([p.inliers for p in planes])
    assert len(ids) == len(set(ids.tolist()))


def test_gable_roof_planes_have_the_truth_pitch():
    truth, planes = _planes_of("gable", 2)
    roofs = [p for p in planes if 0.1 < abs(p.normal[2]) < 0.99]
    truth_roofs = [p for p in truth.polygons if p.label == "roof"]
    assert len(roofs) == 2
    for roof in roofs:
        best = max(abs(roof.normal @ t.normal) for t in truth_roofs)
        assert np.degrees(np.arccos(min(best, 1.0))) < 1.0


def test_detection_is_seeded():
    _, a = _planes_of("hip", 1)
    _, b = _planes_of("hip", 1)
    assert [len(p.inliers) for p in a] == [len(p.inliers) for p in b]


@pytest.mark.parametrize("source", ["synthetic", "building3d"])
def test_one_seed_gives_the_same_planes_on_every_run(source):
    # On Building3D roof 1, Open3D's multithreaded segment_plane (an engine here once)
    # gave four different plane sets in four runs.
    if source == "synthetic":
        truth = synthetic.make_building("multi", seed=3)
        raw = synthetic.sample_surface(truth, 15000, seed=3, noise=0.03).points
    else:
        raw = np.asarray(read_point_cloud(shared_folder("building3d") / "xyz" / "1.xyz").points)
    local = raw - raw.mean(axis=0)
    points, normals, spacing = optimize_cloud(local, OptimizeConfig())
    runs = [detect_planes(points, normals, spacing, PlaneConfig(), seed=7) for _ in range(3)]
    for other in runs[1:]:
        assert len(other) == len(runs[0])
        for a, b in zip(runs[0], other):
            assert np.array_equal(a.normal, b.normal) and a.offset == b.offset
            assert np.array_equal(a.inliers, b.inliers)


def test_ransac_plane_finds_the_dominant_plane_among_outliers():
    from o3d_building.reconstruction.planes import ransac_plane

    rng = np.random.default_rng(0)
    xy = rng.uniform(-5, 5, (600, 2))
    plane = np.column_stack([xy, 0.2 * xy[:, 0] - 0.1 * xy[:, 1] + 3.0 + rng.normal(0, 0.01, 600)])
    clutter = rng.uniform(-5, 5, (400, 3))
    model = ransac_plane(np.concatenate([plane, clutter]), 0.05, 300, np.random.default_rng(1))
    expected = np.array([-0.2, 0.1, 1.0]) / np.linalg.norm([-0.2, 0.1, 1.0])
    assert abs(abs(model[:3] @ expected) - 1.0) < 1e-3
    distances = np.abs(plane @ model[:3] + model[3])
    assert np.median(distances) < 0.02
    # Degenerate input: every hypothesis collinear.
    line = np.column_stack([np.arange(10.0), np.zeros(10), np.zeros(10)])
    assert not np.any(ransac_plane(line, 0.05, 50, np.random.default_rng(0)))
