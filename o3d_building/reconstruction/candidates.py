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

The clipping and cutting are `arrangement`'s; here the support rectangles and lines that limit
the cuts, then the welding, pruning and atomic segments of its cells.

All coordinates are in the recentred local frame (metres).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ReconstructionFailed
from ..geometry.polygons import _plane_basis, neighbour_components
from .arrangement import Cells, TooManyCells, arrangement, codes_of, ring_next, triplets_of

__all__ = ["CandidateConfig", "CandidateSet", "Face", "generate_candidates", "refined_selection"]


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
    max_faces : int
        Most candidate faces an arrangement may have: past it the arrangement is given up
        (`ArrangementTooLarge`). 10 000: the real sets' largest has 1 526, City3D's large
        block 1 722; a face-selection MILP of 10 000 faces does not solve in seconds, and an
        arrangement past it can take a minute to build (many planes of a noisy, cluttered
        cloud, all cut by all: its cost grows with planes cubed).
    """

    box_padding: float = 0.05
    margin: float = 1.0
    weld_tolerance: float = 0.02
    max_faces: int = 10_000


class ArrangementTooLarge(ReconstructionFailed):
    """An arrangement past `CandidateConfig.max_faces` candidate faces."""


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
    segment_face_start : (E + 1,) int64
        Segment e's faces are ``segment_face_ids[segment_face_start[e]:segment_face_start[e + 1]]``.
    segment_face_ids : (K,) int64
        The faces meeting at each segment, segment after segment, each segment's in ascending
        order (`segment_faces` gives them as lists).
    normals : (P, 3) float64
        Plane normals, indexed by ``Face.plane``.
    offsets : (P,) float64
    box : (2, 3) float64
        Lower and upper corner of the enlarged bounding box.
    """

    vertices: np.ndarray
    faces: list
    segments: np.ndarray
    segment_face_start: np.ndarray
    segment_face_ids: np.ndarray
    normals: np.ndarray
    offsets: np.ndarray
    box: np.ndarray
    n_pruned: int = 0
    segment_length: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __len__(self) -> int:
        return len(self.faces)

    @property
    def segment_faces(self) -> list:
        """Faces meeting at each segment: E lists of face indices."""
        ids, start = self.segment_face_ids.tolist(), self.segment_face_start.tolist()
        return [ids[start[k]:start[k + 1]] for k in range(len(start) - 1)]

    @property
    def segment_of_entry(self) -> np.ndarray:
        """(K,) the segment of each entry of ``segment_face_ids``."""
        return np.repeat(np.arange(len(self.segment_face_start) - 1), np.diff(self.segment_face_start))


def _box_planes(lo: np.ndarray, hi: np.ndarray):
    normals, offsets = [], []
    for axis in range(3):
        n = np.zeros(3)
        n[axis] = 1.0
        normals += [n, n.copy()]
        offsets += [-lo[axis], -hi[axis]]
    return np.array(normals), np.array(offsets)


def _intervals(points, directions, centres, bases, rects):
    """Parameter intervals (lo, hi), (L,) each, of L lines ``points + t * directions`` inside a
    rectangle of a plane each (centres (L, 3), bases (L, 2, 3), rects (L, 2, 2): lo / hi per
    basis axis); empty where lo > hi (a line parallel to an axis and outside the rectangle's
    extent along it is empty)."""
    lo_t = np.full(len(points), -np.inf)
    hi_t = np.full(len(points), np.inf)
    for axis in range(2):
        p = np.einsum("ij,ij->i", points - centres, bases[:, axis])
        q = np.einsum("ij,ij->i", directions, bases[:, axis])
        lo, hi = rects[:, axis, 0], rects[:, axis, 1]
        parallel = np.abs(q) < 1e-12
        safe = np.where(parallel, 1.0, q)
        t1, t2 = (lo - p) / safe, (hi - p) / safe
        outside = parallel & ((p < lo) | (p > hi))
        lo_t = np.where(parallel, lo_t, np.maximum(lo_t, np.minimum(t1, t2)))
        hi_t = np.where(parallel, hi_t, np.minimum(hi_t, np.maximum(t1, t2)))
        lo_t, hi_t = np.where(outside, np.inf, lo_t), np.where(outside, -np.inf, hi_t)
    return lo_t, hi_t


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
    bases, centres, rects = _support_rectangles(normals, support, config.margin)
    lines = _pair_lines(normals, offsets, bases, centres, rects)
    try:
        cut = arrangement(all_normals, all_offsets, n_planes, bases, lines, (lo, hi), config.max_faces)
    except TooManyCells:
        raise ArrangementTooLarge(
            f"the arrangement of {n_planes} planes has more than {config.max_faces} candidate faces "
            "(raise CandidateConfig.max_faces, or PlaneConfig.min_support / distance for fewer planes)") from None
    return _assemble(*cut, n_planes, all_normals, all_offsets, bases, centres, rects, lo, hi, config)


def _support_rectangles(normals: np.ndarray, support: list, margin: float):
    """Per plane: its (2, 3) in-plane basis, the centre of its support and the (2, 2) rectangle
    (u and v ranges) of that support grown by ``margin`` metres."""
    bases, centres, rects = [], [], []
    for normal, pts in zip(normals, support):
        basis = _plane_basis(normal)
        pts = np.asarray(pts, dtype=np.float64)
        centre = pts.mean(axis=0) if len(pts) else np.zeros(3)
        uv = (pts - centre) @ basis.T if len(pts) else np.zeros((1, 2))
        bases.append(basis)
        centres.append(centre)
        rects.append(np.stack([uv.min(axis=0) - margin, uv.max(axis=0) + margin], axis=1))
    return bases, centres, rects


def _pair_lines(normals: np.ndarray, offsets: np.ndarray, bases: list, centres: list, rects: list) -> dict:
    """Every pair's intersection line once, ``(i, j) -> (point, direction, (t_lo, t_hi))`` for
    i < j: direction n_i x n_j, the point of the line nearest the origin, and the interval of
    it inside both support rectangles (pairs whose rectangles the line does not cross left out)."""
    n_planes = len(normals)
    directions = np.cross(normals[:, None, :], normals[None, :, :])
    lengths = np.linalg.norm(directions, axis=2)
    safe_lengths = np.where(lengths > 1e-6, lengths, 1.0)[..., None]  # parallel pairs are skipped below
    units = directions / safe_lengths
    # With U = n_i x n_j, x = (c_i (n_j x U) + c_j (U x n_i)) / |U|^2 solves n.x = c for both
    # planes (c = -d); in terms of the unit u = U / |U| that is a division by |U|.
    line_points = (-offsets[:, None, None] * np.cross(normals[None, :, :], units)
                   - offsets[None, :, None] * np.cross(units, normals[:, None, :])) / safe_lengths
    first, second = np.triu_indices(n_planes, 1)
    crossing = lengths[first, second] >= 1e-6
    first, second = first[crossing], second[crossing]
    u, point = units[first, second], line_points[first, second]
    lo_a, hi_a = _intervals(point, u, np.asarray(centres)[first], np.asarray(bases)[first], np.asarray(rects)[first])
    lo_b, hi_b = _intervals(point, u, np.asarray(centres)[second], np.asarray(bases)[second], np.asarray(rects)[second])
    lo_t, hi_t = np.maximum(lo_a, lo_b), np.minimum(hi_a, hi_b)
    meets = lo_t <= hi_t
    return {(i, j): (p, d, (lo, hi)) for i, j, p, d, lo, hi in zip(
        first[meets].tolist(), second[meets].tolist(), point[meets].tolist(), u[meets].tolist(),
        lo_t[meets].tolist(), hi_t[meets].tolist())}


def refined_selection(coarse: CandidateSet, selected: np.ndarray, fine: CandidateSet, chunk: int = 200_000) -> np.ndarray:
    """A selection of ``coarse`` carried onto ``fine``, an arrangement of the same planes with
    more cuts (a wider support margin): each face of ``fine`` whose interior point lies in a
    selected face of ``coarse`` on its plane.

    Each cell of a wider arrangement lies within one cell of a narrower one (both split the
    same convex cells by the same planes, the wider one wherever the narrower one does), so a
    closed selection stays closed: the search's warm start.

    Parameters
    ----------
    coarse, fine : CandidateSet
    selected : (F_coarse,) bool
    chunk : int
        Face pairs tested at once (memory: about 100 bytes a pair).

    Returns
    -------
    (F_fine,) bool
    """
    out = np.zeros(len(fine.faces), dtype=bool)
    kept = np.flatnonzero(selected)
    if not len(kept) or not len(fine.faces):
        return out
    fine_plane = np.array([f.plane for f in fine.faces], dtype=np.int64)
    ids, size = _corner_ids(fine.faces)
    inside = np.add.reduceat(fine.vertices[ids], np.cumsum(size) - size, axis=0) / size[:, None]
    corners = coarse.vertices[padded_corners([coarse.faces[k] for k in kept])]  # (S, C, 3)
    edges = np.roll(corners, -1, axis=1) - corners
    kept_plane = np.array([coarse.faces[k].plane for k in kept], dtype=np.int64)
    # Every (kept coarse face, fine face of its plane) pair, the fine faces grouped by plane.
    order = np.argsort(fine_plane, kind="stable")
    n_planes = int(max(fine_plane.max(), kept_plane.max())) + 1
    count = np.bincount(fine_plane, minlength=n_planes)
    first = np.cumsum(count) - count
    per = count[kept_plane]
    pair_kept = np.repeat(np.arange(len(kept)), per)
    pair_fine = order[np.repeat(first[kept_plane] - np.cumsum(per) + per, per) + np.arange(per.sum())]
    normals = coarse.normals[kept_plane]
    for lo in range(0, len(pair_kept), chunk):
        s, f = pair_kept[lo:lo + chunk], pair_fine[lo:lo + chunk]
        side = np.einsum("pcx,px->pc", np.cross(edges[s], inside[f][:, None, :] - corners[s]), normals[s])
        out[f[(side >= -1e-9).all(axis=1)]] = True
    return out


def _corner_ids(faces: list) -> tuple[np.ndarray, np.ndarray]:
    """The faces' corner vertex ids one face after another, and each face's count."""
    size = np.array([len(f.corners) for f in faces], dtype=np.int64)
    return np.concatenate([f.corners for f in faces]).astype(np.int64), size


def padded_corners(faces: list) -> np.ndarray:
    """(F, K) int64: each face's corner vertex ids, padded to the most corners by repeating its
    last. A padded edge has no length: an inside test over the edges excludes nothing by it."""
    ids, size = _corner_ids(faces)
    end = np.cumsum(size)
    return ids[np.minimum((end - size)[:, None] + np.arange(size.max()), end[:, None] - 1)]


def _assemble(cells, vertex_codes, points, n_planes, all_normals, all_offsets, bases, centres, rects, lo, hi, config):
    """The `CandidateSet` of the raw cells (`_arrangement`): vertices welded, cells outside their
    plane's support pruned, edges cut into atomic segments, each segment with the faces on it."""
    if not len(cells.plane):
        return CandidateSet(vertices=np.zeros((0, 3)), faces=[], segments=np.zeros((0, 2), dtype=np.int64),
                            segment_face_start=np.zeros(1, dtype=np.int64), segment_face_ids=np.zeros(0, dtype=np.int64),
                            normals=all_normals[:n_planes], offsets=all_offsets[:n_planes], box=np.stack([lo, hi]))
    by_code = np.argsort(vertex_codes)
    ids = by_code[np.searchsorted(vertex_codes[by_code], codes_of(cells.triplet, cells.n_all))]
    weld, welded, rings = _welded_rings(points, ids, cells, config)
    ring_flat, edge_flat, following, face_plane, lengths, area, n_pruned = _pruned(welded, rings, bases, centres, rects)
    face_of_entry = np.repeat(np.arange(len(face_plane)), lengths)
    triplets = triplets_of(vertex_codes, cells.n_all)
    chain, chain_edge, last, edge_order = _edge_chains(triplets, weld, welded, ring_flat, edge_flat, following, face_plane,
                                                       face_of_entry, all_normals)
    segments, pairs, traversals, new_rings = _segments(chain, chain_edge, last, edge_order, face_of_entry, len(welded),
                                                       len(face_plane))
    corner_bounds = np.concatenate([[0], np.cumsum(lengths)])
    corners = [ring_flat[corner_bounds[f]:corner_bounds[f + 1]] for f in range(len(face_plane))]
    faces, bounds, pair_face = _faces_on_segments(new_rings, corners, pairs, traversals, face_plane, area, len(segments))
    seg_lengths = np.linalg.norm(welded[segments[:, 0]] - welded[segments[:, 1]], axis=1) if len(segments) else np.zeros(0)
    return CandidateSet(
        vertices=welded,
        faces=faces,
        segments=segments,
        segment_face_start=bounds.astype(np.int64),
        segment_face_ids=pair_face.astype(np.int64),
        normals=all_normals[:n_planes],
        offsets=all_offsets[:n_planes],
        box=np.stack([lo, hi]),
        n_pruned=n_pruned,
        segment_length=seg_lengths,
    )


def _welded_rings(points, ids, raw: Cells, config):
    """Coincident vertices welded (four or more planes through one point): the (V,) weld map,
    the (W, 3) welded vertices, and every ring of every raw cell with at least three corners
    left in one flat array (cell after cell) with the plane of the edge that starts at each
    entry: ``(ring, edge plane, owner cell, cell plane, cells kept, lengths, starts, following)``.
    ``points`` (V, 3) are the vertices, ``ids`` (M,) the vertex ids of ``raw``'s ring entries."""
    weld = neighbour_components(points, config.weld_tolerance)
    welded = np.zeros((int(weld.max()) + 1, 3))
    welded[weld] = points
    n_raw, lengths, edge_flat, cell_plane = len(raw.plane), raw.length, raw.edge, raw.plane
    owner = np.repeat(np.arange(n_raw), lengths)
    ring_flat = weld[ids]
    following = ring_next(raw.starts(), lengths)
    # Welding can make an edge's two ends one vertex: that edge goes.
    keep = ring_flat != ring_flat[following]
    lengths = np.bincount(owner[keep], minlength=n_raw)
    keep &= lengths[owner] >= 3
    ring_flat, edge_flat, owner = ring_flat[keep], edge_flat[keep], owner[keep]
    cells = np.flatnonzero(lengths >= 3)
    lengths = lengths[cells]
    starts = np.cumsum(lengths) - lengths
    following = ring_next(starts, lengths)
    return weld, welded, (ring_flat, edge_flat, owner, cell_plane, cells, lengths, starts, following)


def _pruned(welded, rings, bases, centres, rects):
    """The cells left after those wholly outside their plane's enlarged support rectangle (a true
    face lies where its points are, so such a cell can never be part of the model) and those
    without area went: their flat rings, edge planes and successors, their planes, lengths and
    areas, and the number pruned."""
    ring_flat, edge_flat, owner, cell_plane, cells, lengths, starts, following = rings
    plane_of_entry = cell_plane[owner]
    rel = welded[ring_flat] - np.asarray(centres)[plane_of_entry]
    basis = np.asarray(bases)[plane_of_entry]
    x = np.einsum("ij,ij->i", rel, basis[:, 0])
    y = np.einsum("ij,ij->i", rel, basis[:, 1])
    rect = np.asarray(rects)[cell_plane[cells]]
    outside = ((np.maximum.reduceat(x, starts) < rect[:, 0, 0]) | (np.minimum.reduceat(x, starts) > rect[:, 0, 1])
               | (np.maximum.reduceat(y, starts) < rect[:, 1, 0]) | (np.minimum.reduceat(y, starts) > rect[:, 1, 1]))
    area = 0.5 * np.abs(np.add.reduceat(x * y[following], starts) - np.add.reduceat(x[following] * y, starts))
    accepted = ~outside & (area >= 1e-8)
    entry_ok = np.repeat(accepted, lengths)
    ring_flat, edge_flat, following = ring_flat[entry_ok], edge_flat[entry_ok], following[entry_ok]
    # Positions of the kept entries after the filter: a kept cell keeps all its entries.
    renumber = np.cumsum(entry_ok) - 1
    return (ring_flat, edge_flat, renumber[following], cell_plane[cells[accepted]], lengths[accepted], area[accepted],
            int(outside.sum()))


def _edge_chains(triplets, weld, welded, ring_flat, edge_flat, following, face_plane, face_of_entry, all_normals):
    """Each edge cut at every vertex on its line (plane pair): the chain of each edge (its start,
    the vertices strictly between its ends in its direction, its end), flat, with the edge of
    each chain entry, whether the entry is its edge's last, and the edges in line order.

    Lines are taken in the order of their first edge, edges in ring order, so that segments
    come out in a fixed order."""
    n_all = len(all_normals)
    line_a = np.minimum(face_plane[face_of_entry], edge_flat)
    line_b = np.maximum(face_plane[face_of_entry], edge_flat)
    keys, first_entry, line_of_entry = np.unique(line_a * n_all + line_b, return_index=True, return_inverse=True)
    rank = np.empty(len(keys), dtype=np.int64)
    rank[np.argsort(first_entry, kind="stable")] = np.arange(len(keys))
    line_of_entry = rank[line_of_entry.reshape(-1)]
    keys = keys[np.argsort(first_entry, kind="stable")]
    # Vertices on each line: a welded vertex lies on every pair of the planes it was made from.
    entry_line, entry_vertex = _vertices_on_lines(triplets, weld, len(welded), keys, n_all)
    line_p, line_q = np.divmod(keys, n_all)
    line_directions = np.cross(all_normals[line_p], all_normals[line_q])
    line_directions /= np.linalg.norm(line_directions, axis=1)[:, None]
    # Along each line, its vertices in order (ties by vertex id), line after line.
    entry_t = np.einsum("ij,ij->i", welded[entry_vertex], line_directions[entry_line])
    by_t = np.lexsort((entry_vertex, entry_t, entry_line))
    entry_line, entry_vertex, entry_t = entry_line[by_t], entry_vertex[by_t], entry_t[by_t]
    line_offset = np.searchsorted(entry_line, np.arange(len(keys)), "left")
    edge_order = np.argsort(line_of_entry, kind="stable")
    edge_start, edge_end = ring_flat[edge_order], ring_flat[following[edge_order]]
    edge_line = line_of_entry[edge_order]
    t_start = np.einsum("ij,ij->i", welded[edge_start], line_directions[edge_line])
    t_end = np.einsum("ij,ij->i", welded[edge_end], line_directions[edge_line])
    # The vertices strictly inside each edge (past a 1e-9 m tolerance at both ends).
    first = _count_on_line(entry_line, entry_t, edge_line, np.minimum(t_start, t_end) + 1e-9, inclusive=True)
    stop = _count_on_line(entry_line, entry_t, edge_line, np.maximum(t_start, t_end) - 1e-9, inclusive=False)
    between_first = first + line_offset[edge_line]
    between_count = np.maximum(stop - first, 0)
    backwards = t_end < t_start
    chain_length = between_count + 2
    chain_edge = np.repeat(np.arange(len(edge_order)), chain_length)
    step = np.arange(len(chain_edge)) - np.repeat(np.cumsum(chain_length) - chain_length, chain_length)
    inner = np.clip(step - 1, 0, None)
    along = np.where(backwards[chain_edge], between_first[chain_edge] + between_count[chain_edge] - 1 - inner,
                     between_first[chain_edge] + inner)
    chain = np.where(step == 0, edge_start[chain_edge],
                     np.where(step == chain_length[chain_edge] - 1, edge_end[chain_edge],
                              entry_vertex[np.clip(along, 0, max(len(entry_vertex) - 1, 0))] if len(entry_vertex) else 0))
    return chain, chain_edge, step == chain_length[chain_edge] - 1, edge_order


def _segments(chain, chain_edge, last, edge_order, face_of_entry, n_welded: int, n_faces: int):
    """Atomic segments from the edge chains: consecutive chain entries of one edge, numbered in
    order of first appearance; the (segment, face) pairs with how often the face's ring runs
    along the segment; and each face's new ring (its edges' chains but their ends, in ring order)."""
    seg_a, seg_b = chain[:-1][~last[:-1]], chain[1:][~last[:-1]]
    seg_face = face_of_entry[edge_order][chain_edge[:-1][~last[:-1]]]
    seg_key = np.minimum(seg_a, seg_b) * n_welded + np.maximum(seg_a, seg_b)
    unique_keys, seg_first, seg_id = np.unique(seg_key, return_index=True, return_inverse=True)
    order = np.argsort(seg_first, kind="stable")
    renumber_seg = np.empty(len(order), dtype=np.int64)
    renumber_seg[order] = np.arange(len(order))
    seg_id = renumber_seg[seg_id.reshape(-1)]
    unique_keys = unique_keys[order]
    segments = np.column_stack([unique_keys // n_welded, unique_keys % n_welded]).astype(np.int64).reshape(-1, 2)
    pairs, traversals = np.unique(seg_id * max(n_faces, 1) + seg_face, return_counts=True)
    ring_entries = ~last
    ring_edge = edge_order[chain_edge[ring_entries]]
    new_ring = chain[ring_entries][np.argsort(ring_edge, kind="stable")]
    ring_bounds = np.concatenate([[0], np.cumsum(np.bincount(face_of_entry[ring_edge], minlength=n_faces))])
    return segments, pairs, traversals, [new_ring[ring_bounds[f]:ring_bounds[f + 1]] for f in range(n_faces)]


def _faces_on_segments(rings, corners, pairs, traversals, face_plane, area, n_segments: int):
    """The candidate `Face` list and, per segment, the faces on it (CSR: bounds, face ids).

    A ring that runs along a segment both ways folds back on itself (a, b, a): welding closed a
    sliver next to it. The fold is no border (left in, that segment would have three faces of
    one plane and no closed model could pass it); a face that is all fold goes."""
    n_faces = len(face_plane)
    alive = np.ones(n_faces, dtype=bool)
    folded = traversals % 2 == 0
    if folded.any():
        for f in np.unique(pairs[folded] % max(n_faces, 1)).tolist():
            rings[f] = np.asarray(_unfolded(rings[f].tolist()), dtype=np.int64)
            kept_corners = set(rings[f].tolist())
            corners[f] = np.asarray(_unfolded([v for v in corners[f].tolist() if v in kept_corners]), dtype=np.int64)
            alive[f] = len(rings[f]) >= 3 and len(corners[f]) >= 3
        pairs = pairs[~folded]
    renumber_face = np.cumsum(alive) - 1
    pair_seg, pair_face = pairs // max(n_faces, 1), pairs % max(n_faces, 1)
    pair_seg, pair_face = pair_seg[alive[pair_face]], renumber_face[pair_face[alive[pair_face]]]
    bounds = np.searchsorted(pair_seg, np.arange(n_segments + 1))
    faces = [Face(plane=int(face_plane[f]), ring=rings[f], corners=corners[f], area=float(area[f]))
             for f in np.flatnonzero(alive).tolist()]
    return faces, bounds, pair_face


def _unfolded(ring: list) -> list:
    """A ring of vertex ids without folds: where a vertex's two neighbours are one vertex
    (a, b, a), the tip b and the second a go, until none is left (or fewer than three)."""
    ring = list(ring)
    k = 0
    while len(ring) >= 3 and k < len(ring):
        n = len(ring)
        if ring[(k - 1) % n] != ring[(k + 1) % n]:
            k += 1
            continue
        for gone in sorted({k, (k + 1) % n}, reverse=True):
            del ring[gone]
        k = max(k - 2, 0)  # the fold's removal may expose another just before it
    return ring


def _vertices_on_lines(triplets: np.ndarray, weld: np.ndarray, n_welded: int, keys: np.ndarray, n_all: int):
    """(line, welded vertex) of every vertex on every line of ``keys`` (plane pairs ``p * n_all + q``,
    p < q): a vertex lies on each pair of the planes it was made from, and a welded vertex on
    each pair of its originals' planes together."""
    pair_keys = np.concatenate([triplets[:, 0] * n_all + triplets[:, 1], triplets[:, 0] * n_all + triplets[:, 2],
                                triplets[:, 1] * n_all + triplets[:, 2]])
    pair_vertex = np.tile(weld, 3)
    merged = np.flatnonzero(np.bincount(weld, minlength=n_welded) > 1)
    if len(merged):
        # Four or more planes through one point: pairs across its triplets too (rare, so in Python).
        originals = {}
        for old in np.flatnonzero(np.isin(weld, merged)).tolist():
            originals.setdefault(int(weld[old]), set()).update(triplets[old].tolist())
        extra = [(v, p * n_all + q) for v, planes in originals.items()
                 for p in planes for q in planes if p < q]
        pair_vertex = np.concatenate([pair_vertex, np.array([v for v, _ in extra], dtype=np.int64)])
        pair_keys = np.concatenate([pair_keys, np.array([k for _, k in extra], dtype=np.int64)])
    # A plane id of -1 (an edge whose plane `arrangement` could not name) makes no line.
    valid = pair_keys >= 0
    unique = np.unique(pair_vertex[valid] * (n_all * n_all) + pair_keys[valid])
    pair_vertex, pair_keys = np.divmod(unique, n_all * n_all)
    key_order = np.argsort(keys)
    position = np.clip(np.searchsorted(keys[key_order], pair_keys), 0, max(len(keys) - 1, 0))
    found = keys[key_order][position] == pair_keys
    return key_order[position[found]], pair_vertex[found]


def _count_on_line(entry_line, entry_t, query_line, query_t, inclusive: bool) -> np.ndarray:
    """For each query, how many entries on its line lie before it: ``t < query_t`` (``<=`` when
    inclusive), as ``np.searchsorted`` on each line's own sorted entries would count."""
    n = len(entry_t)
    # A tie sorts the entry first when inclusive, the query first otherwise.
    kind = np.concatenate([np.full(n, 0 if inclusive else 1), np.full(len(query_t), 1 if inclusive else 0)])
    order = np.lexsort((kind, np.concatenate([entry_t, query_t]), np.concatenate([entry_line, query_line])))
    is_entry = order < n
    before = np.cumsum(is_entry) - is_entry
    count = np.empty(len(query_t), dtype=np.int64)
    count[order[~is_entry] - n] = before[~is_entry]
    return count - np.searchsorted(entry_line, query_line, "left")
