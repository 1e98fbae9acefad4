"""Before the stages: a cloud that holds several buildings, cut into one cloud a building.

Buildings are connected parts in plan: the points' (x, y) fall on a grid of ``gap``-metre cells,
and occupied cells that touch (8-connectivity, `scipy.ndimage.label`) are one part. Points
closer than ``gap`` in plan are always in one part; parts more than ``2 * sqrt(2) * gap`` apart
are separate, unless their plan convex hulls overlap and one is hollow (a roof-less scan's
courtyard walls stand apart from its outer walls, inside them). Parts too small to be a
building (a tree, a car, stray returns) are left out. Coordinates are recentred before the grid
is built, so projected coordinates are fine.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import BuildingError, SeveralBuildingsError
from ..geometry.frame import as_points

__all__ = ["SplitConfig", "split_buildings", "building_parts", "check_one_building"]


@dataclass(frozen=True)
class SplitConfig:
    """Parameters of the split.

    Attributes
    ----------
    gap : float
        Plan distance (metres) that parts closer than are one building (the grid's cell).
    min_points : int
        A part with fewer points is no building.
    min_area : float
        A part whose occupied cells cover less plan area (m^2) is no building.
    several_share : float
        `reconstruct` refuses a cloud whose second-largest part holds at least this share of
        the points (and is a building by the two bounds above): it clearly holds several.
    hollow_fill : float
        Parts whose plan convex hulls overlap are one building when one of them is hollow: its
        occupied cells cover less than this share of its hull (walls without their roof, the
        ring around a courtyard). Two roofed parts stay two buildings (a neighbour in an
        L-house's corner). The synthetic L, T, U, courtyard and multi kinds fill 0.75-0.9 of
        their hulls scanned complete or airborne, 0.18-0.28 with the roof not scanned.
    """

    gap: float = 1.0
    min_points: int = 50
    min_area: float = 10.0
    several_share: float = 0.1
    hollow_fill: float = 0.4


def building_parts(points: np.ndarray, config: SplitConfig = SplitConfig()) -> list[np.ndarray]:
    """Indices of each building's points, the largest part first.

    Parameters
    ----------
    points : (N, 3) float64
        Any frame in metres, Z up.

    Returns
    -------
    list of (K,) int64
        One index array a part that passes ``min_points`` and ``min_area``.
    """
    from scipy import ndimage

    if len(points) == 0:
        return []
    xy = points[:, :2] - points[:, :2].min(axis=0)
    cells = np.floor(xy / config.gap).astype(np.int64)
    shape = tuple(cells.max(axis=0) + 1)
    if shape[0] * shape[1] > 50_000_000:
        raise BuildingError(f"the cloud spans {shape[0]} x {shape[1]} cells of {config.gap} m: split it in tiles first, "
                            "or raise SplitConfig.gap")
    occupied = np.zeros(shape, dtype=bool)
    occupied[cells[:, 0], cells[:, 1]] = True
    labels, _ = ndimage.label(occupied, structure=np.ones((3, 3), dtype=bool))
    part = labels[cells[:, 0], cells[:, 1]] - 1
    cell_area = config.gap ** 2
    counts = np.bincount(part)
    areas = np.bincount(labels[occupied] - 1) * cell_area
    keep = np.flatnonzero((counts >= config.min_points) & (areas >= config.min_area))
    order = np.argsort(part, kind="stable")
    starts = np.concatenate([[0], np.cumsum(counts)])
    groups = _nested_groups(labels, occupied, keep, config.gap, config.hollow_fill)
    parts = [np.sort(np.concatenate([order[starts[k]:starts[k + 1]] for k in group])) for group in groups]
    return sorted(parts, key=len, reverse=True)


def _nested_groups(labels: np.ndarray, occupied: np.ndarray, keep: np.ndarray, cell: float,
                   hollow_fill: float) -> list[list[int]]:
    """The kept parts grouped where their plan convex hulls overlap and one of the two is hollow
    (`SplitConfig.hollow_fill`): the walls around a courtyard and the outer walls of a roof-less
    scan are apart in plan, yet one building."""
    import shapely
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if len(keep) <= 1:
        return [[int(k)] for k in keep]
    ij = np.argwhere(occupied)
    owner = labels[occupied] - 1
    # The occupied cells grouped by part once (one sort), not a mask over all cells a part.
    order = np.argsort(owner, kind="stable")
    starts = np.searchsorted(owner[order], np.arange(owner.max() + 2))
    hulls, fill = [], []
    for k in keep:
        cells = ij[order[starts[k]:starts[k + 1]]]
        # The cells' corners, so that a one-cell-wide part still has an area.
        corners = np.concatenate([cells + offset for offset in ((0, 0), (1, 0), (0, 1), (1, 1))]) * cell
        hulls.append(shapely.convex_hull(shapely.multipoints(corners)))
        fill.append(len(cells) * cell**2 / max(hulls[-1].area, cell**2))
    tree = shapely.STRtree(hulls)
    first, second = tree.query(hulls, predicate="intersects")
    hollow = np.asarray(fill) < hollow_fill
    # A part no edge keeps is still a component of its own (the graph has every node).
    joined = hollow[first] | hollow[second]
    first, second = first[joined], second[joined]
    graph = coo_matrix((np.ones(len(first)), (first, second)), shape=(len(hulls), len(hulls)))
    _, group_of = connected_components(graph, directed=False)
    return [[int(keep[m]) for m in np.flatnonzero(group_of == g)] for g in range(group_of.max() + 1)]


def split_buildings(cloud, config: SplitConfig = SplitConfig()):
    """The buildings of one cloud, one cloud each, the largest first.

    Parameters
    ----------
    cloud : o3d.geometry.PointCloud, o3d.t.geometry.PointCloud or (N, 3) array
        Several buildings' points in metres, Z up (a tile, or a scan of a street).
    config : SplitConfig

    Returns
    -------
    list of o3d.geometry.PointCloud, or of (K, 3) arrays when ``cloud`` is an array
        Colours and normals of an Open3D cloud are kept. Parts too small to be a building
        are left out.
    """
    points = as_points(cloud, name="cloud")
    parts = building_parts(points, config)
    if isinstance(cloud, np.ndarray):
        return [points[index] for index in parts]
    import open3d as o3d

    legacy = cloud.to_legacy() if isinstance(cloud, o3d.t.geometry.PointCloud) else cloud
    if isinstance(legacy, o3d.geometry.PointCloud):
        return [legacy.select_by_index(index.tolist()) for index in parts]
    return [o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points[index])) for index in parts]


def check_one_building(points: np.ndarray, config: SplitConfig = SplitConfig()) -> None:
    """Raise `SeveralBuildingsError` when the cloud clearly holds more than one building.

    Clearly: a second part that is a building by ``min_points`` and ``min_area`` and holds at
    least ``several_share`` of the points. A detached chimney, a tree or a few stray returns
    beside one building pass.
    """
    if len(points) < 2 * SplitConfig.min_points:
        return
    try:
        parts = building_parts(points, config)
    except BuildingError:
        return  # too wide for a grid in memory: no part test, the quality gate still judges the model
    if len(parts) >= 2 and len(parts[1]) >= config.several_share * len(points):
        from scipy.spatial import cKDTree

        sizes = ", ".join(str(len(p)) for p in parts[:5])
        # The gap helps a user tell a neighbour from one building whose scan missed a band across
        # it (a tree over the roof, a strip of dark roofing): its two ends, a few metres apart.
        gap = float(cKDTree(points[parts[1], :2]).query(points[parts[0], :2], k=1)[0].min())
        raise SeveralBuildingsError(
            f"the cloud holds {len(parts)} separate buildings in plan (points: {sizes}{', ...' if len(parts) > 5 else ''}), "
            f"more than {config.gap} m apart (the two largest {gap:.1f} m): reconstruct each of ob.split_buildings(cloud); "
            "if they are one building whose scan has a gap across it, pass its footprint"
        )
