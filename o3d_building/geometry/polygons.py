"""Planar polygons and closed triangle meshes: the shapes every stage hands on.

Shared by the synthetic generator (truth models), the mesh stage (the reconstructed model) and the
evaluation, so that "a face" means the same thing everywhere: a maximal connected set of coplanar
triangles, i.e. a planar polygon after merging coplanar neighbours (the paper's face count).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .frame import Recentred

__all__ = [
    "Polygon",
    "planar_regions",
    "region_polygons",
    "triangulate_polygon",
    "polygons_to_mesh",
    "manifold_check",
    "label_for_normal",
    "signed_ring_area",
    "sample_triangles",
    "neighbour_components",
    "to_open3d_mesh",
]

# A face whose normal is within this of horizontal is a wall; within it of vertical (pointing
# down, at the bottom of the model) is ground. Degrees.
_WALL_TOLERANCE_DEG = 1.0


@dataclass
class Polygon:
    """A planar polygon with optional holes, in 3D.

    Attributes
    ----------
    outer : (K, 3) float64
        Outer ring, counter-clockwise seen from the side `normal` points to, not closed
        (first vertex not repeated). Metres.
    holes : list of (M, 3) float64
        Inner rings, clockwise seen from the same side.
    normal : (3,) float64
        Unit outward normal.
    label : str
        ``"roof"``, ``"wall"``, ``"ground"`` or ``"ceiling"`` (a face pointing down over another
        part of the model, `label_for_normal`).
    """

    outer: np.ndarray
    holes: list = field(default_factory=list)
    normal: np.ndarray = field(default_factory=lambda: np.zeros(3))
    label: str = "roof"

    @property
    def offset(self) -> float:
        """Plane offset d with ``normal . x + d = 0``."""
        return -float(self.normal @ self.outer.mean(axis=0))

    @property
    def area(self) -> float:
        """Area in square metres (holes subtracted)."""
        total = _ring_area(self.outer, self.normal)
        return total - sum(_ring_area(h, self.normal) for h in self.holes)

    def translated(self, shift: np.ndarray) -> "Polygon":
        """A copy moved by ``shift`` ((3,) metres)."""
        return Polygon(self.outer + shift, [h + shift for h in self.holes], self.normal.copy(), self.label)


def signed_ring_area(ring: np.ndarray, normal: np.ndarray) -> float:
    """Area of a planar (K, 3) ring, positive when counter-clockwise about ``normal``."""
    # Newell's formula: half the projection of the summed cross products on the normal.
    rolled = np.roll(ring, -1, axis=0)
    return 0.5 * float(np.cross(ring - ring[0], rolled - ring[0]).sum(axis=0) @ normal)


def _ring_area(ring: np.ndarray, normal: np.ndarray) -> float:
    return abs(signed_ring_area(ring, normal))


def sample_triangles(vertices: np.ndarray, triangles: np.ndarray, n: int, rng, weights: np.ndarray | None = None):
    """Draw points on a triangle mesh, uniformly by area (times optional per-triangle weights).

    Parameters
    ----------
    vertices : (V, 3) float64
    triangles : (T, 3) int
    n : int
    rng : numpy.random.Generator
    weights : (T,) float, optional
        Relative density per triangle.

    Returns
    -------
    points : (n, 3) float64
    triangle : (n,) int64
        Triangle each point lies on.
    """
    v = vertices[triangles]
    areas = 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)
    mass = areas if weights is None else areas * weights
    tri = rng.choice(len(triangles), size=n, p=mass / mass.sum())
    r1, r2 = rng.random(n), rng.random(n)
    flip = r1 + r2 > 1.0
    r1[flip], r2[flip] = 1.0 - r1[flip], 1.0 - r2[flip]
    a, b, c = v[tri, 0], v[tri, 1], v[tri, 2]
    return a + r1[:, None] * (b - a) + r2[:, None] * (c - a), tri


def neighbour_components(points: np.ndarray, radius: float) -> np.ndarray:
    """(N,) label of each point's component, neighbours being closer than ``radius`` (metres)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pairs = cKDTree(points).query_pairs(radius, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(points),) * 2)
    return connected_components(graph, directed=False)[1]


def to_open3d_mesh(vertices: np.ndarray, triangles: np.ndarray):
    """An ``o3d.geometry.TriangleMesh`` (float64 vertices) with triangle normals."""
    import open3d as o3d

    mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(vertices), o3d.utility.Vector3iVector(np.asarray(triangles).astype(np.int32))
    )
    mesh.compute_triangle_normals()
    return mesh


def label_for_normal(normals: np.ndarray, is_bottom: np.ndarray | None = None) -> np.ndarray:
    """Label faces from their unit outward normals ((F, 3)).

    Walls have a normal within 1 degree of horizontal; faces pointing down are ground when
    ``is_bottom`` (F,) bool says they are the model's underside (`mesh.assemble_mesh`: no part
    of the model below them, tilted or not, at any height), else ``"ceiling"`` (a face over
    another part of the model: CityJSON's OuterCeilingSurface); the others, pointing up, are
    roof. Before, a face pointing down was ground only where it lay wholly at the model's lowest
    point, and roof elsewhere: a RoofSurface facing the ground, a roof height (`io.cityjson`'s
    LoD 1.2 / 1.3 blocks and attributes) taken from an underside, and no GroundSurface under a
    wedge-shaped model of the Amsterdam tiles whose bottom rose from 0.6 to 2.6 m.
    """
    normals = np.atleast_2d(normals)
    sin_tol = np.sin(np.radians(_WALL_TOLERANCE_DEG))
    labels = np.full(len(normals), "roof", dtype=object)
    labels[np.abs(normals[:, 2]) <= sin_tol] = "wall"
    down = normals[:, 2] < -sin_tol
    if is_bottom is None:
        is_bottom = np.ones(len(normals), dtype=bool)
    labels[down] = "ceiling"
    labels[down & is_bottom] = "ground"
    return labels


def _triangle_planes(vertices: np.ndarray, triangles: np.ndarray):
    a, b, c = (vertices[triangles[:, i]] for i in range(3))
    cross = np.cross(b - a, c - a)
    norm = np.linalg.norm(cross, axis=1)
    normals = cross / np.where(norm > 0, norm, 1.0)[:, None]
    offsets = -np.einsum("ij,ij->i", normals, (a + b + c) / 3.0)
    return normals, offsets, norm / 2.0


def _edge_table(triangles: np.ndarray):
    """Directed half-edges (3T, 2), their triangle, and the undirected key of each."""
    half = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    owner = np.tile(np.arange(len(triangles)), 3)
    key = np.sort(half, axis=1)
    return half, owner, key


def planar_regions(
    vertices: np.ndarray,
    triangles: np.ndarray,
    angle_tol_deg: float = 0.01,
    distance_tol: float = 1e-5,
) -> np.ndarray:
    """Group triangles into maximal connected coplanar regions.

    Parameters
    ----------
    vertices : (V, 3) float64
        Metres, preferably recentred.
    triangles : (T, 3) int
        Vertex indices; neighbours are triangles sharing an edge.
    angle_tol_deg, distance_tol : float
        Two neighbours are coplanar when their normals differ by less than ``angle_tol_deg``
        degrees and their plane offsets by less than ``distance_tol`` metres.

    Returns
    -------
    (T,) int
        Region id per triangle, ids 0..R-1 ordered by first triangle.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    vertices = np.asarray(vertices, dtype=np.float64)
    triangles = np.asarray(triangles, dtype=np.int64)
    normals, offsets, areas = _triangle_planes(vertices, triangles)
    _, owner, key = _edge_table(triangles)
    order = np.lexsort((key[:, 1], key[:, 0]))
    sorted_key = key[order]
    same = np.all(sorted_key[1:] == sorted_key[:-1], axis=1)
    first, second = owner[order[:-1][same]], owner[order[1:][same]]
    # Judge each pair on the plane of its larger triangle: a sliver's own normal is noise, but
    # its vertices still lie on the true plane.
    larger = np.where(areas[first] >= areas[second], first, second)
    smaller = np.where(larger == first, second, first)
    far = vertices[triangles[smaller]]
    distance = np.abs(np.einsum("ij,ikj->ik", normals[larger], far) + offsets[larger][:, None]).max(axis=1)
    cos_tol = np.cos(np.radians(angle_tol_deg))
    tiny = areas[smaller] < 1e-6 * np.maximum(areas[larger], 1e-300) + 1e-12
    agree = np.einsum("ij,ij->i", normals[first], normals[second]) >= np.where(tiny, 0.0, cos_tol)
    coplanar = agree & (distance <= distance_tol)
    graph = coo_matrix(
        (np.ones(int(coplanar.sum())), (first[coplanar], second[coplanar])),
        shape=(len(triangles), len(triangles)),
    )
    _, labels = connected_components(graph, directed=False)
    # Renumber by first appearance so ids are stable for a given triangle order.
    _, first_index, inverse = np.unique(labels, return_index=True, return_inverse=True)
    rank = np.argsort(np.argsort(first_index))
    return rank[inverse]


def _chain_loops(edges: np.ndarray) -> list[np.ndarray]:
    """Chain directed boundary edges (E, 2) into closed vertex loops."""
    successor = {}
    for a, b in edges.tolist():
        successor.setdefault(a, []).append(b)
    loops = []
    while successor:
        start = next(iter(successor))
        loop = [start]
        current = start
        while True:
            nexts = successor.get(current)
            if not nexts:
                break
            nxt = nexts.pop()
            if not nexts:
                del successor[current]
            if nxt == start:
                break
            loop.append(nxt)
            current = nxt
        loops.append(np.array(loop))
    return loops


def _drop_collinear(ring: np.ndarray, tol: float = 1e-7) -> np.ndarray:
    """Remove vertices that lie on the straight line through their neighbours."""
    while len(ring) > 3:
        prev, nxt = np.roll(ring, 1, axis=0), np.roll(ring, -1, axis=0)
        span = nxt - prev
        length = np.linalg.norm(span, axis=1)
        dist = np.linalg.norm(np.cross(ring - prev, span), axis=1) / np.where(length > 0, length, 1.0)
        straight = dist < tol
        if not straight.any():
            break
        # Drop one at a time so that two adjacent straight vertices are judged afresh.
        ring = np.delete(ring, int(np.argmax(straight)), axis=0)
    return ring


def region_polygons(
    vertices: np.ndarray,
    triangles: np.ndarray,
    regions: np.ndarray,
    bottom_z: float | None = None,
    drop_collinear: bool = True,
) -> list[Polygon]:
    """Boundary polygons (with holes) of each planar region.

    Parameters
    ----------
    vertices : (V, 3) float64
    triangles : (T, 3) int
        An outward-oriented, closed mesh.
    regions : (T,) int
        From `planar_regions`.
    bottom_z : float, optional
        z of the model's bottom (metres); downward faces there are labelled ground.
        Defaults to the lowest vertex.
    drop_collinear : bool
        Drop ring vertices between collinear edges; False keeps them, where a neighbouring
        face's edge ends there (a written solid then has no T-junction).

    Returns
    -------
    list[Polygon]
        One polygon a region, in region id order.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    triangles = np.asarray(triangles, dtype=np.int64)
    normals, _, areas = _triangle_planes(vertices, triangles)
    half, owner, key = _edge_table(triangles)
    if bottom_z is None:
        bottom_z = float(vertices[:, 2].min())
    # A half-edge is on the boundary of its region when its twin belongs to another region.
    order = np.lexsort((key[:, 1], key[:, 0]))
    twin = np.empty(len(half), dtype=np.int64)
    twin[order[0::2]] = order[1::2]
    twin[order[1::2]] = order[0::2]
    boundary = regions[owner] != regions[owner[twin]]
    polygons = []
    n_regions = int(regions.max()) + 1 if len(regions) else 0
    for region in range(n_regions):
        in_region = regions == region
        weights = areas[in_region]
        normal = (normals[in_region] * weights[:, None]).sum(axis=0)
        normal /= np.linalg.norm(normal)
        loops = _chain_loops(half[boundary & in_region[owner]])
        rings = [_drop_collinear(vertices[loop]) if drop_collinear else vertices[loop] for loop in loops]
        signed = [signed_ring_area(r, normal) for r in rings]
        outer_index = int(np.argmax(signed))
        outer = rings[outer_index]
        holes = [r for i, r in enumerate(rings) if i != outer_index]
        z_low = float(vertices[triangles[in_region]][:, :, 2].max())
        label = label_for_normal(normal[None], np.array([abs(z_low - bottom_z) < 1e-6]))[0]
        polygons.append(Polygon(outer=outer, holes=holes, normal=normal, label=str(label)))
    return polygons


def _plane_basis(normal: np.ndarray) -> np.ndarray:
    """(2, 3) orthonormal in-plane axes u, v with u x v = normal."""
    # The cross products written out: np.cross costs 15 us on one pair of 3-vectors, and this
    # runs for every plane in every stage (the same arithmetic, so the same bits).
    nx, ny, nz = (float(c) for c in normal)
    u = np.array([0.0, -nz, ny]) if abs(nx) < 0.9 else np.array([nz, 0.0, -nx])
    u /= np.linalg.norm(u)
    ux, uy, uz = u.tolist()
    return np.array([[ux, uy, uz], [ny * uz - nz * uy, nz * ux - nx * uz, nx * uy - ny * ux]])


def triangulate_polygon(outer: np.ndarray, holes, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Triangulate a planar polygon with holes (may be non-convex).

    Uses manifold3d's triangulator in the polygon's own 2D frame.

    Parameters
    ----------
    outer : (K, 3) float64
        Outer ring, counter-clockwise about ``normal``.
    holes : sequence of (M, 3) float64
        Inner rings, clockwise about ``normal``.
    normal : (3,) float64
        Unit normal; triangles are wound counter-clockwise about it.

    Returns
    -------
    vertices : (K + sum M, 3) float64
        The ring vertices, concatenated.
    triangles : (F, 3) int64
        Indices into ``vertices``.
    """
    import manifold3d

    basis = _plane_basis(np.asarray(normal, dtype=np.float64))
    rings = [np.asarray(outer, dtype=np.float64)] + [np.asarray(h, dtype=np.float64) for h in holes]
    origin = rings[0].mean(axis=0)
    flat = [np.ascontiguousarray((r - origin) @ basis.T) for r in rings]
    triangles = np.asarray(manifold3d.triangulate(flat), dtype=np.int64).reshape(-1, 3)
    return np.concatenate(rings), _split_slivers(np.concatenate(flat), triangles)


# A triangle whose height is below this share of its longest edge is a sliver (zero area to
# rounding): its normal is undefined and mesh checks see it cross its neighbours.
_SLIVER_HEIGHT = 1e-6


def _split_slivers(uv: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Remove zero-area triangles from a planar triangulation by edge flips.

    A ring may hold collinear vertices (where a neighbouring face's edge ends), and the
    triangulator may join three of them. Such a sliver's third vertex lies on its longest
    edge; the triangle across that edge is split at that vertex in its place, which keeps
    every boundary edge and the covered area.

    Parameters
    ----------
    uv : (V, 2) float64
        Vertex positions in the polygon's plane.
    triangles : (F, 3) int64
        Counter-clockwise triangles.

    Returns
    -------
    (F, 3) int64
        The same number of triangles, none a sliver where a flip could mend it.
    """
    triangles = triangles.copy()
    for _ in range(len(triangles)):
        a, b, c = uv[triangles[:, 0]], uv[triangles[:, 1]], uv[triangles[:, 2]]
        twice_area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
        lengths = np.stack([np.linalg.norm(b - a, axis=1), np.linalg.norm(c - b, axis=1), np.linalg.norm(a - c, axis=1)], axis=1)
        longest = lengths.max(axis=1)
        slivers = np.flatnonzero(np.abs(twice_area) <= _SLIVER_HEIGHT * longest**2)
        mended = False
        for t in slivers:
            # Rotate the sliver to (p, q, r) with p->q its longest edge.
            k = int(np.argmax(lengths[t]))
            p, q, r = np.roll(triangles[t], -k)
            across = np.flatnonzero(np.any((triangles == q) & (np.roll(triangles, -1, axis=1) == p), axis=1))
            if len(across) == 0:
                continue
            u = across[0]
            s = [v for v in triangles[u] if v != p and v != q][0]
            # The triangle (q, p, s) across the edge, split at r on its edge q->p.
            triangles[t] = (q, r, s)
            triangles[u] = (r, p, s)
            mended = True
            break
        if not mended:
            break
    return triangles


def polygons_to_mesh(polygons, weld_tolerance: float = 1e-6) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangulate polygons and weld their shared vertices into one indexed mesh.

    Returns
    -------
    vertices : (V, 3) float64
    triangles : (T, 3) int64
    face_of_triangle : (T,) int64
        Index of the polygon each triangle came from.
    """
    all_vertices, all_triangles, owners = [], [], []
    base = 0
    for index, polygon in enumerate(polygons):
        verts, tris = triangulate_polygon(polygon.outer, polygon.holes, polygon.normal)
        all_vertices.append(verts)
        all_triangles.append(tris + base)
        owners.append(np.full(len(tris), index))
        base += len(verts)
    vertices = np.concatenate(all_vertices)
    triangles = np.concatenate(all_triangles)
    # Weld on a grid of `weld_tolerance`: vertices computed once per plane triplet are identical,
    # so rounding only merges true duplicates.
    keys = np.round(vertices / weld_tolerance).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    welded = vertices[first]
    triangles = inverse.reshape(-1)[triangles]
    keep = (triangles[:, 0] != triangles[:, 1]) & (triangles[:, 1] != triangles[:, 2]) & (triangles[:, 0] != triangles[:, 2])
    return welded, triangles[keep], np.concatenate(owners)[keep]


def manifold_check(vertices: np.ndarray, triangles: np.ndarray) -> tuple[str, float]:
    """Ask manifold3d whether a mesh is a closed 2-manifold, and its volume.

    Coordinates are recentred first because manifold3d's checks use a tolerance relative to
    the coordinates' magnitude.

    Returns
    -------
    status : str
        manifold3d's status name, ``"NoError"`` for a valid closed manifold.
    volume : float
        Enclosed volume in cubic metres (positive when outward-oriented); 0 when not valid.
    """
    import manifold3d

    vertices = np.asarray(vertices, dtype=np.float64)
    if len(vertices) == 0 or len(triangles) == 0:
        return "Empty", 0.0
    local = Recentred.around(vertices).to_local(vertices)
    mesh = manifold3d.Mesh64(
        vert_properties=np.ascontiguousarray(local),
        tri_verts=np.ascontiguousarray(np.asarray(triangles, dtype=np.uint64)),
    )
    try:
        solid = manifold3d.Manifold(mesh)
    except Exception as error:  # some manifold3d builds raise ManifoldError instead of a status
        return f"NotManifold ({type(error).__name__}: {error})", 0.0
    status = solid.status().name
    if status != "NoError":
        return status, 0.0
    return status, float(solid.volume())
