"""Stage 2, planes: iterative RANSAC, split into connected parts, merge, snap, refit.

Input is the optimised, recentred cloud. Output is a list of `Plane` objects, each holding its
inlier indices, in the same local frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import NotEnoughPlanesError
from ..geometry.polygons import neighbour_components

__all__ = ["PlaneConfig", "Plane", "detect_planes", "fit_plane"]

# RANSAC rounds whose plane lies on no face (too few normal-consistent inliers) tolerated
# before detection stops.
_MAX_FAILED_ROUNDS = 5


@dataclass(frozen=True)
class PlaneConfig:
    """Parameters of plane detection.

    Attributes
    ----------
    distance : float
        RANSAC inlier distance (metres).
    min_support : int
        Fewest points a plane (after splitting into connected parts) must keep. 8: sparse
        airborne roofs (City3D's hold a few points a square metre) have annexes and dormer
        faces of 8-12 points; with 12 the median planar-point RMS on the first half of City3D
        was 0.181 m, with 8 0.155 m (``benchmarks/ablate_real.py``).
    min_support_fraction : float
        ... or this share of the cloud, whichever is larger.
    max_planes : int
        Upper bound on RANSAC rounds.
    ransac_iterations : int
        Open3D ``num_iterations`` per round.
    ransac_sample : int
        RANSAC hypothesises on a random sample of at most this many of the remaining points
        (the largest plane dominates a sample as it does the whole); inliers are then taken
        from all remaining points. Bounds each round's cost on dense clouds.
    normal_agreement_deg : float
        A RANSAC inlier is kept only if its estimated normal is within this of the plane's:
        a point of a crossing face lies near the plane along a line, but its normal disagrees.
    connect_factor : float
        Two inliers are connected when closer than this times the point spacing.
    merge_angle_deg : float
        Planes closer than this in angle may merge (PolyFit: 10 degrees) ...
    merge_distance : float or None
        ... if one plane fitted to both keeps 95% of their points within this (metres;
        None: 1.5 x ``distance``).
    snap_angle_deg : float
        Planes within this of vertical / horizontal are snapped to exactly vertical /
        horizontal (below the smallest roof pitch we expect to keep, ~8 degrees).

    The RANSAC is our own (`ransac_plane`): hypotheses drawn from the seed and scored in one
    vectorised step, so that a seed gives the same planes on every run. Open3D's multithreaded
    ``segment_plane`` was an engine here too: its result varies from run to run even with
    ``o3d.utility.random.seed`` set (its threads draw samples in a varying order; four runs on
    one Building3D roof gave four different plane sets, and see isl-org/Open3D#7270). No
    benchmark used it, and a choice that cannot take a seed went.
    """

    distance: float = 0.08
    min_support: int = 8
    min_support_fraction: float = 0.005
    max_planes: int = 40
    ransac_iterations: int = 300
    ransac_sample: int = 2000
    normal_agreement_deg: float = 30.0
    connect_factor: float = 3.0
    merge_angle_deg: float = 10.0
    merge_distance: float | None = None
    snap_angle_deg: float = 5.0


@dataclass
class Plane:
    """A supporting plane ``normal . x + offset = 0`` in the local frame.

    Attributes
    ----------
    normal : (3,) float64
        Unit normal (upward for roofs, sign otherwise arbitrary).
    offset : float
        Metres.
    inliers : (K,) int64
        Indices into the optimised cloud.
    kind : str
        ``"detected"`` for planes found in the points; other stages add ``"wall"`` (inferred
        from an outline) and ``"ground"``.
    """

    normal: np.ndarray
    offset: float
    inliers: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    kind: str = "detected"

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance of (N, 3) points to the plane (metres)."""
        return points @ self.normal + self.offset


def fit_plane(points: np.ndarray, normal: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """Least-squares plane through (N, 3) points; with ``normal`` given, only the offset is fit."""
    centre = points.mean(axis=0)
    if normal is None:
        _, _, vt = np.linalg.svd(points - centre, full_matrices=False)
        normal = vt[-1]
    normal = normal / np.linalg.norm(normal)
    if normal[2] < 0 or (normal[2] == 0 and (normal[0] < 0 or (normal[0] == 0 and normal[1] < 0))):
        normal = -normal
    return normal, -float(normal @ centre)


def _split_connected(points: np.ndarray, indices: np.ndarray, radius: float) -> list[np.ndarray]:
    """Split indices into spatially connected groups (neighbours closer than ``radius``)."""
    if len(indices) < 2:
        return [indices]
    labels = neighbour_components(points[indices], radius)
    return [indices[labels == k] for k in range(int(labels.max()) + 1)]


def _snap(normal: np.ndarray, snap_deg: float) -> np.ndarray | None:
    """The exactly vertical / horizontal normal a near one snaps to, or None."""
    sin_snap = np.sin(np.radians(snap_deg))
    if abs(normal[2]) < sin_snap:
        horizontal = np.array([normal[0], normal[1], 0.0])
        return horizontal / np.linalg.norm(horizontal)
    if np.hypot(normal[0], normal[1]) < sin_snap:
        return np.array([0.0, 0.0, 1.0])
    return None


def detect_planes(
    points: np.ndarray,
    normals: np.ndarray,
    spacing: float,
    config: PlaneConfig = PlaneConfig(),
    seed: int = 0,
) -> list[Plane]:
    """Find the supporting planes of a building scan.

    Parameters
    ----------
    points : (N, 3) float64
        Recentred positions (metres).
    normals : (N, 3) float64
        Unit normals, any sign.
    spacing : float
        Median point spacing (metres), for connectivity.
    config : PlaneConfig
    seed : int
        Seeds the RANSAC's samples and hypotheses (one seed, one result).

    Returns
    -------
    list[Plane]
        Sorted by support, largest first; inliers are disjoint.

    Raises
    ------
    NotEnoughPlanesError
        When no plane reaches the minimum support.
    """
    n_points = len(points)
    min_support = max(config.min_support, int(config.min_support_fraction * n_points))
    cos_agree = np.cos(np.radians(config.normal_agreement_deg))
    remaining = np.arange(n_points)
    found: list[Plane] = []
    radius = config.connect_factor * spacing
    rng = np.random.default_rng(seed)
    failures = 0
    for _ in range(config.max_planes + _MAX_FAILED_ROUNDS):
        if len(found) >= config.max_planes or failures > _MAX_FAILED_ROUNDS:
            break
        if len(remaining) < min_support:
            break
        model = _ransac_round(points, remaining, config, rng)
        normal = np.asarray(model[:3], dtype=np.float64)
        scale = np.linalg.norm(normal)
        if not scale > 0:  # degenerate sample (collinear points): no plane here
            failures += 1
            continue
        normal /= scale
        inliers = remaining[np.abs(points[remaining] @ normal + model[3] / scale) <= config.distance]
        if len(inliers) < min_support:
            break
        agree = np.abs(normals[inliers] @ normal) >= cos_agree
        accepted = inliers[agree]
        if len(accepted) < min_support:
            # The best plane left crosses faces (near edges) rather than lying on one: its
            # points would win every later round too, so they leave the pool.
            remaining = np.setdiff1d(remaining, inliers, assume_unique=True)
            failures += 1
            continue
        # Rejected points go back to the pool; accepted ones leave it, whether or not their
        # connected part is large enough to keep.
        remaining = np.setdiff1d(remaining, accepted, assume_unique=True)
        for part in _split_connected(points, accepted, radius):
            if len(part) >= min_support:
                n, d = fit_plane(points[part])
                found.append(Plane(n, d, part))
    if not found:
        raise NotEnoughPlanesError(
            f"no plane with at least {min_support} points was found in {n_points} points; "
            "check units (metres) and PlaneConfig.distance"
        )
    return _merged_and_snapped(points, found, config)


def _ransac_round(points: np.ndarray, remaining: np.ndarray, config: PlaneConfig, rng: np.random.Generator):
    """One RANSAC plane ``(a, b, c, d)`` of the points left (a seeded sample of at most
    ``ransac_sample`` of them)."""
    sample = remaining
    if len(remaining) > config.ransac_sample:
        sample = np.sort(rng.choice(remaining, config.ransac_sample, replace=False))
    return ransac_plane(points[sample], config.distance, config.ransac_iterations, rng)


def _merged_and_snapped(points: np.ndarray, found: list, config: PlaneConfig) -> list:
    """The planes found, near-coplanar ones merged, each refit (snapped planes keep the snapped
    normal and refit only the offset), sorted by support, largest first."""
    planes = _merge(points, found, config)
    for plane in planes:
        snapped = _snap(plane.normal, config.snap_angle_deg)
        plane.normal, plane.offset = fit_plane(points[plane.inliers], snapped)
    planes.sort(key=lambda p: -len(p.inliers))
    return planes


def ransac_plane(points: np.ndarray, distance: float, iterations: int, rng: np.random.Generator,
                 confidence: float = 0.9999, batch: int = 64) -> np.ndarray:
    """Best plane of up to ``iterations`` random three-point hypotheses, refitted to its inliers.

    Hypotheses are drawn and scored ``batch`` at a time in one vectorised step; drawing stops
    once, at the best inlier share w found so far, ``confidence`` of finding a better sample
    is reached (the usual 1 - (1 - w^3)^k test), so that a dominant plane costs few batches.

    Parameters
    ----------
    points : (N, 3) float64
        Local frame, metres.
    distance : float
        Inlier distance (metres).
    iterations : int
    rng : numpy Generator
        The only source of randomness: one seed, one result.

    Returns
    -------
    (4,) float64
        ``a, b, c, d`` of ``a x + b y + c z + d = 0`` with a unit normal; all zeros when every
        hypothesis was degenerate (collinear or repeated points).
    """
    n = len(points)
    if n < 3:
        return np.zeros(4)
    # float32 halves the (N, batch) residual traffic; points are recentred, so metres fit.
    centre = points.mean(axis=0)
    local = (points - centre).astype(np.float32)
    best_count, best_residual, best_plane = 0, np.inf, None
    drawn = 0
    while drawn < iterations:
        size = min(batch, iterations - drawn)
        drawn += size
        triples = rng.integers(0, n, size=(size, 3))
        p0, p1, p2 = local[triples[:, 0]], local[triples[:, 1]], local[triples[:, 2]]
        normals = np.cross(p1 - p0, p2 - p0)
        lengths = np.linalg.norm(normals, axis=1)
        valid = lengths > 1e-9
        if valid.any():
            normals = normals[valid] / lengths[valid, None]
            offsets = -np.einsum("ij,ij->i", normals, p0[valid])
            residual = np.abs(local @ normals.T + offsets)  # (N, H)
            inside = residual <= distance
            counts = inside.sum(axis=0)
            top = int(counts.max())
            # Most inliers first; among equals, the smallest mean inlier residual (Open3D's rule).
            for h in np.flatnonzero(counts == top):
                mean_residual = float(residual[inside[:, h], h].mean()) if top else np.inf
                if top > best_count or (top == best_count and mean_residual < best_residual):
                    best_count, best_residual = top, mean_residual
                    best_plane = (normals[h].astype(np.float64), float(offsets[h]))
        share = best_count / n
        if share > 0:
            needed = np.log(1.0 - confidence) / np.log(max(1.0 - share**3, 1e-12))
            if drawn >= needed:
                break
    if best_plane is None:
        return np.zeros(4)
    normal, offset = best_plane
    members = np.abs((points - centre) @ normal + offset) <= distance
    if members.sum() >= 3:
        normal, d = fit_plane(points[members])
        return np.r_[normal, d]
    return np.r_[normal, offset - normal @ centre]


def _merge(points: np.ndarray, planes: list[Plane], config: PlaneConfig) -> list[Plane]:
    """Greedily merge near-parallel planes that one plane fits (PolyFit's 10 degrees)."""
    tolerance = config.merge_distance if config.merge_distance is not None else 1.5 * config.distance
    cos_merge = np.cos(np.radians(config.merge_angle_deg))
    planes = sorted(planes, key=lambda p: -len(p.inliers))
    merged = True
    while merged:
        merged = False
        for a in range(len(planes)):
            for b in range(a + 1, len(planes)):
                pa, pb = planes[a], planes[b]
                if abs(pa.normal @ pb.normal) < cos_merge:
                    continue
                union = np.concatenate([pa.inliers, pb.inliers])
                normal, offset = fit_plane(points[union])
                residual = np.abs(points[union] @ normal + offset)
                if np.quantile(residual, 0.95) <= tolerance:
                    planes[a] = Plane(normal, offset, union)
                    del planes[b]
                    merged = True
                    break
            if merged:
                break
    return planes
