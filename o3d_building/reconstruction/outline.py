"""The roof outline in plan: a concave hull of the points, simplified and regularised.

Used when walls must be inferred (airborne scans). The hull comes from shapely (GEOS's concave
hull, holes allowed for courtyards), is simplified by Douglas-Peucker, and its edges are snapped
to the building's dominant direction and its perpendicular when they are within
``snap_angle_deg`` of them. A user footprint (ring, GeoJSON or OBJ) replaces the hull.
All coordinates are in the recentred local frame (metres).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import DegenerateInputError

__all__ = ["OutlineConfig", "Segment", "roof_outline", "regularise", "oblique_share", "oblique_edges", "filled_area"]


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
        building corners with short diagonals. It also drops the short oblique edges of a
        notch or a step, and the neighbours, extended to meet, bridge it: Building3D 10016
        (the notch between its wings) and 10043 (a step of its outline about 2 m deep) come back
        closed, unflagged and 14-15% off their wireframe's plan (`benchmarks/results/
        flags_wireframe.csv`). Tried and not kept (session of 2026-12-25, 74893d9): a dropped
        piece restored wherever the regularised outline ran more than 0.6 m outside the
        hull, until it ran nowhere so. The outlines then followed both notches, but the
        restored notch edges are oblique: `QualityGate`'s ``"outline_oblique"`` flagged 6
        more of the 43 whole Building3D models (12 -> 18), 10016 went to completion and came
        back 34% off (flagged), and the held-out half (10043's) moved one model closer to its
        wireframe and one farther (within 12% of the wireframe plan 21 -> 20 of 22; tuning
        half 15 -> 17 of 21; real crops, plan within 12%, 12 -> 15 and 10 -> 14, held out 25
        closer, 29 farther; `python benchmarks/flags_wireframe.py --views 5` with and without
        it).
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


