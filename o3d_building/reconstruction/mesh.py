"""Stage 6, mesh: selected faces -> oriented planar polygons -> one welded triangle mesh.

Coplanar neighbouring faces are merged into one polygon (the paper's face count), each polygon
is triangulated by manifold3d's triangulator (non-convex polygons and holes), faces are oriented
consistently by propagation across shared segments and each closed component outward by the sign
of its volume, and the result is checked: manifold3d (status NoError, volume > 0) for how the
triangles are joined, `self_intersections` for where they lie.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from .candidates import CandidateSet
from ..geometry.polygons import (
    Polygon, _chain_loops, label_for_normal, manifold_check, signed_ring_area, triangulate_polygon,
)

__all__ = ["ModelMesh", "assemble_mesh", "self_intersections"]


@dataclass
class ModelMesh:
    """The assembled model, in the local frame.

    Attributes
    ----------
    vertices : (V, 3) float64
    triangles : (T, 3) int64
        Outward-oriented when ``watertight``.
    polygons : list[Polygon]
        Planar polygons after merging coplanar neighbours.
    triangle_polygon : (T,) int64
    status : str
        manifold3d's status name.
    volume : float
        m^3 (0 when the check failed).
    self_intersections : int
        Triangle pairs that meet away from a shared edge or vertex (`self_intersections`):
        manifold3d checks how triangles are joined, not where they lie.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    polygons: list
    triangle_polygon: np.ndarray
    status: str
    volume: float
    self_intersections: int = 0

    @property
    def watertight(self) -> bool:
        """Closed, manifold, outward (positive volume) and free of self-intersections."""
        return self.status == "NoError" and self.volume > 0 and self.self_intersections == 0


def _candidate_pairs(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(K, 2) index pairs i < j of boxes [lo, hi] (each (T, 3)) that overlap, by a sweep along x."""
    order = np.argsort(lo[:, 0], kind="stable")
    lo_sorted = lo[order, 0]
    # Box k's partners along x: the later boxes (in x order) that start before it ends.
    stop = np.searchsorted(lo_sorted, hi[order, 0], side="right")
    counts = np.maximum(stop - np.arange(len(order)) - 1, 0)
    first = np.repeat(np.arange(len(order)), counts)
    second = np.repeat(np.arange(len(order)) + 1 - np.cumsum(counts) + counts, counts) + np.arange(counts.sum())
    a, b = order[first], order[second]
    overlap = np.all((lo[a] <= hi[b]) & (lo[b] <= hi[a]), axis=1)
    return np.sort(np.column_stack([a[overlap], b[overlap]]), axis=1)


def self_intersections(vertices: np.ndarray, triangles: np.ndarray, tolerance: float = 1e-6) -> np.ndarray:
    """Pairs of triangles that meet where the mesh has no edge or vertex joining them.

    Two triangles sharing no vertex must not meet at all; two sharing one vertex only there; two
    sharing an edge are neighbours and are not tested. Non-coplanar triangles are tested on the
    line where their planes meet (each triangle's interval on it; they meet where the intervals
    overlap by more than ``tolerance``, or touch, for triangles sharing no vertex). Coplanar ones
    are tested for a shared area (separating axes).

    Parameters
    ----------
    vertices : (V, 3) float64
        Metres; recentred before the test.
    triangles : (T, 3) int
    tolerance : float
        Metres.

    Returns
    -------
    (K, 2) int64
        Triangle index pairs, i < j.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    triangles = np.asarray(triangles, dtype=np.int64)
    if len(triangles) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    corners = vertices[triangles] - vertices.mean(axis=0)
    pairs = _candidate_pairs(corners.min(axis=1) - tolerance, corners.max(axis=1) + tolerance)
    shared = (triangles[pairs[:, 0]][:, :, None] == triangles[pairs[:, 1]][:, None, :]).sum(axis=(1, 2))
    pairs, shared = pairs[shared < 2], shared[shared < 2]
    if len(pairs) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    A, B = corners[pairs[:, 0]], corners[pairs[:, 1]]
    normal_a = np.cross(A[:, 1] - A[:, 0], A[:, 2] - A[:, 0])
    normal_b = np.cross(B[:, 1] - B[:, 0], B[:, 2] - B[:, 0])
    normal_a /= np.maximum(np.linalg.norm(normal_a, axis=1, keepdims=True), 1e-300)
    normal_b /= np.maximum(np.linalg.norm(normal_b, axis=1, keepdims=True), 1e-300)
    # Signed distances of each triangle's corners to the other's plane.
    dist_a = np.einsum("pkj,pj->pk", A - B[:, :1], normal_b)
    dist_b = np.einsum("pkj,pj->pk", B - A[:, :1], normal_a)
    line = np.cross(normal_a, normal_b)
    line_length = np.linalg.norm(line, axis=1)
    # Planes within a microradian are parallel: their meeting line is not defined to rounding.
    parallel = line_length < 1e-6
    coplanar = parallel & (np.abs(dist_a).max(axis=1) <= tolerance) & (np.abs(dist_b).max(axis=1) <= tolerance)
    separated = (dist_a.min(axis=1) > tolerance) | (dist_a.max(axis=1) < -tolerance) | \
                (dist_b.min(axis=1) > tolerance) | (dist_b.max(axis=1) < -tolerance) | (parallel & ~coplanar)
    meets = np.zeros(len(pairs), dtype=bool)

    crossing = ~separated & ~coplanar
    if crossing.any():
        direction = line[crossing] / line_length[crossing, None]
        lo_a, hi_a = _line_interval(A[crossing], dist_a[crossing], direction, tolerance)
        lo_b, hi_b = _line_interval(B[crossing], dist_b[crossing], direction, tolerance)
        overlap = np.minimum(hi_a, hi_b) - np.maximum(lo_a, lo_b)
        # Sharing a vertex, they meet there (a point on the line): only more than that counts.
        meets[crossing] = np.where(shared[crossing] == 1, overlap > tolerance, overlap >= -tolerance)

    if coplanar.any():
        meets[coplanar] = _overlap_2d(A[coplanar], B[coplanar], normal_a[coplanar], tolerance)
    return pairs[meets]


def _line_interval(corners, distances, direction, tolerance):
    """Each triangle's interval (parameters along ``direction``, from the origin) on the line
    where it meets the other plane: its corners on that plane and its edges' crossings."""
    params = []
    for k in range(3):
        p, q = corners[:, k], corners[:, (k + 1) % 3]
        dp, dq = distances[:, k], distances[:, (k + 1) % 3]
        on = np.abs(dp) <= tolerance
        params.append(np.where(on, np.einsum("ij,ij->i", p, direction), np.nan))
        cuts = (dp * dq < 0) & ~on & (np.abs(dq) > tolerance)
        share = np.where(cuts, dp / np.where(cuts, dp - dq, 1.0), 0.0)
        point = p + (q - p) * share[:, None]
        params.append(np.where(cuts, np.einsum("ij,ij->i", point, direction), np.nan))
    params = np.stack(params, axis=1)
    empty = np.all(np.isnan(params), axis=1)
    params[empty] = [np.inf, -np.inf, np.inf, -np.inf, np.inf, -np.inf]
    return np.nanmin(params, axis=1), np.nanmax(params, axis=1)


def _overlap_2d(A, B, normals, tolerance):
    """Whether coplanar triangle pairs share an area: no edge of either has a separating
    direction (in the plane, across the edge: normal x edge)."""
    overlapping = np.ones(len(A), dtype=bool)
    for tri in (A, B):
        for k in range(3):
            axis = np.cross(normals, tri[:, (k + 1) % 3] - tri[:, k])
            axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-300)
            pa, pb = np.einsum("pkj,pj->pk", A, axis), np.einsum("pkj,pj->pk", B, axis)
            gap = np.maximum(pb.min(axis=1) - pa.max(axis=1), pa.min(axis=1) - pb.max(axis=1))
            overlapping &= gap < -tolerance
    return overlapping


def _directed_edges(ring: np.ndarray) -> list:
    return list(zip(ring.tolist(), np.roll(ring, -1).tolist()))


def _shared_segments(candidates: CandidateSet, chosen: np.ndarray):
    """The segments where exactly two chosen faces meet, in segment order: their vertex pairs
    (S, 2) and the two faces' positions in ``chosen`` (S,), (S,), the lower face first."""
    n_faces = len(candidates.faces)
    position = np.full(n_faces, -1, dtype=np.int64)
    position[chosen] = np.arange(len(chosen))
    ids = candidates.segment_face_ids
    used = position[ids] >= 0
    segment = candidates.segment_of_entry[used]
    count = np.bincount(segment, minlength=len(candidates.segments))
    pair = count[segment] == 2
    local = position[ids[used][pair]].reshape(-1, 2)  # each segment's two entries are adjacent
    shared = segment[pair][::2]
    return candidates.segments[shared], local[:, 0], local[:, 1]


def _orient(candidates: CandidateSet, chosen: np.ndarray, shared) -> np.ndarray:
    """+1 / -1 per chosen face so that neighbours traverse shared segments oppositely.

    ``shared``: `_shared_segments`. Each chosen face's ring runs each of its segments one way
    (+1 from the lower vertex id to the higher); two neighbours agree when their ways at the
    segment they share differ, so a neighbour's sign is the face's times minus the product of
    the two ways. Propagated breadth-first from each still unsigned face, in order.
    """
    seg_vertices, face_a, face_b = shared
    rings = [candidates.faces[f].ring for f in chosen]
    lengths = np.array([len(r) for r in rings], dtype=np.int64)
    start = np.concatenate(rings)
    following = np.concatenate([np.roll(r, -1) for r in rings])
    owner = np.repeat(np.arange(len(chosen)), lengths)
    n_vertices = len(candidates.vertices)
    # Each (face, segment) of the rings once, keyed, with the way the ring runs it.
    key = owner * n_vertices * n_vertices + np.minimum(start, following) * n_vertices + np.maximum(start, following)
    way = np.where(start < following, 1, -1)
    order = np.argsort(key, kind="stable")
    key, way = key[order], way[order]
    seg_key = seg_vertices[:, 0] * n_vertices + seg_vertices[:, 1]
    way_a = way[np.searchsorted(key, face_a * n_vertices * n_vertices + seg_key)]
    way_b = way[np.searchsorted(key, face_b * n_vertices * n_vertices + seg_key)]
    relation = (-way_a * way_b).tolist()
    neighbours = [[] for _ in chosen]
    for a, b, rel in zip(face_a.tolist(), face_b.tolist(), relation):
        neighbours[a].append((b, rel))
        neighbours[b].append((a, rel))
    sign = np.zeros(len(chosen), dtype=int)
    for first in range(len(chosen)):
        if sign[first]:
            continue
        sign[first] = 1
        queue = deque([first])
        while queue:
            k = queue.popleft()
            for other, rel in neighbours[k]:
                if not sign[other]:
                    sign[other] = sign[k] * rel
                    queue.append(other)
    return sign


def _outward(candidates: CandidateSet, chosen: np.ndarray, shell: np.ndarray, sign: np.ndarray) -> np.ndarray:
    """Per chosen face, -1 where its shell's signed volume (from the faces' fan triangles, exact
    for planar polygons) is negative under ``sign``: that shell is turned outward."""
    vertices = candidates.vertices
    # Each face's fan in its ring's own order, all faces at once; reversing a ring negates it.
    rings = [candidates.faces[f].ring for f in chosen]
    fans = np.array([len(r) - 2 for r in rings])
    flat = np.concatenate(rings)
    apex = np.repeat(np.cumsum([0] + [len(r) for r in rings[:-1]]), fans)
    second = apex + 1 + np.arange(fans.sum()) - np.repeat(np.cumsum(fans) - fans, fans)
    a, b, c = vertices[flat[apex]], vertices[flat[second]], vertices[flat[second + 1]]
    fan_volume = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    face_volume = np.bincount(np.repeat(np.arange(len(chosen)), fans), weights=fan_volume, minlength=len(chosen))
    shell_volume = np.bincount(shell, weights=sign * face_volume, minlength=shell.max() + 1)
    return np.where(shell_volume[shell] < 0, -1, 1)


def assemble_mesh(candidates: CandidateSet, selected: np.ndarray) -> ModelMesh:
    """Build the model mesh from the selected candidate faces.

    Parameters
    ----------
    candidates : CandidateSet
    selected : (F,) bool

    Returns
    -------
    ModelMesh
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    chosen = np.flatnonzero(selected)
    if len(chosen) == 0:
        return ModelMesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), [], np.zeros(0, dtype=np.int64), "Empty", 0.0)
    shared = _shared_segments(candidates, chosen)
    sign = _orient(candidates, chosen, shared)

    # Faces of one plane that share a segment form one polygon; components of the face graph
    # are closed shells, oriented outward one by one.
    _, rows, cols = shared
    plane_of = np.array([candidates.faces[f].plane for f in chosen], dtype=np.int64)
    same_plane = plane_of[rows] == plane_of[cols]
    n = len(chosen)
    _, shell = connected_components(coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n)), directed=False)
    _, region = connected_components(
        coo_matrix((np.ones(int(same_plane.sum())), (rows[same_plane], cols[same_plane])), shape=(n, n)), directed=False
    )

    vertices = candidates.vertices
    sign = sign * _outward(candidates, chosen, shell, sign)
    polygons, all_tris, tri_poly = [], [], []
    for r in range(region.max() + 1):
        members = np.flatnonzero(region == r)
        plane = candidates.faces[chosen[members[0]]].plane
        normal = candidates.normals[plane] * sign[members[0]]
        edges = set()
        for k in members:
            ring = candidates.faces[chosen[k]].ring[:: sign[k]]
            edges.update(_directed_edges(ring))
        boundary = np.array([e for e in edges if (e[1], e[0]) not in edges], dtype=np.int64).reshape(-1, 2)
        loops = _chain_loops(boundary)
        rings = [vertices[loop] for loop in loops if len(loop) >= 3]
        if not rings:
            continue
        signed = [signed_ring_area(q, normal) for q in rings]
        order = np.argsort(signed)[::-1]
        loops = [loops[i] for i in order if len(loops[i]) >= 3]
        _, tris = triangulate_polygon(vertices[loops[0]], [vertices[l] for l in loops[1:]], normal)
        ids = np.concatenate(loops)
        all_tris.append(ids[tris])
        tri_poly.append(np.full(len(tris), len(polygons)))
        polygons.append(Polygon(outer=vertices[loops[0]], holes=[vertices[l] for l in loops[1:]], normal=normal, label="roof"))

    triangles = np.concatenate(all_tris) if all_tris else np.zeros((0, 3), dtype=np.int64)
    used_vertices, remap = np.unique(triangles, return_inverse=True)
    triangles = remap.reshape(-1, 3)
    verts = vertices[used_vertices]
    tri_poly = np.concatenate(tri_poly) if tri_poly else np.zeros(0, dtype=np.int64)
    normals = np.array([p.normal for p in polygons]).reshape(-1, 3)
    labels = label_for_normal(normals, _over_nothing(verts, triangles, tri_poly, normals)) if polygons else []
    for polygon, label in zip(polygons, labels):
        polygon.label = str(label)
    status, volume = manifold_check(verts, triangles)
    return ModelMesh(verts, triangles, polygons, tri_poly, status, volume, len(self_intersections(verts, triangles)))


def _over_nothing(vertices: np.ndarray, triangles: np.ndarray, owner: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(P,) bool: per polygon (``normals`` (P, 3); ``owner`` (T,) each triangle's polygon), whether
    it points down with no part of the model below it: the model's underside, its ground
    (`polygons.label_for_normal`), tilted or not, at whatever height each part's bottom lies.
    A probe a hair below the centroid of the polygon's largest triangle is tested against every
    triangle that is not vertical, in plan."""
    out = np.zeros(len(normals), dtype=bool)
    if not len(triangles):
        return out
    corners = vertices[triangles]  # (T, 3, 3)
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    double_area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    size = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    flat_enough = np.abs(double_area) > 1e-12
    safe = np.where(flat_enough, double_area, 1.0)
    for k in np.flatnonzero(normals[:, 2] < 0):
        own = np.flatnonzero(owner == k)
        if not len(own):
            continue
        probe = corners[own[np.argmax(size[own])]].mean(axis=0) - [0.0, 0.0, 1e-6]
        # Barycentric weights of the probe's plan position in each triangle's plan.
        u = ((b[:, 0] - probe[0]) * (c[:, 1] - probe[1]) - (c[:, 0] - probe[0]) * (b[:, 1] - probe[1])) / safe
        v = ((c[:, 0] - probe[0]) * (a[:, 1] - probe[1]) - (a[:, 0] - probe[0]) * (c[:, 1] - probe[1])) / safe
        w = 1.0 - u - v
        inside = flat_enough & (u >= -1e-9) & (v >= -1e-9) & (w >= -1e-9) & (owner != k)
        below = inside & (u * a[:, 2] + v * b[:, 2] + w * c[:, 2] < probe[2])
        out[k] = not below.any()
    return out
