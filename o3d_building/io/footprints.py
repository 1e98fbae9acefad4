"""Building footprints: read from files (GeoJSON, GeoPackage, Shapefile, OBJ) or given as rings,
GeoJSON or shapely polygons, and the points that stand over one.

Footprints stay in their file's frame; `footprint_polygon` shifts one into a recentred local
frame (metres).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..errors import FootprintError, PointCloudReadError, require

__all__ = ["read_footprints", "footprint_polygon", "crop_to_footprint"]


def read_footprints(path, id_field: str | None = None) -> list:
    """Footprints as ``(id, shapely Polygon)`` pairs in the file's frame.

    Parameters
    ----------
    path : str or Path
        GeoJSON (``.geojson`` / ``.json``: Polygon and MultiPolygon features, holes kept; a
        MultiPolygon gives one footprint a part), GeoPackage or Shapefile (``.gpkg``, ``.shp``,
        through pyogrio: the ``gis`` extra), or an OBJ of one footprint (City3D's).
    id_field : str, optional
        Property holding each footprint's id; None numbers them (``"0"``, ``"1"``, ...).
    """
    import shapely

    path = Path(os.fspath(path))
    if not path.is_file():
        raise PointCloudReadError(f"{path}: footprint file not found")
    suffix = path.suffix.lower()
    if suffix == ".obj":
        return [(path.stem, footprint_polygon(path, np.zeros(3)))]
    if suffix in (".geojson", ".json"):
        try:
            document = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise PointCloudReadError(f"{path}: not a GeoJSON file: {exc}") from exc
        features = document.get("features", [document]) if document.get("type") == "FeatureCollection" else [document]
        records = [(f.get("properties") or {}, f.get("geometry", f)) for f in features]
        geometries = [shapely.geometry.shape(g) if g else None for _, g in records]
        properties = [p for p, _ in records]
    elif suffix in (".gpkg", ".shp"):
        require("pyogrio", "gis", "reading GeoPackage and Shapefile footprints")
        from pyogrio.raw import read

        try:
            meta, _, wkb, fields = read(path)
        except Exception as exc:  # GDAL's errors come as several types
            raise PointCloudReadError(f"{path}: cannot be read: {exc}") from exc
        geometries = list(shapely.from_wkb(wkb))
        names = list(meta["fields"])
        properties = [{n: (v.item() if hasattr(v, "item") else v) for n, v in zip(names, row)} for row in zip(*fields)] \
            if names else [{} for _ in geometries]
    else:
        raise PointCloudReadError(f"{path}: footprints must be .geojson, .gpkg, .shp or .obj, not {suffix!r}")
    out = []
    for number, (geometry, props) in enumerate(zip(geometries, properties)):
        if geometry is None or geometry.is_empty or geometry.geom_type not in ("Polygon", "MultiPolygon"):
            continue
        if id_field is not None and id_field not in props:
            raise FootprintError(f"{path}: footprint {number} has no field {id_field!r} (fields: {sorted(props)})")
        name = str(props[id_field]) if id_field is not None else str(number)
        parts = list(geometry.geoms) if geometry.geom_type == "MultiPolygon" else [geometry]
        for k, part in enumerate(parts):
            out.append((name if len(parts) == 1 else f"{name}-{k}", part))
    return out


def footprint_polygon(footprint, offset: np.ndarray):
    """A user footprint as a shapely Polygon in the local frame.

    Parameters
    ----------
    footprint : (K, 2) or (K, 3) array, shapely Polygon, GeoJSON dict / path, OBJ, GPKG or SHP path
        Ring(s) in the input's frame (metres). An OBJ's faces (or its vertices in order) form the
        ring; a GeoJSON Polygon / Feature / FeatureCollection, a GeoPackage or a Shapefile
        (the ``gis`` extra) takes its first polygon, holes kept (a MultiPolygon its largest part).
    offset : (3,) float64
        The local frame's origin (`frame.Recentred.offset`).
    """
    import shapely
    import shapely.affinity
    import shapely.geometry

    if isinstance(footprint, (str, Path)):
        path = Path(footprint)
        if not path.is_file():
            raise FootprintError(f"{path}: footprint file not found")
        if path.suffix.lower() == ".obj":
            footprint = _obj_footprint(path)
        elif path.suffix.lower() in (".gpkg", ".shp"):
            layer = read_footprints(path)
            if not layer:
                raise FootprintError(f"{path}: holds no polygon")
            footprint = layer[0][1]
        else:
            footprint = json.loads(path.read_text())
    if isinstance(footprint, dict):
        geometry = footprint
        if geometry.get("type") == "FeatureCollection":
            geometry = geometry["features"][0]
        if geometry.get("type") == "Feature":
            geometry = geometry["geometry"]
        footprint = shapely.geometry.shape(geometry)
        if footprint.geom_type == "MultiPolygon":
            footprint = max(footprint.geoms, key=lambda g: g.area)
    if not hasattr(footprint, "geom_type"):
        ring = np.asarray(footprint, dtype=np.float64)
        if ring.ndim != 2 or ring.shape[0] < 3 or ring.shape[1] < 2:
            raise FootprintError(f"a footprint ring needs at least 3 points of x y, got shape {ring.shape}")
        footprint = shapely.Polygon(ring[:, :2])
    shifted = shapely.affinity.translate(footprint, xoff=-offset[0], yoff=-offset[1])
    if not shifted.is_valid or shifted.area <= 0:
        from shapely.validation import explain_validity

        raise FootprintError(f"the footprint polygon is invalid or has no area ({explain_validity(shifted)}, "
                            f"area {shifted.area:.3g} m^2)")
    return shifted


def crop_to_footprint(points: np.ndarray, footprint, buffer: float) -> np.ndarray:
    """The points that stand over a footprint, grown by ``buffer`` metres (roof overhangs).

    Parameters
    ----------
    points : (N, 3) float64
        In the footprint's frame (metres).
    footprint
        Anything `footprint_polygon` reads.
    buffer : float
        Metres the footprint is grown by before the test; points of a neighbour that stands
        closer than that come in with it.

    Returns
    -------
    (M, 3) float64
        The points whose (x, y) fall inside (shapely's vectorised ``contains_xy``).
    """
    import shapely

    polygon = footprint_polygon(footprint, np.zeros(3))
    inside = shapely.contains_xy(polygon.buffer(buffer) if buffer > 0 else polygon, points[:, 0], points[:, 1])
    return points[inside]


def _obj_footprint(path: Path):
    """A footprint from an OBJ: its faces' rings (``f 21//21 14//14 ...``: the vertex index before
    any slash, 1-based or negative), the largest polygon of their union; an OBJ without faces
    takes its vertices in file order as the ring."""
    import shapely

    vertices, faces = [], []
    for line in path.read_text().splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v" and len(parts) >= 3:
            vertices.append([float(parts[1]), float(parts[2])])
        elif parts[0] == "f" and len(parts) >= 4:
            faces.append([int(token.split("/")[0]) for token in parts[1:]])
    vertices = np.array(vertices, dtype=np.float64).reshape(-1, 2)
    if not faces:
        return vertices
    try:
        rings = [vertices[[i - 1 if i > 0 else len(vertices) + i for i in face]] for face in faces]
    except IndexError:
        raise FootprintError(f"{path}: a face refers to a vertex the file does not hold") from None
    union = shapely.union_all([shapely.Polygon(r).buffer(0) for r in rings if len(r) >= 3])
    if union.geom_type == "MultiPolygon":
        union = max(union.geoms, key=lambda g: g.area)
    return union
