"""Evaluation of a model against a truth mesh or the input points (benchmarks, tests).

Surface distances use Open3D's ``RaycastingScene`` (exact point-to-triangle distances) on
area-uniform samples of each surface; topology measures use pymeshlab when the ``eval`` extra is
installed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import require
from .frame import Recentred
from .polygons import sample_triangles

__all__ = ["SurfaceDistance", "surface_distance", "points_to_mesh", "sample_mesh", "planar_roof_points", "roof_distances",
           "topology"]


@dataclass(frozen=True)
class SurfaceDistance:
    """Symmetric distances between two surfaces (metres).

    Attributes
    ----------
    hausdorff : float
        max over both directions of the largest sample-to-surface distance.
    rms : float
        root mean square of all sample-to-surface distances, both directions pooled.
    mean_a_to_b, mean_b_to_a : float
    """

    hausdorff: float
    rms: float
    mean_a_to_b: float
    mean_b_to_a: float


def sample_mesh(vertices: np.ndarray, triangles: np.ndarray, n: int, seed: int = 0) -> np.ndarray:
    """(n, 3) points drawn uniformly by area on a triangle mesh."""
    return sample_triangles(vertices, triangles, n, np.random.default_rng(seed))[0]


def points_to_mesh(points: np.ndarray, vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(N,) unsigned distance of each point to the mesh surface (metres).

    Coordinates are recentred on the mesh first: the raycasting scene is float32.
    """
    import open3d as o3d

    centre = Recentred.around(vertices).offset
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor((vertices - centre).astype(np.float32)), o3d.core.Tensor(np.asarray(triangles, dtype=np.uint32))
    )
    query = o3d.core.Tensor((np.asarray(points) - centre).astype(np.float32))
    return scene.compute_distance(query).numpy().astype(np.float64)


def planar_roof_points(points: np.ndarray, k: int = 10, max_variation: float = 0.05, min_normal_z: float = 0.3) -> np.ndarray:
    """(N,) bool: points on a locally planar, non-vertical surface (roof-like), from the points alone.

    A point's k-neighbour covariance gives its surface variation ``l0 / (l0 + l1 + l2)`` and
    its normal (the smallest eigenvector). Vegetation, antennas and stray returns have no
    planar neighbourhood (variation well above 0.05); wall points have a near-horizontal normal.
    The test uses no model, so it can select the points a model is judged on without
    favouring the model.
    """
    from .neighbours import local_covariances

    local = np.asarray(points, dtype=np.float64)
    eigenvalues, eigenvectors = np.linalg.eigh(local_covariances(local - Recentred.around(local).offset, k))
    total = eigenvalues.sum(axis=1)
    variation = np.where(total > 0, eigenvalues[:, 0] / np.where(total > 0, total, 1.0), 1.0)
    normal_z = np.abs(eigenvectors[:, 2, 0])
    return (variation < max_variation) & (normal_z >= min_normal_z)


def roof_distances(points: np.ndarray, vertices: np.ndarray, triangles: np.ndarray, min_height: float = 1.5):
    """Distances from a real scan's roof points to a model, and which of them are planar.

    The roof points are those more than ``min_height`` metres above the model's lowest vertex
    (its ground): airborne scans hold ground and low vegetation that no building model covers.

    Parameters
    ----------
    points : (N, 3) float64
        The scan, in the model's frame (projected coordinates are fine).
    vertices : (V, 3) float64
    triangles : (T, 3) int

    Returns
    -------
    distances : (R,) float64
        Metres, one a roof point, in the points' order.
    planar : (R,) bool
        `planar_roof_points` of the whole scan, at the roof points: the RMS over these leaves
        out trees, antennas and wall points.
    """
    points = np.asarray(points, dtype=np.float64)
    above = points[:, 2] > np.asarray(vertices)[:, 2].min() + min_height
    if not above.any():
        return np.zeros(0), np.zeros(0, dtype=bool)
    return points_to_mesh(points[above], vertices, triangles), planar_roof_points(points)[above]


def surface_distance(mesh_a, mesh_b, n_samples: int = 20000, seed: int = 0) -> SurfaceDistance:
    """Symmetric Hausdorff and RMS distance between two meshes ((V, 3), (T, 3)) tuples or Open3D meshes."""
    va, ta = _arrays(mesh_a)
    vb, tb = _arrays(mesh_b)
    a_to_b = points_to_mesh(sample_mesh(va, ta, n_samples, seed), vb, tb)
    b_to_a = points_to_mesh(sample_mesh(vb, tb, n_samples, seed + 1), va, ta)
    both = np.concatenate([a_to_b, b_to_a])
    return SurfaceDistance(float(both.max()), float(np.sqrt(np.mean(both**2))), float(a_to_b.mean()), float(b_to_a.mean()))


def _arrays(mesh):
    if isinstance(mesh, tuple):
        return np.asarray(mesh[0], dtype=np.float64), np.asarray(mesh[1], dtype=np.int64)
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.triangles, dtype=np.int64)


def topology(mesh) -> dict:
    """pymeshlab's topological measures (needs ``pip install 'o3d_building[eval]'``).

    Returns a dict with ``boundary_edges``, ``non_two_manifold_edges``,
    ``non_two_manifold_vertices``, ``genus`` and ``connected_components_number``.
    """
    pymeshlab = require("pymeshlab", "eval", "topology measures")
    vertices, triangles = _arrays(mesh)
    centre = Recentred.around(vertices).offset
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(vertices - centre, triangles.astype(np.int32)))
    measures = meshset.get_topological_measures()
    keys = ("boundary_edges", "non_two_manifold_edges", "non_two_manifold_vertices", "genus", "connected_components_number")
    return {k: measures.get(k) for k in keys}
