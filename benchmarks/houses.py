"""Simple houses from a generator of their own: the family the completion was never tuned on.

`o3d_building.synthetic` makes the buildings every completion model here was trained and every
policy constant tuned on. These houses share none of its code: a rectangle of 8-20 m rotated
anywhere, walls 3-7 m high, and one of four roofs (flat box, shed, gable, hip) at pitches drawn
here. Each is convex, so its closed truth is the convex hull of its corners. The floor is never
scanned (as in any real scan); the density is 15-60 points/m^2 with 2 cm noise.

    python benchmarks/incomplete.py --family houses      # uses these
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull

ROOFS = ("box", "shed", "gable", "hip")


@dataclass(frozen=True)
class House:
    """A convex house and its scan.

    Attributes
    ----------
    roof : str
        One of `ROOFS`.
    vertices : (V, 3) float
        Metres, in the output frame (the offset added).
    triangles : (T, 3) int
        The closed hull, outward.
    face : (T,) int
        The planar face of each triangle (coplanar hull facets share one).
    kind : (F,) str
        "roof", "wall" or "floor", per face.
    volume : float
        Cubic metres.
    """

    roof: str
    vertices: np.ndarray
    triangles: np.ndarray
    face: np.ndarray
    kind: np.ndarray
    volume: float

    @property
    def n_polygons(self) -> int:
        return len(self.kind)


def _corners(roof: str, length: float, width: float, height: float, pitch: float) -> np.ndarray:
    """Corners in the house's own frame: x along the length, the floor at z = 0."""
    x, y = length / 2, width / 2
    plan = np.array([[-x, -y], [x, -y], [x, y], [-x, y]])
    floor = np.c_[plan, np.zeros(4)]
    rise = np.tan(np.radians(pitch))
    if roof == "box":
        return np.r_[floor, np.c_[plan, np.full(4, height)]]
    if roof == "shed":
        eaves = height + (plan[:, 1] + y) * rise
        return np.r_[floor, np.c_[plan, eaves]]
    eaves = np.c_[plan, np.full(4, height)]
    ridge_z = height + y * rise
    inset = y if roof == "hip" else 0.0
    ridge = np.array([[-x + inset, 0.0, ridge_z], [x - inset, 0.0, ridge_z]])
    return np.r_[floor, eaves, ridge]


def _faces(hull: ConvexHull) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Outward triangles, the planar face of each, and each face's kind."""
    triangles = hull.simplices.copy()
    normals = hull.equations[:, :3]
    points = hull.points
    cross = np.cross(points[triangles[:, 1]] - points[triangles[:, 0]], points[triangles[:, 2]] - points[triangles[:, 0]])
    flip = np.einsum("ij,ij->i", cross, normals) < 0
    triangles[flip] = triangles[flip][:, ::-1]
    keys = np.round(hull.equations, 6)
    _, face = np.unique(keys, axis=0, return_inverse=True)
    face = face.ravel()
    nz = normals[np.unique(face, return_index=True)[1], 2]
    kind = np.where(nz < -0.99, "floor", np.where(np.abs(nz) < 0.05, "wall", "roof"))
    return triangles, face, kind


def make_house(roof: str, seed: int, offset=(0.0, 0.0, 0.0)) -> House:
    """One house of `ROOFS` drawn from ``seed``."""
    rng = np.random.default_rng(seed)
    length = rng.uniform(8.0, 20.0)
    width = length * rng.uniform(0.5, 0.9)
    height = rng.uniform(3.0, 7.0)
    pitch = rng.uniform(10.0, 20.0) if roof == "shed" else rng.uniform(25.0, 45.0)
    corners = _corners(roof, length, width, height, pitch)
    angle = rng.uniform(0.0, np.pi)
    rotation = np.array([[np.cos(angle), -np.sin(angle), 0.0], [np.sin(angle), np.cos(angle), 0.0], [0.0, 0.0, 1.0]])
    hull = ConvexHull(corners @ rotation.T + np.asarray(offset, dtype=float))
    triangles, face, kind = _faces(hull)
    return House(roof, hull.points, triangles, face, kind, float(hull.volume))


def scan_house(house: House, seed: int, noise: float = 0.02) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points on every face but the floor, uniform by area.

    Returns
    -------
    points, normals : (N, 3) float
    face : (N,) int
        The face each point was drawn from (`House.face`'s numbering).
    """
    rng = np.random.default_rng(seed + 1)
    density = rng.uniform(15.0, 60.0)
    a, b, c = (house.vertices[house.triangles[:, k]] for k in range(3))
    cross = np.cross(b - a, c - a)
    area = 0.5 * np.linalg.norm(cross, axis=1)
    area[house.kind[house.face] == "floor"] = 0.0
    n = int(density * area.sum())
    tri = rng.choice(len(area), size=n, p=area / area.sum())
    u, v = rng.random(n), rng.random(n)
    fold = u + v > 1.0
    u[fold], v[fold] = 1.0 - u[fold], 1.0 - v[fold]
    points = a[tri] + u[:, None] * (b - a)[tri] + v[:, None] * (c - a)[tri]
    normals = cross[tri] / np.linalg.norm(cross[tri], axis=1, keepdims=True)
    points += rng.normal(0.0, noise, points.shape)
    return points, normals, house.face[tri]


def remove_pattern(house: House, points: np.ndarray, face: np.ndarray, pattern: str, seed: int):
    """Split a scan into (kept, removed) points by ``pattern``: "roof" (every roof face unseen)
    or "wall" (one of the long walls, drawn by ``seed``, unseen). Raises ValueError for
    another pattern."""
    kind = house.kind[face]
    if pattern == "roof":
        gone = kind == "roof"
    elif pattern == "wall":
        walls = np.flatnonzero(house.kind == "wall")
        sizes = np.array([np.sum(face == w) for w in walls])
        long_walls = walls[np.argsort(sizes)[-2:]]
        gone = face == np.random.default_rng(seed).choice(long_walls)
    else:
        raise ValueError(f"unknown pattern {pattern!r}")
    return points[~gone], points[gone]
