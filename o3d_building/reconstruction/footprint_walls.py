"""A closed model's walls put on its footprint's edges, as 3DBAG's are: neighbours whose
footprints share an edge then share that wall, with no gap and no overlap.

The model stands on the footprint as its outline, but its walls need not lie on the footprint's
edges: the outline is regularised (snapped, chamfers dropped), a wall may sit on a scanned
facade plane near an edge, and roof points over the footprint's buffer may carry a roof cell
beyond it. Row houses then overlap or leave slits between them (`benchmarks/party_walls.py`).

`walls_on_footprint` mends the plan after the fact, by booleans on manifold3d solids (which
stay closed and manifold):

1. each wall that faces a part of the footprint the model left uncovered is swept out along its
   normal over that part: the wall's profile (a gable's triangle, an eave's line) is carried
   out to the footprint's edge, as the roof planes that meet it would be;
2. what the sweeps miss (a corner beyond two walls) is filled by a block whose top at each
   corner is the model's top at the nearest point of its plan;
3. all of it is cut by the footprint's prism: nothing stands beyond the footprint.

The faces are then regrouped into planar polygons and labelled (`geometry.polygons`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.frame import Recentred
from ..geometry.polygons import planar_regions, region_polygons

__all__ = ["FootprintWalls", "walls_on_footprint"]

# Slits and slivers below this area (m^2) are left as they are: below the vertex quantum of a
# CityJSON file (1 mm) they are rounding, not a gap.
_MIN_GAP_AREA = 1e-4
# Metres: the booleans overlap their solids by a millimetre (solids that only touched on a face
# could stay shells of their own) and then fold away features finer than this.
_SIMPLIFY = 1e-3


@dataclass
class FootprintWalls:
    """A model with its walls on its footprint's edges (`walls_on_footprint`).

    Attributes
    ----------
    vertices : (V, 3) float64
    triangles : (T, 3) int64
        Closed, manifold, outward, in the model's frame.
    polygons : list[Polygon]
        Its planar faces, labelled roof / wall / ground.
    volume : float
        m^3.
    filled : float
        Plan area (m^2) of the footprint the model had left uncovered, now filled.
    cut : float
        Plan area (m^2) of the model that stood beyond the footprint, now cut off.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    polygons: list
    volume: float
    filled: float
    cut: float


def _plan(vertices: np.ndarray, triangles: np.ndarray):
    """The model's plan (shapely): the union of its triangles' projections."""
    import shapely

    corners = vertices[triangles][:, :, :2]
    area = 0.5 * np.abs(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]))
    rings = np.concatenate([corners, corners[:, :1]], axis=1)[area > 1e-9]
    return shapely.union_all(shapely.polygons(rings)).buffer(0)


def _prism(polygon, bottom: float, top: float) -> tuple[np.ndarray, np.ndarray]:
    """A closed, outward mesh over a plan polygon (shapely, holes allowed) from ``bottom`` to
    ``top`` (metres)."""
    import shapely

    # On a micrometre grid: a boolean's near-duplicate corners would make degenerate triangles.
    polygon = shapely.set_precision(polygon, 1e-6)
    pieces = shapely.get_parts(shapely.constrained_delaunay_triangles(polygon))
    corners = np.stack([shapely.get_coordinates(p)[:3] for p in pieces]) if len(pieces) else np.zeros((0, 3, 2))
    # Counter-clockwise in plan, so that the top faces up.
    turn = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    corners[turn < 0] = corners[turn < 0][:, ::-1]
    corners = corners[np.abs(turn) > 1e-12]
    xy, index = np.unique(np.round(corners.reshape(-1, 2), 6), axis=0, return_inverse=True)
    faces = index.reshape(-1, 3)
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])]
    n = len(xy)
    vertices = np.vstack([np.column_stack([xy, np.full(n, bottom)]), np.column_stack([xy, np.full(n, top)])])
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = np.sort(edges, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    rim = edges[counts[inverse.reshape(-1)] == 1]  # each once, interior on its left
    a, b = rim[:, 0], rim[:, 1]
    sides = np.concatenate([np.column_stack([a, b, b + n]), np.column_stack([a, b + n, a + n])])
    triangles = np.concatenate([faces[:, ::-1], faces + n, sides])
    return vertices, triangles.astype(np.int64)


def _manifold(vertices: np.ndarray, triangles: np.ndarray):
    import manifold3d

    return manifold3d.Manifold(manifold3d.Mesh64(vert_properties=np.ascontiguousarray(vertices, dtype=np.float64),
                                                 tri_verts=np.ascontiguousarray(triangles, dtype=np.uint64)))


def _widened(polygon, reach: float):
    """A wall's outer ring ((K, 3)) carried ``reach`` metres past each of its two ends at the
    height of that end, as a shapely polygon in its own frame (along the wall, up), and that
    frame's origin and along axis; the ring runs counter-clockwise about the wall's normal."""
    import shapely
    from shapely.geometry.polygon import orient

    normal = polygon.normal[:2] / max(np.linalg.norm(polygon.normal[:2]), 1e-12)
    along = np.array([-normal[1], normal[0], 0.0])  # along x up = the normal
    origin = np.array([*polygon.outer[0, :2], polygon.outer[:, 2].min()])  # its foot: the bottom stays exact
    uv = np.column_stack([(polygon.outer - origin) @ along, polygon.outer[:, 2] - origin[2]])
    low, u0, u1 = uv[:, 1].min(), uv[:, 0].min(), uv[:, 0].max()
    h0 = uv[np.abs(uv[:, 0] - u0) < 1e-6, 1].max()
    h1 = uv[np.abs(uv[:, 0] - u1) < 1e-6, 1].max()
    shape = shapely.union_all([shapely.Polygon(uv), shapely.box(u0 - reach, low, u0 + 1e-3, h0),
                               shapely.box(u1 - 1e-3, low, u1 + reach, h1)])
    if shape.geom_type != "Polygon":
        shape = max(shapely.get_parts(shape), key=lambda part: part.area)
    return orient(shapely.set_precision(shape, 1e-6), 1.0), origin, along


def _sweep(polygon, distance: float) -> tuple[np.ndarray, np.ndarray]:
    """The closed mesh a wall sweeps, widened past its ends (`_widened`) and moved ``distance``
    metres along its normal."""
    from ..geometry.polygons import triangulate_polygon

    shape, origin, along = _widened(polygon, distance)
    lift = lambda ring: origin + np.outer(ring[:-1, 0], along) + np.outer(ring[:-1, 1], [0.0, 0.0, 1.0])  # noqa: E731
    rings = [lift(np.asarray(shape.exterior.coords))] + [lift(np.asarray(h.coords)) for h in shape.interiors]
    corners, faces = triangulate_polygon(rings[0], rings[1:], polygon.normal)
    n = len(corners)
    # From a millimetre inside the wall: a sweep that only met the model on the wall's face could
    # stay a shell of its own in the union.
    corners = corners - 1e-3 * polygon.normal
    vertices = np.vstack([corners, corners + (distance + 1e-3) * polygon.normal])
    starts = np.cumsum([0] + [len(r) for r in rings])
    a = np.concatenate([np.arange(s, e) for s, e in zip(starts[:-1], starts[1:])])
    b = np.concatenate([np.roll(np.arange(s, e), -1) for s, e in zip(starts[:-1], starts[1:])])
    sides = np.concatenate([np.column_stack([a, b, b + n]), np.column_stack([a, b + n, a + n])])
    return vertices, np.concatenate([faces[:, ::-1], faces + n, sides]).astype(np.int64)


def _facing(polygons: list, gap, reach: float) -> list:
    """The walls whose plan strip ``reach`` metres out along their normal reaches into ``gap``."""
    import shapely

    out = []
    for polygon in polygons:
        if polygon.label != "wall":
            continue
        normal = polygon.normal[:2] / max(np.linalg.norm(polygon.normal[:2]), 1e-12)
        along = np.array([-normal[1], normal[0]])
        t = polygon.outer[:, :2] @ along
        base = polygon.outer[np.argmin(t), :2] - (polygon.outer[np.argmin(t), :2] @ along - t.min()) * along
        s0, s1 = base, base + (t.max() - t.min()) * along
        strip = shapely.Polygon([s0, s1, s1 + reach * normal, s0 + reach * normal])
        if strip.intersection(gap).area > _MIN_GAP_AREA:
            out.append(polygon)
    return out


def _filled(solid, polygons: list, plan, gap, bottom: float, top: float):
    """``solid`` with ``gap`` (plan: the footprint's part it leaves uncovered) filled by its
    facing walls swept over it (`_sweep`), each cut to the gap's prism."""
    import manifold3d
    import shapely

    reach = float(shapely.distance(shapely.points(shapely.get_coordinates(gap)), plan).max()) + 0.01
    sweeps = [_manifold(*_sweep(p, reach)) for p in _facing(polygons, gap, reach)]
    if not sweeps:
        return solid
    over_gap = _manifold(*_prism(gap.buffer(1e-3, join_style="mitre"), bottom - 1.0, top + 1.0))
    return solid + (manifold3d.Manifold.batch_boolean(sweeps, manifold3d.OpType.Add) ^ over_gap)


def walls_on_footprint(polygons: list, footprint) -> FootprintWalls:
    """The model cut to its footprint, and the slits it left along the footprint's edges filled.

    Parameters
    ----------
    polygons : list[Polygon]
        A closed model's planar faces (metres, any frame; recentred here), labelled.
    footprint : shapely Polygon or MultiPolygon
        Its footprint in the same frame's plan (holes allowed).

    Returns
    -------
    FootprintWalls

    Raises
    ------
    ValueError
        The cut and filled model is empty or not a valid closed manifold (the caller keeps the
        model it had).
    """
    import shapely.affinity

    from ..geometry.polygons import polygons_to_mesh

    frame = Recentred.around(np.concatenate([p.outer for p in polygons]))
    polygons = [p.translated(-frame.offset) for p in polygons]
    local, triangles, _ = polygons_to_mesh(polygons)
    footprint = shapely.affinity.translate(footprint, -frame.offset[0], -frame.offset[1]).buffer(0)
    plan = _plan(local, triangles)
    bottom, top = float(local[:, 2].min()), float(local[:, 2].max())
    solid = _manifold(local, triangles)
    gap = footprint.difference(plan)
    gap = shapely.unary_union([g for g in shapely.get_parts(gap) if g.area > _MIN_GAP_AREA]) if not gap.is_empty else gap
    if not gap.is_empty:
        solid = _filled(solid, polygons, plan, gap, bottom, top)
    walls = _manifold(*_prism(footprint, bottom - 1.0, top + 1.0))
    # simplify: booleans leave zero-area slivers along coplanar seams, which would join faces.
    solid = (solid ^ walls).simplify(_SIMPLIFY)
    mesh = solid.to_mesh64()
    out_vertices = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
    out_triangles = np.asarray(mesh.tri_verts, dtype=np.int64)
    if solid.status().name != "NoError" or len(out_triangles) == 0 or solid.volume() <= 0:
        raise ValueError(f"the model cut to its footprint is {solid.status().name} with volume {solid.volume():.3f}")
    regions = planar_regions(out_vertices, out_triangles, angle_tol_deg=0.01, distance_tol=1e-4)
    new = [p.translated(frame.offset) for p in region_polygons(out_vertices, out_triangles, regions, bottom_z=bottom)]
    return FootprintWalls(frame.to_world(out_vertices), out_triangles, new, float(solid.volume()),
                          float(gap.area) if not gap.is_empty else 0.0, float(plan.difference(footprint).area))


def _on_plane(polygon, old) -> bool:
    """Whether ``polygon`` lies on ``old``'s plane (normals agree; its corners within 1 mm).
    Judged by distances, not by the planes' offsets: far from the origin (projected coordinates)
    two offsets of one plane differ by the coordinates times the normals' rounding."""
    if polygon.normal @ old.normal < 1 - 1e-6:
        return False
    return float(np.abs((polygon.outer - old.outer[0]) @ old.normal).max()) < 1e-3


def polygon_shares(old: list, new: list, shares: np.ndarray, default: float) -> np.ndarray:
    """Per new polygon, the share (`ReconstructionResult.predicted_share` and the like) of the old
    polygon on the same plane, else ``default`` (a face of the footprint's own walls)."""
    out = np.full(len(new), default, dtype=float)
    if len(old) == 0 or len(shares) != len(old):
        return out
    for k, polygon in enumerate(new):
        same = [j for j, face in enumerate(old) if _on_plane(polygon, face)]
        if same:
            out[k] = float(shares[same[0]])
    return out
