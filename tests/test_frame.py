import numpy as np
import pytest

from o3d_building.errors import EmptyInputError, NonFiniteInputError
from o3d_building.geometry.frame import Recentred, as_points


def test_recentring_round_trips_projected_coordinates_exactly():
    rng = np.random.default_rng(1)
    world = np.array([538000.0, 6584000.0, 30.0]) + rng.uniform(-60, 60, size=(1000, 3))
    frame = Recentred.around(world)
    local = frame.to_local(world)
    assert np.abs(local).max() < 61
    assert np.abs(frame.to_world(local) - world).max() <= 1e-9


def test_as_points_accepts_open3d_legacy_and_tensor_clouds():
    import open3d as o3d

    points = np.arange(12, dtype=float).reshape(4, 3)
    legacy = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    tensor = o3d.t.geometry.PointCloud(o3d.core.Tensor(points))
    np.testing.assert_array_equal(as_points(legacy), points)
    np.testing.assert_array_equal(as_points(tensor), points)


@pytest.mark.parametrize("bad", [np.zeros((0, 3)), np.zeros((5, 2)), "text", [[1, 2]]])
def test_as_points_refuses_bad_shapes(bad):
    with pytest.raises(EmptyInputError):
        as_points(bad)


def test_as_points_refuses_nan():
    with pytest.raises(NonFiniteInputError, match="1 point"):
        as_points(np.array([[0, 0, 0], [np.nan, 0, 0.0]]))


def test_a_y_up_cloud_is_detected_turned_and_its_model_returned_in_its_own_axes():
    import o3d_building as ob
    from o3d_building import synthetic
    from o3d_building.geometry.frame import UP_AXES, detect_up

    # A photogrammetric-like scan (roof and walls, no floor): it scores 0.36 along +y, above the
    # 0.3 that keeps Z-up terrestrial scans (up to 0.26 along a horizontal axis) Z-up.
    building = synthetic.make_building("gable", seed=7)
    scan = synthetic.sample_surface(building, 12000, seed=1, noise=0.02, include_ground=False)
    y_up = scan.points @ UP_AXES["y"]  # the same building with y as its up axis
    assert detect_up(scan.points) == "z" and detect_up(y_up) == "y"
    z_result = ob.reconstruct(scan.points, return_result=True)
    y_result = ob.reconstruct(y_up, return_result=True)
    assert y_result.up == "y" and "up axis is y" in y_result.summary()
    assert len(y_result.polygons) == len(z_result.polygons) == building.n_polygons
    assert y_result.volume == pytest.approx(z_result.volume, rel=1e-6)
    # The model lies where the Y-up points are: its top is at the largest y.
    vertices = np.asarray(y_result.mesh.vertices)
    assert vertices[:, 1].max() == pytest.approx(y_up[:, 1].max(), abs=0.2)
    roofs = [p for p in y_result.polygons if p.label == "roof"]
    assert roofs and all(p.normal[1] > 0.5 for p in roofs)  # polygons turned back too
    forced = ob.reconstruct(y_up, ob.ReconstructionConfig(up="z"), return_result=True)
    assert forced.up == "z"
    with pytest.raises(ValueError, match="up must be"):
        ob.ReconstructionConfig(up="up")


def test_z_up_scans_stay_z_up():
    from o3d_building import synthetic
    from o3d_building.geometry.frame import detect_up

    for kind in synthetic.KINDS:
        building = synthetic.make_building(kind, seed=7)
        for scan in (synthetic.sample_surface(building, 8000, seed=1, noise=0.02), synthetic.scan_airborne(building, 8000, seed=1),
                     synthetic.scan_terrestrial(building, 8000, seed=1)):
            assert detect_up(scan.points) == "z", kind


def test_an_undecidable_up_axis_gets_a_typed_error_naming_the_parameter():
    import o3d_building as ob
    from o3d_building.errors import UpAxisError

    rng = np.random.default_rng(1)
    u, v = rng.uniform(0, 5, (2, 1500))
    corner = np.concatenate([np.column_stack([u, v, np.zeros_like(u)]), np.column_stack([u, np.zeros_like(u), v]),
                             np.column_stack([np.zeros_like(u), u, v])])
    with pytest.raises(UpAxisError, match="up="):
        ob.reconstruct(corner)


def test_real_airborne_roofs_stay_z_up():
    """Roof-only scans: normals turned outward from a centre on the roof point down as often as
    up; 7 of 93 real roofs once scored -z, which is never chosen automatically now."""
    import o3d_building as ob
    from o3d_building.geometry.frame import detect_up

    from .conftest import shared_folder

    files = sorted(shared_folder("city3d").glob("*.ply"))[:25] + sorted(shared_folder("building3d").glob("xyz/*.xyz"))[:25]
    assert all(detect_up(np.asarray(ob.read_point_cloud(str(f)).points)) == "z" for f in files)


def test_a_closed_y_up_scan_is_told_by_its_floor_and_a_closed_box_is_refused():
    """Photogrammetry gives closed scans, floor included: the floor cancels the roof in the
    up-facing count, and a Y-up gable house was taken as Z-up (26% too large). Its floor, a
    plane under the whole plan at one end, tells its up axis; a box reads the same both ways
    along its up axis and is refused unless that axis is z."""
    import o3d_building as ob
    from o3d_building import synthetic
    from o3d_building.errors import UpAxisError
    from o3d_building.geometry.frame import UP_AXES, detect_up

    building = synthetic.make_building("gable", seed=7)
    scan = synthetic.sample_surface(building, 15000, seed=1, noise=0.02)  # the floor scanned
    for up in ("y", "x", "-y"):
        assert detect_up(scan.points @ UP_AXES[up]) == up
    assert detect_up(scan.points) == "z"
    result = ob.reconstruct(scan.points @ UP_AXES["y"], return_result=True)
    assert result.up == "y" and result.watertight
    assert result.volume == pytest.approx(building.volume, rel=0.02)
    box = synthetic.sample_surface(synthetic.make_building("flat", seed=7), 15000, seed=1, noise=0.02)
    assert detect_up(box.points) == "z"  # Z-up, the convention
    with pytest.raises(UpAxisError, match="box"):
        ob.reconstruct(box.points @ UP_AXES["y"])
