"""Coordinate frames: recentre large projected coordinates before geometry, restore them after.

Projected coordinates (x ~ 5e5, y ~ 6.5e6 m) leave float64 with about 1e-9 m of resolution, which
is enough to store them but not to intersect planes or to hand to float32 code (manifold3d, most
of Open3D's kernels). All geometry therefore runs in a local frame whose origin is the cloud's
bounding-box centre; the offset is kept in float64 and added back on output.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import EmptyInputError, NonFiniteInputError

__all__ = ["Recentred", "as_points"]


def as_points(points, name: str = "points") -> np.ndarray:
    """Return ``points`` as a C-contiguous (N, 3) float64 array after checking it.

    Accepts an ``o3d.geometry.PointCloud``, an ``o3d.t.geometry.PointCloud`` or anything
    ``numpy.asarray`` turns into shape (N, 3).

    Raises
    ------
    EmptyInputError
        When there are no points or the shape is not (N, 3).
    NonFiniteInputError
        When any coordinate is NaN or infinite.
    """
    array = _to_numpy(points)
    if array.ndim != 2 or array.shape[1] != 3:
        raise EmptyInputError(f"{name} must have shape (N, 3), got {array.shape}")
    if len(array) == 0:
        raise EmptyInputError(f"{name} is empty: there is nothing to reconstruct")
    finite = np.isfinite(array).all(axis=1)
    if not finite.all():
        raise NonFiniteInputError(
            f"{name} holds {int((~finite).sum())} point(s) with NaN or infinite coordinates; "
            "drop them first (e.g. pcd.remove_non_finite_points())"
        )
    return np.ascontiguousarray(array, dtype=np.float64)


def _to_numpy(points) -> np.ndarray:
    # Open3D is imported lazily so that pure-numpy callers don't pay for it.
    type_name = type(points).__module__ + "." + type(points).__name__
    if "open3d" in type_name:
        if hasattr(points, "point"):  # tensor API: o3d.t.geometry.PointCloud
            if "positions" not in points.point:
                return np.zeros((0, 3))
            return points.point["positions"].numpy().astype(np.float64)
        return np.asarray(points.points, dtype=np.float64)
    try:
        return np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise EmptyInputError(f"cannot read points from a {type(points).__name__}: {exc}") from exc


@dataclass(frozen=True)
class Recentred:
    """A translation that moves a cloud to a local frame around the origin.

    Attributes
    ----------
    offset : (3,) float64
        The local frame's origin in the input frame (metres). ``local = world - offset``.
    """

    offset: np.ndarray

    @classmethod
    def around(cls, points: np.ndarray) -> "Recentred":
        """Frame centred on the bounding box of ``points`` ((N, 3), metres)."""
        lo, hi = points.min(axis=0), points.max(axis=0)
        return cls(offset=(lo + hi) / 2.0)

    def to_local(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) world coordinates -> local coordinates (float64)."""
        return np.asarray(points, dtype=np.float64) - self.offset

    def to_world(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) local coordinates -> world coordinates (float64)."""
        return np.asarray(points, dtype=np.float64) + self.offset
