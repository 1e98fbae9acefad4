"""Building footprints: read from files (GeoJSON, GeoPackage, Shapefile, OBJ) or given as rings,
GeoJSON or shapely polygons, and the points that stand over one.

Footprints stay in their file's frame; `footprint_polygon` shifts one into a recentred local
frame (metres).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import FootprintError, PointCloudReadError, require

__all__ = ["Footprint", "read_footprints", "read_footprint_layer", "reproject_footprints", "footprint_polygon",
           "crop_to_footprint"]


@dataclass
class Footprint:
    """One footprint of a layer: its id, its polygon (the file's frame, metres) and its fields."""

    id: str
    polygon: object
    attributes: dict = field(default_factory=dict)


def read_footprints(path, id_field: str | None = None, layer=None) -> list:
    """Footprints as ``(id, shapely Polygon)`` pairs in the file's frame (`read_footprint_layer`)."""
    return [(f.id, f.polygon) for f in read_footprint_layer(path, id_field, layer)]


def read_footprint_layer(path, id_field: str | None = None, layer=None, crs=None) -> list[Footprint]:
    """The footprints of a file, with their fields, in the file's frame or in ``crs``.

    Parameters
    ----------
    path : str or Path
        GeoJSON (``.geojson`` / ``.json``), an OBJ of one footprint (City3D's), or any vector
        format GDAL reads through pyogrio (the ``gis`` extra): GeoPackage, Shapefile,
        FlatGeobuf, GML, SQLite, ... Polygon and MultiPolygon features, holes kept; a
        MultiPolygon gives one footprint a part (ids ``<id>-0``, ``<id>-1``, ...).
    id_field : str, optional
        The field holding each footprint's id. None: a GeoJSON feature's ``id``, else its
        number (``"0"``, ``"1"``, ...).
    layer : str or int, optional
        The layer of a file that holds several (GeoPackage, SQLite); None: the first.
    crs : int or str, optional
        The frame wanted (an EPSG code, ``"EPSG:7415"``, WKT): footprints in another CRS (the
        layer's own, or a GeoJSON's ``crs`` member) are reprojected to it
        (`reproject_footprints`). A GeoJSON without a ``crs`` member is taken to be in RFC
        7946's lon/lat when every coordinate is in degrees' range, else in ``crs`` already.

    Returns
    -------
    list[Footprint]
        In the file's order; ``attributes`` are the feature's fields as JSON values.

    Raises
    ------
    FootprintError
        The footprints are in degrees and no ``crs`` was given: they cannot meet a tile in metres.
    """
    path = Path(os.fspath(path))
    if not path.is_file():
        raise PointCloudReadError(f"{path}: footprint file not found")
    suffix = path.suffix.lower()
    if suffix == ".obj":
        return [Footprint(path.stem, footprint_polygon(path, np.zeros(3)))]
    geometries, properties, ids, source = _geojson(path) if suffix in (".geojson", ".json") else _ogr(path, layer)
    if crs is not None and source is None and suffix in (".geojson", ".json") and _all_degrees(geometries):
        source = _LONLAT  # RFC 7946's frame, for a GeoJSON with no crs member whose coordinates are all degrees
    if crs is not None and source is not None:
        geometries = reproject_footprints(geometries, source, crs)
    elif source is not None and _in_degrees(source):
        raise FootprintError(f"{path}: the footprints are in degrees ({source}); give the tiles' CRS (epsg= / --epsg) "
                             "to reproject them")
    out = []
    for number, (geometry, props, feature_id) in enumerate(zip(geometries, properties, ids)):
        if geometry is None or geometry.is_empty or geometry.geom_type not in ("Polygon", "MultiPolygon"):
            continue
        if id_field is not None and id_field not in props:
            raise FootprintError(f"{path}: footprint {number} has no field {id_field!r} (fields: {sorted(props)})")
        name = str(props[id_field]) if id_field is not None else str(feature_id if feature_id is not None else number)
        parts = list(geometry.geoms) if geometry.geom_type == "MultiPolygon" else [geometry]
        values = {key: _json_value(value) for key, value in props.items()}
        for k, part in enumerate(parts):
            out.append(Footprint(name if len(parts) == 1 else f"{name}-{k}", part, values))
    return out


def _geojson(path: Path):
    """A GeoJSON file's geometries, properties, feature ids and CRS (None: unknown)."""
    import shapely.geometry

    try:
        document = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise PointCloudReadError(f"{path}: not a GeoJSON file: {exc}") from exc
    features = document.get("features", [document]) if document.get("type") == "FeatureCollection" else [document]
    geometries = [shapely.geometry.shape(f.get("geometry", f)) if f.get("geometry", f) else None for f in features]
    # The pre-RFC 7946 crs member names the frame; without it the frame is unknown here (RFC
    # 7946 says lon/lat, but many files in a projected frame leave the member out).
    named = (document.get("crs") or {}).get("properties", {}).get("name")
    return geometries, [f.get("properties") or {} for f in features], [f.get("id") for f in features], named


def _ogr(path: Path, layer):
    """Any vector file GDAL reads (pyogrio): its geometries, fields, (no) feature ids and CRS."""
    import shapely

    require("pyogrio", "gis", "reading GeoPackage, Shapefile and other GDAL footprint layers")
    from pyogrio.raw import read

    try:
        meta, _, wkb, fields = read(path, layer=layer)
    except Exception as exc:  # GDAL's errors come as several types
        raise PointCloudReadError(f"{path}: cannot be read as a footprint layer: {exc}") from exc
    geometries = list(shapely.from_wkb(wkb))
    names = list(meta["fields"])
    properties = [dict(zip(names, row)) for row in zip(*fields)] if names else [{} for _ in geometries]
    return geometries, properties, [None] * len(geometries), meta.get("crs")


# RFC 7946's frame: WGS 84 longitude, latitude (in that order).
_LONLAT = "OGC:CRS84"


def _all_degrees(geometries: list) -> bool:
    import shapely

    present = [g for g in geometries if g is not None and not g.is_empty]
    if not present:
        return False
    x0, y0, x1, y1 = shapely.total_bounds(present)
    return max(abs(x0), abs(x1)) <= 180.0 and max(abs(y0), abs(y1)) <= 90.0


def _in_degrees(crs) -> bool:
    """Whether a CRS is geographic (lon/lat); without pyproj only the names RFC 7946 and
    EPSG:4326 give are known to be."""
    if str(crs).upper() in (_LONLAT, "EPSG:4326", "URN:OGC:DEF:CRS:OGC:1.3:CRS84", "URN:OGC:DEF:CRS:EPSG::4326"):
        return True
    try:
        import pyproj
    except ImportError:
        return False
    try:
        return pyproj.CRS.from_user_input(crs).is_geographic
    except pyproj.exceptions.CRSError:
        return False  # a name pyproj does not know: nothing says it is in degrees


def _epsg_text(crs) -> str:
    """``"EPSG:n"`` for an int, the text otherwise."""
    return f"EPSG:{crs}" if isinstance(crs, (int, np.integer)) else str(crs)


def reproject_footprints(geometries: list, source, target) -> list:
    """Shapely geometries from CRS ``source`` to ``target`` (EPSG codes, ``"EPSG:n"``, URNs,
    WKT), in x = easting / longitude order. The same horizontal frame (a compound CRS's
    horizontal part counts: EPSG:7415 is EPSG:28992 with NAP heights) leaves them as they are;
    another needs pyproj (the ``gis`` extra). An unknown CRS raises `FootprintError`."""
    source, target = _epsg_text(source), _epsg_text(target)
    if source.upper().replace("URN:OGC:DEF:CRS:EPSG::", "EPSG:") == target.upper():
        return list(geometries)
    pyproj = require("pyproj", "gis", "reprojecting footprints to the tiles' CRS")
    import shapely

    def horizontal(crs):
        crs = pyproj.CRS.from_user_input(crs)
        return crs.sub_crs_list[0] if crs.is_compound else crs

    try:
        a, b = horizontal(source), horizontal(target)
        same = a.equals(b, ignore_axis_order=True)
        transformer = None if same else pyproj.Transformer.from_crs(a, b, always_xy=True)
    except pyproj.exceptions.CRSError as exc:
        raise FootprintError(f"cannot reproject the footprints from {source} to {target}: {exc}") from exc
    if same:
        return list(geometries)
    return [None if g is None else shapely.transform(g, lambda xy: np.column_stack(transformer.transform(xy[:, 0], xy[:, 1])))
            for g in geometries]


def _json_value(value):
    """A field's value as JSON has it: numpy scalars as numbers, dates as ISO text."""
    if hasattr(value, "item"):
        value = value.item()
    if value is None or isinstance(value, (bool, int, float, str)):
        return None if isinstance(value, float) and not np.isfinite(value) else value
    if hasattr(value, "isoformat"):
        return value.isoformat()
    return str(value)


def footprint_polygon(footprint, offset: np.ndarray):
    """A user footprint as a shapely Polygon in the local frame.

    Parameters
    ----------
    footprint : (K, 2) or (K, 3) array, shapely Polygon, GeoJSON dict / path, OBJ, GPKG or SHP path
        Ring(s) in the input's frame (metres). An OBJ's faces (or its vertices in order) form the
        ring; a GeoJSON Polygon / Feature / FeatureCollection, a GeoPackage or a Shapefile
        (the ``gis`` extra) takes its first polygon, holes kept. A MultiPolygon (shapely's or
        GeoJSON's) gives its largest part; a tile gives each part its own model
        (`read_footprint_layer`).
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
        elif path.suffix.lower() not in (".geojson", ".json"):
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
    if not hasattr(footprint, "geom_type"):
        ring = np.asarray(footprint, dtype=np.float64)
        if ring.ndim != 2 or ring.shape[0] < 3 or ring.shape[1] < 2:
            raise FootprintError(f"a footprint ring needs at least 3 points of x y, got shape {ring.shape}")
        footprint = shapely.Polygon(ring[:, :2])
    if footprint.geom_type == "MultiPolygon" and not footprint.is_empty:
        footprint = max(footprint.geoms, key=lambda g: g.area)
    if footprint.geom_type != "Polygon":
        raise FootprintError(f"a footprint is a polygon, not a {footprint.geom_type}")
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
