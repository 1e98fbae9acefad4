"""Predicted points from a scan's own mirror symmetry: a source of points for a hole, apart
from the completion network.

Most buildings are symmetric about a vertical plane along or across their main axis (a gable
about its ridge, a block about its middle). Where a crop or an occlusion took a part of one
side, the mirror image of the other side is a guess at the missing part made of the building's
own surface, at the scan's own density.

`mirror_missing` finds, for the scan's main plan axes (the minimum-area rectangle of its plan),
the vertical plane across an axis whose mirror image of the scan best lands on the scan itself,
keeps it when enough of the image does (``SymmetryConfig.min_score``), and returns the mirrored
points that land where the scan has none. The points go to `pipeline.reconstruct` through
``predicted=`` as any prediction does.

Measured against the completion network, and not in the default path: through ``predicted=`` on
the 120 real 25% crops of `benchmarks/results/generalisation.md`, 18 come back within 5% of the
whole scan's model (tuning halves 8 of 60, held out 10 of 60; ``door_mirror``), against 45 with
the ``cpu_general`` network's points (26 and 19; ``door_general``) and 10 plain; worse than
plain 20 and 28 times. On the houses of another generator, 26 of 36 against 29 (plain 32).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..geometry.frame import as_points

__all__ = ["SymmetryConfig", "Mirror", "mirror_missing", "find_mirror"]


@dataclass(frozen=True)
class SymmetryConfig:
    """How a scan's mirror symmetry is found and used.

    Attributes
    ----------
    min_score : float
        A mirror plane is used when at least this share of the scan's mirror image lies within
        the tolerance of a scanned point. `tests/test_symmetry.py`'s 20 x 10 m gable mirrored
        across its ridge scores 1.0, 0.87 with a seventh of it gone; a shed roof of the same
        plan across the same plane 0.28 and 0.32.
    tolerance : float or None
        Metres: how near a mirrored point must lie to a scanned one to count as on the scan;
        one farther is new. None: twice the scan's median point spacing, at least 0.1 m.
    sample : int
        Points drawn (seeded) to score each candidate plane.
    offset_step : float
        The candidate planes' spacing along an axis, as a share of the tolerance.
    across_length : bool
        Mirror across the plane that cuts the building across its length too, not only the one
        along it. Off: a roof whose section is the same all along (a gable along its ridge)
        lands on itself across any such plane, so the plane's place there is a guess, and its
        image lands beyond the building's end. On, on the same real crops: 17 of 120 within
        5% against 18, worse than plain 32 times against 20 (``door_mirror_across``).
    """

    min_score: float = 0.5
    tolerance: float | None = None
    sample: int = 2000
    offset_step: float = 0.5
    across_length: bool = False


@dataclass
class Mirror:
    """A vertical mirror plane: points ``p`` with ``p[:2] @ axis == offset`` (metres, the frame
    of the points it was found in), and the share of the scan's image that lands on the scan."""

    axis: np.ndarray = field(default_factory=lambda: np.zeros(2))
    offset: float = 0.0
    score: float = 0.0

    def reflect(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) points mirrored across the plane."""
        out = np.array(points, dtype=float, copy=True)
        out[:, :2] -= 2.0 * (out[:, :2] @ self.axis - self.offset)[:, None] * self.axis
        return out


def mirror_missing(cloud, config: SymmetryConfig = SymmetryConfig(), seed: int = 0) -> np.ndarray:
    """The scan's mirror image where the scan has no points: (M, 3) predicted points, the
    cloud's frame (metres); (0, 3) when no plane scores ``config.min_score``.

    Parameters
    ----------
    cloud : open3d.geometry.PointCloud or (N, 3) array
        One building, Z-up.
    config : SymmetryConfig
    seed : int
        Seeds the sample each candidate plane is scored on.
    """
    from scipy.spatial import cKDTree

    world = as_points(cloud, name="cloud")
    centre = world.mean(axis=0)
    points = world - centre
    tolerance = config.tolerance or _tolerance(points)
    rng = np.random.default_rng(seed)
    predicted = np.zeros((0, 3))
    axes = _main_axes(points)
    for axis in axes if config.across_length else axes[1:]:
        known = np.concatenate([points, predicted])
        mirror = find_mirror(known, axis, tolerance, config, rng)
        if mirror.score < config.min_score:
            continue
        image = mirror.reflect(known)
        distance, _ = cKDTree(known).query(image, k=1)
        predicted = np.concatenate([predicted, image[distance > tolerance]])
    return predicted + centre


def find_mirror(points: np.ndarray, axis: np.ndarray, tolerance: float, config: SymmetryConfig = SymmetryConfig(),
                rng: np.random.Generator | None = None) -> Mirror:
    """The vertical plane across unit plan ``axis`` (2,) whose mirror image of (N, 3) ``points``
    lands best on them: planes every ``config.offset_step`` x ``tolerance`` metres between the
    10th and 90th percentiles of the points along the axis, each scored on a sample."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(0) if rng is None else rng
    tree = cKDTree(points)
    sample = points[rng.choice(len(points), min(config.sample, len(points)), replace=False)]
    along = points[:, :2] @ axis
    lo, hi = np.percentile(along, [10, 90])
    offsets = np.arange(lo, hi + 1e-9, max(config.offset_step * tolerance, 1e-3))
    if len(offsets) == 0:
        return Mirror(axis, float(np.median(along)), 0.0)
    # One query for every candidate plane: the sample mirrored across each, stacked.
    s = sample[:, :2] @ axis
    images = np.repeat(sample[None], len(offsets), axis=0)
    images[:, :, :2] -= 2.0 * (s[None, :] - offsets[:, None])[:, :, None] * axis
    distance, _ = tree.query(images.reshape(-1, 3), k=1, distance_upper_bound=tolerance)
    scores = np.isfinite(distance).reshape(len(offsets), -1).mean(axis=1)
    best = int(np.argmax(scores))
    return Mirror(np.asarray(axis, dtype=float), float(offsets[best]), float(scores[best]))


def _main_axes(points: np.ndarray) -> list[np.ndarray]:
    """The two unit plan axes of the minimum-area rectangle around the points' plan, the longer
    side's first."""
    import shapely

    rectangle = shapely.minimum_rotated_rectangle(shapely.MultiPoint(points[:, :2]))
    ring = np.asarray(getattr(rectangle, "exterior", rectangle).coords)
    if len(ring) < 4:
        return [np.array([1.0, 0.0]), np.array([0.0, 1.0])]
    sides = np.diff(ring[:3], axis=0)
    lengths = np.linalg.norm(sides, axis=1)
    order = np.argsort(-lengths)
    # A mirror plane across an axis is perpendicular to it: the long side's direction first,
    # so the first plane cuts the building across its length.
    return [sides[i] / max(lengths[i], 1e-12) for i in order]


def _tolerance(points: np.ndarray) -> float:
    """Twice the median nearest-neighbour spacing of (N, 3) points, at least 0.1 m."""
    from scipy.spatial import cKDTree

    sample = points[:: max(1, len(points) // 2000)]
    distance, _ = cKDTree(points).query(sample, k=2)
    return max(0.1, 2.0 * float(np.median(distance[:, 1])))
