"""Walls and ground for scans that lack them (airborne LiDAR sees roofs, hardly any walls).

City3D's idea in our pipeline: vertical planes through the regularised roof outline and
through height jumps inside the roof, and a ground plane. They have no points, so they enter
the face selection with support of their own: *virtual points*, laid on a grid of the cloud's
spacing over the part of each plane a wall must occupy (from the ground up to the roof edge
above it; over the outline for the ground). With them, inferred planes are fitted, covered and
counted exactly as scanned ones, and the energy needs no special case.

Only what is missing is inferred: an outline segment that a detected vertical plane already
covers along at least ``observed_share`` of its length is left to the points, and a ground
plane is added only when no detected horizontal plane covers the bottom. Height jumps inside
the roof are sought in every scan: in a walled one (the one wall a viewpoint missed may be the
step between two roof heights) a jump between two roof planes that no detected wall stands on
gets its wall.
All coordinates are in the recentred local frame (metres).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import DegenerateInputError
from ..geometry.draws import random_subsets
from .outline import HULL_SAMPLE, OutlineConfig, Segment, filled_area, regularise, roof_outline
from ..io.footprints import footprint_polygon
from .planes import Plane

__all__ = ["WallConfig", "WallReport", "infer_walls", "estimate_ground"]


@dataclass(frozen=True)
class WallConfig:
    """Parameters of wall and ground inference.

    Attributes
    ----------
    mode : str
        ``"auto"`` (infer what is missing), ``"always"`` (all outline walls and ground get
        virtual support) or ``"never"`` (full scans only; PolyFit's behaviour).
    ground_z : float or None
        Ground height in the input's frame (metres). None estimates it (`estimate_ground`).
    default_wall_height : float
        When the cloud holds no point near the ground (a roof-only scan), the ground is put
        this far below the lowest roof point (metres; our choice: a storey).
    ground_gap : float
        Points this far (metres) below the lowest roof plane mean the ground was scanned.
    observed_share : float
        Share of a segment's length a detected wall must cover for the segment to count as seen.
    step_min : float
        Height jumps inside the roof larger than this (metres) get a step wall.
    step_cell : float or None
        Raster cell of the roof height grid (metres); None: 2 x point spacing, at least 0.4.
    step_min_length : float
        Shortest step wall (metres).
    match_angle_deg, match_distance : float
        A detected vertical plane is the wall of an outline segment when within this angle
        (degrees) and this distance of the segment's midpoint (metres).
    outline : OutlineConfig
    """

    mode: str = "auto"
    ground_z: float | None = None
    default_wall_height: float = 3.0
    ground_gap: float = 2.0
    observed_share: float = 0.5
    step_min: float = 1.0
    step_cell: float | None = None
    step_min_length: float = 2.0
    match_angle_deg: float = 10.0
    match_distance: float = 1.0
    outline: OutlineConfig = field(default_factory=OutlineConfig)


@dataclass
class WallReport:
    """What was inferred.

    Attributes
    ----------
    lacks_walls : bool
        The cloud's detected walls cover less than ``observed_share`` of the outline.
    seen_share : float
        Share of the outline's length (0 to 1) along which a detected wall stands with scanned
        inliers: about 0 for an airborne scan, about 1 for a terrestrial scan all round.
    outline_segments : int
    outline_area : float
        Plan area (square metres) inside the scan's outline, holes filled: the caller's
        footprint, or the outline of the scanned points above the ground (a completion's points
        and an inferred roof's left out), before its segments are regularised.
    inferred_walls : int
        Outline walls given virtual support.
    step_walls : int
        Walls inferred at height jumps inside the roof.
    hole_edges : int
        Unseen outline segments of a scan that has its walls, taken for the edge of a hole and
        left to the seen walls, extended, to close (see `_hole_edge`).
    hole_share : float
        Their length as a share of the outline's (0 to 1).
    inferred_ground : bool
    ground_z : float
        Ground height used (local frame, metres).
    n_virtual : int
        Virtual points added.
    virtual_step : float
        Grid step of the virtual points (metres): the roof's mean point spacing in plan.
    """

    lacks_walls: bool = False
    seen_share: float = 0.0
    outline_segments: int = 0
    outline_area: float = 0.0
    inferred_walls: int = 0
    step_walls: int = 0
    hole_edges: int = 0
    hole_share: float = 0.0
    inferred_ground: bool = False
    ground_z: float = 0.0
    n_virtual: int = 0
    virtual_step: float = 0.0


def _hull_area(xy: np.ndarray) -> float:
    """Area (square metres) of the convex hull of (N, 2) plan points; 0 when degenerate."""
    from scipy.spatial import ConvexHull, QhullError

    if len(xy) < 3:
        return 0.0
    try:
        return float(ConvexHull(xy).volume)  # a 2-D hull's "volume" is its area
    except QhullError:
        return 0.0


def _plan_spacing(polygon, n_points: int, spacing: float) -> float:
    """Spacing (metres) of ``n_points`` spread evenly over a plan polygon, at least ``spacing``."""
    return max(float(np.sqrt(polygon.area / max(n_points, 1))), spacing)


def estimate_ground(points: np.ndarray, planes: list[Plane], config: WallConfig, raw: np.ndarray | None = None,
                    n_observed: int | None = None) -> float:
    """Ground height in the local frame (metres).

    A horizontal plane at the bottom that spans 70% of the footprint is the ground (a
    complete scan). Otherwise the lowest supported point of the raw cloud (one with two
    neighbours within 2 m: a single stray return is no ground) is the ground when it lies
    ``ground_gap`` below the lowest roof plane (ground or wall points were scanned) and is no
    low roof plane itself; else the scan is roof-only and the ground is put
    ``default_wall_height`` below the lowest point. The raw cloud is
    used because the outlier filter removes sparse wall points first.

    What the scan saw decides it where it can: with ``n_observed``, the points from there on (a
    completion's) do not lower the lowest point; a plane's height is its scanned inliers' median
    where its predicted ones pull it down by more than half ``ground_gap`` (`_scanned_height`);
    and the lowest roof plane is sought among the planes with scanned points (or inferred from
    them) first, planes of predictions alone counting only when there are none (the completion
    gave the roof the scan lacked). A network's scatter at a wall's foot, taken for a low roof,
    had made a cropped block "roof-only" and put its ground 3 m under the scanned one.
    """
    from scipy.spatial import cKDTree

    observed = points if n_observed is None else points[:n_observed]
    z_min = float(observed[:, 2].min())
    if raw is not None and len(raw) > 3:
        low = raw[np.argsort(raw[:, 2])[: max(50, len(raw) // 20)]]
        counts = cKDTree(raw).query_ball_point(low, 2.0, return_length=True)
        supported = low[counts >= 3]
        if len(supported):
            z_min = min(z_min, float(supported[:, 2].min()))
    heights = [(_scanned_height(points, p.inliers, n_observed, 0.5 * config.ground_gap), p)
               for p in planes if abs(p.normal[2]) > 0.3 and len(p.inliers)]
    seen = [(h, p) for h, p in heights if n_observed is None or p.kind != "detected" or np.any(p.inliers < n_observed)]
    footprint = _hull_area(points[:, :2])
    for height, plane in heights:
        if abs(plane.normal[2]) > 0.99 and abs(height - z_min) <= 0.5:
            # A horizontal plane at the bottom is the ground when it spans the building's
            # footprint; a smaller one is a low roof part of a roof-only scan.
            bottom = float(-plane.offset / plane.normal[2])
            above = np.mean(points[:, 2] > bottom + config.ground_gap)
            # Ground carries the building (points stand above it) and spans its footprint; a
            # bottom plane failing either is a roof of a roof-only scan.
            if above >= 0.05 and _hull_area(points[plane.inliers, :2]) >= 0.7 * footprint:
                return bottom
            return z_min - config.default_wall_height
    roofs = [h for h, _ in seen if h > z_min + 0.5] or [h for h, _ in heights if h > z_min + 0.5]
    lowest_roof = min(roofs, default=z_min)
    if lowest_roof - z_min >= config.ground_gap:
        return z_min
    return z_min - config.default_wall_height


def _scanned_height(points: np.ndarray, inliers: np.ndarray, n_observed: int | None, pull: float) -> float:
    """Median height (metres) of a plane's inliers; of its scanned ones where the predicted
    ones pull it down by more than ``pull`` metres. A roof plane can take in predicted points
    of a wall where it cuts it: the 256 true missing points of a wall under an L's lower wing
    put that roof's median 4 m down, nearly at the ground, and the ground 3 m under the scanned
    one. Not for every difference: on airborne crops whose lowest roof lies about
    ``ground_gap`` above the lowest point, a centimetre either way flipped the ground by 3 m
    (Building3D 10035, 10044: volume +1 over the whole scan's)."""
    height = float(np.median(points[inliers, 2]))
    if n_observed is None:
        return height
    scanned = inliers[inliers < n_observed]
    if not len(scanned):
        return height
    scanned_height = float(np.median(points[scanned, 2]))
    return scanned_height if scanned_height - height > pull else height


def _grid_on_segment(segment: Segment, heights_fn, ground_z: float, step: float) -> np.ndarray:
    """Virtual points on the vertical strip over a plan segment, from the ground to heights_fn(u)."""
    n_u = max(int(np.ceil(segment.length / step)), 1)
    u = (np.arange(n_u) + 0.5) * (segment.length / n_u)
    top = heights_fn(u)
    valid = np.isfinite(top) & (top > ground_z)
    u, top = u[valid], top[valid]
    # np.arange(start, top, step) for every column at once: the same count and values
    # (arange steps by (start + step) - start).
    start = ground_z + step / 2
    delta = (start + step) - start
    counts = np.maximum(np.ceil((top - start) / step), 0).astype(np.int64)
    index = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    z = start + index * delta
    xy = segment.start + u[:, None] * segment.direction
    return np.column_stack([np.repeat(xy, counts, axis=0), z])


def _edge_heights(points: np.ndarray, segment: Segment, reach: float, bin_size: float):
    """Function u -> roof height at a plan segment: the lowest roof point within ``reach``
    in each bin along it (the eave, not the slope above it; roof points only, so that
    sparse wall points don't pull it down)."""
    rel = points[:, :2] - segment.start
    along = rel @ segment.direction
    across = rel @ segment.normal
    near = (np.abs(across) <= reach) & (along >= -reach) & (along <= segment.length + reach)
    if not near.any():
        return lambda u: np.full(len(u), np.nan)
    n_bins = max(int(np.ceil(segment.length / bin_size)), 1)
    index = np.clip((along[near] / segment.length * n_bins).astype(int), 0, n_bins - 1)
    top = np.full(n_bins, np.inf)
    np.minimum.at(top, index, points[near, 2])
    known = np.isfinite(top)
    centres = (np.arange(n_bins) + 0.5) * segment.length / n_bins
    if known.sum() == 0:
        return lambda u: np.full(len(u), np.nan)
    filled = np.interp(centres, centres[known], top[known])
    return lambda u: np.interp(u, centres, filled)


def _coverage_along(points: np.ndarray, plane: Plane, segment: Segment, bin_size: float) -> float:
    """Share of a segment's length where a vertical plane has scanned inliers (``points``: the
    scanned cloud; virtual inliers an earlier segment gave the plane lie past its end)."""
    inliers = plane.inliers[plane.inliers < len(points)]
    if len(inliers) == 0:
        return 0.0
    along = (points[inliers, :2] - segment.start) @ segment.direction
    n_bins = max(int(np.ceil(segment.length / bin_size)), 1)
    inside = (along >= 0) & (along <= segment.length)
    hit = np.zeros(n_bins, dtype=bool)
    hit[np.clip((along[inside] / segment.length * n_bins).astype(int), 0, n_bins - 1)] = True
    return float(hit.mean())


def _step_segments(points: np.ndarray, labels: np.ndarray, planes: list[Plane], cell: float, config: WallConfig, seed: int,
                   planes_only: bool = False):
    """Plan segments where the roof height jumps by more than ``step_min``, with low/high z.

    ``labels``: each point's roof plane, -1 for a roof point on no plane, below -1 to leave
    the point out. A jump counts only between raster cells whose highest points lie on two
    different non-vertical planes whose heights at the cells' common edge differ by
    ``step_min`` (a steep roof makes large height differences between neighbouring cells of
    one plane), or between a plane's cell and a cell of unassigned points whose top lies
    ``step_min`` off that plane. ``planes_only`` counts jumps between two planes alone: in a
    walled scan, the points on no plane are mostly wall edges and corners, not roof.
    """
    keep = labels >= -1
    points, labels = points[keep], labels[keep]
    if len(points) < 3:
        return []
    jumps = _step_jumps(points, labels, planes, cell, config, planes_only)
    return _step_lines(*jumps, cell, config, seed) if jumps is not None else []


def _step_jumps(points: np.ndarray, labels: np.ndarray, planes: list[Plane], cell: float, config: WallConfig,
                planes_only: bool):
    """The (J, 2) plan midpoints of the raster cell edges where the roof jumps by more than
    ``step_min``, with the (J,) low and high z of each jump; None where there is none."""
    lo = points[:, :2].min(axis=0)
    ij = np.floor((points[:, :2] - lo) / cell).astype(int)
    shape = ij.max(axis=0) + 1
    flat = np.ravel_multi_index((ij[:, 0], ij[:, 1]), shape)
    order = np.lexsort((points[:, 2], flat))
    last = np.r_[flat[order][1:] != flat[order][:-1], True]
    # -2: empty cell; -1: the cell's highest point is on no plane; else that point's plane.
    label_grid = np.full(shape, -2)
    label_grid.ravel()[flat[order][last]] = labels[order][last]
    top_grid = np.full(shape, np.nan)
    top_grid.ravel()[flat[order][last]] = points[order][last][:, 2]
    normals = np.array([p.normal for p in planes])
    offsets = np.array([p.offset for p in planes])

    def plane_height(label, xy):
        return -(np.einsum("ij,ij->i", normals[label, :2], xy) + offsets[label]) / normals[label, 2]

    mids, lows, highs = [], [], []
    for axis in (0, 1):
        a = label_grid[:-1, :] if axis == 0 else label_grid[:, :-1]
        b = label_grid[1:, :] if axis == 0 else label_grid[:, 1:]
        top_a = top_grid[:-1, :] if axis == 0 else top_grid[:, :-1]
        top_b = top_grid[1:, :] if axis == 0 else top_grid[:, 1:]
        # Two planes meet, or a plane meets points that no plane took (a roof part too small
        # or too rough for RANSAC: without this its step wall is missing and the part cannot
        # be closed).
        pair = (a >= -1) & (b >= -1) & (a != b) & (((a >= 0) & (b >= 0)) if planes_only else ((a >= 0) | (b >= 0)))
        idx = np.argwhere(pair)
        if len(idx) == 0:
            continue
        la, lb = a[idx[:, 0], idx[:, 1]], b[idx[:, 0], idx[:, 1]]
        centre = lo + (idx + 0.5) * cell
        centre[:, axis] += 0.5 * cell
        za, zb = top_a[idx[:, 0], idx[:, 1]], top_b[idx[:, 0], idx[:, 1]]
        # Between two planes the points' own tops must jump too: a plane the arrangement
        # does not need (a sliver, a wall's top edge) can extrapolate far off its points.
        seen_jump = np.abs(za - zb) > config.step_min
        za[la >= 0] = plane_height(la[la >= 0], centre[la >= 0])
        zb[lb >= 0] = plane_height(lb[lb >= 0], centre[lb >= 0])
        jump = np.abs(za - zb) > config.step_min
        if planes_only:
            jump &= seen_jump
        mids.append(centre[jump])
        lows.append(np.minimum(za, zb)[jump])
        highs.append(np.maximum(za, zb)[jump])
    if not mids:
        return None
    return np.concatenate(mids), np.concatenate(lows), np.concatenate(highs)


def _step_lines(mids: np.ndarray, lows: np.ndarray, highs: np.ndarray, cell: float, config: WallConfig, seed: int) -> list:
    """Straight runs of jump midpoints (seeded RANSAC of lines), each a plan `Segment` with the
    median low and high z of its jumps."""
    rng = np.random.default_rng(seed)
    found = []
    remaining = np.arange(len(mids))
    min_cells = max(int(config.step_min_length / cell), 3)
    for _ in range(12):
        if len(remaining) < min_cells:
            break
        # 200 line hypotheses through two random midpoints, scored all at once; the first
        # of the best-supported wins.
        pairs = random_subsets(rng, remaining, 2, 200)
        d = mids[pairs[:, 1]] - mids[pairs[:, 0]]
        length = np.linalg.norm(d, axis=1)
        valid = length >= cell
        if not valid.any():
            break
        d = d[valid] / length[valid, None]
        across = np.stack([-d[:, 1], d[:, 0]], axis=1)
        offsets = mids[remaining][None, :, :] - mids[pairs[valid, 0]][:, None, :]
        near = np.abs(offsets[..., 0] * across[:, None, 0] + offsets[..., 1] * across[:, None, 1]) <= 0.75 * cell
        best = int(np.argmax(near.sum(axis=1)))
        inl = remaining[near[best]]
        if len(inl) < min_cells:
            break
        # Refit the direction by PCA of the inliers, then take their extent.
        centre = mids[inl].mean(axis=0)
        _, _, vt = np.linalg.svd(mids[inl] - centre)
        d = vt[0]
        t = (mids[inl] - centre) @ d
        if t.max() - t.min() >= config.step_min_length:
            found.append((Segment(centre + t.min() * d, centre + t.max() * d), float(np.median(lows[inl])), float(np.median(highs[inl]))))
        remaining = np.setdiff1d(remaining, inl)
    return found


def _walls_on(planes: list, vertical: list, segment: Segment, config: WallConfig) -> list:
    """The vertical planes (indices from ``vertical``, in order) that stand on a plan segment:
    within ``match_angle_deg`` of its direction and ``match_distance`` of its midpoint."""
    normal3 = np.array([segment.normal[0], segment.normal[1], 0.0])
    mid = (segment.start + segment.end) / 2.0
    cos_match = np.cos(np.radians(config.match_angle_deg))
    return [k for k in vertical
            if abs(planes[k].normal @ normal3) >= cos_match and abs(planes[k].normal[:2] @ mid + planes[k].offset) <= config.match_distance]


def _seen_wall(points: np.ndarray, planes: list, vertical: list, segment: Segment, config: WallConfig) -> bool:
    """Whether a detected vertical plane stands on a plan segment (`_walls_on`) with scanned
    inliers along ``observed_share`` of it."""
    return any(_coverage_along(points, planes[k], segment, 1.0) >= config.observed_share
               for k in _walls_on(planes, vertical, segment, config))


def _hole_edge(points: np.ndarray, planes: list, vertical: list, segment: Segment, config: WallConfig, polygon) -> bool:
    """Whether an unseen outline segment of a scan that has its walls is the edge of a hole (a
    crop, an occlusion) rather than a missing wall: seen walls, extended, close it instead.

    It is when it runs oblique to every detected wall (walls of a walled scan follow the seen
    walls' directions; a crop's edge cuts across them), or when a detected wall parallel to it
    stands beyond it (outwards, ``match_distance`` or more away) along at least half its length,
    with the outside of the outline behind it (the hole lies between the segment and that outer
    wall; behind a wall across a U's notch or a courtyard lies the building, and the segment is
    a missing inner wall).
    """
    import shapely
    if not vertical:
        return False
    normal3 = np.array([segment.normal[0], segment.normal[1], 0.0])
    cos_match = np.cos(np.radians(config.match_angle_deg))
    cos_oblique = np.cos(np.radians(config.outline.snap_angle_deg))
    mid = (segment.start + segment.end) / 2.0
    aligned = False
    facing = []  # (distance outwards, plane) of the parallel walls beyond the segment along it
    for k in vertical:
        plane = planes[k]
        cosine = abs(plane.normal @ normal3)
        if cosine >= cos_oblique or cosine <= np.sin(np.radians(config.outline.snap_angle_deg)):
            aligned = True
        if cosine < cos_match:
            continue
        sign = 1.0 if plane.normal @ normal3 > 0 else -1.0
        beyond = -sign * (plane.normal[:2] @ mid + plane.offset)
        if beyond >= config.match_distance and _coverage_along(points, plane, segment, 1.0) >= config.observed_share:
            facing.append((beyond, k))
    if facing:
        # The nearest such wall decides: outside behind it, it is the building's outer wall.
        beyond, _ = min(facing)
        behind = mid + (beyond + 1.0) * segment.normal
        return not bool(shapely.contains_xy(polygon, *behind))
    return not aligned


def _points_outline(points: np.ndarray, spacing: float, config: WallConfig, seed: int):
    """The plan outline of (N, 3) points (local frame): `outline.roof_outline` of a sample,
    grown by ``edge_margin`` point spacings."""
    polygon = roof_outline(points[:, :2], config.outline, sample=HULL_SAMPLE, seed=seed)
    if config.outline.edge_margin > 0:
        polygon = polygon.buffer(config.outline.edge_margin * _plan_spacing(polygon, len(points), spacing), join_style="mitre")
    return polygon


def infer_walls(
    points: np.ndarray,
    planes: list[Plane],
    spacing: float,
    offset: np.ndarray,
    config: WallConfig = WallConfig(),
    footprint=None,
    seed: int = 0,
    raw: np.ndarray | None = None,
    n_observed: int | None = None,
):
    """Add inferred walls and ground, with virtual support points, where the scan lacks them.

    Parameters
    ----------
    points : (N, 3) float64
        Optimised cloud, local frame.
    planes : list[Plane]
        Detected planes (inliers index ``points``).
    spacing : float
        Point spacing (metres); also the virtual grid step.
    offset : (3,) float64
        Local frame origin in the input frame (for ``ground_z`` and ``footprint``).
    footprint : optional
        A user footprint (see `io.footprints.footprint_polygon`); replaces the roof outline.
    raw : (R, 3) float64, optional
        The recentred cloud before optimisation, for the ground estimate.
    n_observed : int, optional
        ``points[n_observed:]`` were not scanned (a completion's predictions, inferred roof
        points); a walled scan's steps are sought in the scanned points alone.

    Returns
    -------
    points : (N + M, 3) float64
        The cloud with M virtual points appended.
    planes : list[Plane]
        Detected planes (some with virtual inliers added) and inferred ones.
    report : WallReport
    """
    report = WallReport()
    if config.mode == "never":
        return points, planes, report
    ground_z = (config.ground_z - offset[2]) if config.ground_z is not None else estimate_ground(points, planes, config, raw, n_observed)
    report.ground_z = float(ground_z)
    is_above = points[:, 2] > ground_z + 0.5 * config.ground_gap if config.ground_z is None else np.ones(len(points), dtype=bool)
    if is_above.sum() < 3:
        is_above[:] = True
    polygon = _outline_of(points, is_above, spacing, offset, footprint, config, seed, n_observed, report)
    segments = regularise(polygon, config.outline)
    report.outline_segments = len(segments)
    # Virtual points as dense as the roof's points in plan, so that inferred planes weigh in
    # the energy like scanned ones would.
    step = max(_plan_spacing(polygon, int(is_above.sum()), spacing), 0.05)
    vertical = [k for k, p in enumerate(planes) if abs(p.normal[2]) < 0.1]
    roof_ids = np.concatenate(
        [p.inliers for p in planes if abs(p.normal[2]) >= 0.1 and np.median(points[p.inliers, 2]) > ground_z + 0.5]
        or [np.zeros(0, dtype=np.int64)]
    )
    roof_points = points[roof_ids] if len(roof_ids) else points[is_above]
    planes = [Plane(p.normal.copy(), p.offset, p.inliers.copy(), p.kind) for p in planes]
    virtual = _Virtual(len(points))
    _outline_walls(points, planes, vertical, segments, polygon, roof_points, ground_z, step, spacing, config, virtual, report)
    _step_walls(points, planes, vertical, ground_z, step, spacing, config, seed, n_observed, virtual, report)
    _ground(points, planes, polygon, ground_z, step, config, virtual, report)
    points = virtual.joined(points)
    report.n_virtual = virtual.count
    report.virtual_step = step
    return points, _merge_coplanar_walls(points, planes), report


class _Virtual:
    """Virtual support points, appended in turn after the cloud's ``n_base`` points."""

    def __init__(self, n_base: int):
        self.n_base, self.parts, self.count = n_base, [], 0

    def add(self, new_points: np.ndarray) -> np.ndarray:
        """Append (K, 3) points; returns their (K,) indices in the joined cloud."""
        start = self.n_base + self.count
        self.parts.append(new_points)
        self.count += len(new_points)
        return np.arange(start, start + len(new_points))

    def joined(self, points: np.ndarray) -> np.ndarray:
        return np.concatenate([points] + self.parts) if self.parts else points


def _outline_of(points, is_above, spacing, offset, footprint, config: WallConfig, seed, n_observed, report: WallReport):
    """The outline the walls stand on (local frame): the footprint, else the points' regularised
    hull; sets ``report.outline_area`` from the scanned points' own outline."""
    if footprint is not None:
        polygon = footprint_polygon(footprint, offset)
        report.outline_area = filled_area(polygon)
        return polygon
    polygon = _points_outline(points[is_above], spacing, config, seed)
    report.outline_area = filled_area(polygon)
    scanned = is_above & (np.arange(len(points)) < (n_observed if n_observed is not None else len(points)))
    if 3 <= scanned.sum() < is_above.sum():
        # The quality gate measures the model against the scan's own outline, not one that
        # holds a network's scatter or an inferred roof's grid.
        try:
            report.outline_area = filled_area(_points_outline(points[scanned], spacing, config, seed))
        except DegenerateInputError:
            report.outline_area = 0.0  # scanned points on a line: nothing to measure against
    return polygon


def _outline_walls(points, planes, vertical, segments, polygon, roof_points, ground_z, step, spacing, config: WallConfig,
                   virtual: _Virtual, report: WallReport) -> None:
    """Walls through the outline's edges that no scanned wall covers (virtual points on a
    detected wall in line with the edge, else a wall of their own), up to the roof's edge."""
    matches, seens = [], []
    covered_length = 0.0
    for segment in segments:
        match = next(iter(_walls_on(planes, vertical, segment, config)), None)
        matches.append(match)
        seens.append(_coverage_along(points, planes[match], segment, 1.0) if match is not None else 0.0)
        covered_length += seens[-1] * segment.length
    perimeter = sum(s.length for s in segments)
    report.seen_share = covered_length / perimeter if perimeter > 0 else 0.0
    report.lacks_walls = perimeter > 0 and covered_length < config.observed_share * perimeter
    for segment, match, seen in zip(segments, matches, seens):
        if config.mode == "auto" and seen >= config.observed_share:
            continue
        if config.mode == "auto" and not report.lacks_walls and _hole_edge(points, planes, vertical, segment, config, polygon):
            report.hole_edges += 1
            report.hole_share += segment.length / perimeter
            continue
        heights = _edge_heights(roof_points, segment, reach=max(1.0, 3 * spacing), bin_size=1.0)
        strip = _grid_on_segment(segment, heights, ground_z, step)
        if len(strip) == 0:
            continue
        if match is not None:
            plane = planes[match]
            strip = strip - np.outer(plane.distance(strip), plane.normal)
            plane.inliers = np.concatenate([plane.inliers, virtual.add(strip)])
        else:
            planes.append(_wall_through(segment, virtual.add(strip)))
        report.inferred_walls += 1


def _wall_through(segment: Segment, inliers: np.ndarray) -> Plane:
    """The vertical plane through an outline segment, supported by ``inliers``."""
    normal3 = np.array([segment.normal[0], segment.normal[1], 0.0])
    return Plane(normal3, -float(normal3 @ np.array([*segment.start, 0.0])), inliers, kind="wall")


def _step_walls(points, planes, vertical, ground_z, step, spacing, config: WallConfig, seed, n_observed,
                virtual: _Virtual, report: WallReport) -> None:
    """Walls under the roof's height steps (`_step_segments`).

    A walled scan can miss a step wall too (the one wall a viewpoint did not see): steps are
    sought in every scan, and in a walled one a step a detected wall covers is left to it.
    """
    n_base = len(points)
    cell = config.step_cell if config.step_cell is not None else max(2.0 * spacing, 0.4)
    # Roof points carry their plane's index, roof points on no plane -1; wall and ground
    # points (-3) take no part.
    labels = np.full(n_base, -1)
    for k, plane in enumerate(planes):
        real = plane.inliers[plane.inliers < n_base]
        if plane.kind == "detected" and abs(plane.normal[2]) > 0.3:
            labels[real] = k
        elif abs(plane.normal[2]) <= 0.3:
            labels[real] = -3
    labels[points[:, 2] <= ground_z + 0.5 * config.ground_gap] = -3
    walled = config.mode == "auto" and not report.lacks_walls
    if walled:
        scanned = n_observed if n_observed is not None else n_base
        # A completion's roof next to a scanned one differs by its error, not by a step; and a
        # scanned floor is no roof, wherever predictions below it put the ground estimate.
        labels[scanned:] = -3
        if scanned:
            labels[points[:n_base, 2] <= points[:scanned, 2].min() + 0.5 * config.ground_gap] = -3
    for segment, low, high in _step_segments(points, labels, planes, cell, config, seed, planes_only=walled):
        if walled and _seen_wall(points, planes, vertical, segment, config):
            continue
        strip = _grid_on_segment(segment, lambda u, h=high: np.full(len(u), h), low, step)
        if len(strip) == 0:
            continue
        planes.append(_wall_through(segment, virtual.add(strip)))
        report.step_walls += 1


def _ground(points, planes, polygon, ground_z, step, config: WallConfig, virtual: _Virtual, report: WallReport) -> None:
    """A ground plane of virtual points over the outline, unless the scan saw its ground (a
    horizontal detected plane at the ground height covering the outline)."""
    import shapely

    bottom = [p for p in planes if p.kind == "detected" and abs(p.normal[2]) > 0.99 and abs(-p.offset / p.normal[2] - ground_z) < 0.5]
    ground_seen = False
    if bottom:
        seen = np.concatenate([p.inliers for p in bottom])
        seen_xy = points[seen[seen < len(points)], :2]
        ground_seen = _hull_area(seen_xy) >= config.observed_share * polygon.area
    if config.mode == "always" or not ground_seen:
        lo_xy, hi_xy = np.array(polygon.bounds[:2]), np.array(polygon.bounds[2:])
        gx, gy = np.meshgrid(np.arange(lo_xy[0] + step / 2, hi_xy[0], step), np.arange(lo_xy[1] + step / 2, hi_xy[1], step))
        gx, gy = gx.ravel(), gy.ravel()
        inside = shapely.contains_xy(polygon, gx, gy)
        floor = np.column_stack([gx[inside], gy[inside], np.full(int(inside.sum()), ground_z)])
        if len(floor):
            planes.append(Plane(np.array([0.0, 0.0, 1.0]), -float(ground_z), virtual.add(floor), kind="ground"))
            report.inferred_ground = True


def _merge_coplanar_walls(points: np.ndarray, planes: list[Plane], angle_deg: float = 5.0, distance: float = 0.5):
    """One plane for vertical planes that are one wall: outline pieces on both sides of a
    wing and the step wall above it are a single polygon in the model."""
    cos_tol = np.cos(np.radians(angle_deg))
    merged: list[Plane] = []
    for plane in planes:
        target = None
        if abs(plane.normal[2]) < 1e-9 and plane.kind != "ground":
            for other in merged:
                if abs(other.normal[2]) < 1e-9 and other.kind != "ground" and abs(other.normal @ plane.normal) >= cos_tol:
                    sign = 1.0 if other.normal @ plane.normal > 0 else -1.0
                    if abs(other.offset - sign * plane.offset) <= distance:
                        target = other
                        break
        if target is None:
            merged.append(plane)
            continue
        target.inliers = np.concatenate([target.inliers, plane.inliers])
        # Keep the (exactly vertical) normal, refit the offset on all support.
        target.offset = -float(np.mean(points[target.inliers] @ target.normal))
        if plane.kind == "detected":
            target.kind = "detected"
    return merged
