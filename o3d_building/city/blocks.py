"""LoD 1.3 blocks: a footprint split where its roof jumps in height, each part extruded.

3DBAG's LoD 1.3 (roofer's ``--lod13``) steps the block at the roof's height jumps: a low annex
beside a tall main part gets its own height, where the LoD 1.2 block puts both at one. Here the
jumps are found in the points over the footprint, so a building whose LoD 2.2 model failed gets
its stepped block too:

1. the footprint is gridded in plan (``cell`` metres) and each cell with points takes their
   70th-percentile height;
2. the cells' heights are split into tiers wherever sorted heights jump by more than ``step``;
3. each tier's cells, smoothed (a ``cell`` buffer out and in, simplified by half a cell), make
   its region; regions are cut out of the footprint from the highest tier down, so that they
   partition it without overlap, and the lowest tier takes what is left (cells without points
   among them); a region under ``min_cells`` cells joins the tier below;
4. each region is extruded from the ground to the 70th percentile of its points' heights.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["StepConfig", "height_tiers"]


@dataclass(frozen=True)
class StepConfig:
    """How an LoD 1.3 block is stepped.

    Attributes
    ----------
    step : float
        Metres: a jump in roof height over this starts a new tier. 3.0, roofer's LoD 1.3 default
        step height (a storey).
    cell : float
        Metres: the plan grid's cell, about AHN's point spacing of 2-3 points a metre.
    min_cells : int
        A tier's region under this many cells joins the tier below it (a chimney, a dormer).
    percentile : float
        The roof height of a tier: this percentile of its points' heights (3DBAG's 70th).
    """

    step: float = 3.0
    cell: float = 1.0
    min_cells: int = 8
    percentile: float = 70.0


def _cell_heights(points: np.ndarray, cell: float, percentile: float):
    """Cells with points: their integer (i, j) keys and each cell's height percentile."""
    keys = np.floor(points[:, :2] / cell).astype(np.int64)
    unique, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    order = np.lexsort((points[:, 2], inverse))
    counts = np.bincount(inverse, minlength=len(unique))
    starts = np.r_[0, np.cumsum(counts)[:-1]]
    # The percentile of each cell's sorted heights, by rank (no loop over cells).
    rank = starts + np.floor((counts - 1) * percentile / 100.0).astype(np.int64)
    return unique, points[order, 2][rank]


def _tiers_of(heights: np.ndarray, step: float) -> np.ndarray:
    """Each height's tier (0 the lowest): sorted heights split where they jump by over ``step``."""
    order = np.argsort(heights)
    jumps = np.r_[0, np.cumsum(np.diff(heights[order]) > step)]
    tiers = np.empty(len(heights), dtype=np.int64)
    tiers[order] = jumps
    return tiers


def height_tiers(points: np.ndarray, footprint, config: StepConfig = StepConfig()) -> list[tuple[object, float]]:
    """The footprint's parts and their heights, highest first.

    Parameters
    ----------
    points : (N, 3) float
        The building points over the footprint (metres, the footprint's frame, Z up).
    footprint : shapely Polygon

    Returns
    -------
    list of (shapely Polygon or MultiPolygon, float)
        Parts that partition the footprint, each with its roof height (metres); one part, the
        whole footprint, where the roof has no jump (or there are too few points to tell).
    """
    import shapely

    if len(points) == 0:
        return []
    keys, heights = _cell_heights(points, config.cell, config.percentile)
    tiers = _tiers_of(heights, config.step)
    boxes = shapely.box(keys[:, 0] * config.cell, keys[:, 1] * config.cell, (keys[:, 0] + 1) * config.cell,
                        (keys[:, 1] + 1) * config.cell)
    parts, taken = [], shapely.Polygon()
    for tier in range(tiers.max(), 0, -1):
        mine = tiers == tier
        if mine.sum() < config.min_cells:
            tiers[mine] = tier - 1  # too small to stand alone: it joins the tier below
            continue
        region = shapely.union_all(boxes[mine]).buffer(config.cell, join_style="mitre").buffer(-config.cell, join_style="mitre")
        region = region.simplify(config.cell / 2).intersection(footprint).difference(taken)
        region = _polygonal(region)
        if region.is_empty or region.area < config.min_cells * config.cell**2:
            tiers[mine] = tier - 1
            continue
        parts.append((region, mine))
        taken = taken.union(region)
    rest = _polygonal(footprint.difference(taken))
    parts.append((rest, tiers == 0))
    return [(region, _height(points, heights, mine, region, config)) for region, mine in parts if not region.is_empty]


def _polygonal(geometry):
    """The polygons of a geometry (an intersection can leave lines and points along edges)."""
    import shapely

    polygons = [g for g in shapely.get_parts(geometry) if g.geom_type == "Polygon" and g.area > 0]
    return shapely.MultiPolygon(polygons) if len(polygons) > 1 else (polygons[0] if polygons else shapely.Polygon())


def _height(points, heights, mine, region, config: StepConfig) -> float:
    """A part's roof height: the percentile of the points inside it, else of its cells' heights."""
    import shapely

    inside = shapely.contains_xy(region, points[:, 0], points[:, 1])
    if inside.sum() >= 3:
        return float(np.percentile(points[inside, 2], config.percentile))
    return float(np.percentile(heights[mine], config.percentile)) if mine.any() else float(np.percentile(points[:, 2], config.percentile))
