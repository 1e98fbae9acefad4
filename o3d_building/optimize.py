"""Stage 1, point cloud optimisation: outliers out, an even density, normals.

Works on recentred coordinates (see `frame`). Uses Open3D's statistical outlier removal, voxel
down-sampling and normal estimation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["OptimizeConfig", "optimize_cloud", "point_spacing"]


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
    """

    outlier_neighbours: int = 16
    outlier_std_ratio: float = 3.0
    voxel_size: float | None = None
    max_points: int = 8000
    normal_neighbours: int = 16


def point_spacing(points: np.ndarray, sample: int = 2000, seed: int = 0) -> float:
    """Median distance from a point to its nearest neighbour (metres), on a random sample."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    probe = points if len(points) <= sample else points[rng.choice(len(points), sample, replace=False)]
    distances, _ = cKDTree(points).query(probe, k=2)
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
        extent = np.ptp(kept, axis=0)
        # Surface area of the bounding box is an upper bound of the scanned area.
        area = 2.0 * (extent[0] * extent[1] + extent[1] * extent[2] + extent[0] * extent[2])
        voxel = max(spacing, float(np.sqrt(area / max(config.max_points, 1))) * 0.5)
    cloud = cloud.voxel_down_sample(voxel)
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(config.normal_neighbours))
    out = np.asarray(cloud.points).copy()
    normals = np.asarray(cloud.normals).copy()
    normals[normals[:, 2] < 0] *= -1.0
    return out, normals, point_spacing(out, seed=seed)
