import numpy as np

from o3d_building import synthetic
from o3d_building.optimize import OptimizeConfig, optimize_cloud
from o3d_building.planes import PlaneConfig, detect_planes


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
