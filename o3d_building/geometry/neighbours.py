"""Point neighbourhoods: the k-nearest-neighbour covariance that both the completion network's
curvature and the evaluation's planar roof points are computed from."""

from __future__ import annotations

import numpy as np

__all__ = ["local_covariances"]


def local_covariances(points: np.ndarray, k: int = 16) -> np.ndarray:
    """(N, 3, 3) covariance of each point's k nearest neighbours (Open3D), in the points' frame."""
    import open3d as o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))
    cloud.estimate_covariances(o3d.geometry.KDTreeSearchParamKNN(min(k, len(points))))
    return np.asarray(cloud.covariances)
