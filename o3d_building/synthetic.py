"""Synthetic LoD-2 buildings with exact ground truth, and simulated scans of them.

A building is a set of parts: axis-aligned rectangles in a local plan frame, each a convex prism
(walls up to an eave height) with one roof (flat, shed, gable, hip, pyramid). Parts touch but
never overlap, so the model's volume is the sum of the parts' analytic volumes. Wings are kept
lower than the main part's eave, so a step in height leaves an inner vertical wall and every
kind has a face count that follows from its recipe. The union is computed by manifold3d; planar
faces are the maximal coplanar regions of the result (see `polygons`).

Everything random takes a ``seed`` and uses ``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .geometry.polygons import planar_regions, region_polygons, sample_triangles, to_open3d_mesh

__all__ = [
    "KINDS",
    "ROOF_TYPES",
    "Part",
    "SyntheticBuilding",
    "Scan",
    "make_building",
    "sample_surface",
    "scan_airborne",
    "scan_terrestrial",
    "crop_viewpoint",
    "crop_occlusion",
    "crop_walls",
    "crop_roof",
    "crop_band",
    "crop_pattern",
    "point_labels",
    "thin_walls",
    "PATTERNS",
    "Tile",
    "make_tile",
    "rotation_matrix",
]

ROOF_TYPES = ("flat", "shed", "gable", "hip", "pyramid")
#: Building kinds: one-part rectangles named by their roof, then multi-part footprints.
KINDS = ROOF_TYPES + ("L", "T", "U", "courtyard", "multi")

_ROOF_FACES = {"flat": 1, "shed": 1, "gable": 2, "hip": 4, "pyramid": 4}
# Walls a kind has after hidden contact faces vanish and flush walls merge (see module docstring).
_WALLS = {"L": 6, "T": 7, "U": 8, "multi": 5, "courtyard": 8}
# How far a wing reaches into the part it leans on (metres); see `Part.grow`.
_REACH = 0.25


@dataclass(frozen=True)
class Part:
    """One convex part of a building, in the local plan frame (metres, before rotation).

    Attributes
    ----------
    x0, y0, x1, y1 : float
        Plan rectangle, x0 < x1, y0 < y1.
    eave : float
        Wall height above the ground (for a shed, the low side).
    roof : str
        One of `ROOF_TYPES`.
    rise : float
        Height of the ridge / apex / high eave above ``eave`` (0 for flat).
    axis : str
        Gable and hip: ridge direction, ``"x"`` or ``"y"``. Shed: the high side,
        ``"+x"``, ``"-x"``, ``"+y"`` or ``"-y"``.
    grow : (4,) float
        How far the solid reaches past x0, y0, x1, y1 into its neighbour (metres). Parts that
        merely touch stay two shells in a boolean union, so a wing reaches a little into the
        part it leans on; the reach lies inside that part (the wing is lower than its eave),
        so the model and its volume are those of the nominal rectangle. Only flat and shed
        roofs, and gables whose ridge runs along the growth, may grow.
    """

    x0: float
    y0: float
    x1: float
    y1: float
    eave: float
    roof: str = "flat"
    rise: float = 0.0
    axis: str = "x"
    grow: tuple = (0.0, 0.0, 0.0, 0.0)

    @property
    def top(self) -> float:
        """Highest point of the part (metres)."""
        return self.eave + (0.0 if self.roof == "flat" else self.rise)

    def _along_across(self):
        lx, ly = self.x1 - self.x0, self.y1 - self.y0
        return (lx, ly) if self.axis.endswith("x") else (ly, lx)

    def ridge_length(self) -> float:
        """Ridge length for gable (full), hip (equal slopes: length - width), pyramid (0)."""
        along, across = self._along_across()
        if self.roof == "gable":
            return along
        if self.roof == "hip":
            return max(along - across, 0.0)
        return 0.0

    def volume(self) -> float:
        """Analytic volume in cubic metres."""
        lx, ly = self.x1 - self.x0, self.y1 - self.y0
        prism = lx * ly * self.eave
        if self.roof == "flat":
            return prism
        if self.roof == "shed":
            return prism + lx * ly * self.rise / 2.0
        along, across = self._along_across()
        # Prismatoid rule for a roof with base along x across and a ridge of length r.
        return prism + self.rise * across * (2.0 * along + self.ridge_length()) / 6.0

    def vertices(self) -> np.ndarray:
        """(K, 3) corners whose convex hull is the part's solid (growth included)."""
        e, top = self.eave, self.eave + self.rise
        gx0, gy0, gx1, gy1 = self.grow
        x0, y0, x1, y1 = self.x0 - gx0, self.y0 - gy0, self.x1 + gx1, self.y1 + gy1
        corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
        base = np.column_stack([corners, np.zeros(4)])
        eaves = np.column_stack([corners, np.full(4, e)])
        xc, yc = (self.x0 + self.x1) / 2.0, (self.y0 + self.y1) / 2.0
        if self.roof == "flat":
            roof = np.zeros((0, 3))
        elif self.roof == "shed":
            # The roof plane of the nominal rectangle, evaluated at the grown corners.
            coord, lo, hi = {"+x": (0, self.x0, self.x1), "-x": (0, self.x1, self.x0),
                             "+y": (1, self.y0, self.y1), "-y": (1, self.y1, self.y0)}[self.axis]
            eaves[:, 2] = e + self.rise * (corners[:, coord] - lo) / (hi - lo)
            roof = np.zeros((0, 3))
        elif self.roof == "pyramid":
            roof = np.array([[xc, yc, top]])
        elif self.roof == "gable":
            if self.axis == "x":
                roof = np.array([[x0, yc, top], [x1, yc, top]])
            else:
                roof = np.array([[xc, y0, top], [xc, y1, top]])
        else:
            half = self.ridge_length() / 2.0
            if self.axis == "x":
                roof = np.array([[xc - half, yc, top], [xc + half, yc, top]])
            else:
                roof = np.array([[xc, yc - half, top], [xc, yc + half, top]])
        return np.concatenate([base, eaves, roof])


@dataclass
class SyntheticBuilding:
    """A synthetic building with its exact ground truth.

    Attributes
    ----------
    kind : str
        One of `KINDS`.
    seed : int
    parts : tuple[Part, ...]
        In the local plan frame.
    rotation_deg : float
        Rotation about z applied to the plan (degrees, counter-clockwise).
    offset : (3,) float64
        Translation applied after the rotation (metres; may be a projected coordinate).
    vertices : (V, 3) float64
        Truth mesh vertices in the output frame (rotation and offset applied).
    triangles : (T, 3) int64
        Outward-oriented triangles of the closed truth mesh.
    polygons : list[Polygon]
        Planar faces (maximal coplanar regions), labelled roof / wall / ground.
    triangle_polygon : (T,) int64
        Polygon index of each triangle.
    expected_polygon_count : int
        Face count predicted by the kind's recipe.
    volume : float
        Analytic volume (cubic metres).
    """

    kind: str
    seed: int
    parts: tuple
    rotation_deg: float
    offset: np.ndarray
    vertices: np.ndarray
    triangles: np.ndarray
    polygons: list
    triangle_polygon: np.ndarray
    expected_polygon_count: int
    volume: float

    @property
    def n_polygons(self) -> int:
        return len(self.polygons)

    def to_open3d(self):
        """The truth as an ``o3d.geometry.TriangleMesh`` (output frame)."""
        return to_open3d_mesh(self.vertices, self.triangles)

    def summary(self) -> str:
        labels = [p.label for p in self.polygons]
        lo, hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
        size = hi - lo
        return (
            f"{self.kind} building (seed {self.seed}): {self.n_polygons} faces "
            f"({labels.count('roof')} roof, {labels.count('wall')} wall, {labels.count('ground')} ground), "
            f"{size[0]:.1f} x {size[1]:.1f} x {size[2]:.1f} m, volume {self.volume:.1f} m^3"
        )


def _roof_for(rng, roof: str, lx: float, ly: float, eave_cap: float | None = None):
    """Draw a roof's rise and axis for a lx x ly rectangle (metres)."""
    pitch = np.radians(rng.uniform(20.0, 40.0))
    if roof == "flat":
        return 0.0, "x"
    if roof == "shed":
        axis = str(rng.choice(["+x", "-x", "+y", "-y"]))
        span = lx if axis.endswith("x") else ly
        rise = span * np.tan(np.radians(rng.uniform(8.0, 20.0)))
    elif roof == "pyramid":
        rise = min(lx, ly) / 2.0 * np.tan(pitch)
        axis = "x"
    else:
        axis = "x" if lx >= ly else "y"
        rise = min(lx, ly) / 2.0 * np.tan(pitch)
    if eave_cap is not None:
        rise = min(rise, eave_cap)
    return float(rise), axis


def _parts_for(kind: str, rng: np.random.Generator) -> tuple[Part, ...]:
    if kind in ROOF_TYPES:
        width = rng.uniform(6.0, 20.0)
        # Gables and hips are longer than wide so that the ridge direction is unambiguous.
        ratio = rng.uniform(1.0, 1.25) if kind == "pyramid" else rng.uniform(1.3, 2.5)
        length = min(width * ratio, 60.0)
        eave = rng.uniform(3.0, 12.0)
        rise, axis = _roof_for(rng, kind, length, width)
        return (Part(0.0, 0.0, length, width, eave, kind, rise, axis),)

    if kind == "courtyard":
        length, width = rng.uniform(24.0, 60.0), rng.uniform(20.0, 40.0)
        ring_x, ring_y = rng.uniform(6.0, length / 3.0), rng.uniform(6.0, width / 3.0)
        eave = rng.uniform(6.0, 15.0)
        reach = (0.0, _REACH, 0.0, _REACH)
        return (
            Part(0, 0, length, ring_y, eave),
            Part(0, width - ring_y, length, width, eave),
            Part(0, ring_y, ring_x, width - ring_y, eave, grow=reach),
            Part(length - ring_x, ring_y, length, width - ring_y, eave, grow=reach),
        )

    main_roof = str(rng.choice(["flat", "gable", "hip", "shed"]))
    main_length, main_width = rng.uniform(14.0, 36.0), rng.uniform(8.0, 16.0)
    main_eave = rng.uniform(7.0, 14.0)
    rise, axis = _roof_for(rng, main_roof, main_length, main_width)
    main = Part(0.0, 0.0, main_length, main_width, main_eave, main_roof, rise, axis)

    def wing(x0, y0, x1, y1, along: str, grow):
        # Wings carry flat, shed or gable roofs with the ridge running away from the main part,
        # as real wings do; a hip end would face the main wall.
        roof = str(rng.choice(["flat", "gable", "shed"]))
        eave = rng.uniform(0.35, 0.6) * main_eave
        # Keep the wing's top (grown reach included) at least 0.5 m below the main eave: its
        # contact face is then hidden inside the main wall, which the face-count recipe uses.
        cap = (main_eave - 0.5 - eave) * 0.9
        rise, axis = _roof_for(rng, roof, x1 - x0, y1 - y0, eave_cap=cap)
        if roof == "gable":
            axis = along
        return Part(x0, y0, x1, y1, eave, roof, rise, axis, grow=grow)

    if kind == "L":
        wing_width = rng.uniform(0.4, 0.7) * main_width
        wing_length = rng.uniform(6.0, 16.0)
        return main, wing(main_length, 0.0, main_length + wing_length, wing_width, "x", (_REACH, 0, 0, 0))
    if kind == "T":
        wing_width = rng.uniform(0.25, 0.5) * main_length
        centre = main_length / 2.0
        wing_length = rng.uniform(6.0, 14.0)
        return main, wing(centre - wing_width / 2, main_width, centre + wing_width / 2,
                          main_width + wing_length, "y", (0, _REACH, 0, 0))
    if kind == "U":
        left, right = rng.uniform(0.2, 0.35, size=2) * main_length
        wing_length = rng.uniform(6.0, 14.0)
        return (
            main,
            wing(0.0, main_width, left, main_width + wing_length, "y", (0, _REACH, 0, 0)),
            wing(main_length - right, main_width, main_length, main_width + wing_length, "y", (0, _REACH, 0, 0)),
        )
    if kind == "multi":
        extra = rng.uniform(6.0, 20.0)
        return main, wing(main_length, 0.0, main_length + extra, main_width, "x", (_REACH, 0, 0, 0))
    raise ValueError(f"unknown building kind {kind!r}; choose one of {KINDS}")


def _expected_count(kind: str, parts) -> int:
    if kind in ROOF_TYPES:
        return _ROOF_FACES[kind] + 4 + 1
    if kind == "courtyard":
        return 1 + _WALLS[kind] + 1
    return sum(_ROOF_FACES[p.roof] for p in parts) + _WALLS[kind] + 1


def make_building(kind: str, seed: int = 0, offset=(0.0, 0.0, 0.0), rotation_deg: float | None = None) -> SyntheticBuilding:
    """Generate a synthetic LoD-2 building with its truth mesh and planar faces.

    Parameters
    ----------
    kind : str
        One of `KINDS`.
    seed : int
        Seeds the dimensions, roof pitches and rotation.
    offset : (3,) float
        Translation of the result (metres), e.g. a projected coordinate.
    rotation_deg : float, optional
        Rotation about z; drawn uniformly in [0, 360) when not given.

    Returns
    -------
    SyntheticBuilding
    """
    import manifold3d

    if kind not in KINDS:
        raise ValueError(f"unknown building kind {kind!r}; choose one of {KINDS}")
    rng = np.random.default_rng(seed)
    parts = _parts_for(kind, rng)
    angle = float(rng.uniform(0.0, 360.0)) if rotation_deg is None else float(rotation_deg)

    all_xy = np.concatenate([p.vertices()[:, :2] for p in parts])
    centre = (all_xy.min(axis=0) + all_xy.max(axis=0)) / 2.0
    c, s = np.cos(np.radians(angle)), np.sin(np.radians(angle))
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def place(points):
        shifted = points - np.array([centre[0], centre[1], 0.0])
        return shifted @ rotation.T

    solids = [manifold3d.Manifold.hull_points(np.ascontiguousarray(place(p.vertices()))) for p in parts]
    union = manifold3d.Manifold.batch_boolean(solids, manifold3d.OpType.Add) if len(solids) > 1 else solids[0]
    mesh = union.to_mesh64()
    vertices = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
    triangles = np.asarray(mesh.tri_verts, dtype=np.int64)
    regions = planar_regions(vertices, triangles)
    polygons = region_polygons(vertices, triangles, regions, bottom_z=0.0)
    shift = np.asarray(offset, dtype=np.float64)
    return SyntheticBuilding(
        kind=kind,
        seed=seed,
        parts=parts,
        rotation_deg=angle,
        offset=shift,
        vertices=vertices + shift,
        triangles=triangles,
        polygons=[p.translated(shift) for p in polygons],
        triangle_polygon=regions,
        expected_polygon_count=_expected_count(kind, parts),
        volume=float(sum(p.volume() for p in parts)),
    )


@dataclass
class Scan:
    """Simulated scan of a synthetic building.

    Attributes
    ----------
    points : (N, 3) float64
        Metres, in the building's output frame.
    normals : (N, 3) float64
        Unit outward normals of the surface each point was drawn from (outliers: zeros).
    polygon_ids : (N,) int64
        Index into ``building.polygons`` of each point's face; -1 for outliers.
    """

    points: np.ndarray
    normals: np.ndarray
    polygon_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def __len__(self) -> int:
        return len(self.points)

    def subset(self, mask: np.ndarray) -> "Scan":
        return Scan(self.points[mask], self.normals[mask], self.polygon_ids[mask])

    def to_open3d(self):
        """An ``o3d.geometry.PointCloud`` with points and normals (float64)."""
        import open3d as o3d

        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(self.points))
        cloud.normals = o3d.utility.Vector3dVector(self.normals)
        return cloud


def _sample(building: SyntheticBuilding, n_points: int, density: dict, rng, noise: float, outliers: float) -> Scan:
    """Area-weighted sampling with a relative density per face label."""
    labels = np.array([p.label for p in building.polygons])[building.triangle_polygon]
    density_of = np.vectorize(lambda lab: density.get(lab, 0.0), otypes=[float])(labels)
    if not (density_of > 0).any():
        raise ValueError("the requested densities leave no surface to sample")
    n_outliers = int(round(n_points * outliers))
    n_surface = n_points - n_outliers
    points, tri = sample_triangles(building.vertices, building.triangles, n_surface, rng, weights=density_of)
    poly = building.triangle_polygon[tri]
    normals = np.array([p.normal for p in building.polygons])[poly]
    if noise > 0:
        points = points + rng.normal(0.0, noise, size=points.shape)
    if n_outliers:
        lo, hi = building.vertices.min(axis=0), building.vertices.max(axis=0)
        pad = 0.1 * (hi - lo)
        stray = rng.uniform(lo - pad, hi + pad, size=(n_outliers, 3))
        points = np.concatenate([points, stray])
        normals = np.concatenate([normals, np.zeros((n_outliers, 3))])
        poly = np.concatenate([poly, np.full(n_outliers, -1)])
    return Scan(points, normals, poly.astype(np.int64))


def sample_surface(
    building: SyntheticBuilding,
    n_points: int = 20000,
    seed: int = 0,
    noise: float = 0.0,
    outliers: float = 0.0,
    include_ground: bool = True,
) -> Scan:
    """Uniform sampling of the whole surface: the complete cloud.

    Parameters
    ----------
    n_points : int
        Total points, outliers included.
    noise : float
        Standard deviation of isotropic Gaussian noise (metres).
    outliers : float
        Fraction of points drawn uniformly in the enlarged bounding box instead.
    include_ground : bool
        Sample the bottom face too (a closed object's full surface).
    """
    density = {"roof": 1.0, "wall": 1.0, "ground": 1.0 if include_ground else 0.0}
    return _sample(building, n_points, density, np.random.default_rng(seed), noise, outliers)


def scan_airborne(
    building: SyntheticBuilding,
    n_points: int = 8000,
    seed: int = 0,
    wall_density: float = 0.02,
    noise: float = 0.03,
    outliers: float = 0.0,
) -> Scan:
    """An airborne-like scan: roofs dense, walls at ``wall_density`` of the roof density, no ground.

    ``noise`` is in metres (AHN's vertical accuracy is a few centimetres).
    """
    density = {"roof": 1.0, "wall": wall_density, "ground": 0.0}
    return _sample(building, n_points, density, np.random.default_rng(seed), noise, outliers)


def scan_terrestrial(
    building: SyntheticBuilding,
    n_points: int = 15000,
    seed: int = 0,
    n_sides: int = 2,
    noise: float = 0.02,
    outliers: float = 0.0,
) -> Scan:
    """A terrestrial-like scan: walls seen from ``n_sides`` random horizontal directions only.

    A face is seen when its outward normal has a positive component towards one of the viewers;
    roofs are seen, sparsely, when they face a viewer; the ground is never seen.
    """
    rng = np.random.default_rng(seed)
    start = rng.uniform(0.0, 2 * np.pi)
    angles = start + np.arange(n_sides) * (2 * np.pi / max(n_sides, 1)) + rng.uniform(-0.3, 0.3, n_sides)
    views = np.column_stack([np.cos(angles), np.sin(angles), np.zeros(n_sides)])
    scan = _sample(building, n_points, {"roof": 0.3, "wall": 1.0, "ground": 0.0}, rng, noise, 0.0)
    facing = (np.array([p.normal for p in building.polygons]) @ views.T > 0.1).any(axis=1)
    seen = facing[scan.polygon_ids]
    kept = scan.subset(seen)
    if outliers > 0:
        extra = _sample(building, int(round(len(kept) * outliers)) + 1, {"roof": 1.0, "wall": 1.0}, rng, 0.0, 1.0)
        extra = extra.subset(extra.polygon_ids < 0)
        kept = Scan(np.concatenate([kept.points, extra.points]), np.concatenate([kept.normals, extra.normals]),
                    np.concatenate([kept.polygon_ids, extra.polygon_ids]))
    return kept


# PF-Net's five crop viewpoints, in units of the cloud's radius around its centre: the four
# upper diagonal corners and the top.
PFNET_VIEWPOINTS = np.array([[1, 0, 1], [-1, 0, 1], [0, 1, 1], [0, -1, 1], [0, 0, 1.0]])


def crop_viewpoint(scan: Scan, fraction: float = 0.25, seed: int = 0, viewpoints: np.ndarray | None = None):
    """PF-Net's crop: remove the ``fraction`` of points nearest a viewpoint.

    Parameters
    ----------
    fraction : float
        Share of points removed, in (0, 1).
    viewpoints : (V, 3) float, optional
        Candidate viewpoints in units of the cloud's radius around its centre; by default
        PF-Net's five (the four upper diagonal corners and the top).

    Returns
    -------
    kept, removed : Scan
        ``len(removed) == round(fraction * len(scan))``.
    """
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"fraction must be in (0, 1), got {fraction}")
    rng = np.random.default_rng(seed)
    if viewpoints is None:
        viewpoints = PFNET_VIEWPOINTS
    centre = scan.points.mean(axis=0)
    radius = np.linalg.norm(scan.points - centre, axis=1).max()
    view = centre + radius * np.asarray(viewpoints, dtype=float)[rng.integers(len(viewpoints))]
    n_remove = int(round(fraction * len(scan)))
    order = np.argsort(np.linalg.norm(scan.points - view, axis=1), kind="stable")
    removed = np.zeros(len(scan), dtype=bool)
    removed[order[:n_remove]] = True
    return scan.subset(~removed), scan.subset(removed)


def crop_occlusion(scan: Scan, building: SyntheticBuilding, target: str = "wall", seed: int = 0):
    """Occlusion crop: remove every point of one wall, or of one roof face.

    Parameters
    ----------
    target : str
        ``"wall"`` or ``"roof"``; the face is drawn among those of that label that hold points.

    Returns
    -------
    kept, removed : Scan
    """
    rng = np.random.default_rng(seed)
    labels = np.array([p.label for p in building.polygons])
    candidates = np.flatnonzero(labels == target)
    present = candidates[np.isin(candidates, scan.polygon_ids)]
    if len(present) == 0:
        raise ValueError(f"the scan holds no points on a {target} face")
    face = int(rng.choice(present))
    removed = scan.polygon_ids == face
    return scan.subset(~removed), scan.subset(removed)


def crop_walls(scan: Scan, building: SyntheticBuilding, count: int = 1, seed: int = 0):
    """Remove every point of ``count`` walls (a side never scanned), chosen among the walls that
    hold points; the first is drawn at random, the others are its nearest neighbours in plan (two
    sides hidden from one position are adjacent).

    Returns
    -------
    kept, removed : Scan
    """
    rng = np.random.default_rng(seed)
    labels = np.array([p.label for p in building.polygons])
    walls = np.flatnonzero(labels == "wall")
    walls = walls[np.isin(walls, scan.polygon_ids)]
    if len(walls) < count:
        raise ValueError(f"the scan holds points on {len(walls)} walls; {count} requested")
    centres = np.array([building.polygons[w].outer[:, :2].mean(axis=0) for w in walls])
    first = int(rng.integers(len(walls)))
    chosen = walls[np.argsort(np.linalg.norm(centres - centres[first], axis=1), kind="stable")[:count]]
    removed = np.isin(scan.polygon_ids, chosen)
    return scan.subset(~removed), scan.subset(removed)


def crop_roof(scan: Scan, building: SyntheticBuilding):
    """Remove every roof point (a terrestrial scanner does not see the roof).

    Returns
    -------
    kept, removed : Scan
    """
    labels = np.array([p.label for p in building.polygons])
    removed = np.isin(scan.polygon_ids, np.flatnonzero(labels == "roof"))
    if not removed.any():
        raise ValueError("the scan holds no roof point")
    return scan.subset(~removed), scan.subset(removed)


def crop_band(scan: Scan, width: float = 0.25, seed: int = 0):
    """Occlusion band: an object between scanner and building (a tree, a parked van) hides a
    vertical band of the facing side. Removes the points that face a random horizontal view
    direction and lie in a vertical slab across it, ``width`` of the building's extent wide.

    Returns
    -------
    kept, removed : Scan
    """
    if not 0.0 < width < 1.0:
        raise ValueError(f"width must be in (0, 1), got {width}")
    rng = np.random.default_rng(seed)
    angle = rng.uniform(0.0, 2 * np.pi)
    view = np.array([np.cos(angle), np.sin(angle), 0.0])
    across = np.array([-view[1], view[0], 0.0])
    t = scan.points @ across
    lo, hi = np.percentile(t, [2, 98])
    centre = rng.uniform(lo + 0.5 * width * (hi - lo), hi - 0.5 * width * (hi - lo))
    facing = scan.normals @ view > 0.1
    removed = facing & (np.abs(t - centre) <= 0.5 * width * (hi - lo))
    return scan.subset(~removed), scan.subset(removed)


#: Incomplete-scan patterns of `crop_pattern` (training and the incomplete benchmark).
PATTERNS = ("viewpoint", "wall", "two_walls", "roof", "band", "airborne_part")


def crop_pattern(scan: Scan, building: SyntheticBuilding, pattern: str, seed: int = 0, fraction: float = 0.25):
    """One incomplete-scan pattern of `PATTERNS` applied to a complete scan.

    ``fraction`` is the viewpoint crop's share (``"viewpoint"``, ``"airborne_part"``) or the
    band's width (``"band"``). ``"airborne_part"`` first thins the walls to 2% of their points
    (an airborne scan) and then crops the roof from a viewpoint; its removed points are roof
    points only.

    Returns
    -------
    kept, removed : Scan
    """
    if pattern == "viewpoint":
        return crop_viewpoint(scan, fraction, seed=seed)
    if pattern == "wall":
        return crop_walls(scan, building, 1, seed=seed)
    if pattern == "two_walls":
        return crop_walls(scan, building, 2, seed=seed)
    if pattern == "roof":
        return crop_roof(scan, building)
    if pattern == "band":
        return crop_band(scan, fraction, seed=seed)
    if pattern == "airborne_part":
        kept, removed = crop_viewpoint(thin_walls(scan, building, seed=seed), fraction, seed=seed)
        return kept, removed.subset(point_labels(removed, building) == "roof")
    raise ValueError(f"unknown pattern {pattern!r}; one of {PATTERNS}")


def point_labels(scan: Scan, building: SyntheticBuilding) -> np.ndarray:
    """(N,) the label of each point's polygon (``"wall"``, ``"roof"``, ...)."""
    return np.array([p.label for p in building.polygons])[np.maximum(scan.polygon_ids, 0)]


def thin_walls(scan: Scan, building: SyntheticBuilding, keep: float = 0.02, seed: int = 0) -> Scan:
    """An airborne scan of a complete one: every roof (and ground) point, ``keep`` of the wall
    points drawn at random."""
    rng = np.random.default_rng(seed)
    return scan.subset((point_labels(scan, building) != "wall") | (rng.random(len(scan)) < keep))


@dataclass
class Tile:
    """A synthetic classified tile: airborne-like buildings on scanned ground, with footprints.

    Attributes
    ----------
    points : (N, 3) float64
        Building and ground points (metres, the tile's frame).
    classes : (N,) uint8
        ASPRS classes: 6 building, 2 ground.
    buildings : list[SyntheticBuilding]
    footprints : list of shapely Polygon
        Each building's exact footprint, in the tile's frame.
    """

    points: np.ndarray
    classes: np.ndarray
    buildings: list
    footprints: list

    def write_las(self, path, epsg: int | None = None):
        """The tile as LAS/LAZ (laspy; the ``las`` extra), millimetre scale, its CRS in the header."""
        from .errors import require

        laspy = require("laspy", "las", "writing LAS/LAZ tiles")
        header = laspy.LasHeader(point_format=6, version="1.4")
        header.scales = [0.001] * 3
        header.offsets = np.floor(self.points.min(axis=0))
        if epsg is not None:
            # A WKT 1 string whose outermost authority is the code; enough for readers of the
            # header's CRS (`tile._las_epsg`), without pyproj.
            wkt = f'PROJCS["EPSG {int(epsg)}",UNIT["metre",1],AUTHORITY["EPSG","{int(epsg)}"]]'
            header.global_encoding.wkt = True
            header.vlrs.append(laspy.vlrs.known.WktCoordinateSystemVlr(wkt))
        data = laspy.LasData(header)
        data.x, data.y, data.z = self.points[:, 0], self.points[:, 1], self.points[:, 2]
        data.classification = self.classes
        data.write(str(path))
        return path

    def write_footprints(self, path, id_field: str = "identificatie"):
        """The footprints as a GeoJSON FeatureCollection, each with its id in ``id_field``."""
        import json

        import shapely

        features = [{"type": "Feature", "properties": {id_field: f"building-{k}"},
                     "geometry": shapely.geometry.mapping(polygon)} for k, polygon in enumerate(self.footprints)]
        with open(path, "w") as handle:
            json.dump({"type": "FeatureCollection", "features": features}, handle)
        return path


def make_tile(kinds=("gable", "hip", "flat"), spacing: float = 35.0, offset=(85000.0, 446000.0, 0.0),
              points_per_building: int = 6000, ground_spacing: float = 1.0, seed: int = 0) -> Tile:
    """A row of synthetic buildings, airborne-scanned, on a scanned ground plane.

    Parameters
    ----------
    kinds : sequence of str
        One building a kind, ``spacing`` metres apart along x.
    offset : (3,) float
        The tile's origin (metres): projected coordinates, as a real tile has.
    ground_spacing : float
        Grid step of the ground points (metres) around and between the buildings.
    """
    import shapely

    rng = np.random.default_rng(seed)
    buildings, clouds, footprints = [], [], []
    for k, kind in enumerate(kinds):
        building = make_building(kind, seed=seed + k, offset=(offset[0] + k * spacing, offset[1], offset[2]))
        buildings.append(building)
        clouds.append(scan_airborne(building, points_per_building, seed=seed + k).points)
        ground = [p for p in building.polygons if p.label == "ground"][0]
        footprints.append(shapely.Polygon(ground.outer[:, :2], [h[:, :2] for h in ground.holes]).normalize())
    building_points = np.concatenate(clouds)
    lo = building_points.min(axis=0)[:2] - 10.0
    hi = building_points.max(axis=0)[:2] + 10.0
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0], ground_spacing), np.arange(lo[1], hi[1], ground_spacing))
    ground = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, float(offset[2]))])
    union = shapely.union_all(footprints)
    ground = ground[~shapely.contains_xy(union, ground[:, 0], ground[:, 1])]
    ground[:, 2] += rng.normal(0.0, 0.03, len(ground))
    points = np.concatenate([building_points, ground])
    classes = np.concatenate([np.full(len(building_points), 6, np.uint8), np.full(len(ground), 2, np.uint8)])
    return Tile(points, classes, buildings, footprints)


def rotation_matrix(angles) -> np.ndarray:
    """(3, 3) rotation by ``angles`` = (about x, about y, about z) radians, applied in that order."""
    a, b, c = angles
    rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    rz = np.array([[np.cos(c), -np.sin(c), 0], [np.sin(c), np.cos(c), 0], [0, 0, 1]])
    return rz @ ry @ rx
