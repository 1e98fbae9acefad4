"""Stage 4, energy: the per-face and per-edge costs of the face-selection problem.

PolyFit's three terms (point fitting, coverage, complexity) and the paper's fourth, building
geometry. The geometry term's form is our choice (the paper gives it in prose only): each face
costs its area share times ``1 - max(|n_z|, sqrt(1 - n_z^2))``, zero for an exactly vertical or
horizontal face and largest (0.29) at 45 degrees, so among faces that explain the points about
equally well, walls and flat roofs win over slanted faces cutting corners.

Coverage uses an occupancy raster in numpy: each plane's inliers are rasterised in the plane's
own frame (cells of ``coverage_cell`` metres), small gaps closed, and a face's covered area is
the area of occupied cells whose centre lies inside it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .candidates import CandidateSet, padded_corners
from ..geometry.polygons import _plane_basis

__all__ = ["EnergyConfig", "FaceEnergy", "compute_energy"]


@dataclass(frozen=True)
class EnergyConfig:
    """Weights and tolerances of the energy.

    Attributes
    ----------
    fitting, coverage, complexity : float
        PolyFit's default weights (0.43, 0.27, 0.30).
    geometry : float
        Weight of the building-geometry term (0 gives PolyFit's energy).
    distance : float or None
        Point-to-face distance below which a point supports a face (metres); None takes the
        plane detection distance.
    coverage_cell : float or None
        Raster cell for coverage (metres); None: 1.5 x point spacing.
    virtual_weight : float
        Weight of a virtual point (an inferred wall's or ground's, see `walls`) in the
        fitting term, against 1 for a scanned point: inferred support should close the model,
        not outvote the roof points on how the roof is shaped.
    """

    fitting: float = 0.43
    coverage: float = 0.27
    complexity: float = 0.30
    geometry: float = 0.10
    distance: float | None = None
    coverage_cell: float | None = None
    virtual_weight: float = 0.25


@dataclass
class FaceEnergy:
    """Per-face quantities, each (F,) float64 in candidate order.

    Attributes
    ----------
    support : point-fitting support, sum of (1 - dist/eps) over supporting points.
    covered : covered area (m^2).
    area : face area (m^2).
    geometry : building-geometry penalty in [0, 0.3].
    n_points : weighted number of points in planes (|P|).
    box_area : surface area of the enlarged bounding box (m^2), PolyFit's normaliser.
    """

    support: np.ndarray
    covered: np.ndarray
    area: np.ndarray
    geometry: np.ndarray
    n_points: float
    box_area: float


def _sum_inside(planes: list) -> np.ndarray:
    """Per polygon, the sum of a value over the points of its plane inside it (edges included),
    for every plane at once.

    Parameters
    ----------
    planes : list of (uv, values, corners)
        Per plane: (M, 2) float64 points in the plane's frame, sorted along u; (M,) float64
        values in the same order, or None to count the points; (F, K, 2) float64
        counter-clockwise convex polygons, each padded to K corners by repeating its last
        corner (a padded edge has length 0 and excludes nothing).

    Returns
    -------
    (sum of F,) float64
        The planes' polygons one plane after another.

    Notes
    -----
    One call for all planes, not one a plane: the 179 energies of the real sets' searches took
    2.08 s, now 1.46 s, the same to the bit (`python benchmarks/arrangement_ab.py --base a927fb8`).
    """
    width = max((corners.shape[1] for _, _, corners in planes), default=1)
    # One array of every plane's polygons, padded to the widest by their last corner.
    corners = np.concatenate([np.concatenate([c, np.repeat(c[:, -1:], width - c.shape[1], axis=1)], axis=1)
                              for _, _, c in planes]) if planes else np.zeros((0, width, 2))
    n_faces = len(corners)
    lo, hi = corners.min(axis=1) - 1e-9, corners.max(axis=1) + 1e-9
    # Each polygon's bounding box first, as a slice of its plane's points along u (most points
    # of a plane lie outside any one polygon), all polygons' slices in one flat array.
    first, counts, base = [], [], 0
    face = 0
    for uv, _, c in planes:
        u_lo, u_hi = lo[face:face + len(c), 0], hi[face:face + len(c), 0]
        start = np.searchsorted(uv[:, 0], u_lo, "left")
        first.append(start + base)
        counts.append(np.maximum(np.searchsorted(uv[:, 0], u_hi, "right") - start, 0))
        base, face = base + len(uv), face + len(c)
    uv = np.concatenate([p[0] for p in planes]) if planes else np.zeros((0, 2))
    first, counts = (np.concatenate(x) if x else np.zeros(0, dtype=np.int64) for x in (first, counts))
    polygon = np.repeat(np.arange(n_faces), counts)
    ends = np.cumsum(counts)
    point = np.repeat(first - ends + counts, counts) + np.arange(ends[-1] if n_faces else 0)
    v = uv[point, 1]
    in_box = (v >= lo[polygon, 1]) & (v <= hi[polygon, 1])
    point, polygon = point[in_box], polygon[in_box]
    edges = np.roll(corners, -1, axis=1) - corners
    u, v = uv[point, 0], uv[point, 1]
    # One edge at a time, keeping only the pairs still inside: most pairs leave at an early edge.
    for k in range(width):
        cross = edges[polygon, k, 0] * (v - corners[polygon, k, 1]) - edges[polygon, k, 1] * (u - corners[polygon, k, 0])
        keep = cross >= -1e-9
        point, polygon, u, v = point[keep], polygon[keep], u[keep], v[keep]
    if planes and planes[0][1] is None:
        return np.bincount(polygon, minlength=n_faces).astype(np.float64)
    values = np.concatenate([p[1] for p in planes]) if planes else np.zeros(0)
    return np.bincount(polygon, weights=values[point], minlength=n_faces).astype(np.float64)


def _plane_samples(points, inliers, normal, offset, eps, cell, point_weight):
    """A plane's inliers and occupied raster cells in its own frame, each sorted along u.

    Returns (origin (3,), basis (2, 3), uv (M, 2), support weight (M,), cell centres (C, 2)).
    """
    from scipy.ndimage import binary_closing

    basis = _plane_basis(normal)
    pts = points[inliers]
    dist = np.abs(pts @ normal + offset)
    weight = np.clip(1.0 - dist / eps, 0.0, None) * point_weight[inliers]
    origin = pts.mean(axis=0)
    uv = (pts - origin) @ basis.T
    # Occupancy raster of the inliers in the plane's frame.
    lo = uv.min(axis=0) - cell
    shape = np.ceil((uv.max(axis=0) + cell - lo) / cell).astype(int) + 1
    grid = np.zeros(shape, dtype=bool)
    cells = np.floor((uv - lo) / cell).astype(int)
    grid[cells[:, 0], cells[:, 1]] = True
    grid = binary_closing(grid, iterations=1)
    centres = lo + (np.argwhere(grid) + 0.5) * cell
    by_u = np.argsort(uv[:, 0], kind="stable")
    cells_by_u = np.argsort(centres[:, 0], kind="stable")
    return origin, basis, uv[by_u], weight[by_u], centres[cells_by_u]


def compute_energy(
    candidates: CandidateSet,
    points: np.ndarray,
    plane_inliers: list,
    spacing: float,
    distance: float,
    config: EnergyConfig = EnergyConfig(),
    n_scanned: int | None = None,
    cache: dict | None = None,
) -> FaceEnergy:
    """Support, coverage, area and geometry penalty of every candidate face.

    Parameters
    ----------
    candidates : CandidateSet
    points : (N, 3) float64
        The optimised cloud (local frame).
    plane_inliers : list of (K_i,) int64
        Inlier indices of each plane (empty for inferred planes).
    spacing : float
        Median point spacing (metres).
    distance : float
        Default support distance (metres).
    n_scanned : int, optional
        Points ``points[n_scanned:]`` are virtual and weigh ``config.virtual_weight``.
    cache : dict, optional
        Each plane's samples in its own frame (inliers, weights, coverage raster), kept between
        calls: pass the same dict to every call on the same points, planes, spacing and config
        (the arrangements one reconstruction tries), and a new one otherwise.
    """
    eps = config.distance if config.distance is not None else distance
    cell = config.coverage_cell if config.coverage_cell is not None else 1.5 * spacing
    n_faces = len(candidates.faces)
    support = np.zeros(n_faces)
    covered = np.zeros(n_faces)
    area = np.array([f.area for f in candidates.faces])
    nz = np.abs(candidates.normals[[f.plane for f in candidates.faces]][:, 2]) if n_faces else np.zeros(0)
    geometry = 1.0 - np.maximum(nz, np.sqrt(np.clip(1.0 - nz**2, 0.0, 1.0)))

    point_weight = np.ones(len(points))
    if n_scanned is not None:
        point_weight[n_scanned:] = config.virtual_weight
    by_plane: dict = {}
    for index, face in enumerate(candidates.faces):
        by_plane.setdefault(face.plane, []).append(index)
    points_of, cells_of, face_order = [], [], []
    for plane, face_ids in by_plane.items():
        inliers = plane_inliers[plane] if plane < len(plane_inliers) else np.zeros(0, dtype=np.int64)
        if len(inliers) == 0:
            continue
        samples = cache.get(plane) if cache is not None else None
        if samples is None:
            samples = _plane_samples(points, inliers, candidates.normals[plane], candidates.offsets[plane],
                                     eps, cell, point_weight)
            if cache is not None:
                cache[plane] = samples
        origin, basis, uv, weight, centres = samples
        corners = (candidates.vertices[padded_corners([candidates.faces[f] for f in face_ids])] - origin) @ basis.T
        points_of.append((uv, weight, corners))
        cells_of.append((centres, None, corners))
        face_order += face_ids
    face_order = np.asarray(face_order, dtype=np.int64)
    support[face_order] = _sum_inside(points_of)
    covered[face_order] = np.minimum(_sum_inside(cells_of) * cell * cell, area[face_order])

    lo, hi = candidates.box
    ext = hi - lo
    box_area = 2.0 * (ext[0] * ext[1] + ext[1] * ext[2] + ext[0] * ext[2])
    n_points = float(sum(point_weight[i].sum() for i in plane_inliers if len(i)))
    return FaceEnergy(support, covered, area, geometry, max(n_points, 1.0), float(box_area))
