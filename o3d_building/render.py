"""Pictures of a model: faces coloured by semantics (roof, wall, ground), the points drawn over.

Open3D's offscreen renderer is used where it runs (it needs EGL or a GPU: a probe in a child
process says so once a process, since a failed start can abort the interpreter); elsewhere, as
on a headless CI machine, matplotlib draws the same view (the ``render`` extra). Nothing here is
on the reconstruction path.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from .errors import BuildingError, require

__all__ = ["render", "ROOF_COLOUR", "WALL_COLOUR", "GROUND_COLOUR"]

ROOF_COLOUR = (0.80, 0.33, 0.25)
WALL_COLOUR = (0.86, 0.86, 0.82)
GROUND_COLOUR = (0.45, 0.45, 0.45)
_COLOURS = {"roof": ROOF_COLOUR, "wall": WALL_COLOUR, "ground": GROUND_COLOUR, "ceiling": GROUND_COLOUR}
_SEMANTIC_LABELS = {"RoofSurface": "roof", "WallSurface": "wall", "GroundSurface": "ground", "OuterCeilingSurface": "ceiling"}
_OPEN3D_RUNS: bool | None = None


def _labelled_triangles(model):
    """(vertices (V, 3), triangles (T, 3), labels (T,) str) of a result, mesh, model file, folder
    of CityJSON files, or a list of any of these (drawn together, in their shared frame)."""
    if isinstance(model, (str, Path)) and Path(os.fspath(model)).is_dir():
        folder = Path(os.fspath(model))
        model = sorted(folder.glob("*.city.json")) + sorted(folder.glob("*.city.jsonl"))
        if not model:
            raise BuildingError(f"{folder}: holds no .city.json or .city.jsonl file to draw")
    if isinstance(model, (list, tuple)):
        if not model:
            raise BuildingError("no model to draw")
        parts = [_labelled_triangles(m) for m in model]
        starts = np.cumsum([0] + [len(v) for v, _, _ in parts[:-1]])
        return (np.concatenate([v for v, _, _ in parts]), np.concatenate([t + k for (_, t, _), k in zip(parts, starts)]),
                np.concatenate([labels for _, _, labels in parts]))
    return _one_model(model)


def _one_model(model):
    from .geometry.polygons import label_for_normal, polygons_to_mesh

    polygons = None
    if isinstance(model, (str, Path)):
        path = Path(os.fspath(model))
        if path.name.endswith(".json"):
            polygons = _cityjson_polygons(path)
        elif path.name.endswith(".jsonl"):
            polygons = _cityjsonseq_polygons(path)
        else:
            from .io.clouds import read_mesh

            model = read_mesh(path)
    polygons = polygons or getattr(model, "polygons", None)
    if polygons:
        vertices, triangles, owner = polygons_to_mesh(polygons)
        return vertices, triangles, np.array([p.label for p in polygons])[owner]
    vertices, triangles = np.asarray(model.vertices, dtype=float), np.asarray(model.triangles, dtype=np.int64)
    if len(triangles) == 0:
        raise BuildingError("the model has no triangles to draw")
    # A mesh without semantics: its faces labelled by their normals, by the rule the models' own
    # faces are labelled with.
    normal = np.cross(vertices[triangles[:, 1]] - vertices[triangles[:, 0]], vertices[triangles[:, 2]] - vertices[triangles[:, 0]])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    return vertices, triangles, label_for_normal(normal).astype(str)


def _cityjson_polygons(path: Path) -> list:
    """The surfaces of a CityJSON file as `polygons.Polygon` (input frame), labelled by their
    semantic surfaces (by their normals where a surface has none)."""
    try:
        document = json.loads(path.read_text())
        transform = document["transform"]
    except (OSError, ValueError, KeyError) as exc:
        raise BuildingError(f"{path}: not a CityJSON file with a transform: {exc}") from exc
    polygons = _document_polygons(document, transform, path)
    if not polygons:
        raise BuildingError(f"{path}: holds no surfaces to draw")
    return polygons


def _cityjsonseq_polygons(path: Path) -> list:
    """The surfaces of every feature of a CityJSONSeq (``.city.jsonl``: a header line with the
    transform, then one CityJSONFeature a line, each with its own vertices)."""
    try:
        lines = [line for line in path.read_text().splitlines() if line.strip()]
        transform = json.loads(lines[0])["transform"]
        features = [json.loads(line) for line in lines[1:]]
    except (OSError, ValueError, KeyError, IndexError) as exc:
        raise BuildingError(f"{path}: not a CityJSONSeq file with a transform in its first line: {exc}") from exc
    polygons = [p for feature in features for p in _document_polygons(feature, transform, path)]
    if not polygons:
        raise BuildingError(f"{path}: holds no surfaces to draw")
    return polygons


def _document_polygons(document: dict, transform: dict, path: Path) -> list:
    """The surfaces of a CityJSON document or CityJSONFeature under ``transform``."""
    from .geometry.polygons import Polygon, label_for_normal

    try:
        points = np.asarray(document["vertices"], dtype=float).reshape(-1, 3) * np.asarray(transform["scale"]) \
            + np.asarray(transform["translate"])
    except (KeyError, ValueError) as exc:
        raise BuildingError(f"{path}: a document without readable vertices: {exc}") from exc
    polygons = []
    for city_object in document.get("CityObjects", {}).values():
        geometry = _finest(city_object.get("geometry", []))
        if geometry is not None:
            shells, values = _shells(geometry)
            surfaces = geometry.get("semantics", {}).get("surfaces", [])
            for shell, shell_values in zip(shells, values):
                for f, face in enumerate(shell):
                    rings = [points[np.asarray(ring)] for ring in face]
                    outer = rings[0]
                    normal = np.cross(outer - outer.mean(axis=0), np.roll(outer, -1, axis=0) - outer.mean(axis=0)).sum(axis=0)
                    if np.linalg.norm(normal) < 1e-12:
                        continue
                    normal = normal / np.linalg.norm(normal)
                    index = shell_values[f] if shell_values else None
                    kind = surfaces[index]["type"] if index is not None and index < len(surfaces) else ""
                    label = _SEMANTIC_LABELS.get(kind) or str(label_for_normal(normal)[0])
                    polygons.append(Polygon(outer, rings[1:], normal, label))
    return polygons


# The geometry types drawn (`_shells` finds their shells).
_DRAWN = ("Solid", "CompositeSolid", "MultiSurface", "CompositeSurface")


def _finest(geometries: list):
    """An object's geometry of the highest LoD that can be drawn (a tile's Building holds its
    LoD 2.2 model and its LoD 1.2 and 1.3 blocks: one of them is drawn, not all three)."""
    drawn = [g for g in geometries if g.get("type") in _DRAWN]
    return max(drawn, key=lambda g: float(g.get("lod", 0))) if drawn else None


def _shells(geometry: dict) -> tuple[list, list]:
    """A geometry's shells (lists of faces) and each shell's semantic values (or None)."""
    values = geometry.get("semantics", {}).get("values")
    kind, boundaries = geometry["type"], geometry["boundaries"]
    if kind == "Solid":
        return boundaries, values or [None] * len(boundaries)
    if kind == "CompositeSolid":
        shells = [shell for solid in boundaries for shell in solid]
        return shells, [v for solid in values for v in solid] if values else [None] * len(shells)
    return [boundaries], [values]


def _open3d_runs() -> bool:
    """Whether Open3D's offscreen renderer starts here, probed once in a child process."""
    global _OPEN3D_RUNS
    if _OPEN3D_RUNS is None:
        probe = "import open3d.visualization.rendering as r; r.OffscreenRenderer(32, 32)"
        try:
            done = subprocess.run([sys.executable, "-c", probe], capture_output=True, timeout=60)
            _OPEN3D_RUNS = done.returncode == 0
        except (OSError, subprocess.TimeoutExpired):
            _OPEN3D_RUNS = False
    return _OPEN3D_RUNS


def _view_direction(azimuth: float, elevation: float) -> np.ndarray:
    a, e = np.radians(azimuth), np.radians(elevation)
    return np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])


def _render_open3d(vertices, triangles, labels, points, path, size, azimuth, elevation):
    import open3d as o3d
    import open3d.visualization.rendering as rendering

    renderer = rendering.OffscreenRenderer(*size)
    renderer.scene.set_background([1, 1, 1, 1])
    centre = vertices.mean(axis=0)
    for label, colour in _COLOURS.items():
        keep = labels == label
        if not keep.any():
            continue
        mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(vertices - centre), o3d.utility.Vector3iVector(triangles[keep]))
        mesh.compute_vertex_normals()
        material = rendering.MaterialRecord()
        material.shader = "defaultLit"
        material.base_color = [*colour, 1.0]
        renderer.scene.add_geometry(label, mesh, material)
    if points is not None:
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points - centre))
        cloud.paint_uniform_color([0.1, 0.2, 0.6])
        material = rendering.MaterialRecord()
        material.shader = "defaultUnlit"
        material.point_size = 2.0
        renderer.scene.add_geometry("points", cloud, material)
    radius = float(np.linalg.norm(np.ptp(vertices, axis=0)))
    eye = _view_direction(azimuth, elevation) * radius * 1.3
    renderer.setup_camera(45.0, [0, 0, 0], eye.tolist(), [0, 0, 1])
    o3d.io.write_image(str(path), renderer.render_to_image())


def _subdivided(corners: np.ndarray, labels: np.ndarray, longest: float, budget: int = 40000):
    """Triangles ((T, 3, 3) corners) split in four until no edge is longer than ``longest`` (or
    the count would pass ``budget``): a painter's sort of small triangles rarely errs."""
    while True:
        edges = np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2).max(axis=1)
        big = edges > longest
        if not big.any() or len(corners) + 3 * big.sum() > budget:
            return corners, labels
        a, b, c = corners[big, 0], corners[big, 1], corners[big, 2]
        ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
        pieces = np.stack([np.stack([a, ab, ca], 1), np.stack([ab, b, bc], 1), np.stack([ca, bc, c], 1),
                           np.stack([ab, bc, ca], 1)], axis=1).reshape(-1, 3, 3)
        corners = np.concatenate([corners[~big], pieces])
        labels = np.concatenate([labels[~big], np.repeat(labels[big], 4)])


def _render_matplotlib(vertices, triangles, labels, points, path, size, azimuth, elevation, title):
    require("matplotlib", "render", "drawing models without Open3D's offscreen renderer")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    figure = plt.figure(figsize=(size[0] / 100, size[1] / 100), dpi=100)
    axes = figure.add_subplot(projection="3d")
    axes.computed_zorder = False  # the points are drawn over the faces, as the docstring says
    light = _view_direction(azimuth + 40.0, 60.0)
    corners = vertices[triangles]
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    # matplotlib sorts whole polygons by depth (a painter), which fails for long triangles that
    # reach behind one another; a closed, outward-oriented model needs only its faces towards
    # the viewer, and those never hide one another wrongly on a convex part.
    facing = normal @ _view_direction(azimuth, elevation) > 0
    corners, normal, labels = corners[facing], normal[facing], labels[facing]
    corners, labels = _subdivided(corners, labels, float(np.ptp(vertices, axis=0).max()) / 15.0)
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    shade = 0.55 + 0.45 * np.abs(normal @ light)
    colours = np.array([_COLOURS[label] for label in labels]).reshape(-1, 3) * shade[:, None]
    colours = np.clip(colours, 0, 1)
    # Edges in the face's own colour close the hairline seams between the small triangles.
    axes.add_collection3d(Poly3DCollection(corners, facecolors=colours, edgecolors=colours, linewidths=0.4,
                                          zorder=1))
    if points is not None:
        axes.scatter(points[:, 0], points[:, 1], points[:, 2], s=0.8, c=[(0.1, 0.2, 0.6)], alpha=0.6, depthshade=False, zorder=2)
    every = np.concatenate([vertices] + ([points] if points is not None else []))
    low, high = every.min(axis=0), every.max(axis=0)
    half = float((high - low).max()) * 0.36  # a box a little inside the extent: the view fills the frame
    middle = (low + high) / 2
    axes.set_xlim(middle[0] - half, middle[0] + half)
    axes.set_ylim(middle[1] - half, middle[1] + half)
    axes.set_zlim(middle[2] - half, middle[2] + half)
    axes.set_box_aspect((1, 1, 1))
    axes.view_init(elev=elevation, azim=azimuth)
    axes.set_axis_off()
    if title:
        figure.suptitle(title, fontsize=9, y=0.97)
    figure.subplots_adjust(0, 0, 1, 0.93 if title else 1)
    figure.savefig(path)
    plt.close(figure)


def render(model, path, points=None, size=(800, 600), azimuth: float = -60.0, elevation: float = 30.0,
           backend: str = "auto", title: str = "", max_points: int = 20000, seed: int = 0) -> Path:
    """Draw a model (and its points) to a PNG.

    Parameters
    ----------
    model : ReconstructionResult, o3d.geometry.TriangleMesh, a path, or a list of them
        A result carries its faces' semantics; a mesh (or an ``.obj`` / ``.ply`` file) is
        labelled by its normals (up: roof, down: ground, else wall); a ``.city.json`` file, a
        ``.city.jsonl`` CityJSONSeq (a tile: every feature) or a folder of them by their
        semantic surfaces. A list is drawn together, in its shared frame.
    path : str or Path
        The PNG to write.
    points : o3d.geometry.PointCloud, (N, 3) array or path, optional
        Drawn over the faces, at most ``max_points`` of them (a seeded random subset).
    size : (width, height)
        Pixels.
    azimuth, elevation : float
        View direction (degrees; azimuth about +z from +x, elevation above the horizon).
    backend : str
        ``"auto"`` (Open3D's offscreen renderer where it runs, else matplotlib),
        ``"open3d"`` or ``"matplotlib"``.

    Returns
    -------
    Path
        The file written.
    """
    from .geometry.frame import as_points

    if backend not in ("auto", "open3d", "matplotlib"):
        raise ValueError(f"backend must be 'auto', 'open3d' or 'matplotlib', not {backend!r}")
    path = Path(os.fspath(path))
    vertices, triangles, labels = _labelled_triangles(model)
    if points is not None:
        if isinstance(points, (str, Path)):
            from .io.clouds import read_point_cloud

            points = read_point_cloud(points)
        points = as_points(points, name="points")
        if len(points) > max_points:
            points = points[np.random.default_rng(seed).choice(len(points), max_points, replace=False)]
    if backend == "open3d" or (backend == "auto" and _open3d_runs()):
        _render_open3d(vertices, triangles, labels, points, path, size, azimuth, elevation)
    else:
        _render_matplotlib(vertices, triangles, labels, points, path, size, azimuth, elevation, title)
    return path
