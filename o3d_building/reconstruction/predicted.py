"""Predicted points (a completion's output) turned into support for the reconstruction.

A completion network gives a few hundred points for a missing region that the scan samples with
thousands; fed in as they are, they are too few to win a plane, an outline or a face against
the observed density. This stage makes them count, in numpy, in the recentred local frame:

1. *Drop* predictions that lie on an observed surface (within ``keep_out`` spacings of an
   observed point): nothing is missing there, so the number kept follows the missing share.
   Where the predictions beyond the observed cloud's plan make a wall with no roof above it,
   the scan saw its roof whole: drop them and the wall-height ones near the roof's edge
   (`roofless_walls`), as a building's walls stand under its roof's edge, which the outline
   gives.
2. *Snap* each remaining prediction onto the nearest observed plane extended into the hole,
   when within ``snap_distance`` (the paper's geometric constraint, carried into the runtime):
   a seen wall or roof face goes on across the hole rather than stopping at its edge.
3. *Densify*: each kept prediction stands for the area around it (its neighbour spacing
   squared) and becomes a patch of points on its plane (snapped: that plane; free: the local
   plane of its predicted neighbours) at the observed spacing, so that a predicted region
   weighs in every later stage (planes, outline, walls, candidate extents, fitting, coverage)
   like an observed one of the same area.

The points it returns are marked, so the result can say which faces rest on predicted support.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..errors import EmptyInputError, PredictedPointsError

# A scan whose near-vertical planes hold at least this share of its points (`wall_share`) saw
# its walls (terrestrial, mobile, photogrammetric). The real airborne scans hold up to 0.217
# (City3D 52; their five-view crops up to 0.215, five buildings' over 0.1), the synthetic test
# scans 0.21 and more (one of 210 under 0.28). It says which rules apply: `roofless_walls`
# (on a crop of an airborne roof a network's points beyond the scan lie more than 0.5 m below
# the roof near them as often as not, and height there says nothing of a wall: on 22 crops of
# those five, at 0.1 the rule made 6 worse by more than 10 points of volume, 12.ply view 2 with
# ``cpu_mix`` -14% to -100%, and 3 better), and `quality.QualityGate`'s stricter
# ``min_within_walled`` and its ``"plan_unobserved"`` only without walls.
WALLED_SHARE = 0.25

__all__ = ["PredictedConfig", "PredictedSupport", "check_predicted", "height_over_roof", "prediction_scatter", "predicted_support",
           "roofless_walls", "wall_share"]


@dataclass(frozen=True)
class PredictedConfig:
    """Parameters of how predicted points become support.

    Attributes
    ----------
    keep_out : float
        A prediction closer than this many observed point spacings to an observed point lies on
        a seen surface and is dropped.
    snap_distance : float
        A prediction within this distance (metres) of an observed plane, and inside that
        plane's extent grown by ``snap_reach``, is projected onto it.
    snap_reach : float
        How far beyond its inliers' extent (as a share of the building's plan diagonal) an
        observed plane may be extended to take a prediction.
    neighbours : int
        Predicted neighbours for a free prediction's local plane and its area.
    max_patch : int
        Most points one prediction may become (bounds the cost of a far too sparse prediction).
    max_frame_distance : float
        Predictions farther than this many building diagonals from the observed cloud's box are
        taken to be in another frame: `PredictedPointsError`.
    free_distance : float
        RANSAC inlier distance (metres) among free predictions (a network's scatter is wider
        than a scan's noise).
    min_free_predictions : int
        A plane of free (unsnapped) predictions must hold at least this many predictions (not
        densified points): a network's scatter otherwise forms many small planes that slow the
        selection and can win it (measured with the first cpu model: 24 planes instead of 7,
        3 s of MILP, an L 88% too small). At 12, 256 true missing points of an L lost a wing's
        small face (11 polygons for 12); 8 kept it.
    max_free_planes : int
        Most planes formed by free predictions (the best supported are kept).
    shown_roof_band : float or None
        Where the scan lacks its roof and its walls' top edges show a sloped one (gable ends, a
        shed's sloped sides: `roof.infer_roof`'s ``"sloped"``), predictions above that roof, or
        less than this (metres) below it, are dropped, and the rest may only extend observed
        planes: the walls' evidence is sharper than a network's points, which lie a metre or
        more off the surface. None keeps them all (see `steps._under_shown_roof`).
    cut_top_rise, cut_top_share : float
        ... unless more than ``cut_top_share`` of the predictions lie more than
        ``cut_top_rise`` (metres) above that roof: then the walls' tops are where a scan cut
        off from above ends, not the roof, and the predictions are all kept. Tuning seeds:
        the two such crops had 89% and 93% of their predictions over 1 m above, the 13 scans
        without their roof at most 68%.
    trusted_scatter : float
        Predictions as precise as a scan are trusted over the walls: the rule above (and
        `roofless_walls`) does not apply when their median local scatter
        (`prediction_scatter`) is at most this (metres).
        Tuning scans (4 kinds x 2 seeds x crop 25%, crop 40%, wall gone): the true missing
        points 0.015-0.037 m (0.18 on one 40% crop), the bundled network's 0.10-0.38 m.
    roofless_margin : float or None
        `roofless_walls`: predictions farther than this (metres) outside the plan outline of
        the observed points (`outline.roof_outline`: concave, holes allowed) are beyond the
        scan. None keeps them all.
    roof_drop : float
        ... and one of them lies under no roof where it is more than this (metres) below the
        highest of the ``roof_neighbours`` observed points nearest it in plan.
    roofed_share : float
        When fewer than this share of the predictions beyond the scan rise to the roof there,
        they are all dropped (a wall beyond the roof's edge, as a network predicts for a wall
        the scan missed); when more do, a crop took a part of the building, walls and roof, and
        they are all kept. Measured with the bundled ``cpu_mix`` network on the synthetic test
        scans of `benchmarks/incomplete.py` (tuned on each kind's first seed, 3 000 000 + 100 k):
        a wall or two walls gone 0.00-0.33 of them rise to the roof (held-out seeds up to 0.44,
        and 0.51, 0.69 and 1.00 on three wall-gone scans, one with 10 beyond), a crop of 25%
        or 40% 0.91-1.00 (held out 0.75-1.00, and 0.42 on one crop 40%), a crop of 10%
        0.00-0.91.
    roof_neighbours : int
    roof_probe : float
        ... a prediction beyond the scan counts as roof too where the seen roof falls by more
        than ``roof_drop`` from the outline's edge nearest it to this far (metres) inward,
        square to that edge: the edge is a ridge or a cut across a slope that went on down
        beyond it (an occlusion band that took a roof face turned to the scanner), not an eave
        or a gable end (along which the roof neither rises nor falls).
    wall_reach : float
        How far inside the outline's edge (metres) the wall-height predictions go with the ones
        beyond it: a network's scatter of one wall straddles the roof's edge by a metre or
        more, and predictions deeper in may fill an inner wall that the outline does not give
        (around a courtyard smaller than its holes, `outline.OutlineConfig.min_hole_area`).
    roofless_max_walls : float
        The rule is for scans that see their walls (`WALLED_SHARE` of their points and more
        on near-vertical planes, `wall_share`), and at most this share: where walls hold
        more, the scan did not see its roof (the synthetic test scans without their roof
        0.97-0.99, all the others at most 0.97: one crop 40%; the next 0.94), and its walls'
        points ring the roof's plan with holes that the roof's predictions fill.
    """

    keep_out: float = 3.0
    snap_distance: float = 0.4
    snap_reach: float = 0.6
    neighbours: int = 6
    max_patch: int = 400
    max_frame_distance: float = 1.0
    free_distance: float = 0.25
    min_free_predictions: int = 8
    max_free_planes: int = 6
    shown_roof_band: float | None = 0.5
    cut_top_rise: float = 1.0
    cut_top_share: float = 0.8
    trusted_scatter: float = 0.06
    roofless_margin: float | None = 0.3
    roof_drop: float = 0.5
    roofed_share: float = 0.5
    roof_neighbours: int = 20
    roof_probe: float = 2.0
    wall_reach: float = 2.0
    roofless_max_walls: float = 0.95

    def marks_a_cut(self, rise: np.ndarray) -> bool:
        """Whether predictions ``rise`` metres above a roof inferred from the walls' sloped tops
        (`height_over_roof`) say those tops are a cut's edge (``cut_top_share``, ``cut_top_rise``)."""
        return bool(np.mean(rise > self.cut_top_rise) > self.cut_top_share)


@dataclass
class PredictedSupport:
    """What `predicted_support` made of the predictions.

    Attributes
    ----------
    points, normals : (M, 3) float64
        The densified predicted points and their unit normals (local frame).
    plane : (M,) int64
        The observed plane each point was snapped to, -1 for free points.
    owner : (M,) int64
        The kept prediction each point was densified from.
    centres, centre_normals : (K, 3) float64
        The kept predictions (snapped where snapped) and their normals.
    centre_step : (K,) float64
        The side of each kept prediction's patch (metres).
    centre_plane : (K,) int64
        The observed plane each kept prediction was snapped to, -1 when free.
    n_given, n_kept, n_snapped : int
        Predictions given, kept after the drop, and of those snapped onto an observed plane.
    n_as_walls : int
        Predictions dropped as a wall's scatter under a roof the scan saw whole
        (`roofless_walls`), among those not on an observed surface.
    """

    points: np.ndarray
    normals: np.ndarray
    plane: np.ndarray
    owner: np.ndarray
    centres: np.ndarray
    centre_normals: np.ndarray
    centre_step: np.ndarray
    centre_plane: np.ndarray
    n_given: int = 0
    n_kept: int = 0
    n_snapped: int = 0
    n_as_walls: int = 0


def check_predicted(predicted, observed_world: np.ndarray, config: PredictedConfig = PredictedConfig()) -> np.ndarray:
    """Validate predicted points against the observed cloud (both in the input's frame).

    Returns
    -------
    (M, 3) float64

    Raises
    ------
    PredictedPointsError
        Not an (M, 3) array, or far from the observed cloud (another frame or unit).
    NonFiniteInputError
        NaN or infinite coordinates (from `frame.as_points`).
    """
    from ..geometry.frame import as_points

    if isinstance(predicted, np.ndarray) and predicted.ndim == 2 and predicted.shape[0] == 0:
        return np.zeros((0, 3))
    try:
        points = as_points(predicted, name="predicted")
    except EmptyInputError as error:  # the shape (an empty prediction is fine, handled above)
        raise PredictedPointsError(f"predicted points must be an (M, 3) array or a point cloud: {error}") from None
    lo, hi = observed_world.min(axis=0), observed_world.max(axis=0)
    diagonal = float(np.linalg.norm(hi - lo)) or 1.0
    outside = np.linalg.norm(np.maximum(lo - points, 0.0) + np.maximum(points - hi, 0.0), axis=1)
    if np.median(outside) > config.max_frame_distance * diagonal:
        raise PredictedPointsError(
            f"the predicted points lie a median {np.median(outside):.3g} m outside the observed cloud's box "
            f"(diagonal {diagonal:.3g} m): are they in another frame or unit? Pass them in the cloud's own coordinates"
        )
    return points


def height_over_roof(predicted: np.ndarray, roof_points: np.ndarray) -> np.ndarray:
    """How far each prediction lies above a roof inferred from the walls.

    Parameters
    ----------
    predicted : (P, 3) float64
        A completion's points, local frame (metres).
    roof_points : (R, 3) float64, R >= 1
        The inferred roof's virtual points: a plan grid over the walls' outline, each at the
        roof's height there (`roof.infer_roof`).

    Returns
    -------
    (P,) float64
        Metres above (negative: below) the roof point nearest in plan, also beyond the
        outline: a prediction just outside a wall and above the eave would raise that wall's
        top edge, which the roof is inferred from.
    """
    from scipy.spatial import cKDTree

    if len(predicted) == 0:
        return np.zeros(0)
    _, nearest = cKDTree(roof_points[:, :2]).query(predicted[:, :2], k=1)
    return predicted[:, 2] - roof_points[nearest, 2]


def prediction_scatter(predicted: np.ndarray, neighbours: int = 8) -> float:
    """How far predictions stray from a surface: the median, over the predictions, of the RMS
    distance of each one's ``neighbours`` nearest predictions (itself included) to their
    best-fitting plane (metres). About the scan noise for points on the true surface, a few
    decimetres for a network's scatter; inf for fewer than ``neighbours`` points."""
    from scipy.spatial import cKDTree

    if len(predicted) < neighbours:
        return float("inf")
    _, index = cKDTree(predicted).query(predicted, k=neighbours)
    neighbourhoods = predicted[index]
    centred = neighbourhoods - neighbourhoods.mean(axis=1, keepdims=True)
    smallest = np.linalg.svd(centred, compute_uv=False)[:, -1]
    return float(np.median(smallest) / np.sqrt(neighbours))


def _tangent_basis(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangent vectors (M, 3) each, orthogonal to the (M, 3) unit normals."""
    helper = np.where(np.abs(normals[:, 2:3]) < 0.9, np.array([[0.0, 0.0, 1.0]]), np.array([[1.0, 0.0, 0.0]]))
    u = np.cross(normals, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return u, np.cross(normals, u)


def predicted_support(
    predicted: np.ndarray,
    observed: np.ndarray,
    spacing: float,
    planes: list,
    config: PredictedConfig = PredictedConfig(),
    seed: int = 0,
) -> PredictedSupport:
    """Densified, snapped predicted points in the local frame.

    Parameters
    ----------
    predicted : (P, 3) float64
        A completion's points, local frame (metres).
    observed : (N, 3) float64
        The optimised observed cloud, local frame.
    spacing : float
        Observed point spacing after optimisation (metres): the patches' spacing.
    planes : list[Plane]
        Planes detected in the observed cloud (inliers index ``observed``).
    seed : int
        Seeds the patches' jitter.

    Returns
    -------
    PredictedSupport
    """
    from scipy.spatial import cKDTree

    none = np.zeros(0, dtype=np.int64)
    empty = PredictedSupport(np.zeros((0, 3)), np.zeros((0, 3)), none, none, np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), none,
                             n_given=len(predicted))
    if len(predicted) == 0 or len(observed) == 0:
        return empty
    observed_tree = cKDTree(observed)
    near, _ = observed_tree.query(predicted, k=1)
    kept = predicted[near > config.keep_out * spacing]
    # The rule is for a network's scatter: points as precise as a scan are where they are.
    walls = wall_share(planes, len(observed))
    if (WALLED_SHARE <= walls <= config.roofless_max_walls
            and prediction_scatter(predicted) > config.trusted_scatter):
        as_walls = roofless_walls(kept, observed, config, seed=seed)
        kept = kept[~as_walls]
        n_as_walls = int(as_walls.sum())
    else:
        n_as_walls = 0
    if len(kept) == 0:
        return replace(empty, n_as_walls=n_as_walls)

    plane_of = _snap(kept, observed, planes, config)
    snapped = plane_of >= 0
    tree = cKDTree(kept)
    normals, step = _areas_and_normals(kept, tree, planes, plane_of, spacing, config)
    points, out_normals, owner = _patches(kept, normals, step, spacing, config, seed)
    # Patches tile the predicted region without overlap: a patch point belongs to the prediction
    # nearest it (a Voronoi cell); and a patch must not spill onto observed surfaces.
    _, nearest = tree.query(points, k=1)
    # Only whether an observed point lies within the bound matters: the bounded search stops
    # early (a tenth of the unbounded one's time on 10^5 patch points), and is inf past it.
    seen_within = 0.5 * config.keep_out * spacing
    near, _ = observed_tree.query(points, k=1, distance_upper_bound=seen_within)
    off_seen = (near >= seen_within) & (np.atleast_1d(nearest) == owner)
    # ... nor reach past the points it comes from: a patch at a wall's foot or a roof's edge
    # would otherwise hang half a patch below the ground or beyond the eave (a lower ground, a
    # larger roof). Kept: inside the plan hull and height span of the observed and predicted
    # points.
    off_seen &= _inside_hull(points, np.concatenate([observed, kept]))
    return PredictedSupport(points[off_seen], out_normals[off_seen], plane_of[owner][off_seen], owner[off_seen],
                            kept, normals, step, plane_of, n_given=len(predicted), n_kept=len(kept), n_snapped=int(snapped.sum()),
                            n_as_walls=n_as_walls)


def _snap(kept: np.ndarray, observed: np.ndarray, planes: list, config: PredictedConfig) -> np.ndarray:
    """Snap ``kept`` (in place) onto the nearest observed plane whose inlier extent, grown by
    ``snap_reach``, holds the point; returns each point's (K,) plane index, -1 where none."""
    lo, hi = observed.min(axis=0), observed.max(axis=0)
    reach = config.snap_reach * float(np.linalg.norm(hi[:2] - lo[:2]))
    plane_of = np.full(len(kept), -1)
    best = np.full(len(kept), np.inf)
    for k, plane in enumerate(planes):
        if len(plane.inliers) < 3:
            continue
        inl = observed[plane.inliers]
        dist = np.abs(kept @ plane.normal + plane.offset)
        box_lo, box_hi = inl.min(axis=0) - reach, inl.max(axis=0) + reach
        inside = np.all((kept >= box_lo) & (kept <= box_hi), axis=1)
        better = inside & (dist <= config.snap_distance) & (dist < best)
        plane_of[better] = k
        best[better] = dist[better]
    snapped = plane_of >= 0
    if snapped.any():
        plane_normals = np.array([p.normal for p in planes])[plane_of[snapped]]
        plane_offsets = np.array([p.offset for p in planes])[plane_of[snapped]]
        d = np.einsum("ij,ij->i", kept[snapped], plane_normals) + plane_offsets
        kept[snapped] -= d[:, None] * plane_normals
    return plane_of


def _areas_and_normals(kept: np.ndarray, tree, planes: list, plane_of: np.ndarray, spacing: float, config: PredictedConfig):
    """Each prediction's unit normal (its plane's where snapped, else its neighbours' fit) and
    side of the square it stands for (metres), from the k-nearest-neighbour density on a
    surface: k neighbours within r_k means pi r_k^2 / k square metres a point."""
    snapped = plane_of >= 0
    normals = np.zeros_like(kept)
    if snapped.any():
        normals[snapped] = np.array([p.normal for p in planes])[plane_of[snapped]]
    k = min(config.neighbours + 1, len(kept))
    dist, index = tree.query(kept, k=k)
    dist, index = np.atleast_2d(dist), np.atleast_2d(index)
    step = np.sqrt(np.pi / (k - 1)) * dist[:, -1] if k > 1 else np.full(len(kept), spacing)
    step = np.maximum(step, spacing)
    free = ~snapped
    if free.any():
        neighbourhood = kept[index[free]]  # (F, k, 3)
        centred = neighbourhood - neighbourhood.mean(axis=1, keepdims=True)
        _, _, vt = np.linalg.svd(centred, full_matrices=False)
        normals[free] = vt[:, -1, :] if k >= 3 else np.array([0.0, 0.0, 1.0])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return normals, step


def _patches(kept: np.ndarray, normals: np.ndarray, step: np.ndarray, spacing: float, config: PredictedConfig, seed: int):
    """A square patch of side ``step`` around each prediction, on its plane, at the observed
    spacing (jittered, seeded): the (Q, 3) points, their upward (Q, 3) normals and (Q,) owners.
    At the observed spacing a predicted region weighs in the energy as an observed one of the
    same area."""
    side = np.clip(np.round(step / spacing).astype(int), 1, int(np.sqrt(config.max_patch)))
    counts = side * side
    owner = np.repeat(np.arange(len(kept)), counts)
    local = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    rng = np.random.default_rng(seed)
    grid_side = side[owner]
    a = (local % grid_side + 0.5) / grid_side - 0.5 + rng.uniform(-0.25, 0.25, len(owner)) / grid_side
    b = (local // grid_side + 0.5) / grid_side - 0.5 + rng.uniform(-0.25, 0.25, len(owner)) / grid_side
    u, v = _tangent_basis(normals)
    points = kept[owner] + (a * step[owner])[:, None] * u[owner] + (b * step[owner])[:, None] * v[owner]
    out_normals = normals[owner].copy()
    out_normals[out_normals[:, 2] < 0] *= -1.0
    return points, out_normals, owner


# Planes within 10 degrees of vertical are walls.
_NEAR_VERTICAL = float(np.sin(np.radians(10.0)))


def wall_share(planes: list, n_points: int) -> float:
    """The share of ``n_points`` (a cloud's) that its near-vertical planes (`planes.Plane`
    list, inliers indexing that cloud) hold: under about a tenth, an airborne scan."""
    if n_points <= 0:
        return 0.0
    return sum(len(p.inliers) for p in planes if abs(p.normal[2]) < _NEAR_VERTICAL) / n_points


def roofless_walls(predicted: np.ndarray, observed: np.ndarray, config: PredictedConfig = PredictedConfig(),
                   seed: int = 0) -> np.ndarray:
    """Which predictions make walls under a roof the scan saw whole.

    Parameters
    ----------
    predicted : (P, 3) float64
        A completion's points, local frame, z up (metres).
    observed : (N, 3) float64
        The observed cloud, same frame.
    seed : int
        Seeds the sample of observed points whose plan outline (`outline.roof_outline`, holes
        allowed) tells where the scan ends (`_plan_outline`).

    Returns
    -------
    (P,) bool
        Where fewer than ``config.roofed_share`` of the predictions farther than
        ``config.roofless_margin`` outside the outline count as roof (within
        ``config.roof_drop`` of the highest observed point near them in plan, or past a seen
        roof that falls away inward from the outline's edge: ``config.roof_probe``), True for
        those beyond the outline and for the predictions lower than that within
        ``config.wall_reach`` inside its edge (the same wall's scatter); otherwise all False.
        A network asked to complete a scan without a wall puts that wall's points on both
        sides of the roof's edge, some beyond the roof. A true wall stands under the roof's
        edge, which the outline gives (`walls.infer_walls`); the scatter would move it
        outward or inward. A crop that took a part of the building, walls and roof, leaves
        predictions at roof height beyond the scan: they are all kept. The outline, not the
        convex hull: a wall missing in a U's or an L's notch, or around a courtyard, has its
        scatter inside the hull but outside the outline.
    """
    import shapely
    from scipy.spatial import cKDTree

    none = np.zeros(len(predicted), dtype=bool)
    if config.roofless_margin is None or len(predicted) == 0 or len(observed) < 3:
        return none
    outline = _plan_outline(observed, seed)
    if outline is None:  # the observed points lie on a line in plan: no area to test against
        return none
    plan_points = shapely.points(predicted[:, :2])
    edge_distance = shapely.distance(outline.boundary, plan_points)
    outside = np.where(shapely.contains_xy(outline, predicted[:, 0], predicted[:, 1]), -edge_distance, edge_distance)
    beyond = outside > config.roofless_margin
    if not beyond.any():
        return none
    plan = cKDTree(observed[:, :2])
    k = min(config.roof_neighbours, len(observed))

    def top_near(xy):
        nearest = plan.query(xy, k=k)[1].reshape(len(xy), -1)
        return observed[nearest, 2].max(axis=1)

    roof_there = top_near(predicted[:, :2])
    under = predicted[:, 2] <= roof_there - config.roof_drop
    # Where the seen roof falls away inward from the outline's edge (a ridge, a cut across a
    # slope that went on down beyond), a prediction beyond it may lie lower and still be roof.
    # Inward is square to the edge: along a gable end the roof neither rises nor falls.
    edge = shapely.get_coordinates(shapely.shortest_line(outline.boundary, plan_points[beyond]))[0::2]
    inward = edge - predicted[beyond, :2]
    inward /= np.maximum(np.linalg.norm(inward, axis=1, keepdims=True), 1e-9)
    falls = top_near(edge + config.roof_probe * inward) < top_near(edge) - config.roof_drop
    roofed = ~under[beyond] | falls
    # The wall the network scattered across the roof's edge: beyond it, and under the roof near it.
    return (beyond | (under & (outside > -config.wall_reach))) if np.mean(roofed) < config.roofed_share else none


def _plan_outline(observed: np.ndarray, seed: int = 0):
    """`outline.roof_outline` of (N, 3) points' plan (a sample of them, as `walls.infer_walls`
    takes), or None where they have no area in plan."""
    from ..errors import DegenerateInputError
    from .outline import HULL_SAMPLE, roof_outline

    try:
        return roof_outline(observed[:, :2], sample=HULL_SAMPLE, seed=seed)
    except DegenerateInputError:
        return None


def _inside_hull(points: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """(N,) bool: inside the plan convex hull and the height span of the reference points.

    The hull's half-planes (scipy's Qhull) test all points at once: a tenth of the time shapely's
    point-in-polygon took on the patch points."""
    from scipy.spatial import ConvexHull, QhullError

    z_lo, z_hi = reference[:, 2].min(), reference[:, 2].max()
    inside = (points[:, 2] >= z_lo) & (points[:, 2] <= z_hi)
    try:
        equations = ConvexHull(reference[:, :2]).equations  # (H, 3): n . xy + d <= 0 inside
    except QhullError:  # the reference lies on a line in plan: no area to clip to
        return inside
    return inside & np.all(points[:, :2] @ equations[:, :2].T + equations[:, 2] <= 1e-6, axis=1)


def join_predicted(points: np.ndarray, normals: np.ndarray, planes: list, support: PredictedSupport, spacing: float,
                   plane_config, seed: int = 0, config: PredictedConfig = PredictedConfig()):
    """Append densified predictions to the optimised cloud and its planes.

    Snapped points join their observed plane's inliers. Free points get planes of their own:
    `planes.detect_planes` on the free predictions alone (not their patch points, and not the
    observed cloud, so that observed planes are not re-cut), each patch then projected onto its
    prediction's plane; free points on no such plane are dropped. ``support.points`` and
    ``support.normals`` are projected in place.

    Returns
    -------
    points, normals : (N + M, 3) float64
    planes : list[Plane]
        Observed planes (with snapped inliers added) followed by planes of free predictions.
    n_observed : int
        ``points[n_observed:]`` are predicted.
    """

    from ..errors import NotEnoughPlanesError
    from .planes import Plane, detect_planes

    n_observed = len(points)
    if len(support.points) == 0:
        return points, normals, planes, n_observed
    index = n_observed + np.arange(len(support.points))
    planes = [Plane(p.normal.copy(), p.offset, p.inliers.copy(), p.kind) for p in planes]
    snapped = support.plane >= 0
    for k in np.unique(support.plane[snapped]):
        planes[k].inliers = np.concatenate([planes[k].inliers, index[support.plane == k]])
    free = np.flatnonzero(~snapped)
    keep = snapped.copy()
    free_centres = np.flatnonzero(support.centre_plane < 0)
    if len(free) and len(free_centres) >= config.min_free_predictions:
        # Planes among the free predictions themselves (a few hundred at most, not their
        # thousands of patch points), then each patch follows its prediction.
        free_config = replace(plane_config, min_support=config.min_free_predictions, min_support_fraction=0.0,
                              distance=max(plane_config.distance, config.free_distance))
        try:
            found = detect_planes(support.centres[free_centres], support.centre_normals[free_centres],
                                  float(np.median(support.centre_step[free_centres])), free_config, seed=seed)
        except NotEnoughPlanesError:  # the free predictions are scatter: they form no plane
            found = []
        found = sorted(found, key=lambda p: -len(p.inliers))[: config.max_free_planes]
        centre_plane = np.full(len(support.centres), -1)
        for k, plane in enumerate(found):
            centre_plane[free_centres[plane.inliers]] = k
        point_plane = centre_plane[support.owner[free]]
        for k, plane in enumerate(found):
            members = free[point_plane == k]
            if len(members) == 0:
                continue
            # Onto the plane the predictions agree on (a patch lies on its own local plane).
            support.points[members] -= np.outer(support.points[members] @ plane.normal + plane.offset, plane.normal)
            support.normals[members] = plane.normal
            planes.append(Plane(plane.normal, plane.offset, index[members], "detected"))
            keep[members] = True
    # Free points on no kept plane are dropped: they would support nothing, yet widen the box.
    reindex = np.cumsum(keep) - 1
    for plane in planes:
        predicted = plane.inliers >= n_observed
        plane.inliers = np.concatenate([plane.inliers[~predicted], n_observed + reindex[plane.inliers[predicted] - n_observed]])
    return (np.concatenate([points, support.points[keep]]), np.concatenate([normals, support.normals[keep]]), planes,
            n_observed)


def polygon_support(polygons: list, points: np.ndarray, distance: float) -> list[np.ndarray]:
    """Per model polygon, the indices of the points that support it: within ``distance``
    (metres) of its plane and inside it in the plane's frame. ``points`` (N, 3) and
    ``polygons`` share one frame."""
    import shapely

    from ..geometry.polygons import _plane_basis

    support = []
    for polygon in polygons:
        dist = np.abs(points @ polygon.normal + polygon.offset)
        near = np.flatnonzero(dist <= distance)
        if len(near) == 0:
            support.append(near)
            continue
        basis = _plane_basis(polygon.normal)
        origin = polygon.outer[0]
        ring = shapely.Polygon((polygon.outer - origin) @ basis.T, [(h - origin) @ basis.T for h in polygon.holes])
        uv = (points[near] - origin) @ basis.T
        support.append(near[shapely.contains_xy(ring.buffer(distance), uv[:, 0], uv[:, 1])])
    return support


def support_share(support: list, marked: np.ndarray, unsupported: float = 0.0) -> np.ndarray:
    """Per polygon, the share of its supporting points (`polygon_support`) that ``marked``
    ((N,) bool: predicted, or any other kind not observed) marks; ``unsupported`` for a polygon
    with no support."""
    return np.array([float(marked[index].mean()) if len(index) else float(unsupported) for index in support])


def predicted_share(polygons: list, points: np.ndarray, predicted: np.ndarray, distance: float) -> np.ndarray:
    """Per model polygon, the share of its supporting points (`polygon_support`) that are
    predicted (``predicted`` (N,) bool); a polygon with no support gets 0.

    Returns
    -------
    (F,) float64 in [0, 1]
    """
    return support_share(polygon_support(polygons, points, distance), predicted)
