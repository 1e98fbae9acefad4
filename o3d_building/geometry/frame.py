"""Coordinate frames: recentre large projected coordinates before geometry, restore them after.

Projected coordinates (x ~ 5e5, y ~ 6.5e6 m) leave float64 with about 1e-9 m of resolution, which
is enough to store them but not to intersect planes or to hand to float32 code (manifold3d, most
of Open3D's kernels). All geometry therefore runs in a local frame whose origin is the cloud's
bounding-box centre; the offset is kept in float64 and added back on output.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import EmptyInputError, NonFiniteInputError

__all__ = ["Recentred", "as_points", "UP_AXES", "detect_up"]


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


#: Signed axes a cloud's up may be, and the exact rotation (a signed permutation, det +1) that
#: turns each onto +z.
UP_AXES = {
    "z": np.eye(3),
    "-z": np.diag([1.0, -1.0, -1.0]),
    "y": np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]),
    "-y": np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]]),
    "x": np.array([[0, 0, -1.0], [0, 1.0, 0], [1.0, 0, 0]]),
    "-x": np.array([[0, 0, 1.0], [0, 1.0, 0], [-1.0, 0, 0]]),
}
# +z stays up unless its net share of up-facing surface is below _Z_UP_MIN (nothing faces up
# along z more than down: z is a horizontal axis) and another axis scores at least _UP_MIN: a
# box scanned with its floor reads the same from every side, a terrestrial scan sees walls on
# one side only, and z is the convention of LiDAR and GIS data.
# Measured on synthetic scans (scores: net up-facing share): Y-up airborne 0.51-0.97, Y-up
# without floor 0.23-0.37; Z-up terrestrial scans (walls from two sides, little roof) score up
# to 0.26 along a horizontal axis, so 0.3 keeps them Z-up (and misses a Y-up U at 0.23).
_Z_UP_MIN = 0.05
_UP_MIN = 0.3
_WALLS_ONLY = 0.9
_WALLS_ONLY_UP = 0.45
# A closed scan's floor (`_closed_scan_up`): a plane within 3% of the extent of an end of the
# cloud, under at least 60% of its plan on a grid of 5% of the extent; measured floors of the
# synthetic buildings cover 0.67-0.87, their roofs' tops 0.01-0.22 (flat roofs 0.77-0.87).
# A scan goes to that test where at least 4% of its normals face down along z (0.048-0.329 of a
# closed scan's with another axis up, its walls along z), and z's score is under 0.09 (closed
# scans with another axis up: -0.085 to 0.085; open Z-up scans, no floor: 0.096 and more; every
# synthetic kind, seeds 0-9).
_CLOSED_DOWN = 0.04
_CLOSED_Z = 0.09
_FLOOR_BAND = 0.03
_FLOOR_COVER = 0.6
_FLOOR_CELL = 0.05
# z wins a closed scan's floors within 0.03 of the best: a Z-up shed's high wall scored 0.209
# against its floor's 0.208; a Y-up L's wall along z at most 0.05 under its floor.
_Z_FLOOR_TIE = 0.03


def detect_up(points: np.ndarray, seed: int = 0) -> str:
    """The signed axis (a key of `UP_AXES`) a building cloud's up most likely is.

    A building's outward normals face up over its roof and sideways over its walls; down only
    over a floor, which scans seldom see. For each signed axis d the score is the share of
    normals facing d (n . d > 0.5) less the share facing away (< -0.5), normals turned outward
    from the cloud's centre; walls seen from both sides cancel out, roofs don't. ``+z`` is kept
    unless it scores under ``_Z_UP_MIN`` and another axis at least ``_UP_MIN``. A terrestrial
    scan of a Y-up building whose seen walls face +z reads as Z-up: pass ``up="y"`` for it.

    Raises
    ------
    UpAxisError
        Two other axes score alike and better than +z (the up axis cannot be decided): pass
        ``ReconstructionConfig(up=...)``.
    """
    import open3d as o3d

    rng = np.random.default_rng(seed)
    sample = points if len(points) <= 5000 else points[rng.choice(len(points), 5000, replace=False)]
    if len(sample) < 20:
        return "z"
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(sample - sample.mean(axis=0)))
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(16))
    normals = np.asarray(cloud.normals)
    outward = np.einsum("ij,ij->i", normals, np.asarray(cloud.points))
    normals = normals * np.where(outward < 0, -1.0, 1.0)[:, None]
    scores = {}
    # "-z" (upside down) is never chosen here: a roof-only scan's normals, turned outward from a
    # centre that lies on the roof itself, point down as often as up (7 of the 93 real airborne
    # roofs scored -z). up="-z" stays explicit.
    for name, rotation in UP_AXES.items():
        if name == "-z":
            continue
        direction = rotation.T @ np.array([0.0, 0.0, 1.0])  # the axis this rotation turns onto +z
        cosine = normals @ direction
        scores[name] = float(np.mean(cosine > 0.5) - np.mean(cosine < -0.5))
    best = max(scores.values())
    # Walls without their roof (a terrestrial scan): nearly every normal is horizontal, and one
    # wall larger than its opposite scores as up. Measured: 0.99 of a roofless scan's normals
    # lie within 12 degrees of horizontal, at most 0.84 of a Y-up scan's with walls and roof.
    walls_only = np.mean(np.abs(normals[:, 2]) < 0.2) >= _WALLS_ONLY
    if (best < _UP_MIN and abs(scores["z"]) < _CLOSED_Z and not walls_only
            and np.mean(normals[:, 2] < -0.5) >= _CLOSED_DOWN):
        # Nothing clearly faces up, and as much faces down along z as up: a closed scan (its
        # floor cancels its roof), whichever axis is up.
        return _closed_scan_up(np.asarray(cloud.points), normals)
    if scores["z"] >= _Z_UP_MIN or best < _UP_MIN:
        return "z"
    if walls_only and best < _WALLS_ONLY_UP:
        return "z"
    return _leader(scores, "face up alike")


def _leader(scores: dict, how: str) -> str:
    """The axis of the best score; `UpAxisError` where others come within 0.02 of it."""
    from ..errors import UpAxisError

    best = max(scores.values())
    leaders = [name for name, score in scores.items() if score >= best - 0.02]
    if len(leaders) > 1:
        raise UpAxisError(
            f"the up axis cannot be decided: {', '.join(leaders)} {how} (scores "
            f"{', '.join(f'{k} {v:.2f}' for k, v in scores.items())}); pass ReconstructionConfig(up='z') or up='y'"
        )
    return max(scores, key=scores.get)


def _closed_scan_up(centred: np.ndarray, normals: np.ndarray) -> str:
    """The up axis of a scan whose normals face every way alike: where a floor is.

    A floor is a plane at one end of the cloud, facing out, under nearly all of it: along a
    signed axis d, the points within `_FLOOR_BAND` of the extent of the lowest end whose normals
    face -d, covering at least `_FLOOR_COVER` of the cloud's plan (cells of `_FLOOR_CELL` of the
    extent). Without it, the rest scores as a floorless scan does (the share of normals facing d
    less the share facing away); the roof makes the up axis win. A box (flat top, flat bottom)
    reads the same both ways: ``"z"`` where that axis is z (the convention of LiDAR and GIS),
    `UpAxisError` otherwise; ``"z"`` where no axis has a floor, or where z scores within
    `_Z_FLOOR_TIE` of the best (a tall Z-up shed's high wall reads as a floor too). ``-z`` is
    never chosen.

    Measured on closed synthetic scans (20 000 points, 2 cm noise, floor scanned; every kind,
    seeds 0-4, turned to each of z, y, x, -y up): every non-box building's up axis found; its
    score 0.11-0.49 against at most 0.17 for a wall taken for a floor (L and multi with walls
    along the axes).
    """
    extent = float(np.ptp(centred, axis=0).max())
    cell = _FLOOR_CELL * extent
    scores = {}
    for name, rotation in UP_AXES.items():
        direction = rotation.T @ np.array([0.0, 0.0, 1.0])
        height = centred @ direction
        floor = (height <= height.min() + _FLOOR_BAND * extent) & (normals @ direction < -0.95)
        plan = np.linalg.svd(np.eye(3) - np.outer(direction, direction))[0][:, :2]
        cells = len(np.unique(np.floor(centred @ plan / cell).astype(int), axis=0))
        covered = len(np.unique(np.floor(centred[floor] @ plan / cell).astype(int), axis=0))
        if floor.sum() >= 3 and covered >= _FLOOR_COVER * cells:
            cosine = normals[~floor] @ direction
            scores[name] = float(np.mean(cosine > 0.5) - np.mean(cosine < -0.5))
    scores.pop("-z", None)  # as for open scans: a roof's top taken for a floor (4 of 43 Building3D roofs)
    if not scores or ("z" in scores and scores["z"] >= max(scores.values()) - _Z_FLOOR_TIE):
        return "z"
    best = max(scores, key=scores.get)
    opposite = {"y": "-y", "-y": "y", "x": "-x", "-x": "x"}[best]
    if opposite in scores and scores[opposite] >= scores[best] - 0.05:
        return _leader({best: scores[best], opposite: scores[best]}, "end in a floor alike (a box)")
    return _leader(scores, "stand on a floor alike")
