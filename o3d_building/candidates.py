"""Stage 3, candidate faces: clip each plane to the enlarged box and cut it by the other planes.

PolyFit's hypothesis generation with three decisions of ours:

* Every vertex is the intersection of three planes (box faces count as planes) and is computed
  once per plane triplet, so faces that meet share vertices exactly. Vertices that several
  triplets put at the same place (four planes through one point) are welded afterwards.
* Plane i is cut by plane j only where their intersection line passes through both planes'
  support rectangles (inlier extent in the plane, enlarged by ``margin``), and only the cells
  that line crosses there. A true edge between two faces lies where both faces' points are, so
  it survives; lines through empty space would only multiply candidates.
* Edges are split into atomic segments at every vertex on their line, so adjacency ("which
  faces meet at this piece of edge") is exact even where cuts differ on the two sides.

All coordinates are in the recentred local frame (metres).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .polygons import _plane_basis, neighbour_components

__all__ = ["CandidateConfig", "CandidateSet", "Face", "generate_candidates"]


@dataclass(frozen=True)
class CandidateConfig:
    """Parameters of candidate generation.

    Attributes
    ----------
    box_padding : float
        The bounding box of the points is enlarged by this share of its diagonal on every side.
    margin : float
        Support rectangles are enlarged by this (metres) before testing where lines cut.
    weld_tolerance : float
        Vertices closer than this (metres) are one vertex.
    """

    box_padding: float = 0.05
    margin: float = 1.0
    weld_tolerance: float = 0.02


@dataclass
class Face:
    """A convex candidate face.

    Attributes
    ----------
    plane : int
        Index of its supporting plane.
    ring : (K,) int64
        Vertex ids, counter-clockwise about the plane normal, atomic-segment vertices included.
    corners : (C,) int64
        The convex corners only (a subset of ``ring``), for inside tests.
    area : float
        Square metres.
    """

    plane: int
    ring: np.ndarray
    corners: np.ndarray
    area: float = 0.0


@dataclass
class CandidateSet:
    """Candidate faces and their adjacency.

    Attributes
    ----------
    vertices : (V, 3) float64
        Welded vertex positions (local frame).
    faces : list[Face]
    segments : (E, 2) int64
        Atomic edge segments (vertex ids, sorted pair).
    segment_faces : list[list[int]]
        Faces meeting at each segment.
    normals : (P, 3) float64
        Plane normals, indexed by ``Face.plane``.
    offsets : (P,) float64
    box : (2, 3) float64
        Lower and upper corner of the enlarged bounding box.
    """

    vertices: np.ndarray
    faces: list
    segments: np.ndarray
    segment_faces: list
    normals: np.ndarray
    offsets: np.ndarray
    box: np.ndarray
    n_pruned: int = 0
    segment_length: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __len__(self) -> int:
        return len(self.faces)


class _Vertices:
    """Plane-triplet vertices, each computed once."""

    def __init__(self, normals: np.ndarray, offsets: np.ndarray):
        self.normals, self.offsets = normals, offsets
        self.key_to_id: dict = {}
        self.points: list = []
        self.planes: list = []

    def get(self, a: int, b: int, c: int) -> int:
        key = tuple(sorted((a, b, c)))
        found = self.key_to_id.get(key)
        if found is not None:
            return found
        matrix = self.normals[list(key)]
        point = np.linalg.solve(matrix, -self.offsets[list(key)])
        self.key_to_id[key] = len(self.points)
        self.points.append(point)
        self.planes.append(set(key))
        return self.key_to_id[key]


def _box_planes(lo: np.ndarray, hi: np.ndarray):
    normals, offsets = [], []
    for axis in range(3):
        n = np.zeros(3)
        n[axis] = 1.0
        normals += [n, n.copy()]
        offsets += [-lo[axis], -hi[axis]]
    return np.array(normals), np.array(offsets)


# Pairs of box planes (indices after the supporting planes) that meet in a box edge.
_BOX_EDGE_PAIRS = np.array([(a, b) for a in range(6) for b in range(a + 1, 6) if a // 2 != b // 2])


def _clip_to_box(i: int, n_planes: int, verts: _Vertices, basis: np.ndarray, lo, hi):
    """Plane i inside the box: a convex ring of vertex ids and the plane of each edge."""
    pts, ids = [], []
    # Each box edge is the meeting of two box planes of different axes: the twelve of them
    # tested at once, then the vertices inside the box made (once each) by `verts`.
    pairs = _BOX_EDGE_PAIRS + n_planes
    triplets = np.column_stack([np.full(len(pairs), i), pairs])
    matrices = verts.normals[triplets]
    solvable = np.abs(np.linalg.det(matrices)) >= 1e-12
    points = np.full((len(pairs), 3), np.nan)
    points[solvable] = np.linalg.solve(matrices[solvable], -verts.offsets[triplets[solvable]][..., None])[..., 0]
    inside = solvable & np.all(points >= lo - 1e-9, axis=1) & np.all(points <= hi + 1e-9, axis=1)
    for (pa, pb), point in zip(pairs[inside].tolist(), points[inside]):
        ids.append(verts.get(i, pa, pb))
        pts.append(point)
    if len(ids) < 3:
        return None
    ids = np.array(ids)
    uv = (np.array(pts) - np.mean(pts, axis=0)) @ basis.T
    order = np.argsort(np.arctan2(uv[:, 1], uv[:, 0]))
    ring = list(dict.fromkeys(ids[order].tolist()))
    edge_planes = []
    for k in range(len(ring)):
        shared = (verts.planes[ring[k]] & verts.planes[ring[(k + 1) % len(ring)]]) - {i}
        edge_planes.append(min(shared) if shared else -1)
    return ring, edge_planes


def _split(i, j, ring, edge_planes, positions, verts: _Vertices, allowed, line_point, line_dir):
    """Split a convex cell of plane i by plane j where the chord meets the allowed interval.

    ``positions`` (K, 3) are the ring's vertices. Returns the two (ring, edge planes,
    positions) halves, or None when the line misses the cell's interior or crosses it outside
    ``allowed`` (a parameter interval along the line).
    """
    d = positions @ verts.normals[j] + verts.offsets[j]
    tol = 1e-9
    # Most cells lie wholly on one side of most planes: decide that before anything else.
    if d.max() <= tol or d.min() >= -tol:
        return None
    side = np.where(d > tol, 1, np.where(d < -tol, -1, 0))
    pos_ring, neg_ring, chord = [], [], []
    count = len(ring)
    for k in range(count):
        v = ring[k]
        s, s_next = side[k], side[(k + 1) % count]
        if s >= 0:
            pos_ring.append(v)
        if s <= 0:
            neg_ring.append(v)
        if s == 0:
            chord.append(v)
        if s * s_next < 0:
            cross = verts.get(i, edge_planes[k], j)
            chord.append(cross)
            pos_ring.append(cross)
            neg_ring.append(cross)
    t = np.array([(verts.points[c] - line_point) @ line_dir for c in chord])
    if len(chord) < 2 or t.max() < allowed[0] or t.min() > allowed[1]:
        return None
    if len(pos_ring) < 3 or len(neg_ring) < 3:
        return None
    return (
        (pos_ring, _edge_planes(pos_ring, verts, i, j, edge_planes, ring), np.array([verts.points[v] for v in pos_ring])),
        (neg_ring, _edge_planes(neg_ring, verts, i, j, edge_planes, ring), np.array([verts.points[v] for v in neg_ring])),
    )


def _edge_planes(ring, verts: _Vertices, i, j, old_planes, old_ring):
    """Plane of each edge of a ring: the old edge's plane, or j for the new chord edge."""
    old_edges = {}
    for k in range(len(old_ring)):
        old_edges[(old_ring[k], old_ring[(k + 1) % len(old_ring)])] = old_planes[k]
    planes = []
    for k in range(len(ring)):
        a, b = ring[k], ring[(k + 1) % len(ring)]
        if (a, b) in old_edges:
            planes.append(old_edges[(a, b)])
            continue
        shared = (verts.planes[a] & verts.planes[b]) - {i}
        if j in shared:
            planes.append(j)
        elif shared:
            planes.append(min(shared))
        else:
            planes.append(j)
    return planes


def _interval(point, direction, centre, basis, rect):
    """Parameter interval of the line point + t*direction inside a rectangle of a plane."""
    lo_t, hi_t = -np.inf, np.inf
    for axis in range(2):
        p = (point - centre) @ basis[axis]
        q = direction @ basis[axis]
        lo, hi = rect[axis]
        if abs(q) < 1e-12:
            if p < lo or p > hi:
                return None
            continue
        t1, t2 = (lo - p) / q, (hi - p) / q
        lo_t, hi_t = max(lo_t, min(t1, t2)), min(hi_t, max(t1, t2))
    return (lo_t, hi_t) if lo_t <= hi_t else None


def generate_candidates(
    normals: np.ndarray,
    offsets: np.ndarray,
    support: list,
    points_box: np.ndarray,
    config: CandidateConfig = CandidateConfig(),
) -> CandidateSet:
    """Candidate faces from the arrangement of the supporting planes.

    Parameters
    ----------
    normals : (P, 3) float64
        Unit plane normals (local frame).
    offsets : (P,) float64
        Plane offsets, ``normal . x + offset = 0``.
    support : list of (K_i, 3) float64
        Points that show where each plane is present (its inliers; for inferred planes,
        points standing for the outline). Used for the support rectangles.
    points_box : (2, 3) float64
        Lower / upper corner of the data; enlarged by ``config.box_padding``.

    Returns
    -------
    CandidateSet
    """
    n_planes = len(normals)
    lo, hi = points_box
    pad = config.box_padding * float(np.linalg.norm(hi - lo))
    lo, hi = lo - pad, hi + pad
    box_normals, box_offsets = _box_planes(lo, hi)
    all_normals = np.concatenate([normals, box_normals])
    all_offsets = np.concatenate([offsets, box_offsets])
    verts = _Vertices(all_normals, all_offsets)

    bases, centres, rects = [], [], []
    for i in range(n_planes):
        basis = _plane_basis(normals[i])
        pts = np.asarray(support[i], dtype=np.float64)
        centre = pts.mean(axis=0) if len(pts) else np.zeros(3)
        uv = (pts - centre) @ basis.T if len(pts) else np.zeros((1, 2))
        rect = np.stack([uv.min(axis=0) - config.margin, uv.max(axis=0) + config.margin], axis=1)
        bases.append(basis)
        centres.append(centre)
        rects.append(rect)

    # Every pair's intersection line once: direction n_i x n_j (for i < j), the point of the
    # line nearest the origin, and the interval of it inside both support rectangles.
    directions = np.cross(normals[:, None, :], normals[None, :, :])
    lengths = np.linalg.norm(directions, axis=2)
    safe_lengths = np.where(lengths > 1e-6, lengths, 1.0)[..., None]  # parallel pairs are skipped below
    units = directions / safe_lengths
    # With U = n_i x n_j, x = (c_i (n_j x U) + c_j (U x n_i)) / |U|^2 solves n.x = c for both
    # planes (c = -d); in terms of the unit u = U / |U| that is a division by |U|.
    line_points = (-offsets[:, None, None] * np.cross(normals[None, :, :], units)
                   - offsets[None, :, None] * np.cross(units, normals[:, None, :])) / safe_lengths
    lines = {}
    for i in range(n_planes):
        for j in range(i + 1, n_planes):
            if lengths[i, j] < 1e-6:
                continue
            u, point = units[i, j], line_points[i, j]
            a = _interval(point, u, centres[i], bases[i], rects[i])
            b = _interval(point, u, centres[j], bases[j], rects[j])
            if a is None or b is None or max(a[0], b[0]) > min(a[1], b[1]):
                continue
            lines[(i, j)] = (point, u, (max(a[0], b[0]), min(a[1], b[1])))

    faces_raw = []
    for i in range(n_planes):
        clipped = _clip_to_box(i, n_planes, verts, bases[i], lo, hi)
        if clipped is None:
            continue
        cells = [(*clipped, np.array([verts.points[v] for v in clipped[0]]))]
        for j in range(n_planes):
            line = lines.get((min(i, j), max(i, j)))
            if line is None:
                continue
            line_point, direction, allowed = line
            next_cells = []
            for cell in cells:
                split = _split(i, j, *cell, verts, allowed, line_point, direction)
                if split is None:
                    next_cells.append(cell)
                else:
                    next_cells.extend(split)
            cells = next_cells
        faces_raw.extend((i, ring, planes) for ring, planes, _ in cells)

    return _assemble(verts, faces_raw, n_planes, all_normals, all_offsets, bases, centres, rects, lo, hi, config)


def _assemble(verts, faces_raw, n_planes, all_normals, all_offsets, bases, centres, rects, lo, hi, config):
    points = np.array(verts.points)
    # Weld coincident vertices (four or more planes through one point).
    weld = neighbour_components(points, config.weld_tolerance)
    n_welded = int(weld.max()) + 1
    welded = np.zeros((n_welded, 3))
    welded[weld] = points
    plane_sets = [set() for _ in range(n_welded)]
    for old, new in enumerate(weld):
        plane_sets[new] |= verts.planes[old]

    # Prune cells that lie wholly outside their plane's enlarged support rectangle: a true face
    # lies where its points are, so such a cell can never be part of the model.
    faces, face_edges = [], []
    n_pruned = 0
    for plane, ring, planes in faces_raw:
        ring_w = [weld[v] for v in ring]
        keep = [k for k in range(len(ring_w)) if ring_w[k] != ring_w[(k + 1) % len(ring_w)]]
        ring_w = [ring_w[k] for k in keep]
        planes = [planes[k] for k in keep]
        if len(ring_w) < 3:
            continue
        uv = (welded[ring_w] - centres[plane]) @ bases[plane].T
        rect = rects[plane]
        if (uv[:, 0].max() < rect[0, 0] or uv[:, 0].min() > rect[0, 1]
                or uv[:, 1].max() < rect[1, 0] or uv[:, 1].min() > rect[1, 1]):
            n_pruned += 1
            continue
        x, y = uv[:, 0], uv[:, 1]
        x_next, y_next = np.concatenate([x[1:], x[:1]]), np.concatenate([y[1:], y[:1]])
        area = 0.5 * abs(float(x @ y_next - x_next @ y))
        if area < 1e-8:
            continue
        faces.append(Face(plane=plane, ring=np.array(ring_w), corners=np.array(ring_w), area=area))
        face_edges.append(planes)

    # Atomic segments: on each line (plane pair), cut every edge at every vertex on that line.
    by_line: dict = {}
    for f, (face, planes) in enumerate(zip(faces, face_edges)):
        ring = face.ring
        for k in range(len(ring)):
            other = planes[k]
            key = (min(face.plane, other), max(face.plane, other))
            by_line.setdefault(key, []).append((f, k))
    # Vertices on each line: a welded vertex lies on every pair of the planes it was made from.
    on_line: dict = {key: [] for key in by_line}
    for v, planes_of_v in enumerate(plane_sets):
        members = sorted(int(p) for p in planes_of_v)
        for x in range(len(members)):
            for y in range(x + 1, len(members)):
                found = on_line.get((members[x], members[y]))
                if found is not None:
                    found.append(v)
    new_rings = [[[] for _ in range(len(face.ring))] for face in faces]
    segment_faces: dict = {}
    line_directions = np.cross(all_normals[:, None, :], all_normals[None, :, :])
    for key, entries in by_line.items():
        p, q = key
        direction = line_directions[p, q] / np.linalg.norm(line_directions[p, q])
        cand = np.array(on_line.get(key, []), dtype=np.int64)
        t_cand = welded[cand] @ direction
        by_t = np.argsort(t_cand, kind="stable")
        t_sorted, cand_sorted = t_cand[by_t], cand[by_t].tolist()
        # Every edge of this line at once: its end parameters, then the vertices strictly
        # between them as a slice of the line's sorted vertices.
        starts = np.array([faces[f].ring[k] for f, k in entries])
        ends = np.array([faces[f].ring[(k + 1) % len(faces[f].ring)] for f, k in entries])
        t_start, t_end = welded[starts] @ direction, welded[ends] @ direction
        first = np.searchsorted(t_sorted, np.minimum(t_start, t_end) + 1e-9, side="right")
        stop = np.searchsorted(t_sorted, np.maximum(t_start, t_end) - 1e-9, side="left")
        backwards = t_end < t_start
        for (f, k), a, b, lo_i, hi_i, back in zip(entries, starts.tolist(), ends.tolist(), first.tolist(), stop.tolist(), backwards.tolist()):
            between = cand_sorted[lo_i:hi_i] if hi_i > lo_i else []
            if back:
                between = between[::-1]
            chain = [a] + between + [b]
            new_rings[f][k] = chain[:-1]
            for s in range(len(chain) - 1):
                seg = (min(chain[s], chain[s + 1]), max(chain[s], chain[s + 1]))
                segment_faces.setdefault(seg, []).append(f)
    for f, face in enumerate(faces):
        face.ring = np.array([v for part in new_rings[f] for v in part], dtype=np.int64)
    segments = np.array(list(segment_faces.keys()), dtype=np.int64).reshape(-1, 2)
    seg_faces = [sorted(set(v)) for v in segment_faces.values()]
    lengths = np.linalg.norm(welded[segments[:, 0]] - welded[segments[:, 1]], axis=1) if len(segments) else np.zeros(0)
    return CandidateSet(
        vertices=welded,
        faces=faces,
        segments=segments,
        segment_faces=seg_faces,
        normals=all_normals[:n_planes],
        offsets=all_offsets[:n_planes],
        box=np.stack([lo, hi]),
        n_pruned=n_pruned,
        segment_length=lengths,
    )
