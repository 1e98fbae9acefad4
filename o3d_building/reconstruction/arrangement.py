"""The plane arrangement of stage 3: each plane clipped to the box and cut into convex cells by the others.

Plane i is cut by plane j only where their intersection line passes through both planes' support
rectangles (``lines``, from `candidates`), and only the cells that the line crosses there. Every
vertex is the meeting point of three planes (box faces count as planes), a function of that
triplet alone, so that cells that meet share vertices exactly.

The cutting is done for all planes at once, in rounds: in round r each plane is cut by its r-th
cutting plane (ascending), every cell of every plane in a few array operations. The cells and the
vertices come out numbered as cutting one plane after another, cell after cell, would number
them, so that the arrangement does not depend on how the work is batched. Before, a Python loop
per cell and cutting plane did it (in plain floats): the 183 arrangements that the 93 real
buildings' searches ask for took 3.15 s, now 2.60 s (the median arrangement 0.97 of its time);
City3D's large block's six, 0.82 -> 0.41 s; every one the same to the bit (`python
benchmarks/arrangement_ab.py --base a927fb8 --large`). A round costs a fixed few hundred
microseconds of array calls, so the small arrangements gain least.

All coordinates are in the recentred local frame (metres).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Cells", "TooManyCells", "arrangement", "codes_of", "triplets_of", "meeting_points", "ring_next"]

# Metres: a vertex this near a cutting plane lies on it.
_ON_PLANE = 1e-9


class TooManyCells(Exception):
    """Raised by `arrangement` past its ``max_cells``: (the planes' count, the limit)."""


def codes_of(triplets: np.ndarray, n_all: int) -> np.ndarray:
    """(T,) int64 key of each sorted plane triplet ((T, 3), of ``n_all`` planes; -1, an edge
    whose plane `_clipped_to_box` could not name, allowed)."""
    base = n_all + 1
    return ((triplets[:, 0] + 1) * base + triplets[:, 1] + 1) * base + triplets[:, 2] + 1


def triplets_of(codes: np.ndarray, n_all: int) -> np.ndarray:
    """(T, 3) int64: the sorted plane triplets of `codes_of`'s keys."""
    base = n_all + 1
    return np.stack([codes // (base * base), (codes // base) % base, codes % base], axis=1) - 1


def meeting_points(triplets: np.ndarray, normals: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(T, 3): where each sorted triplet of planes meets (n.x = -d for the three) by Cramer's
    rule; a near-singular triplet goes to np.linalg.solve, which raises where it is singular."""
    planes = normals[triplets]  # (T, 3, 3): the triplet's normals, one a row
    (ax, ay, az), (bx, by, bz), (cx, cy, cz) = (planes[:, k].T for k in range(3))
    da, db, dc = (-offsets[triplets]).T
    # The cross products b x c, c x a, a x b.
    bc = (by * cz - bz * cy, bz * cx - bx * cz, bx * cy - by * cx)
    ca = (cy * az - cz * ay, cz * ax - cx * az, cx * ay - cy * ax)
    ab = (ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx)
    det = ax * bc[0] + ay * bc[1] + az * bc[2]
    singular = np.abs(det) < 1e-12
    safe = np.where(singular, 1.0, det)
    points = np.stack([(da * bc[k] + db * ca[k] + dc * ab[k]) / safe for k in range(3)], axis=1)
    for t in np.flatnonzero(singular).tolist():
        points[t] = np.linalg.solve(normals[triplets[t]], -offsets[triplets[t]])
    return points


# Pairs of box planes (indices after the supporting planes) that meet in a box edge.
_BOX_EDGE_PAIRS = np.array([(a, b) for a in range(6) for b in range(a + 1, 6) if a // 2 != b // 2])


def ring_next(start: np.ndarray, length: np.ndarray) -> np.ndarray:
    """(sum of length,) the index of each flat ring entry's successor, the last of a ring
    wrapping to its first (rings at ``start``, ``length`` entries each, back to back)."""
    following = np.arange(int(length.sum())) + 1
    following[start + length - 1] = start
    return following


def _shared_plane(a: np.ndarray, b: np.ndarray, own: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Of two vertices' (K, 3) plane triplets, the planes both lie on but ``own`` (K,): whether
    each pair has one, and the smallest such plane, (K,) each. Also which entries of ``a``
    they are, (K, 3) bool."""
    shared = (a[:, :, None] == b[:, None, :]).any(axis=2) & (a != own[:, None])
    return shared.any(axis=1), np.where(shared, a, np.iinfo(np.int64).max).min(axis=1), shared


def _box_edge_crossings(n_planes: int, normals: np.ndarray, offsets: np.ndarray, lo, hi):
    """Where each plane meets the box's twelve edges (each the meeting of two box planes of
    different axes): (P, 12, 3) points, nan where the plane runs parallel to the edge, and
    (P, 12) whether the point lies on the box. All planes at once (one batched solve)."""
    pairs = _BOX_EDGE_PAIRS + n_planes
    triplets = np.concatenate([np.repeat(np.arange(n_planes), len(pairs))[:, None], np.tile(pairs, (n_planes, 1))], axis=1)
    matrices = normals[triplets]
    solvable = np.abs(np.linalg.det(matrices)) >= 1e-12
    points = np.full((len(triplets), 3), np.nan)
    points[solvable] = np.linalg.solve(matrices[solvable], -offsets[triplets[solvable]][..., None])[..., 0]
    inside = solvable & np.all(points >= lo - 1e-9, axis=1) & np.all(points <= hi + 1e-9, axis=1)
    return points.reshape(n_planes, len(pairs), 3), inside.reshape(n_planes, len(pairs))


def _clipped_to_box(n_planes: int, bases: list, crossings):
    """Every plane inside the box: the (K, 3) triplets of the box edges each crosses, plane after
    plane in box-edge order (the vertices they make), and the convex ring of each plane that
    crosses three or more (counter-clockwise about its normal): (C,) planes, (C,) lengths, the
    rings' (M, 3) triplets and the plane of each ring edge, ring after ring."""
    points, inside = crossings  # (P, 12, 3), (P, 12)
    n_edges = len(_BOX_EDGE_PAIRS)
    plane = np.repeat(np.arange(n_planes), n_edges)[inside.reshape(-1)]
    made = np.column_stack([plane, np.tile(_BOX_EDGE_PAIRS, (n_planes, 1))[inside.reshape(-1)] + n_planes])  # sorted
    count = inside.sum(axis=1)
    ringed = np.flatnonzero(count >= 3)
    # Each ring's corners by their angle about the corners' centroid in the plane's frame.
    kept = inside[ringed]
    corners = np.where(kept[..., None], points[ringed], 0.0)
    centre = corners.sum(axis=1) / count[ringed][:, None]
    uv = np.einsum("pkx,pax->pka", corners - centre[:, None, :], np.asarray(bases).reshape(-1, 2, 3)[ringed])
    angle = np.where(kept, np.arctan2(uv[..., 1], uv[..., 0]), np.inf)
    order = np.argsort(angle, axis=1, kind="stable")
    length = count[ringed]
    slot = np.arange(n_edges) < length[:, None]
    box_edge = order[slot]  # ring after ring, each in angle order
    ring = np.column_stack([np.repeat(ringed, length), _BOX_EDGE_PAIRS[box_edge] + n_planes])
    following = ring_next(np.cumsum(length) - length, length)
    # The plane two consecutive vertices share, but their own: the box plane of their edge.
    has, smallest, _ = _shared_plane(ring, ring[following], ring[:, 0])
    return made, ringed, length, ring, np.where(has, smallest, -1)


@dataclass
class Cells:
    """Every plane's convex cells, flat: grouped by plane (ascending), each plane's in the order
    that cutting them one plane after another leaves them; each cell's ring counter-clockwise
    about its plane's normal.

    Attributes
    ----------
    n_all : int
        Planes, the box's six (last) included.
    plane : (C,) int64
        Each cell's plane.
    length : (C,) int64
        Ring entries per cell.
    triplet : (M, 3) int64
        Each ring entry's vertex: the sorted triplet of planes it is the meeting point of.
    edge : (M,) int64
        The plane of the edge from each entry to the next (-1: none found).
    xyz : (M, 3) float64
        Each entry's position.
    """

    n_all: int
    plane: np.ndarray
    length: np.ndarray
    triplet: np.ndarray
    edge: np.ndarray
    xyz: np.ndarray

    def starts(self) -> np.ndarray:
        return np.cumsum(self.length) - self.length

    def entries(self, cells: np.ndarray) -> np.ndarray:
        """(K,) the flat entries of ``cells`` (ascending cell ids), cell after cell."""
        count = self.length[cells]
        return np.repeat(self.starts()[cells] - np.cumsum(count) + count, count) + np.arange(count.sum())


def _rounds(n_planes: int, lines: dict):
    """Each plane's cutting planes in ascending order, as rounds: (R, P) the plane that cuts
    plane i in round r (-1: none left), the line's (R, P, 3) point and direction and its
    (R, P, 2) allowed parameter interval."""
    pairs = sorted((i, j, line) for (a, b), line in lines.items() for i, j in ((a, b), (b, a)))
    count = np.bincount([i for i, _, _ in pairs], minlength=n_planes)
    rounds = int(count.max(initial=0))
    cutter = np.full((rounds, n_planes), -1, dtype=np.int64)
    point, direction = np.zeros((rounds, n_planes, 3)), np.zeros((rounds, n_planes, 3))
    allowed = np.zeros((rounds, n_planes, 2))
    if pairs:
        plane = np.array([i for i, _, _ in pairs])
        rank = np.arange(len(pairs)) - (np.cumsum(count) - count)[plane]
        cutter[rank, plane] = [j for _, j, _ in pairs]
        point[rank, plane] = [line[0] for _, _, line in pairs]
        direction[rank, plane] = [line[1] for _, _, line in pairs]
        allowed[rank, plane] = [line[2] for _, _, line in pairs]
    return cutter, point, direction, allowed


def arrangement(normals: np.ndarray, offsets: np.ndarray, n_planes: int, bases: list, lines: dict, box, max_cells: int):
    """The cells of ``n_planes`` planes (the first of ``normals``, (P + 6, 3), and ``offsets``,
    the box's six planes last) clipped to ``box`` ((lo, hi), (3,) each) and cut by each other
    where ``lines`` allows: ``(i, j) -> (point, direction, (t_lo, t_hi))`` for i < j, the line
    of the two planes (floats) and the interval of it where j may cut i and i cut j.

    Returns
    -------
    cells : Cells
    vertex_codes : (V,) int64
        The vertices' keys (`codes_of`), numbered as cutting one plane after another, cell after
        cell, would first make them (the box's crossings of a plane before its cuts).
    vertices : (V, 3) float64

    Raises
    ------
    TooManyCells
        Past ``max_cells`` cells on the planes up to one that a cut split (the planes before
        it counted whole), as cutting plane after plane would have found.
    """
    n_all = len(normals)
    crossings = _box_edge_crossings(n_planes, normals, offsets, *box)
    box_made, ringed, length, triplet, edge = _clipped_to_box(n_planes, bases, crossings)
    made, made_plane, made_round = [box_made], [box_made[:, 0]], [np.full(len(box_made), -1)]  # before any cut
    cells = Cells(n_all, ringed, length, triplet, edge, meeting_points(triplet, normals, offsets))
    cutter, point, direction, allowed = _rounds(n_planes, lines)
    was_cut = np.zeros(n_planes, dtype=bool)
    for r in range(len(cutter)):
        cells, crossing, crossing_plane, split_planes = _cut(cells, cutter[r], point[r], direction[r], allowed[r],
                                                             normals, offsets)
        made.append(crossing)
        made_plane.append(crossing_plane)
        made_round.append(np.full(len(crossing), r))
        was_cut[split_planes] = True
        if (was_cut & (np.cumsum(np.bincount(cells.plane, minlength=n_planes)) > max_cells)).any():
            raise TooManyCells(n_planes, max_cells)
    codes = codes_of(np.concatenate(made), n_all)
    order = np.lexsort((np.arange(len(codes)), np.concatenate(made_round), np.concatenate(made_plane)))
    unique, first = np.unique(codes[order], return_index=True)
    vertex_codes = unique[np.argsort(first)]
    return cells, vertex_codes, meeting_points(triplets_of(vertex_codes, n_all), normals, offsets)


def _cut(cells: Cells, cutter, point, direction, allowed, normals: np.ndarray, offsets: np.ndarray):
    """One round of `arrangement`: each cell of a plane i that plane j = ``cutter[i]`` passes
    through is split in two there, if the chord meets the line's ``allowed[i]`` interval
    (parameters along ``point[i] + t * direction[i]``) and leaves three vertices on each side;
    the halves (the side j's normal points to first) take the cell's place.

    Returns the cells; the (K, 3) triplets of the crossings made, cell after cell, edge after
    edge (a cell that j passes through makes them even where it stays whole), and their planes
    i; the planes of the cells split.
    """
    none = np.zeros(0, dtype=np.int64)
    active = np.flatnonzero(cutter[cells.plane] >= 0)
    count = cells.length[active]
    entry = cells.entries(active)
    j = np.repeat(cutter[cells.plane[active]], count)
    x, y, z = cells.xyz[entry].T
    nx, ny, nz = normals[j].T
    d = nx * x + ny * y + nz * z + offsets[j]
    start = np.cumsum(count) - count
    # Most cells lie wholly on one side of most planes: decide that before anything else.
    straddles = np.zeros(len(active), dtype=bool)
    if len(entry):
        straddles = (np.maximum.reduceat(d, start) > _ON_PLANE) & (np.minimum.reduceat(d, start) < -_ON_PLANE)
    if not straddles.any():
        return cells, np.zeros((0, 3), dtype=np.int64), none, none
    keep = np.repeat(straddles, count)
    cut = _Crossed(cells, active[straddles], entry[keep], d[keep], j[keep], normals, offsets)
    split = cut.splits(point, direction, allowed)
    made_plane = cut.plane[cut.cell_of[cut.cross]]
    if not split.any():
        return cells, cut.made, made_plane, none
    return _replaced(cells, cut.cells[split], cut.halves(split)), cut.made, made_plane, cells.plane[cut.cells[split]]


class _Crossed:
    """The cells a cutting plane passes through in one round, entry by entry: the side of it
    each vertex is on, the edges it crosses and the crossings' vertices."""

    def __init__(self, cells: Cells, crossed: np.ndarray, entry, d, j, normals, offsets):
        self.source, self.cells, self.entry, self.j = cells, crossed, entry, j
        self.count = cells.length[crossed]
        self.start = np.cumsum(self.count) - self.count
        self.cell_of = np.repeat(np.arange(len(crossed)), self.count)
        self.local = np.arange(len(entry)) - self.start[self.cell_of]
        self.plane = cells.plane[crossed]
        self.side = (d > _ON_PLANE).astype(np.int64) - (d < -_ON_PLANE)
        self.cross = self.side * self.side[ring_next(self.start, self.count)] < 0
        self.made = np.sort(np.column_stack([self.plane[self.cell_of], cells.edge[entry], j])[self.cross], axis=1)
        self.made_xyz = meeting_points(self.made, normals, offsets)

    def splits(self, point, direction, allowed) -> np.ndarray:
        """(len(cells),) bool: the cells split: their chord (the vertices on the plane and the
        crossings) has two ends and meets the allowed interval, and each side keeps three
        vertices."""
        zero = self.side == 0
        # The chord's points: the vertices on the plane and the crossings (never both at once).
        chord_at = np.concatenate([np.flatnonzero(zero), np.flatnonzero(self.cross)])
        line = self.plane[self.cell_of[chord_at]]
        px, py, pz = point[line].T
        dx, dy, dz = direction[line].T
        x, y, z = np.concatenate([self.source.xyz[self.entry[zero]], self.made_xyz]).T
        t_hi, t_lo = np.full(len(self.entry), -np.inf), np.full(len(self.entry), np.inf)
        t_hi[chord_at] = t_lo[chord_at] = (x - px) * dx + (y - py) * dy + (z - pz) * dz
        counts = np.add.reduceat(np.column_stack([zero, self.side >= 0, self.side <= 0]).astype(np.int64)
                                 + self.cross[:, None], self.start, axis=0)
        chord, positive, negative = counts.T
        lo, hi = allowed[self.plane].T
        return ((chord >= 2) & ~(np.maximum.reduceat(t_hi, self.start) < lo)
                & ~(np.minimum.reduceat(t_lo, self.start) > hi) & (positive >= 3) & (negative >= 3))

    def halves(self, split: np.ndarray):
        """The two halves of each split cell: its ring vertices on either side (those on the plane
        in both) with the crossings between, in ring order; per entry (triplet, xyz, edge plane,
        cell, 0 positive / 1 negative), half after half."""
        mine = split[self.cell_of]
        n = int(mine.sum())
        where = np.flatnonzero(mine)
        cross_at = np.cumsum(self.cross) - 1  # each entry's crossing among `made`, where it has one
        slot_triplet = np.empty((2 * n, 3), dtype=np.int64)
        slot_triplet[0::2] = self.source.triplet[self.entry[where]]
        slot_xyz = np.empty((2 * n, 3))
        slot_xyz[0::2] = self.source.xyz[self.entry[where]]
        crossed = self.cross[where]
        slot_triplet[1::2][crossed] = self.made[cross_at[where][crossed]]
        slot_xyz[1::2][crossed] = self.made_xyz[cross_at[where][crossed]]
        origin = np.column_stack([self.local[where], -self.local[where] - 1]).reshape(-1)  # k: vertex k; -k-1: edge k's crossing
        owner = np.repeat(self.cell_of[where], 2)
        side = self.side[where]
        positive = np.flatnonzero(np.column_stack([side >= 0, crossed]).reshape(-1))
        negative = np.flatnonzero(np.column_stack([side <= 0, crossed]).reshape(-1))
        take = np.concatenate([positive, negative])
        half = np.repeat([0, 1], [len(positive), len(negative)])
        edge = self._half_edges(slot_triplet[take], origin[take], owner[take], half)
        return slot_triplet[take], slot_xyz[take], edge, self.cells[owner[take]], half

    def _half_edges(self, triplet, origin, owner, half) -> np.ndarray:
        """The plane of each edge of the halves (entries half after half): an edge between the old
        ring's k-th and next vertex keeps its plane; the chord between two crossings is j's; a
        vertex and a crossing (made of i, the crossed edge's plane e and j) share e where the
        vertex lies on e and not on j, else j; two vertices share the plane (not i) they both
        lie on, j where j is one of them or they share none."""
        first = np.flatnonzero(np.diff(owner * 2 + half, prepend=-1) != 0)  # each half's first entry
        following = ring_next(first, np.diff(np.append(first, len(owner))))
        o_a, o_b = origin, origin[following]
        j = self.j[self.start[owner]]
        old = self.entry[self.start[owner]]  # the old ring's first entry
        edge = j.copy()
        consecutive = (o_a >= 0) & (o_b == (o_a + 1) % self.count[owner])  # an old edge, or part of one
        kept = np.flatnonzero(consecutive)
        edge[kept] = self.source.edge[old[kept] + o_a[kept]]
        one = np.flatnonzero((o_a < 0) ^ (o_b < 0))
        vertex = np.where((o_b < 0)[one][:, None], triplet[one], triplet[following[one]])
        crossed = self.source.edge[old[one] - np.minimum(o_a[one], o_b[one]) - 1]
        on_e = (vertex == crossed[:, None]).any(axis=1) & ~(vertex == j[one][:, None]).any(axis=1)
        edge[one] = np.where(on_e, crossed, j[one])
        two = np.flatnonzero((o_a >= 0) & (o_b >= 0) & ~consecutive)
        if len(two):
            a = triplet[two]
            has, smallest, shared = _shared_plane(a, triplet[following[two]], self.plane[owner[two]])
            edge[two] = np.where((shared & (a == j[two][:, None])).any(axis=1) | ~has, j[two], smallest)
        return edge


def _replaced(cells: Cells, split: np.ndarray, halves) -> Cells:
    """``cells`` with each cell of ``split`` replaced by its two ``halves`` (`_Crossed.halves`),
    in its place."""
    triplet, xyz, edge, source, half = halves
    whole = np.ones(len(cells.plane), dtype=bool)
    whole[split] = False
    whole = np.flatnonzero(whole)
    entry = cells.entries(whole)
    key = np.concatenate([np.repeat(whole * 2, cells.length[whole]), source * 2 + half])
    order = np.argsort(key, kind="stable")
    groups, length = np.unique(key[order], return_counts=True)
    return Cells(cells.n_all, cells.plane[groups // 2], length, np.concatenate([cells.triplet[entry], triplet])[order],
                 np.concatenate([cells.edge[entry], edge])[order], np.concatenate([cells.xyz[entry], xyz])[order])
