import numpy as np
import pytest

import o3d_building as ob
from o3d_building.errors import EmptyInputError, MeshWriteError, NonFiniteInputError, PointCloudReadError
from o3d_building.io.clouds import read_mesh, read_point_cloud, write_mesh, write_point_cloud

from .conftest import shared_folder

PROJECTED = np.array([538093.96, 6584173.70, 36.48])


@pytest.fixture
def projected_points():
    rng = np.random.default_rng(0)
    return PROJECTED + rng.uniform(-40.0, 40.0, size=(2000, 3))


@pytest.mark.parametrize("suffix", [".ply", ".pcd", ".xyz"])
def test_round_trip_keeps_projected_coordinates(tmp_path, projected_points, suffix):
    path = write_point_cloud(projected_points, tmp_path / f"cloud{suffix}")
    back = np.asarray(read_point_cloud(path).points)
    assert np.abs(back - projected_points).max() <= 1e-9


def test_round_trip_from_open3d_cloud_keeps_normals(tmp_path, projected_points):
    import open3d as o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(projected_points))
    cloud.normals = o3d.utility.Vector3dVector(np.tile([0.0, 0.0, 1.0], (len(projected_points), 1)))
    back = read_point_cloud(write_point_cloud(cloud, tmp_path / "c.ply"))
    assert back.has_normals()
    assert np.abs(np.asarray(back.points) - projected_points).max() <= 1e-9


def test_text_reader_takes_extra_columns_comments_and_commas(tmp_path):
    path = tmp_path / "scan.txt"
    path.write_text("# x y z r g b\n1.5 2.5 3.5 10 20 30\n\n4,5,6,7\n  # trailing comment\n7 8 9\n")
    np.testing.assert_array_equal(np.asarray(read_point_cloud(path).points), [[1.5, 2.5, 3.5], [4, 5, 6], [7, 8, 9]])


@pytest.mark.parametrize("suffix", [".obj", ".ply"])
def test_mesh_round_trip_keeps_projected_coordinates(tmp_path, suffix):
    building = ob.synthetic.make_building("hip", seed=1, offset=tuple(PROJECTED))
    mesh = building.to_open3d()
    back = read_mesh(write_mesh(mesh, tmp_path / f"model{suffix}"))
    assert np.abs(np.asarray(back.vertices) - building.vertices).max() <= 1e-9
    np.testing.assert_array_equal(np.asarray(back.triangles), building.triangles)


def test_las_reader_filters_classes(tmp_path):
    laspy = pytest.importorskip("laspy", reason="the las extra is not installed")
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.offsets = PROJECTED
    header.scales = np.array([0.001, 0.001, 0.001])
    las = laspy.LasData(header)
    xyz = PROJECTED + np.arange(30).reshape(10, 3)
    las.x, las.y, las.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    las.classification = np.array([6, 2] * 5, dtype=np.uint8)
    las.write(tmp_path / "b.las")
    everything = np.asarray(read_point_cloud(tmp_path / "b.las").points)
    np.testing.assert_allclose(everything, xyz, atol=1e-9)
    buildings = np.asarray(read_point_cloud(tmp_path / "b.las", classes=(6,)).points)
    np.testing.assert_allclose(buildings, xyz[::2], atol=1e-9)


@pytest.mark.parametrize(
    "name, content",
    [
        ("broken.ply", b"this is not a ply file"),
        ("broken.pcd", b"garbage"),
        ("empty.xyz", b"# nothing here\n"),
        ("short.xyz", b"1 2\n3 4\n"),
        ("words.xyz", b"a b c\n"),
        ("binary.xyz", b"\xff\xfe\x00\x01"),
        ("broken.las", b"LASF but not really"),
        ("cloud.e57", b"unsupported"),
    ],
)
def test_bad_files_raise_the_typed_error_naming_the_file(tmp_path, name, content):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(PointCloudReadError, match=name):
        read_point_cloud(path)


def test_missing_file_is_a_read_error(tmp_path):
    with pytest.raises(PointCloudReadError, match="no such file"):
        read_point_cloud(tmp_path / "absent.ply")


def test_non_finite_file_is_refused(tmp_path):
    path = tmp_path / "nan.xyz"
    path.write_text("1 2 3\nnan 1 2\n")
    with pytest.raises(NonFiniteInputError):
        read_point_cloud(path)


def test_writers_refuse_unknown_formats_and_empty_clouds(tmp_path):
    with pytest.raises(MeshWriteError):
        write_point_cloud(np.zeros((3, 3)), tmp_path / "c.e57")
    with pytest.raises(MeshWriteError):
        write_mesh(ob.synthetic.make_building("flat").to_open3d(), tmp_path / "m.stl3")
    with pytest.raises(EmptyInputError):
        write_point_cloud(np.zeros((0, 3)), tmp_path / "c.ply")


def test_reads_every_city3d_file():
    folder = shared_folder("city3d")
    files = sorted(folder.glob("*.ply"))
    assert files
    for path in files:
        cloud = read_point_cloud(path)
        assert len(cloud.points) > 0 and cloud.has_normals()


def test_reads_every_building3d_file():
    folder = shared_folder("building3d")
    xyz = sorted((folder / "xyz").glob("*.xyz"))
    assert xyz
    for path in xyz:
        points = np.asarray(read_point_cloud(path).points)
        assert points[:, 0].min() > 1e5 and points[:, 1].min() > 1e6
    for path in sorted((folder / "wireframe").glob("*.obj")):
        assert len(read_mesh(path).vertices) > 0


def test_reads_every_roofn3d_file():
    folder = shared_folder("roofn3d")
    files = sorted(folder.rglob("*.pts"))
    assert files
    for path in files:
        assert len(read_point_cloud(path).points) > 10
