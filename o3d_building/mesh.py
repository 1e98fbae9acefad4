"""Stage 6, mesh: selected faces -> oriented planar polygons -> one welded triangle mesh.

Coplanar neighbouring faces are merged into one polygon (the paper's face count), each polygon
is triangulated by manifold3d's triangulator (non-convex polygons and holes), faces are oriented
consistently by propagation across shared segments and each closed component outward by the sign
of its volume, and manifold3d checks the result (status NoError, volume > 0).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from .candidates import CandidateSet
from .polygons import Polygon, _chain_loops, label_for_normal, manifold_check, signed_ring_area, triangulate_polygon

__all__ = ["ModelMesh", "assemble_mesh"]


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
    """

    vertices: np.ndarray
    triangles: np.ndarray
    polygons: list
    triangle_polygon: np.ndarray
    status: str
    volume: float

    @property
    def watertight(self) -> bool:
        return self.status == "NoError" and self.volume > 0


def _directed_edges(ring: np.ndarray) -> list:
    return list(zip(ring.tolist(), np.roll(ring, -1).tolist()))


def _orient(candidates: CandidateSet, chosen: np.ndarray) -> np.ndarray:
    """+1 / -1 per chosen face so that neighbours traverse shared segments oppositely."""
    index = {int(f): k for k, f in enumerate(chosen)}
    direction = [dict() for _ in chosen]
    for k, f in enumerate(chosen):
        for a, b in _directed_edges(candidates.faces[f].ring):
            direction[k][(min(a, b), max(a, b))] = 1 if a < b else -1
    neighbours = [[] for _ in chosen]
    for seg, faces in zip(map(tuple, candidates.segments.tolist()), candidates.segment_faces):
        used = [index[f] for f in faces if f in index]
        if len(used) == 2:
            a, b = used
            neighbours[a].append((b, seg))
            neighbours[b].append((a, seg))
    sign = np.zeros(len(chosen), dtype=int)
    for start in range(len(chosen)):
        if sign[start]:
            continue
        sign[start] = 1
        queue = deque([start])
        while queue:
            k = queue.popleft()
            for other, seg in neighbours[k]:
                wanted = -sign[k] * direction[k][seg] * direction[other][seg]
                if not sign[other]:
                    sign[other] = wanted
                    queue.append(other)
    return sign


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
    sign = _orient(candidates, chosen)
    index = {int(f): k for k, f in enumerate(chosen)}

    # Faces of one plane that share a segment form one polygon; components of the face graph
    # are closed shells, oriented outward one by one.
    rows, cols, same_plane = [], [], []
    for faces in candidates.segment_faces:
        used = [index[f] for f in faces if f in index]
        if len(used) == 2:
            a, b = used
            rows.append(a), cols.append(b)
            same_plane.append(candidates.faces[chosen[a]].plane == candidates.faces[chosen[b]].plane)
    rows, cols, same_plane = np.array(rows, dtype=int), np.array(cols, dtype=int), np.array(same_plane, dtype=bool)
    n = len(chosen)
    _, shell = connected_components(coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n)), directed=False)
    _, region = connected_components(
        coo_matrix((np.ones(int(same_plane.sum())), (rows[same_plane], cols[same_plane])), shape=(n, n)), directed=False
    )

    vertices = candidates.vertices
    # Signed volume per shell, from the faces' fan triangles (exact for planar polygons).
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
    flip = np.where(shell_volume[shell] < 0, -1, 1)
    sign = sign * flip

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
    bottom = verts[:, 2].min() if len(verts) else 0.0
    is_bottom = np.array([abs(p.outer[:, 2].max() - bottom) < 1e-3 for p in polygons])
    labels = label_for_normal(np.array([p.normal for p in polygons]), is_bottom) if polygons else []
    for polygon, label in zip(polygons, labels):
        polygon.label = str(label)
    status, volume = manifold_check(verts, triangles)
    return ModelMesh(verts, triangles, polygons, np.concatenate(tri_poly) if tri_poly else np.zeros(0, dtype=np.int64), status, volume)
