"""A closed model's roof put on its footprint, as 3DBAG's extruder does: walls on the footprint's
edges, so that neighbours whose footprints share an edge share that wall, with no gap and no
overlap.

A model reconstructed with a footprint stands on it as its outline, but its walls need not lie on
the footprint's edges: the outline is regularised (snapped, chamfers dropped), a wall may sit on a
scanned facade near an edge, and roof points over the footprint's buffer may carry a roof face
beyond it. Row houses then overlap or leave slits between them (`benchmarks/party_walls.py`).

`extrude_on_footprint` keeps the model's roof planes and rebuilds everything below them, in 2.5D
(roofer's ``ArrangementExtruder``):

1. each roof face's plan is clipped to the footprint, the higher faces first, so the parts cover
   it without overlap (a face under another is hidden by it: the upper envelope);
2. a part of the footprint that no roof face covers (a slit between the model's wall and the
   footprint's edge) is shared out among the parts beside it, each place to the nearest, and
   along the line where two neighbours' planes meet (a ridge carried on to the gable wall); each
   share carries its part's plane, or, where the building's points over it lie well off that
   plane, a flat roof at their height;
3. the parts are noded into one planar arrangement, snap-rounded to the grid
   (`shapely.polygonize`), each cell lifted to its roof plane;
4. a wall stands on every arrangement edge whose two sides differ in height (the outside is at
   the ground), through every height its end vertices carry, so no wall meets another at a
   T-junction; two roofs that cross over an edge split it at the crossing;
5. the footprint at the ground height closes the solid; the faces are merged into a polygon a
   plane, and the mesh is checked (manifold3d, two faces an edge, no face collapsing at the grid).

No Python loop over points: a loop runs over the model's faces and the arrangement's walls.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..geometry.polygons import Polygon, manifold_check, planar_regions, polygons_to_mesh, region_polygons

__all__ = ["ExtrudeConfig", "Extruded", "extrude_on_footprint", "result_on_footprint", "replanned"]


@dataclass(frozen=True)
class ExtrudeConfig:
    """How a model is put on its footprint.

    Attributes
    ----------
    grid : float
        Metres: the footprint and the roof parts are snapped to this grid in plan, CityJSON's
        vertex quantum (1 mm), so that no cell narrower than it is written to collapse.
    max_filled : float or None
        `result_on_footprint` leaves a model as it is where more than this share of the
        footprint lies beyond its roof: its planes carried that far are a guess (a model of
        4.7 times the volume). The slits between a model and its footprint are a few square
        metres: of the 20 closed models of the shared Amsterdam tiles (the only real
        footprints here, so chosen on them), 9 leave under 2.5% of their footprint, 6 leave
        6-17%, and the other five 40-81%, models of a part of the building. None: always.
    """

    grid: float = 1e-3
    max_filled: float | None = 0.2


@dataclass
class Extruded:
    """A model's roof on its footprint (`extrude_on_footprint`).

    Attributes
    ----------
    polygons : list[Polygon]
        Roof cells, walls and the ground, in the model's frame (metres).
    vertices : (V, 3) float64
    triangles : (T, 3) int64
        The polygons triangulated and welded.
    status : str
        manifold3d's verdict on the mesh: ``"NoError"`` for a closed 2-manifold.
    volume : float
        m^3 (0 when not closed).
    filled : float
        Plan area (m^2) of the footprint that no roof face covered, now under a neighbouring roof.
    cut : float
        Plan area (m^2) of the model's roof beyond the footprint, left out.
    sources : (P,) int64
        Per polygon, the index of the model's roof face it lies on (-1: a wall, the ground, or a
        slit's flat roof from its points).
    """

    polygons: list = field(default_factory=list)
    vertices: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    triangles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), dtype=np.int64))
    status: str = "Empty"
    volume: float = 0.0
    filled: float = 0.0
    cut: float = 0.0
    sources: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    @property
    def closed(self) -> bool:
        return self.status == "NoError" and self.volume > 0


# Metres between the boundary points whose Voronoi cells share a slit out among the roof parts
# beside it: finer than a slit is wide (0.1-0.5 m on the Amsterdam BAG footprints).
_SLIT_SPACING = 0.1

# Metres: a vertex this close to another cell's edge lies on it (the noding's own rounding). Not
# the grid: a vertex half a grid step off an edge is a sliver's tip, and put on the edge it
# would make a spike of no area, which no triangulation covers.
_ON_EDGE = 1e-7

# Metres: heights at one vertex closer than this are one (the roofs there move to it): two roof
# faces of a model meet along a hip or at a corner a few millimetres apart, and a wall between
# them would be a sliver (synthetic hip houses of the tile tests: 2-6 mm, up to seven such
# walls a house). Under CityJSON validators' usual planarity tolerance (val3dity's 1 cm), which
# the moved roofs then keep.
_SAME_HEIGHT = 0.008

# Metres: two neighbouring roof parts whose heights agree this well along their shared boundary
# meet at a ridge or valley there (their planes' intersection), which a slit beside them carries on.
_RIDGE_TOLERANCE = 0.05

# A slit share whose points (at least _FILL_POINTS) lie further than _FILL_OFF metres (median)
# off the roof plane carried over it is a part the model left out, at the points' height: on
# the shared Amsterdam tiles (`benchmarks/party_walls.py`), a flat roof at 17.4 m carried over
# 7 m^2 of a model that missed a lower part. A metre: well over a plane's fit to its points
# (0.1-0.2 m), under a storey.
_FILL_POINTS = 10
_FILL_OFF = 1.0

# Metres: roof shadows' vertices this close to the footprint's (or its edges) move onto them.
# Under AHN's point spacing (0.3 m and more), so never a corner the points show.
_SNAP = 0.02

# Metres: a roof part narrower than this (twice its area over its perimeter) where it shows from
# above is the model's roof face edging past its neighbour's, not a roof of its own: it is left
# to the slits (one such 4 cm triangle a synthetic gable's ridge end); a cell of the arrangement
# that narrow is a sliver of the noding, joined to its neighbour.
_MIN_WIDTH = 0.05

# Degrees: the extruded faces are merged into one polygon a plane when they are this parallel
# and within `_SAME_HEIGHT` of each other (`planar_regions`): the grid's rounding kinks a
# straight wall by half a step at a node, which tilts a short piece of it by a few hundredths of
# a degree (a synthetic gable's end wall in two), and merged heights tilt a roof triangle more.
_MERGE_ANGLE = 1.0


def extrude_on_footprint(polygons, footprint, ground_z: float, config: ExtrudeConfig = ExtrudeConfig(),
                         points=None) -> Extruded:
    """Rebuild a model below its roof planes on its footprint (the module docstring's steps).

    Parameters
    ----------
    polygons : list[Polygon]
        The model's faces (`ReconstructionResult.polygons`); only the roof faces are used.
    footprint : shapely Polygon or MultiPolygon
        In the model's frame (metres, plan).
    ground_z : float
        The ground height (metres, the model's frame): the bottom of every wall.
    config : ExtrudeConfig
    points : (N, 3) float, optional
        The building's points (the model's frame): a slit whose points lie off the plane
        carried over it gets a flat roof at their height instead (`_joined`).

    Returns
    -------
    Extruded
        ``closed`` False (and no polygons) where there is no roof over the footprint; check it
        before using the polygons.
    """
    import shapely

    chosen = [i for i, p in enumerate(polygons) if p.label == "roof" and p.normal[2] > 0]
    roofs = [polygons[i] for i in chosen]
    origin = np.round(np.asarray(shapely.get_coordinates(footprint)).mean(axis=0) / config.grid) * config.grid
    plan = shapely.set_precision(shapely.transform(shapely.make_valid(footprint), lambda xy: xy - origin), config.grid)
    if not roofs or plan.is_empty:
        return Extruded()
    shift = np.r_[origin, 0.0]
    planes = np.array([[*p.normal, p.offset + float(p.normal @ shift)] for p in roofs])
    local = None if points is None else np.asarray(points, dtype=float) - shift
    parts, cut = _roof_parts([p.translated(-shift) for p in roofs], plan, config.grid, planes, local)
    if not parts:
        return Extruded(cut=cut)
    shares, filled = _fill_slits(parts, plan, planes, config.grid)
    parts, planes = _joined(parts, shares, planes, local, config.grid)
    cells = _cells(parts, plan, config.grid)
    if not cells:
        return Extruded(cut=cut, filled=filled)
    faces, on_roof = _solid_faces(cells, planes, float(ground_z), config.grid)
    vertices, triangles, face = polygons_to_mesh(faces)
    status, volume = manifold_check(vertices, triangles)
    if status == "NoError" and not _two_faces_an_edge(triangles):
        # Two higher cells that touch at a corner share a wall edge four ways: a valid
        # manifold3d solid, but not a 2-manifold shell as CityJSON asks.
        status = "NonManifoldEdge"
    if status != "NoError":
        return Extruded([f.translated(shift) for f in faces], vertices + shift, triangles, status, 0.0, filled, cut)
    # One polygon a plane: the arrangement's cells of one roof and a wall's pieces along one
    # footprint edge are merged, their rings keeping every vertex a neighbour needs.
    regions = planar_regions(vertices, triangles, angle_tol_deg=_MERGE_ANGLE, distance_tol=max(_SAME_HEIGHT, config.grid))
    merged = [p.translated(shift) for p in region_polygons(vertices, triangles, regions, float(ground_z), drop_collinear=False)]
    if any(_collapses(p.outer, config.grid) for p in merged):
        # A face under a grid step across would be dropped when written: the shell would open.
        return Extruded(merged, vertices + shift, triangles, "CollapsesAtGrid", 0.0, filled, cut)
    first = np.unique(regions, return_index=True)[1]
    sources = np.array([chosen[on_roof[f]] if 0 <= on_roof[f] < len(chosen) else -1 for f in face[first]], dtype=np.int64)
    return Extruded(merged, vertices + shift, triangles, status, volume, filled, cut, sources)


def _collapses(ring: np.ndarray, grid: float) -> bool:
    """Whether a ring keeps fewer than three distinct vertices on the grid."""
    q = np.round(ring / grid).astype(np.int64)
    return int(np.any(q != np.roll(q, 1, axis=0), axis=1).sum()) < 3


def _two_faces_an_edge(triangles: np.ndarray) -> bool:
    """Whether every edge of the mesh bounds exactly two triangles."""
    edges = np.sort(np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]]), axis=1)
    return bool(np.all(np.unique(edges, axis=0, return_counts=True)[1] == 2))


def result_on_footprint(result, footprint, config: ExtrudeConfig = ExtrudeConfig(), points=None, gate=None):
    """A closed `ReconstructionResult` with its roof on its footprint (`extrude_on_footprint`,
    from the model's lowest point), and the `Extruded`; the result unchanged where that is not
    closed (or GEOS refuses an overlay), or fills more than ``config.max_filled`` of the
    footprint; ``points`` ((N, 3), the result's frame: the scanned points) as there. The
    reports stay the model's, they judge the roof planes; the fit and the measures of the plan,
    which is now the footprint, are taken again (`replanned`) with ``gate`` (default
    `QualityGate()`): the flags and attributes describe the model returned."""
    from dataclasses import replace

    import shapely

    from ..geometry.polygons import to_open3d_mesh

    ground = min(float(p.outer[:, 2].min()) for p in result.polygons)
    try:
        extruded = extrude_on_footprint(result.polygons, footprint, ground, config, points)
    except shapely.errors.GEOSException as exc:  # GEOS refusing a degenerate overlay: keep the model
        return result, Extruded(status=f"GEOSException: {exc}")
    too_far = config.max_filled is not None and extruded.filled > config.max_filled * shapely.area(footprint)
    if not extruded.closed or too_far:
        return result, extruded
    per_face = {name: _on_sources(np.asarray(getattr(result, name), dtype=float), extruded.sources, len(result.polygons))
                for name in ("predicted_share", "inferred_share")}
    return replace(result, polygons=extruded.polygons, mesh=to_open3d_mesh(extruded.vertices, extruded.triangles),
                   volume=float(extruded.volume), **per_face, **replanned(result, extruded.polygons, points, gate,
                                                                            (extruded.vertices, extruded.triangles))), extruded


def replanned(result, polygons: list, points=None, gate=None, mesh=None) -> dict:
    """A result's measures for new ``polygons`` (same frame): ``outline_fill``, ``unobserved``
    (NaN without ``points``, (N, 3)) and ``flags`` with ``"outline_unfilled"`` and
    ``"plan_unobserved"`` judged again by ``gate`` (`quality.QualityGate.plan_flags`); with
    ``points`` and ``mesh`` ((V, 3) vertices, (T, 3) triangles of the polygons), the ``fit`` too,
    and its flags (`quality.QualityGate.fit_flags`). The others are kept.
    A model put on its footprint covers the outline its points drew, or the part of it over
    the footprint: the flag that said it left some out no longer holds. Its walls are the
    footprint's, not the model's: the points along them (an overhang, a facade) are explained
    or missed anew, and the flags and attributes describe the model returned. On the shared
    Amsterdam tiles (BAG footprints), two whole buildings flagged ``"misses_points"`` by their
    model on its own outline are not by their model on the footprint (`benchmarks/
    party_walls.py`: 15 -> 14 of the 19 solids flagged, with this change alone)."""
    from .quality import QualityGate, footprint_faces, model_fit, open_plan, outline_fill, plan_footprint, unobserved_share

    gate = QualityGate() if gate is None else gate
    fill = outline_fill(plan_footprint([p.outer[:, :2] for p in footprint_faces(polygons)]), result.walls.outline_area)
    measured = points is not None and len(points) > 0
    unobserved = unobserved_share(open_plan(polygons), points, result.fit.tolerance) if measured else float("nan")
    refit = measured and mesh is not None
    fit = model_fit(points, *mesh, result.fit.tolerance) if refit else result.fit
    again = gate.PLAN_FLAGS + (gate.FIT_FLAGS if refit else ())
    flags = [f for f in result.flags if f not in again] + gate.plan_flags(fill, unobserved, result.wall_share)
    flags += gate.fit_flags(fit, result.wall_share) if refit else []
    return {"outline_fill": fill, "unobserved": unobserved, "flags": flags, "fit": fit}


def _on_sources(values: np.ndarray, sources: np.ndarray, n_polygons: int) -> np.ndarray:
    """A per-polygon array of the model carried onto the extruded polygons (0 on a new wall or
    the ground); an array that was not per polygon (empty) stays as it is."""
    if len(values) != n_polygons:
        return values
    return np.where(sources >= 0, values[np.maximum(sources, 0)], 0.0)


def _roof_parts(roofs: list, plan, grid: float, planes: np.ndarray | None = None, points: np.ndarray | None = None):
    """Roof face index -> its plan clipped to ``plan``, the higher faces first so that the
    parts do not overlap, unless the building's ``points`` ((N, 3), local frame) over the
    overlap lie nearer the lower face's plane (`_supported`); and the roofs' plan area beyond
    ``plan`` (m^2)."""
    import shapely

    shadows = [shapely.make_valid(shapely.Polygon(p.outer[:, :2], [h[:, :2] for h in p.holes])) for p in roofs]
    # A model's corner a few millimetres from the footprint's is that corner: clipped as it is,
    # it leaves a wall a few millimetres wide beside it.
    shadows = [_areal(shapely.make_valid(shapely.snap(s, plan, _SNAP))) for s in shadows]
    order = np.argsort([-p.outer[:, 2].mean() for p in roofs], kind="stable")
    parts = {}
    for k in order:
        part = _areal(shapely.set_precision(shadows[k].intersection(plan), grid))
        for j in list(parts) if points is not None else []:
            # A model that is not 2.5D (a part over its own lower roof): the points seen from
            # above say which roof is there.
            overlap = parts[j].intersection(part)
            if overlap.area > _FILL_POINTS * grid and _supported(overlap, planes[k], planes[j], points):
                parts[j] = _areal(shapely.set_precision(parts[j].difference(overlap), grid))
        taken = shapely.union_all(list(parts.values())) if parts else shapely.Polygon()
        part = _areal(shapely.set_precision(part.difference(taken), grid))
        if part.area > grid * grid and 2 * part.area / part.length >= _MIN_WIDTH:
            parts[int(k)] = part
    parts = {k: p for k, p in parts.items() if p.area > grid * grid}
    cut = shapely.union_all(shadows).difference(plan).area
    return parts, float(cut)


def _supported(region, lower: np.ndarray, upper: np.ndarray, points: np.ndarray) -> bool:
    """Whether more of the ``points`` over ``region`` lie within `_FILL_OFF` of the ``lower``
    plane than of the ``upper`` one (at least `_FILL_POINTS` of them)."""
    over = _points_over(region, points)
    near = [int(np.sum(np.abs(over[:, 2] - _height(plane, over[:, :2])) < _FILL_OFF)) for plane in (lower, upper)]
    return near[0] >= _FILL_POINTS and near[0] > near[1]


def _points_over(region, points: np.ndarray) -> np.ndarray:
    """The ``points`` ((N, 3)) whose plan position lies in ``region`` (a shapely polygon)."""
    import shapely

    x0, y0, x1, y1 = region.bounds
    box = points[(points[:, 0] >= x0) & (points[:, 0] <= x1) & (points[:, 1] >= y0) & (points[:, 1] <= y1)]
    return box[shapely.contains_xy(region, box[:, 0], box[:, 1])]


def _areal(geometry):
    """The polygonal part of a shapely geometry (a clip may leave lines and points behind)."""
    import shapely

    pieces = [g for g in shapely.get_parts(geometry) if g.geom_type in ("Polygon", "MultiPolygon")]
    return shapely.union_all(pieces) if pieces else shapely.Polygon()


def _fill_slits(parts: dict, plan, planes: np.ndarray, grid: float, spacing: float = _SLIT_SPACING) -> tuple[dict, float]:
    """Part -> its share of the pieces of ``plan`` the parts leave uncovered, each
    place to the part nearest it (Voronoi cells of points ``spacing`` metres apart along the
    parts' boundaries), then split where two neighbours meet at a ridge or valley along its
    line (`_split_at_ridges`); and the area shared out (m^2)."""
    import shapely

    keys = list(parts)
    left = _areal(shapely.set_precision(plan.difference(shapely.union_all(list(parts.values()))), grid))
    if left.area <= grid * grid:
        return {}, 0.0
    samples, owner = [], []
    for k in keys:
        boundary = shapely.boundary(parts[k])
        n = max(int(np.ceil(boundary.length / spacing)), 4)
        points = shapely.get_coordinates(shapely.line_interpolate_point(boundary, np.linspace(0, 1, n, endpoint=False), normalized=True))
        samples.append(points)
        owner.append(np.full(len(points), k))
    samples, owner = np.concatenate(samples), np.concatenate(owner)
    samples, first = np.unique(np.round(samples, 6), axis=0, return_index=True)
    owner = owner[first]
    # Only the boundary beside a slit decides who gets it (all of it for a slit touching none).
    beside = shapely.dwithin(left, shapely.points(samples), 10 * grid)
    if beside.sum() >= 3:
        samples, owner = samples[beside], owner[beside]
    cells = shapely.get_parts(shapely.voronoi_polygons(shapely.multipoints(samples), extend_to=plan.buffer(10 * spacing),
                                                       ordered=True))
    shares = {k: _areal(shapely.set_precision(left.intersection(_union_of_cells(cells[owner == k])), grid))
              for k in keys if np.any(owner == k)}
    return _split_at_ridges(shares, parts, planes, grid), float(left.area)


def _joined(parts: dict, shares: dict, planes: np.ndarray, points: np.ndarray | None, grid: float):
    """The parts with their shares of the slits joined, and the planes; where the building's
    ``points`` ((N, 3), the local frame) over a share lie off its part's plane by more than
    `_FILL_OFF` (median, `_FILL_POINTS` of them at least), the share is a flat part of its own
    at their 70th-percentile height (3DBAG's roof height), a new plane appended."""
    import shapely

    out, planes = dict(parts), [*planes]
    for k, extra in shares.items():
        if extra.area <= grid * grid:
            continue
        if points is not None:
            over = _points_over(extra, points)
            if len(over) >= _FILL_POINTS and np.median(np.abs(over[:, 2] - _height(planes[k], over[:, :2]))) > _FILL_OFF:
                out[len(planes)] = extra
                planes.append(np.array([0.0, 0.0, 1.0, -float(np.percentile(over[:, 2], 70))]))
                continue
        out[k] = _areal(shapely.set_precision(out[k].union(extra), grid))
    return out, np.array(planes)


def _union_of_cells(cells: np.ndarray):
    """The union of Voronoi cells (a coverage: GEOS's coverage union, many times quicker than an
    overlay union; the overlay where GEOS refuses the coverage)."""
    import shapely

    cells = cells[shapely.get_type_id(cells) == 3]
    try:
        return shapely.coverage_union_all(cells)
    except shapely.errors.GEOSException:
        return shapely.union_all(cells)


def _split_at_ridges(shares: dict, parts: dict, planes: np.ndarray, grid: float) -> dict:
    """Each pair of neighbouring parts whose planes meet along their shared boundary (within
    `_RIDGE_TOLERANCE`) gets the slit beside them split along that meeting line, each side to
    the part on it: the ridge (or valley) carried on to the footprint's edge, where a nearest-
    part split would leave a step in the gable wall."""
    import shapely

    keys = list(shares)
    for i, a in enumerate(keys):
        for b in keys[i + 1:]:
            line = shapely.boundary(parts[a]).intersection(parts[b].buffer(2 * grid))
            if line.length <= 10 * grid:
                continue
            samples = shapely.get_coordinates(shapely.line_interpolate_point(line, np.linspace(0, 1, 9), normalized=True))
            if np.abs(_height(planes[a], samples) - _height(planes[b], samples)).max() > _RIDGE_TOLERANCE:
                continue
            both = shares[a].union(shares[b])
            side = _half_plane(planes[a] / planes[a, 2] - planes[b] / planes[b, 2], parts[a].representative_point(),
                               both.bounds)
            shares[a], shares[b] = _areal(both.intersection(side)), _areal(both.difference(side))
    return shares


def _half_plane(difference: np.ndarray, inside, bounds):
    """The box ``bounds`` grown by a metre, cut to the side of the plan line
    ``difference[0] x + difference[1] y + difference[3] = 0`` where ``inside`` lies."""
    import shapely

    x0, y0, x1, y1 = np.asarray(bounds) + [-1, -1, 1, 1]
    box = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    value = lambda xy: difference[0] * xy[:, 0] + difference[1] * xy[:, 1] + difference[3]  # noqa: E731
    sign = np.sign(value(np.array([[inside.x, inside.y]]))[0]) or 1.0
    # Clip the box (convex) to value * sign >= 0, edge by edge.
    out = []
    for p, q in zip(box, np.roll(box, -1, axis=0)):
        vp, vq = value(p[None])[0] * sign, value(q[None])[0] * sign
        if vp >= 0:
            out.append(p)
        if vp * vq < 0:
            out.append(p + (q - p) * vp / (vp - vq))
    return shapely.Polygon(out) if len(out) >= 3 else shapely.Polygon()


def _cells(parts: dict, plan, grid: float) -> list[tuple[int, np.ndarray, list]]:
    """The noded arrangement of the parts: (roof index, exterior ring (K, 2) counter-clockwise,
    hole rings clockwise) a cell, the cells of one roof merged."""
    import shapely
    from shapely.geometry.polygon import orient

    # Noded by snap-rounding to the grid (OverlayNG with a grid size): every vertex of the
    # arrangement on the grid, none a noding's stray a micrometre from another.
    lines = shapely.union_all([shapely.boundary(p) for p in parts.values()] + [shapely.boundary(plan)], grid_size=grid)
    faces = list(shapely.get_parts(shapely.polygonize(list(shapely.get_parts(lines)))))
    keys = list(parts)
    label = np.array([keys[int(np.argmax([face.intersection(parts[k]).area for k in keys]))] for face in faces])
    inside = np.array([face.intersection(plan).area > 0.5 * face.area for face in faces])
    # A sliver of the noding joins the neighbour it shares the most edge with: on its own it
    # would collapse when written.
    width = np.array([2 * f.area / max(f.length, 1e-12) for f in faces])
    for i in np.flatnonzero(inside & (width < _MIN_WIDTH)):
        shared = np.array([faces[i].boundary.intersection(f.boundary).length if j != i and inside[j] and width[j] >= _MIN_WIDTH
                           else 0.0 for j, f in enumerate(faces)])
        if shared.max() > 0:
            label[i] = label[int(np.argmax(shared))]
    owner = {}
    for face, k, keep in zip(faces, label, inside):
        if keep:
            owner.setdefault(int(k), []).append(face)
    cells = []
    for k, group in owner.items():
        for polygon in shapely.get_parts(shapely.union_all(group)):
            if polygon.geom_type != "Polygon" or polygon.is_empty:
                continue
            polygon = orient(polygon)
            outer = np.asarray(polygon.exterior.coords)[:-1]
            holes = [np.asarray(r.coords)[:-1] for r in polygon.interiors]
            cells.append((k, outer, holes))
    return cells


def _solid_faces(cells: list, planes: np.ndarray, ground: float, grid: float) -> list:
    """The roof cells lifted to their planes, the walls between them and round them, and the
    ground: a closed solid's polygons (local frame), and each one's roof (-1: not a roof)."""
    cells = _with_nodes(_without_lone_bends(cells, grid), grid)
    cells = _with_nodes(cells, grid, extra=_crossings(_Table(cells, planes, ground, grid)))
    table = _Table(cells, planes, ground, grid)
    faces = [Polygon(np.column_stack([table.xy[s], table.z[s]]), [np.column_stack([table.xy[h], table.z[h]]) for h in holes],
                     planes[k, :3] / np.linalg.norm(planes[k, :3]), "roof")
             for k, s, holes in table.cells]
    on_roof = [k for k, _, _ in table.cells]
    walls, floor = _walls(table, grid), _ground(table)
    return faces + walls + floor, on_roof + [-1] * (len(walls) + len(floor))


def _height(plane: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """(K,) heights of plane(s) (a, b, c, d) over plan points (K, 2); one plane, or one a point."""
    plane = np.broadcast_to(plane, (len(xy), 4))
    return -(plane[:, 0] * xy[:, 0] + plane[:, 1] * xy[:, 1] + plane[:, 3]) / plane[:, 2]


def _without_lone_bends(cells: list, grid: float) -> list:
    """The rings without the vertices where the arrangement does not branch (two neighbours in
    all its rings) and that bend its edge by under a grid step: a snapped vertex of a roof's
    shadow on a straight footprint edge, a model's vertex mid-ridge. Kept, the triangulation
    joins it to the edge's ends in a roof triangle of no area, a polygon of its own."""
    rings = [r for _, outer, holes in cells for r in [outer, *holes]]
    key = [_keys(r, grid) @ np.array([1, 1 << 32]) for r in rings]
    pairs = np.concatenate([np.column_stack([np.r_[k, k], np.r_[np.roll(k, 1), np.roll(k, -1)]]) for k in key])
    pairs = np.unique(pairs, axis=0)
    vertex, degree = np.unique(pairs[:, 0], return_counts=True)
    straight = set(vertex[degree == 2].tolist())

    def thinned(ring, k):
        before, after = np.roll(ring, 1, axis=0), np.roll(ring, -1, axis=0)
        chord = after - before
        offset = np.abs(chord[:, 0] * (ring - before)[:, 1] - chord[:, 1] * (ring - before)[:, 0])
        bend = offset / np.maximum(np.linalg.norm(chord, axis=1), 1e-12) < grid
        keep = ~(bend & np.array([v in straight for v in k.tolist()]))
        return ring[keep] if keep.sum() >= 3 else ring

    out, i = [], 0
    for k, outer, holes in cells:
        out.append((k, thinned(outer, key[i]), [thinned(h, key[i + 1 + j]) for j, h in enumerate(holes)]))
        i += 1 + len(holes)
    return out


def _with_nodes(cells: list, grid: float, extra: np.ndarray | None = None) -> list:
    """Every ring with the arrangement's vertices (and ``extra`` points) that lie inside its
    edges inserted there, so that no edge of one cell meets another's vertex mid-way."""
    nodes = np.concatenate([r for _, outer, holes in cells for r in [outer, *holes]])
    if extra is not None and len(extra):
        nodes = np.concatenate([nodes, extra])
    nodes = np.unique(nodes, axis=0)
    return [(k, _insert(outer, nodes, grid), [_insert(h, nodes, grid) for h in holes]) for k, outer, holes in cells]


def _insert(ring: np.ndarray, nodes: np.ndarray, grid: float) -> np.ndarray:
    """``ring`` (K, 2) with the ``nodes`` (M, 2) that lie on an edge (within `_ON_EDGE`), more
    than ``grid / 2`` inside it, added."""
    start, end = ring, np.roll(ring, -1, axis=0)
    direction = end - start
    length = np.maximum(np.linalg.norm(direction, axis=1), 1e-12)
    t = ((nodes[None, :, :] - start[:, None, :]) * direction[:, None, :]).sum(axis=2) / length[:, None] ** 2
    foot = start[:, None, :] + t[..., None] * direction[:, None, :]
    near = np.linalg.norm(nodes[None, :, :] - foot, axis=2) <= _ON_EDGE
    hit = near & (t * length[:, None] > grid / 2) & ((1 - t) * length[:, None] > grid / 2)
    if not hit.any():
        return ring
    edge, node = np.nonzero(hit)
    # Each edge's start (at t = -1) and the nodes inserted on it, in order along it.
    order = np.lexsort((np.r_[np.full(len(ring), -1.0), t[edge, node]], np.r_[np.arange(len(ring)), edge]))
    return np.concatenate([ring, nodes[node]])[order]


def _keys(points: np.ndarray, grid: float) -> np.ndarray:
    """(K, 2) int64: a plan point's key, equal for points within a tenth of the grid."""
    return np.round(points / (grid / 10)).astype(np.int64)


class _Table:
    """The arrangement's directed edges, a cell on each one's left, with every vertex's height.

    Attributes
    ----------
    xy : (E, 2) float64
        Each directed edge's start; ``after`` (E,) the index of its end (the ring's next).
    roof : (E,) int64
        The roof plane of the cell on its left.
    exact : (E,) float64
        That roof's height at the start.
    z : (E,) float64
        The same, merged with the other heights at that vertex within `_SAME_HEIGHT` (the ground wins),
        so that the roofs, walls and ground meeting there share the vertex.
    twin : (E,) int64
        The reverse edge (the right-hand cell's), -1 on the footprint's boundary.
    levels : dict
        Vertex key -> the sorted distinct heights there (the ground among them).
    ground : float
    cells : list of (roof, (K,) edge indices of the exterior, list of the holes' indices)
    """

    def __init__(self, cells: list, planes: np.ndarray, ground: float, grid: float):
        self.ground = ground
        rings = [(k, r) for k, outer, holes in cells for r in [outer, *holes]]
        sizes = np.array([len(r) for _, r in rings])
        first = np.r_[0, np.cumsum(sizes)[:-1]]
        self.xy = np.concatenate([r for _, r in rings])
        self.roof = np.repeat([k for k, _ in rings], sizes)
        position = np.arange(len(self.xy)) - np.repeat(first, sizes)
        self.after = np.repeat(first, sizes) + (position + 1) % np.repeat(sizes, sizes)
        self.exact = _height(planes[self.roof], self.xy)
        keys = _keys(self.xy, grid)
        edges = [tuple(e) for e in np.column_stack([keys, keys[self.after]]).tolist()]
        index = {edge: i for i, edge in enumerate(edges)}
        self.twin = np.array([index.get((c, d, a, b), -1) for a, b, c, d in edges])
        self.z, self.levels = _merged_heights(keys, self.exact, ground, max(grid, _SAME_HEIGHT))
        self.cells, cursor = [], 0
        for k, outer, holes in cells:
            spans = []
            for r in [outer, *holes]:
                spans.append(np.arange(cursor, cursor + len(r)))
                cursor += len(r)
            self.cells.append((k, spans[0], spans[1:]))


def _merged_heights(keys: np.ndarray, z: np.ndarray, ground: float, grid: float):
    """Each height merged with the others at its vertex lying within ``grid`` metres of it (sorted
    chains; a chain with the ground takes the ground, any other its lowest), and vertex key ->
    the sorted distinct merged heights there."""
    vertex, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    n = len(vertex)
    allv = np.r_[inverse, np.arange(n)]
    allz = np.r_[z, np.full(n, ground)]
    is_ground = np.r_[np.zeros(len(z), bool), np.ones(n, bool)]
    order = np.lexsort((allz, allv))
    v, zz = allv[order], allz[order]
    new = np.r_[True, (np.diff(v) != 0) | (np.diff(zz) > grid)]
    chain = np.cumsum(new) - 1
    level = zz[new]
    grounded = np.zeros(len(level), bool)
    np.logical_or.at(grounded, chain, is_ground[order])
    level[grounded] = ground
    merged = np.empty(len(allz))
    merged[order] = level[chain]
    levels = {}
    for c in np.flatnonzero(new):
        levels.setdefault(tuple(vertex[v[c]].tolist()), []).append(level[chain[c]])
    return merged[: len(z)], {key: np.sort(np.array(val)) for key, val in levels.items()}


def _crossings(table: _Table) -> np.ndarray:
    """(M, 2): where two roofs that share an edge cross each other's height inside it."""
    i = np.flatnonzero((table.twin >= 0) & (np.arange(len(table.twin)) < table.twin))
    j = table.twin[i]
    # Edge i runs u -> w on the left roof; its twin j runs w -> u on the right one.
    du = table.exact[i] - table.exact[table.after[j]]
    dw = table.exact[table.after[i]] - table.exact[j]
    # Heights within _SAME_HEIGHT at an end are one there (`_merged_heights`): no crossing.
    crossing = (du * dw < 0) & (np.abs(du) > _SAME_HEIGHT) & (np.abs(dw) > _SAME_HEIGHT)
    u, w = table.xy[i][crossing], table.xy[table.after[i]][crossing]
    t = du[crossing] / (du[crossing] - dw[crossing])
    return u + t[:, None] * (w - u)


def _walls(table: _Table, grid: float) -> list:
    """A wall on each arrangement edge whose sides differ in height (the outside is the ground)."""
    keys = _keys(table.xy, grid)
    walls = []
    for i in np.flatnonzero((table.twin < 0) | (np.arange(len(table.twin)) < table.twin)):
        j, end = table.twin[i], table.after[i]
        left = np.array([table.z[i], table.z[end]])
        right = np.array([table.z[table.after[j]], table.z[j]]) if j >= 0 else np.full(2, table.ground)
        wall = _wall(table.xy[i], table.xy[end], left, right, table.levels[tuple(keys[i])], table.levels[tuple(keys[end])])
        if wall is not None:
            walls.append(wall)
    return walls


def _wall(u: np.ndarray, w: np.ndarray, left: np.ndarray, right: np.ndarray, at_u: np.ndarray, at_w: np.ndarray):
    """The vertical polygon between heights ``left`` and ``right`` ((2,) at u and at w) over the
    edge u -> w, through every height its ends carry; None where the two sides meet."""
    lo, hi = np.minimum(left, right), np.maximum(left, right)
    up = at_u[(at_u >= lo[0]) & (at_u <= hi[0])]
    down = at_w[(at_w >= lo[1]) & (at_w <= hi[1])][::-1]
    if len(up) + len(down) < 3:
        return None
    ring = np.concatenate([np.column_stack([np.repeat(u[None], len(up), 0), up]),
                           np.column_stack([np.repeat(w[None], len(down), 0), down])])
    direction = (w - u) / max(np.linalg.norm(w - u), 1e-12)
    # The wall faces the lower side: the solid stands under the higher roof.
    normal = np.array([direction[1], -direction[0], 0.0])
    if (left - right).sum() < 0:
        normal = -normal
    newell = np.cross(ring - ring.mean(axis=0), np.roll(ring, -1, axis=0) - ring.mean(axis=0)).sum(axis=0)
    if newell @ normal < 0:
        ring = ring[::-1]
    return Polygon(ring, [], normal, "wall")


def _ground(table: _Table) -> list:
    """The footprint at the ground, facing down: a polygon a cell, with its ring's vertices (a
    wall's foot meets the ground there); `planar_regions` merges them."""
    down = np.array([0.0, 0.0, -1.0])
    lift = lambda ring: np.column_stack([table.xy[ring[::-1]], np.full(len(ring), table.ground)])  # noqa: E731
    return [Polygon(lift(outer), [lift(h) for h in holes], down, "ground") for _, outer, holes in table.cells]
