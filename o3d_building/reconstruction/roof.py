"""A roof for scans that lack it (a terrestrial scanner sees the walls, not the roof).

When no plane above the walls' mid-height carries points, the roof is inferred from what the
walls show: the top edge of each wall (the highest point in each bin along it) lies on the roof.
Gable ends and a shed's sloped sides give sloped top edges, eaves give level ones.

The tops fall into height tiers, one a part of the building: tops next to each other join when
the edge between them rises no steeper than a roof, so a low wing's tops form a tier apart from
the main part's. In each tier, planes are hypothesised through the top-edge points of at least
two walls (seeded RANSAC in numpy), and the set of at most ``max_planes`` of them whose lower
envelope best matches the tier's top edges is that part's roof (a gable is the lower of its two
planes everywhere). Each plane covers the plan its top-edge points span (their convex hull), so
a wing's cap does not reach over the taller main part. Where the walls show no slope (all tops
level: a flat, hip or pyramid roof), a tier's roof is one level plane, which caps its walls flat.

The roof planes enter the selection with virtual support (like `walls`): points on a grid of
the walls' plan outline, at the envelope's height, each given to the plane that forms the
envelope there. All coordinates are in the recentred local frame (metres).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import combinations

import numpy as np

from ..geometry.draws import random_subsets
from .planes import Plane, fit_plane

__all__ = ["RoofConfig", "RoofReport", "lacks_roof", "infer_roof"]


@dataclass(frozen=True)
class RoofConfig:
    """Parameters of roof inference.

    Attributes
    ----------
    mode : str
        ``"auto"`` (infer a roof when the scan has none) or ``"never"``. `pipeline.reconstruct`
        takes ``"never"`` when ``WallConfig.mode`` is ``"never"`` (PolyFit's behaviour: nothing
        inferred).
    min_share : float
        A scan lacks its roof when the non-vertical planes above the walls' mid-height hold less
        than this share of the points.
    bin_size : float or None
        Bin along a wall for its top edge (metres); None: 3 x point spacing, at least 0.25.
    tolerance : float
        A top-edge point lies on a roof plane within this distance (metres).
    max_planes : int
        Most roof planes inferred a height tier (a part of the building at its own height).
    min_tilt_z : float
        A roof plane's normal has at least this vertical component (|n_z|; 0.34: no steeper
        than 70 degrees).
    hypotheses : int
        RANSAC plane hypotheses a round.
    """

    mode: str = "auto"
    min_share: float = 0.02
    bin_size: float | None = None
    tolerance: float = 0.15
    max_planes: int = 4
    min_tilt_z: float = 0.34
    hypotheses: int = 600


@dataclass
class RoofReport:
    """What was inferred.

    Attributes
    ----------
    lacks_roof : bool
        The scan showed no roof (see `RoofConfig.min_share`).
    inferred_planes : int
        Roof planes inferred from the walls' top edges (0 when the roof was seen).
    from_walls : str
        ``"sloped"`` (the walls' top edges gave sloped planes), ``"flat"`` (level tops: the
        walls, or those of one part at its own height, are capped flat, a guess at a hip or
        pyramid roof) or ``""`` (nothing inferred).
    top_residual : float
        Median distance (metres) of the walls' top-edge points to the inferred roof.
    n_virtual : int
        Virtual roof points added.
    outline : shapely.Polygon or None
        The walls' plan outline the roof covers (local frame); the walls stage takes it as the
        building's outline.
    roof_points : (M, 3) float64 or None
        The virtual roof points (a plan grid over the walls' outline at the roof's height,
        local frame); None when nothing was inferred.
    cut_top : bool
        The scan's walls showed sloped tops, but a completion's points lay nearly all well above
        them (`predicted.PredictedConfig.cut_top_share`): the tops were taken for the edge of a
        scan cut off from above, not for the roof, and the predictions gave the roof.
    """

    lacks_roof: bool = False
    inferred_planes: int = 0
    from_walls: str = ""
    top_residual: float = 0.0
    n_virtual: int = 0
    outline: object = None
    roof_points: object = field(default=None, repr=False)
    cut_top: bool = False


def lacks_roof(points: np.ndarray, planes: list, config: RoofConfig = RoofConfig()) -> bool:
    """Whether the planes above the walls' mid-height hold less than ``min_share`` of the points
    and some vertical planes were found (walls without a roof)."""
    vertical = [p for p in planes if abs(p.normal[2]) < 0.1]
    if not vertical or len(points) == 0:
        return False
    z_lo, z_hi = float(points[:, 2].min()), float(points[:, 2].max())
    mid = z_lo + 0.5 * (z_hi - z_lo)
    roof = sum(len(p.inliers) for p in planes
               if abs(p.normal[2]) >= 0.1 and len(p.inliers) and np.median(points[p.inliers, 2]) > mid)
    return roof < config.min_share * len(points)


def _top_edges(points: np.ndarray, walls: list, bin_size: float):
    """The highest inlier in each bin along each wall, in order along it: (T, 3) points, (T,)
    wall index, and (T,) whether the bin is not at the wall's end (the bins at a wall's two ends
    hold its corner, where a neighbour's top may be lower)."""
    tops, owner, inner = [], [], []
    for w, plane in enumerate(walls):
        pts = points[plane.inliers]
        if len(pts) < 3:
            continue
        direction = np.array([-plane.normal[1], plane.normal[0], 0.0])
        direction /= np.linalg.norm(direction)
        along = pts @ direction
        index = np.floor((along - along.min()) / bin_size).astype(int)
        order = np.lexsort((pts[:, 2], index))
        last = np.r_[index[order][1:] != index[order][:-1], True]
        top = pts[order[last]]
        tops.append(top)
        owner.append(np.full(len(top), w))
        inner.append(np.r_[False, np.ones(len(top) - 2, dtype=bool), False] if len(top) > 4 else np.ones(len(top), dtype=bool))
    if not tops:
        return np.zeros((0, 3)), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=bool)
    return np.concatenate(tops), np.concatenate(owner), np.concatenate(inner)


def _envelope(normals: np.ndarray, offsets: np.ndarray, xy: np.ndarray, regions: list | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Roof heights over (M, 2) plan points, and the plane giving each: the lower envelope of the
    non-vertical planes whose plan region (``regions``, `_region` half-planes) holds the point,
    where none does of those whose region is nearest (a plane extended far from the tops it
    rests on can reach any height), and without regions of all of them."""
    outside = None if regions is None else np.column_stack([_outside(region, xy) for region in regions])
    return _lowest(_plane_heights(normals, offsets, xy), outside)


def _plane_heights(normals: np.ndarray, offsets: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """(M, P) height of each non-vertical plane over each plan point (metres)."""
    return -(xy @ normals[:, :2].T + offsets[None, :]) / normals[None, :, 2]


def _lowest(heights: np.ndarray, outside: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """`_envelope` from (M, P) plane heights and (M, P) distances outside each plane's region
    (metres; None: no regions): each point's lowest usable height and the plane giving it."""
    if outside is not None:
        nearest = outside.min(axis=1, keepdims=True)
        usable = (outside <= 0.0) | ((outside <= nearest + 1e-9) & (nearest > 0.0))
        heights = np.where(usable, heights, np.inf)
    which = np.argmin(heights, axis=1)
    return heights[np.arange(len(heights)), which], which


def _region(xy: np.ndarray, margin: float) -> np.ndarray:
    """A plane's plan region: the convex hull of its top-edge points (K, 2) grown by ``margin``
    metres, as (H, 3) half-planes ``a x + b y + c <= 0``; all of plan without points."""
    from scipy.spatial import ConvexHull, QhullError

    if len(xy) == 0:
        return np.zeros((0, 3))
    try:
        equations = ConvexHull(xy).equations.copy()  # unit outward normals: a x + b y + c <= 0 inside
    except (QhullError, ValueError):
        # Tops along one line (or too few for a hull): the rectangle round them in their own axes.
        centre = xy.mean(axis=0)
        axes = np.linalg.svd(xy - centre, full_matrices=True)[2] if len(xy) > 1 else np.eye(2)
        extent = np.abs((xy - centre) @ axes.T).max(axis=0)
        normals = np.concatenate([axes, -axes])
        equations = np.column_stack([normals, -(normals @ centre) - np.concatenate([extent, extent])])
    equations[:, 2] -= margin
    return equations


def _outside(region: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """(M,) how far (metres, at least) plan points lie outside a `_region`; 0 or less inside."""
    if len(region) == 0:
        return np.zeros(len(xy))
    return np.max(xy @ region[:, :2].T + region[:, 2], axis=1)


def _hypotheses(tops: np.ndarray, owner: np.ndarray, config: RoofConfig, rng) -> list[tuple[np.ndarray, float]]:
    """Roof plane candidates: seeded RANSAC rounds over the top-edge points, each plane held by
    the top edges of at least two walls, refitted by least squares; and a level plane at the
    walls' median top height (the flat cap)."""
    found = [(np.array([0.0, 0.0, 1.0]), -float(np.median(tops[:, 2])))]
    remaining = np.arange(len(tops))
    for _ in range(2 * config.max_planes):
        if len(remaining) < 6:
            break
        triples = random_subsets(rng, remaining, 3, config.hypotheses)
        a, b, c = tops[triples[:, 0]], tops[triples[:, 1]], tops[triples[:, 2]]
        normal = np.cross(b - a, c - a)
        length = np.linalg.norm(normal, axis=1)
        ok = length > 1e-6
        normal[ok] /= length[ok, None]
        ok &= np.abs(normal[:, 2]) >= config.min_tilt_z
        if not ok.any():
            continue
        normal, a = normal[ok], a[ok]
        offset = -np.einsum("ij,ij->i", normal, a)
        near = np.abs(tops[remaining] @ normal.T + offset[None, :]) <= config.tolerance  # (R, H)
        walls_held = _walls_per_column(owner[remaining], near)
        score = np.where(walls_held >= 2, near.sum(axis=0), 0)
        best = int(np.argmax(score))
        if score[best] < 6:
            break
        inliers = remaining[near[:, best]]
        n, d = fit_plane(tops[inliers])
        if abs(n[2]) >= config.min_tilt_z:
            found.append((n, d))
        remaining = np.setdiff1d(remaining, inliers)
    return found


def _walls_per_column(owner: np.ndarray, near: np.ndarray) -> np.ndarray:
    """(H,) per column of ``near`` ((R, H) bool), how many distinct walls (``owner`` (R,), a
    wall per row) its marked rows hold."""
    _, wall = np.unique(owner, return_inverse=True)
    rows, cols = np.nonzero(near)
    held = np.zeros((int(wall.max()) + 1 if len(wall) else 0, near.shape[1]), dtype=bool)
    held[wall[rows], cols] = True
    return held.sum(axis=0)


def _height_tiers(tops: np.ndarray, owner: np.ndarray, config: RoofConfig) -> np.ndarray:
    """(T,) tier of each top-edge point (`_top_edges`, in order along each wall): tops whose
    heights a roof's slope joins.

    Two neighbouring tops of one wall join the heights between them when the edge rises between
    them no steeper than a roof can (``min_tilt_z``); a steeper jump is a step between parts (a
    wall shared by a tall part and a low wing). A wall's end bins join it to its neighbours at
    the corners. The tiers are the runs of heights so joined (within twice ``tolerance``); a
    run held by one wall alone (a gable end whose corners did not join it to its eaves) is no
    part and joins the run nearest in height.
    """
    same_wall = owner[1:] == owner[:-1]
    rise = np.abs(np.diff(tops[:, 2]))
    run = np.linalg.norm(np.diff(tops[:, :2], axis=0), axis=1)
    max_slope = np.sqrt(1.0 - config.min_tilt_z**2) / config.min_tilt_z
    pairs = np.flatnonzero(same_wall & (rise <= max_slope * run))
    lows = np.concatenate([tops[:, 2], np.minimum(tops[pairs, 2], tops[pairs + 1, 2])])
    highs = np.concatenate([tops[:, 2], np.maximum(tops[pairs, 2], tops[pairs + 1, 2])])
    order = np.argsort(lows, kind="stable")
    reach = np.maximum.accumulate(highs[order])
    starts = np.r_[True, lows[order][1:] > reach[:-1] + 2.0 * config.tolerance]
    tier_of_interval = np.empty(len(lows), dtype=np.int64)
    tier_of_interval[order] = np.cumsum(starts) - 1
    tier = tier_of_interval[: len(tops)]
    # Tiers are numbered upwards; a one-wall tier goes to the neighbour across the smaller gap.
    while tier.max() > 0:
        walls = np.array([len(np.unique(owner[tier == t])) for t in range(tier.max() + 1)])
        lonely = np.flatnonzero(walls < 2)
        if not len(lonely):
            break
        t = int(lonely[0])
        below = tops[tier == t, 2].min() - tops[tier == t - 1, 2].max() if t > 0 else np.inf
        above = tops[tier == t + 1, 2].min() - tops[tier == t, 2].max() if t < tier.max() else np.inf
        tier[tier == t] = t - 1 if below <= above else t + 1
        tier = np.unique(tier, return_inverse=True)[1].reshape(-1)
    return tier


def _fit_tier(tops: np.ndarray, owner: np.ndarray, config: RoofConfig, rng, bin_size: float):
    """Roof planes of one height tier: normals (K, 3), offsets (K,) and each plane's plan region
    (`_region`): the subset of `_hypotheses` whose lower envelope follows the tier's tops best."""
    candidates = _hypotheses(tops, owner, config, rng)
    normals = np.array([n for n, _ in candidates])
    offsets = np.array([d for _, d in candidates])
    # Each plane covers the plan its top-edge points span: a lower wing's level cap does not
    # reach over the taller main part, whose walls stand above it.
    near = np.abs(tops @ normals.T + offsets[None, :]) <= config.tolerance
    regions = [_region(tops[near[:, k], :2], 2.0 * bin_size) for k in range(len(candidates))]
    # Every candidate's height and region distance at the tops, once; a subset takes its columns.
    at_tops = _plane_heights(normals, offsets, tops[:, :2])
    outside = np.column_stack([_outside(region, tops[:, :2]) for region in regions])
    # The subset whose lower envelope follows the walls' top edges best; a plane more must lower
    # the median misfit by a tolerance's worth, so a level cap stays one plane.
    best = None
    for size in range(1, min(config.max_planes, len(candidates)) + 1):
        for subset in combinations(range(len(candidates)), size):
            heights, _ = _lowest(at_tops[:, subset], outside[:, subset])
            misfit = float(np.median(np.abs(heights - tops[:, 2]))) + float(np.mean(np.abs(heights - tops[:, 2]) > 2 * config.tolerance))
            cost = misfit + 0.5 * config.tolerance * size
            if best is None or cost < best[0]:
                best = (cost, subset)
    subset = list(best[1])
    return normals[subset], offsets[subset], [regions[k] for k in subset]


def _walls_outline_grid(points: np.ndarray, walls: list, spacing: float, outline_config, rng: np.random.Generator):
    """The walls' plan outline (its holes filled: wall points ring an interior no one scanned)
    and the (G, 2) grid of virtual roof points inside it, as dense as the cloud over that area."""
    import shapely

    from .outline import OutlineConfig, roof_outline

    wall_xy = np.concatenate([points[p.inliers, :2] for p in walls])
    if len(wall_xy) > 3000:
        wall_xy = wall_xy[rng.choice(len(wall_xy), 3000, replace=False)]
    polygon = shapely.Polygon(roof_outline(wall_xy, outline_config or OutlineConfig(), fill_holes=True).exterior)
    step = max(float(np.sqrt(polygon.area / max(len(points), 1))), spacing)
    lo, hi = np.array(polygon.bounds[:2]), np.array(polygon.bounds[2:])
    gx, gy = np.meshgrid(np.arange(lo[0] + step / 2, hi[0], step), np.arange(lo[1] + step / 2, hi[1], step))
    gx, gy = gx.ravel(), gy.ravel()
    inside = shapely.contains_xy(polygon, gx, gy)
    return polygon, np.column_stack([gx[inside], gy[inside]])


def infer_roof(
    points: np.ndarray,
    planes: list,
    spacing: float,
    config: RoofConfig = RoofConfig(),
    seed: int = 0,
    outline_config=None,
):
    """Add inferred roof planes, with virtual support points, to a scan that lacks its roof.

    Parameters
    ----------
    points : (N, 3) float64
        The cloud (local frame); planes' inliers index it.
    planes : list[Plane]
    spacing : float
        Point spacing (metres).
    outline_config : OutlineConfig, optional
        For the walls' plan outline (see `outline.roof_outline`).

    Returns
    -------
    points : (N + M, 3) float64
        With M virtual roof points appended.
    planes : list[Plane]
        The planes given, then the inferred roof planes (kind ``"roof"``).
    report : RoofReport
    """
    report = RoofReport()
    if config.mode == "never" or not lacks_roof(points, planes, config):
        return points, planes, report
    report.lacks_roof = True
    walls = [p for p in planes if abs(p.normal[2]) < 0.1 and len(p.inliers) >= 3]
    bin_size = config.bin_size if config.bin_size is not None else max(3.0 * spacing, 0.25)
    tops, owner, inner = _top_edges(points, walls, bin_size)
    if inner.sum() < 6:
        return points, planes, report
    rng = np.random.default_rng(seed)
    # Parts at different heights (a low wing beside the main part) are fitted apart: a plane
    # hypothesised through one part's eave and another's fits many tops and no roof.
    tier = _height_tiers(tops, owner, config)[inner]
    tops, owner = tops[inner], owner[inner]
    fitted = [_fit_tier(tops[tier == t], owner[tier == t], config, rng, bin_size) for t in range(int(tier.max()) + 1)
              if np.sum(tier == t) >= 6]
    if not fitted:
        return points, planes, report
    normals = np.concatenate([n for n, _, _ in fitted])
    offsets = np.concatenate([d for _, d, _ in fitted])
    regions = [region for _, _, part in fitted for region in part]
    heights, _ = _envelope(normals, offsets, tops[:, :2], regions)
    report.top_residual = float(np.median(np.abs(heights - tops[:, 2])))

    polygon, xy = _walls_outline_grid(points, walls, spacing, outline_config, rng)
    report.outline = polygon
    if len(xy) == 0:
        return points, planes, report
    z, which = _envelope(normals, offsets, xy, regions)
    virtual = np.column_stack([xy, z])
    start = len(points)
    planes = list(planes)
    for k in range(len(normals)):
        members = np.flatnonzero(which == k)
        if len(members) == 0:
            continue
        n, d = normals[k], offsets[k]
        if n[2] < 0:
            n, d = -n, -d
        planes.append(Plane(n.copy(), float(d), start + members, kind="roof"))
        report.inferred_planes += 1
    # A level plane over level tops is a guess wherever it lies: a part capped flat beside a
    # sloped one (a hip part beside a shed wing, one height tier) is as unknown as a whole one.
    report.from_walls = "flat" if any(abs(n[2]) > 0.999 for n in normals) else "sloped"
    report.n_virtual = len(virtual)
    report.roof_points = virtual
    return np.concatenate([points, virtual]), planes, report
