"""Reading point clouds and writing meshes, without losing projected-coordinate precision.

Coordinates stay float64 from file to file. Two Open3D writers lose precision and are not used
for that reason: the legacy PCD writer stores float32 (0.25 m error at y ~ 6.5e6) and the OBJ
writer prints six significant digits (metres of error); PCD goes through the tensor API with
float64 positions and OBJ is written here with 17 significant digits.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..errors import MeshWriteError, PointCloudReadError, require
from ..geometry.frame import as_points

__all__ = ["read_point_cloud", "write_point_cloud", "write_mesh", "read_mesh", "POINT_FORMATS", "MESH_FORMATS"]

POINT_FORMATS = (".ply", ".pcd", ".xyz", ".pts", ".txt", ".las", ".laz")
MESH_FORMATS = (".obj", ".ply")


def _checked_path(path) -> Path:
    path = Path(os.fspath(path))
    if not path.exists():
        raise PointCloudReadError(f"{path}: no such file")
    if not path.is_file():
        raise PointCloudReadError(f"{path}: not a file")
    return path


def read_point_cloud(path, classes=None):
    """Read a point cloud file into an ``o3d.geometry.PointCloud`` (float64).

    Parameters
    ----------
    path : str or Path
        ``.ply`` or ``.pcd`` (Open3D), ``.xyz`` / ``.pts`` / ``.txt`` (whitespace- or
        comma-separated text, any number of columns, the first three x y z, ``#`` comments),
        ``.las`` / ``.laz`` (needs ``pip install 'o3d_building[las]'``).
    classes : sequence of int, optional
        LAS only: keep points whose classification is in ``classes`` (e.g. ``(6,)`` for
        ASPRS buildings).

    Returns
    -------
    o3d.geometry.PointCloud
        Points in the file's own frame (metres, not recentred); normals and colours when the
        file has them (PLY/PCD).

    Raises
    ------
    PointCloudReadError
        Missing file, unknown extension, unreadable content or no points.
    NonFiniteInputError
        The file holds NaN or infinite coordinates.
    """
    import open3d as o3d

    path = _checked_path(path)
    suffix = path.suffix.lower()
    if suffix in (".ply", ".pcd"):
        cloud = _read_open3d(path)
    elif suffix in (".xyz", ".pts", ".txt"):
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(_read_text(path)))
    elif suffix in (".las", ".laz"):
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(_read_las(path, classes)))
    else:
        raise PointCloudReadError(f"{path}: unknown point-cloud format {suffix!r}; expected one of {POINT_FORMATS}")
    if len(cloud.points) == 0:
        raise PointCloudReadError(f"{path}: holds no points (or is not a valid {suffix[1:].upper()} file)")
    as_points(cloud, name=str(path))
    return cloud


def _read_open3d(path: Path):
    import open3d as o3d

    # The tensor reader keeps float64 positions as stored; the legacy object it converts to
    # is float64 throughout.
    try:
        tensor = o3d.t.io.read_point_cloud(str(path))
    except RuntimeError as exc:
        raise PointCloudReadError(f"{path}: cannot be read by Open3D: {exc}") from exc
    if "positions" not in tensor.point or len(tensor.point.positions) == 0:
        return o3d.geometry.PointCloud()
    cloud = o3d.geometry.PointCloud(
        o3d.utility.Vector3dVector(tensor.point.positions.numpy().astype(np.float64))
    )
    if "normals" in tensor.point:
        cloud.normals = o3d.utility.Vector3dVector(tensor.point.normals.numpy().astype(np.float64))
    if "colors" in tensor.point:
        colors = tensor.point.colors.numpy().astype(np.float64)
        if colors.max(initial=0.0) > 1.0:
            colors = colors / 255.0
        cloud.colors = o3d.utility.Vector3dVector(colors)
    return cloud


def _read_text(path: Path) -> np.ndarray:
    try:
        with open(path, "r", encoding="utf-8", errors="strict") as handle:
            text = handle.read()
    except (OSError, UnicodeDecodeError) as exc:
        raise PointCloudReadError(f"{path}: not a text point file ({exc})") from exc
    lines = [line.split("#", 1)[0].replace(",", " ").split() for line in text.splitlines()]
    rows = [line for line in lines if line]
    if not rows:
        return np.zeros((0, 3))
    short = [i for i, row in enumerate(rows) if len(row) < 3]
    if short:
        raise PointCloudReadError(f"{path}: data row {short[0] + 1} has fewer than 3 columns (x y z)")
    try:
        return np.array([row[:3] for row in rows], dtype=np.float64)
    except ValueError as exc:
        raise PointCloudReadError(f"{path}: x y z must be numbers ({exc})") from exc


#: Points a LAS/LAZ file is read in at a time by `las_chunks`.
LAS_CHUNK_POINTS = 2_000_000


def las_chunks(path: Path, chunk_points: int = LAS_CHUNK_POINTS):
    """A LAS/LAZ file (the ``las`` extra) read ``chunk_points`` points at a time: yields
    ``(header, chunk)`` pairs (laspy's header and ``ScaleAwarePointRecord``), so that a tile
    costs the memory of what the caller keeps of it; `PointCloudReadError` when it is not one."""
    laspy = require("laspy", "las", "reading LAS/LAZ files")
    try:
        with laspy.open(str(path)) as reader:
            for chunk in reader.chunk_iterator(chunk_points):
                yield reader.header, chunk
    except Exception as exc:  # laspy raises several unrelated types on corrupt files
        raise PointCloudReadError(f"{path}: cannot be read as LAS/LAZ: {exc}") from exc


def las_header(path: Path):
    """A LAS/LAZ file's header (laspy's), its points unread; `PointCloudReadError` when it is not one."""
    laspy = require("laspy", "las", "reading LAS/LAZ files")
    try:
        with laspy.open(str(path)) as reader:
            return reader.header
    except Exception as exc:  # laspy raises several unrelated types on corrupt files
        raise PointCloudReadError(f"{path}: cannot be read as LAS/LAZ: {exc}") from exc


def las_points(data) -> np.ndarray:
    """(N, 3) float64 x y z of a ``LasData`` or point record, its scale and offset applied (metres)."""
    return np.column_stack([np.asarray(data.x), np.asarray(data.y), np.asarray(data.z)]).astype(np.float64)


def _read_las(path: Path, classes) -> np.ndarray:
    kept = []
    for _, chunk in las_chunks(path):
        if classes is not None:
            chunk = chunk[np.isin(np.asarray(chunk.classification), np.asarray(list(classes)))]
        kept.append(las_points(chunk))
    return np.concatenate(kept) if kept else np.zeros((0, 3))


def write_point_cloud(cloud, path) -> Path:
    """Write a cloud (``o3d.geometry.PointCloud`` or (N, 3) array) as PLY, PCD or XYZ, float64.

    Returns the path written.
    """
    import open3d as o3d

    path = Path(os.fspath(path))
    points = as_points(cloud)
    suffix = path.suffix.lower()
    if suffix in (".xyz", ".pts", ".txt"):
        np.savetxt(path, points, fmt="%.17g")
        return path
    if suffix not in (".ply", ".pcd"):
        raise MeshWriteError(f"{path}: cannot write points as {suffix!r}; use .ply, .pcd or .xyz")
    tensor = o3d.t.geometry.PointCloud(o3d.core.Tensor(points))
    if hasattr(cloud, "normals") and hasattr(cloud, "has_normals") and cloud.has_normals():
        tensor.point.normals = o3d.core.Tensor(np.asarray(cloud.normals, dtype=np.float64))
    if not o3d.t.io.write_point_cloud(str(path), tensor):
        raise MeshWriteError(f"{path}: Open3D could not write the file")
    return path


def write_mesh(mesh, path) -> Path:
    """Write an ``o3d.geometry.TriangleMesh`` as OBJ (17 significant digits) or PLY (float64).

    Returns the path written.
    """
    import open3d as o3d

    path = Path(os.fspath(path))
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    triangles = np.asarray(mesh.triangles, dtype=np.int64)
    suffix = path.suffix.lower()
    try:
        if suffix == ".obj":
            with open(path, "w", encoding="ascii") as handle:
                handle.write("# o3d_building LoD-2 model\n")
                np.savetxt(handle, vertices, fmt="v %.17g %.17g %.17g")
                np.savetxt(handle, triangles + 1, fmt="f %d %d %d")
            return path
        if suffix == ".ply":
            if not o3d.io.write_triangle_mesh(str(path), mesh, write_ascii=False):
                raise MeshWriteError(f"{path}: Open3D could not write the file")
            return path
    except OSError as exc:
        raise MeshWriteError(f"{path}: {exc}") from exc
    raise MeshWriteError(f"{path}: cannot write a mesh as {suffix!r}; use one of {MESH_FORMATS}")


def read_mesh(path):
    """Read a triangle mesh (OBJ, PLY, ...) into an ``o3d.geometry.TriangleMesh`` (float64).

    OBJ files are parsed here so that 17-digit coordinates survive; ``l`` (line) records are
    ignored.
    """
    import open3d as o3d

    path = _checked_path(path)
    if path.suffix.lower() == ".obj":
        vertices, faces = [], []
        with open(path, "r", encoding="utf-8", errors="replace") as handle:
            for line in handle:
                parts = line.split()
                if not parts:
                    continue
                if parts[0] == "v":
                    vertices.append([float(v) for v in parts[1:4]])
                elif parts[0] == "f":
                    ids = [int(p.split("/")[0]) for p in parts[1:]]
                    ids = [i - 1 if i > 0 else len(vertices) + i for i in ids]
                    faces.extend([ids[0], ids[k], ids[k + 1]] for k in range(1, len(ids) - 1))
        mesh = o3d.geometry.TriangleMesh(
            o3d.utility.Vector3dVector(np.array(vertices, dtype=np.float64).reshape(-1, 3)),
            o3d.utility.Vector3iVector(np.array(faces, dtype=np.int32).reshape(-1, 3)),
        )
        return mesh
    mesh = o3d.io.read_triangle_mesh(str(path))
    if len(mesh.vertices) == 0:
        raise PointCloudReadError(f"{path}: holds no mesh vertices")
    return mesh
