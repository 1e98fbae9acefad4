"""The roof outline in plan: a concave hull of the points, simplified and regularised.

Used when walls must be inferred (airborne scans). The hull comes from shapely (GEOS's concave
hull, holes allowed for courtyards), is simplified by Douglas-Peucker, and its edges are snapped
to the building's dominant direction and its perpendicular when they are within
``snap_angle_deg`` of them. A user footprint (ring, GeoJSON or OBJ) replaces the hull.
All coordinates are in the recentred local frame (metres).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import DegenerateInputError, FootprintError

__all__ = ["OutlineConfig", "Segment", "roof_outline", "regularise", "oblique_share", "oblique_edges", "filled_area", "footprint_polygon", "crop_to_footprint"]


@dataclass(frozen=True)
class OutlineConfig:
    """Parameters of the outline.

    Attributes
    ----------
    hull_ratio : float
        shapely ``concave_hull`` ratio (0: most concave, 1: convex hull).
    simplify : float
        Douglas-Peucker tolerance (metres).
    snap_angle_deg : float
        Edges within this of the dominant direction (or its perpendicular) are snapped to it.
    merge_distance : float
        Consecutive snapped edges of one direction closer than this (metres) become one.
    min_edge : float
        Edges shorter than this (metres) are dropped as jogs.
    min_oblique_edge : float
        Edges that did not snap and are shorter than this (metres) are dropped: a hull cuts
        building corners with short diagonals.
    max_chamfer : float
        Unsnapped edges shorter than this (metres) between two perpendicular snapped edges
        are taken for the hull cutting a corner, and dropped.
    closing : float
        Radius (metres) of a morphological closing (mitred buffer out, then in) that removes
        the hull's notches narrower than twice this.
    min_hole_area : float
        Holes (courtyards) smaller than this (square metres) are filled: gaps in the scan.
    edge_margin : float
        The hull is grown by this many point spacings (in plan) before regularising: it runs
        through the outermost samples, and a roof's edge lies beyond them (on average half a
        spacing for an even sampling). Not applied to a user footprint.
    """

    hull_ratio: float = 0.2
    simplify: float = 0.4
    snap_angle_deg: float = 15.0
    merge_distance: float = 0.6
    min_edge: float = 1.0
    min_oblique_edge: float = 3.0
    max_chamfer: float = 8.0
    closing: float = 1.0
    min_hole_area: float = 16.0
    edge_margin: float = 0.5


@dataclass
class Segment:
    """A straight piece of outline in plan.

    Attributes
    ----------
    start, end : (2,) float64
        Endpoints (metres, local frame), the building to the left when walking start -> end
        along the exterior.
    """

    start: np.ndarray
    end: np.ndarray

    @property
    def direction(self) -> np.ndarray:
        d = self.end - self.start
        return d / np.linalg.norm(d)

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.end - self.start))

    @property
    def normal(self) -> np.ndarray:
        """Outward normal in plan (the building is on the other side)."""
        d = self.direction
        return np.array([d[1], -d[0]])


# Plan points a stage draws its outline from, at most (`roof_outline`'s ``sample``).
HULL_SAMPLE = 3000


def roof_outline(xy: np.ndarray, config: OutlineConfig = OutlineConfig(), fill_holes: bool = False,
                 sample: int | None = None, seed: int = 0):
    """Concave hull (shapely Polygon, holes allowed) of (N, 2) plan points, simplified.

    ``fill_holes``: the points ring an interior (walls seen from outside), so every hole is
    filled before the closing; a thin ring of a low wing's sparse wall points would vanish in
    the closing and take the wing with it. ``sample``: the hull of at most this many of the
    points, drawn at random (``seed``): its cost grows with the point count, and a sample of
    a few thousand keeps its shape."""
    import shapely
    import shapely.affinity
    import shapely.geometry

    if sample is not None and len(xy) > sample:
        xy = xy[np.random.default_rng(seed).choice(len(xy), sample, replace=False)]
    hull = shapely.concave_hull(shapely.multipoints(xy), ratio=config.hull_ratio, allow_holes=True)
    if hull.geom_type == "MultiPolygon":
        hull = max(hull.geoms, key=lambda g: g.area)
    if hull.geom_type != "Polygon" or hull.area <= 0:
        raise DegenerateInputError("the points' plan outline has no area: they may lie on a line")
    if fill_holes:
        hull = shapely.Polygon(hull.exterior)
    if config.closing > 0:
        closed = hull.buffer(config.closing, join_style="mitre").buffer(-config.closing, join_style="mitre")
        if closed.geom_type == "MultiPolygon":
            closed = max(closed.geoms, key=lambda g: g.area)
        if closed.geom_type == "Polygon" and closed.area > 0:
            hull = closed
    holes = [ring for ring in hull.interiors if shapely.Polygon(ring).area >= config.min_hole_area]
    hull = shapely.Polygon(hull.exterior, holes)
    return shapely.simplify(hull, config.simplify, preserve_topology=True)


def _dominant_angle(edges: np.ndarray) -> float:
    d = edges[:, 1] - edges[:, 0]
    length = np.linalg.norm(d, axis=1)
    theta = np.arctan2(d[:, 1], d[:, 0])
    # Angles modulo 90 degrees, averaged on the circle with length weights.
    mean = np.angle(np.sum(length * np.exp(4j * theta)))
    return float(mean / 4.0)


def oblique_share(rings: list, angle_deg: float) -> float:
    """Share of a plan outline's perimeter in edges more than ``angle_deg`` off its two main
    axes (the length-weighted dominant direction, modulo 90 degrees).

    Parameters
    ----------
    rings : list of (K, 2) float64
        The outline's rings (exterior and holes, any orientation, not repeating the first
        vertex), metres in any plan frame.

    Returns
    -------
    float
        In [0, 1]; 0.0 for an outline with no perimeter.
    """
    edges, oblique = _edges_off_axes(rings, angle_deg)
    length = np.linalg.norm(edges[:, 1] - edges[:, 0], axis=1)
    if not length.sum() > 0:
        return 0.0
    return float(length[oblique].sum() / length.sum())


def oblique_edges(rings: list, angle_deg: float) -> np.ndarray:
    """The edges of a plan outline more than ``angle_deg`` off its two main axes (those
    `oblique_share` counts): (E, 2, 2) float64, each edge's two (x, y) ends, in the rings' frame."""
    edges, oblique = _edges_off_axes(rings, angle_deg)
    return edges[oblique]


def _edges_off_axes(rings: list, angle_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """(E, 2, 2) edges of the rings and (E,) whether each is off the main axes by more than
    ``angle_deg``."""
    edges = [np.stack([r, np.roll(r, -1, axis=0)], axis=1) for r in rings if len(r) >= 2]
    if not edges:
        return np.zeros((0, 2, 2)), np.zeros(0, dtype=bool)
    edges = np.concatenate(edges).astype(float)
    d = edges[:, 1] - edges[:, 0]
    if not np.linalg.norm(d, axis=1).sum() > 0:
        return edges, np.zeros(len(edges), dtype=bool)
    alpha = np.degrees(_dominant_angle(edges))
    theta = np.degrees(np.arctan2(d[:, 1], d[:, 0]))
    off = np.abs((theta - alpha + 45.0) % 90.0 - 45.0)
    return edges, off > angle_deg


def filled_area(geometry) -> float:
    """Plan area (square metres) inside the exteriors of a shapely Polygon or MultiPolygon, its
    holes filled: a courtyard counts as inside, whether an outline opened it or not."""
    import shapely

    parts = getattr(geometry, "geoms", [geometry])
    return float(sum(shapely.Polygon(part.exterior).area for part in parts if part.geom_type == "Polygon" and not part.is_empty))


def regularise(polygon, config: OutlineConfig = OutlineConfig()) -> list[Segment]:
    """Straight, snapped outline segments of a polygon's exterior and holes.

    Returns
    -------
    list[Segment]
        Exterior counter-clockwise, holes clockwise, so the building is always on the left.
    """
    import shapely
    import shapely.affinity
    import shapely.geometry

    polygon = shapely.geometry.polygon.orient(polygon, 1.0)
    rings = [np.asarray(polygon.exterior.coords)[:-1]] + [np.asarray(r.coords)[:-1] for r in polygon.interiors]
    all_edges = np.concatenate([np.stack([r, np.roll(r, -1, axis=0)], axis=1) for r in rings])
    alpha = _dominant_angle(all_edges)
    axes = np.array([[np.cos(alpha), np.sin(alpha)], [-np.sin(alpha), np.cos(alpha)]])
    snap = np.radians(config.snap_angle_deg)
    segments: list[Segment] = []
    for ring in rings:
        edges = np.stack([ring, np.roll(ring, -1, axis=0)], axis=1)
        pieces = []
        for a, b in edges:
            d = b - a
            length = np.linalg.norm(d)
            if length < 1e-9:
                continue
            unit = d / length
            # Snap to the nearest of +-axis0, +-axis1 when close enough.
            dots = np.concatenate([axes @ unit, -(axes @ unit)])
            best = int(np.argmax(dots))
            target = (axes[best % 2] * (1 if best < 2 else -1))
            snapped = np.arccos(np.clip(dots[best], -1, 1)) <= snap
            if snapped:
                mid = (a + b) / 2.0
                half = 0.5 * float(d @ target)
                a, b = mid - half * target, mid + half * target
                unit = target
            elif length < config.min_oblique_edge:
                continue
            pieces.append([a, b, unit, snapped, length])
        # A hull cuts corners, convex and concave, with a diagonal: an unsnapped edge between
        # two perpendicular snapped ones, shorter than `max_chamfer`, is such a cut.
        count = len(pieces)
        chamfer = [
            not pieces[k][3] and pieces[k][4] < config.max_chamfer
            and pieces[k - 1][3] and pieces[(k + 1) % count][3]
            and abs(pieces[k - 1][2] @ pieces[(k + 1) % count][2]) < 1e-6
            for k in range(count)
        ]
        pieces = [p[:3] for p, cut in zip(pieces, chamfer) if not cut]
        merged = _merge_collinear(pieces, config.merge_distance)
        merged = [p for p in merged if np.linalg.norm(p[1] - p[0]) >= config.min_edge]
        segments += [Segment(a, b) for a, b in _close_corners(merged)]
    return segments


def _close_corners(pieces: list) -> list:
    """Make consecutive pieces meet: at their lines' intersection, or by a connecting piece
    where they are (near) parallel (a jog in the outline). A piece that closes to a point is
    left out."""
    count = len(pieces)
    if count < 2:
        return [(p[0], p[1]) for p in pieces]
    starts = [p[0].copy() for p in pieces]
    ends = [p[1].copy() for p in pieces]
    connectors = {}
    for k in range(count):
        n = (k + 1) % count
        u, v = pieces[k][2], pieces[n][2]
        cross = u[0] * v[1] - u[1] * v[0]
        if abs(cross) > np.sin(np.radians(20.0)):
            # Solve ends[k] + s u = starts[n] + t v for the corner.
            rhs = starts[n] - ends[k]
            s = (rhs[0] * v[1] - rhs[1] * v[0]) / cross
            corner = ends[k] + s * u
            ends[k], starts[n] = corner, corner.copy()
        elif np.linalg.norm(starts[n] - ends[k]) > 1e-6:
            connectors[k] = (ends[k], starts[n])
    out = []
    for k in range(count):
        # A short piece whose neighbours' lines meet on it closes to a point: a wall through
        # it would take its direction from rounding.
        if np.linalg.norm(ends[k] - starts[k]) > 1e-6:
            out.append((starts[k], ends[k]))
        if k in connectors:
            out.append(connectors[k])
    return out


def _merge_collinear(pieces: list, tolerance: float) -> list:
    """Join consecutive pieces with the same direction whose lines are within ``tolerance``."""
    if not pieces:
        return []
    merged = [pieces[0]]
    for a, b, unit in pieces[1:]:
        pa, pb, pu = merged[-1]
        normal = np.array([-pu[1], pu[0]])
        if pu @ unit > np.cos(np.radians(1.0)) and abs((a - pa) @ normal) <= tolerance and abs((b - pa) @ normal) <= tolerance:
            merged[-1] = [pa, pa + ((b - pa) @ pu) * pu, pu]
        else:
            merged.append([a, b, unit])
    # The ring closes: the last piece may continue the first.
    if len(merged) > 1:
        a, b, unit = merged[-1]
        pa, pb, pu = merged[0]
        normal = np.array([-pu[1], pu[0]])
        if pu @ unit > np.cos(np.radians(1.0)) and abs((a - pa) @ normal) <= tolerance:
            merged[0] = [pb - ((pb - a) @ pu) * pu, pb, pu]
            merged.pop()
    return merged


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
            from .tile import read_footprints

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
