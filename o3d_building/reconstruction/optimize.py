"""Stage 1, point cloud optimisation: thinned once, outliers out, an even density, normals.

Works on recentred coordinates (see `frame`). A dense cloud (a terrestrial or photogrammetric
scan, 10^6 to 10^7 points) is thinned first, once, to a working spacing chosen from its extent
(`thin_cloud`); every later stage sees that cloud, so their cost follows the building, not the
scanner. Uses Open3D's voxel down-sampling, statistical outlier removal and normal estimation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["OptimizeConfig", "optimize_cloud", "point_spacing", "thin_cloud", "working_spacing"]

# The first thinning's spacing against the spacing at which max_points points cover the bounding
# box's surface: two thirds of the down-sampling's voxel (half that spacing), so that it still
# decides the density. Measured on a gable house at 1.7 M points (benchmarks/scaling.py):
# 1/4 gave 5.7x the time of 17 k points, 1/3 4.8x, 1/2 3.3x but moved the volume by -0.33%.
_THIN_FACTOR = 1.0 / 3.0


@dataclass(frozen=True)
class OptimizeConfig:
    """Parameters of the optimisation stage.

    Attributes
    ----------
    outlier_neighbours : int
        Neighbours for the statistical outlier filter (Open3D's ``nb_neighbors``).
    outlier_std_ratio : float
        Points farther than mean + ratio * std of the neighbour distance are dropped.
    voxel_size : float or None
        Down-sampling voxel edge (metres). None picks it from the data: the larger of the
        median point spacing and the spacing that leaves about ``max_points`` points.
    max_points : int
        Budget that bounds the run time of the later stages.
    normal_neighbours : int
        Neighbours for normal estimation.
    thin_above : int
        A cloud of more points is thinned first (`thin_cloud`) at the working spacing before
        anything else; a smaller one goes through as it is (its result does not depend on it).
    thin_spacing : float or None
        Working spacing of that first thinning (metres). None picks it from the extent
        (`working_spacing`): fine enough that the later down-sampling still chooses the density.
    """

    outlier_neighbours: int = 16
    outlier_std_ratio: float = 3.0
    voxel_size: float | None = None
    max_points: int = 8000
    normal_neighbours: int = 16
    thin_above: int = 50_000
    thin_spacing: float | None = None


def _box_area(points: np.ndarray) -> float:
    """Surface area of the axis-aligned bounding box (m^2): an upper bound of the scanned area."""
    extent = np.ptp(points, axis=0)
    return 2.0 * float(extent[0] * extent[1] + extent[1] * extent[2] + extent[0] * extent[2])


def working_spacing(points: np.ndarray, config: OptimizeConfig = OptimizeConfig(), seed: int = 0) -> float:
    """Spacing (metres) the first thinning keeps: ``config.thin_spacing``, or from the extent.

    Two thirds of the voxel the later down-sampling (`optimize_cloud`) picks at the least, so
    that it still decides the density: a third of the spacing at which ``max_points`` points
    cover the bounding box's surface. The thinned cloud then has at most ``9 * max_points``
    points over a bounding box's worth of surface, whatever the scanner's density. The box is the
    0.1-99.9 percentile range of a sample, so that a few far strays cannot widen the spacing.
    """
    if config.thin_spacing is not None:
        return float(config.thin_spacing)
    rng = np.random.default_rng(seed)
    sample = points if len(points) <= 100_000 else points[rng.choice(len(points), 100_000, replace=False)]
    low, high = np.quantile(sample, [0.001, 0.999], axis=0)
    return _THIN_FACTOR * float(np.sqrt(_box_area(np.stack([low, high])) / max(config.max_points, 1)))


def thin_cloud(points: np.ndarray, config: OptimizeConfig = OptimizeConfig(), seed: int = 0) -> np.ndarray:
    """The cloud every later stage works on: a dense one thinned once, a sparse one as it is.

    Parameters
    ----------
    points : (N, 3) float64
        Recentred positions (metres).

    Returns
    -------
    (M, 3) float64
        ``points`` itself when N <= ``config.thin_above``; else the centroids of the occupied
        cells of a grid at `working_spacing` (Open3D's voxel down-sampling), M << N. Sparse
        points (a few wall returns of an airborne scan) keep a cell each, so none is lost.
    """
    if len(points) <= config.thin_above:
        return points
    import open3d as o3d

    spacing = working_spacing(points, config, seed)
    if not spacing > 0:
        return points
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    return np.asarray(cloud.voxel_down_sample(spacing).points)


def point_spacing(points: np.ndarray, sample: int = 2000, seed: int = 0, tree=None) -> float:
    """Median distance from a point to its nearest neighbour (metres), on a random sample;
    ``tree``: a `scipy.spatial.cKDTree` of ``points`` the caller already built."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    probe = points if len(points) <= sample else points[rng.choice(len(points), sample, replace=False)]
    distances, _ = (tree if tree is not None else cKDTree(points)).query(probe, k=2)
    return float(np.median(distances[:, 1]))


def optimize_cloud(points: np.ndarray, config: OptimizeConfig = OptimizeConfig(), seed: int = 0):
    """Clean, thin and orient a recentred cloud.

    Parameters
    ----------
    points : (N, 3) float64
        Recentred positions (metres).
    config : OptimizeConfig

    Returns
    -------
    points : (M, 3) float64
        Kept, down-sampled positions, M <= N.
    normals : (M, 3) float64
        Unit normals (sign arbitrary; oriented towards +z where that is unambiguous).
    spacing : float
        Median point spacing after down-sampling (metres).
    """
    import open3d as o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    if len(points) > config.outlier_neighbours * 2:
        cloud, _ = cloud.remove_statistical_outlier(config.outlier_neighbours, config.outlier_std_ratio)
    kept = np.asarray(cloud.points)
    voxel = config.voxel_size
    if voxel is None:
        spacing = point_spacing(kept, seed=seed)
        voxel = max(spacing, float(np.sqrt(_box_area(kept) / max(config.max_points, 1))) * 0.5)
    cloud = cloud.voxel_down_sample(voxel)
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(config.normal_neighbours))
    out = np.asarray(cloud.points).copy()
    normals = np.asarray(cloud.normals).copy()
    normals[normals[:, 2] < 0] *= -1.0
    return out, normals, point_spacing(out, seed=seed)
