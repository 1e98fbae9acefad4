"""A tile's points gathered by footprint, in memory bounded by a chunk of the tile.

The tiles are named first (`open_tiles`: their files, CRS and plan extent, from the LAS
headers), then read once, a chunk at a time (`tile_chunks`). Each chunk's building points are
cut by footprint (`points_by_footprint`: a grid index of the chunk's points, then shapely's
vectorised point-in-polygon for the cells a footprint's box covers) and appended to one file a
footprint in a temporary folder, with the heights of the ground points around it
(`FootprintPoints`). A building is then read back on its own when its turn comes, so a city of
any size costs the memory of one chunk and of the buildings in flight, not of all its points.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import BuildingError, PointCloudReadError
from ..io.clouds import LAS_CHUNK_POINTS

__all__ = ["TileSources", "FootprintPoints", "open_tiles", "tile_chunks", "tile_paths", "points_by_footprint"]

# Points a LAS/LAZ tile is read in at a time (`io.clouds.LAS_CHUNK_POINTS`): only the building and
# ground classes of each chunk are kept, and those only until they are written by footprint.
_LAS_CHUNK = LAS_CHUNK_POINTS


def tile_paths(tile) -> list[Path]:
    """The point files a tile argument names: a file, a folder (its point files), a glob pattern
    (``"tiles/*.laz"``), or a list of these; sorted, each once."""
    import glob

    from ..io.clouds import POINT_FORMATS

    items = list(tile) if isinstance(tile, (list, tuple)) else [tile]
    paths: list[Path] = []
    for item in items:
        item = Path(os.fspath(item))
        if item.is_dir():
            paths += sorted(p for p in item.iterdir() if p.suffix.lower() in POINT_FORMATS)
        elif any(ch in str(item) for ch in "*?["):
            paths += sorted(Path(p) for p in glob.glob(str(item)))
        else:
            paths.append(item)
    unique = sorted(set(p.resolve() for p in paths))
    missing = [str(p) for p in unique if not p.is_file()]
    if not unique or missing:
        raise PointCloudReadError(f"no tile file at {', '.join(missing) or tile}")
    return unique


def _is_las(path) -> bool:
    return isinstance(path, Path) and path.suffix.lower() in (".las", ".laz")


def _las_epsg(header) -> int | None:
    """The EPSG code of a LAS header's WKT coordinate system VLR, or None.

    Read from the WKT itself (the outermost ``AUTHORITY["EPSG", "N"]`` of WKT 1, or ``ID["EPSG", N]``
    of WKT 2, which close the string), so that pyproj is not needed.
    """
    import re

    for vlr in list(getattr(header, "vlrs", [])) + list(getattr(header, "evlrs", None) or []):
        text = getattr(vlr, "string", None)
        if not text:
            continue
        codes = re.findall(r'(?:AUTHORITY|ID)\[\s*"EPSG"\s*,\s*"?(\d+)"?\s*\]', text)
        if codes:
            return int(codes[-1])
    return None


@dataclass
class TileSources:
    """The tiles before their points are read.

    Attributes
    ----------
    items : list of Path or (N, 3) float64
        LAS/LAZ files (read in chunks); any other cloud is read whole here, as its points (all
        of them building points: such a file has no classes).
    epsg : int or None
        The LAS headers' CRS (they must agree).
    extent : shapely geometry
        The union of the tiles' plan boxes (a LAS header's bounds, else the points').
    """

    items: list
    epsg: int | None
    extent: object


def open_tiles(tile) -> TileSources:
    """The tiles a `reconstruct_tile` argument names (`tile_paths`, or an (N, 3) array of
    building points), their CRS and extent; `BuildingError` when two tiles' CRSs differ."""
    import shapely

    if not isinstance(tile, (str, Path, list, tuple)):
        points = np.asarray(tile, dtype=np.float64)
        return TileSources([points], None, _box(points))
    items, boxes, codes = [], [], {}
    for path in tile_paths(tile):
        if _is_las(path):
            from ..io.clouds import las_header

            header = las_header(path)
            items.append(path)
            boxes.append(shapely.box(*header.mins[:2], *header.maxs[:2]))
            epsg = _las_epsg(header)
            if epsg is not None:
                codes[epsg] = path
        else:
            from ..io.clouds import read_point_cloud

            points = np.asarray(read_point_cloud(path).points)
            items.append(points)
            boxes.append(_box(points))
    if len(codes) > 1:
        raise BuildingError("the tiles are in different coordinate reference systems: "
                            + ", ".join(f"EPSG:{code} ({path.name})" for code, path in codes.items()))
    return TileSources(items, next(iter(codes), None), shapely.union_all(boxes))


def _box(points: np.ndarray):
    import shapely

    if len(points) == 0:
        return shapely.Polygon()
    return shapely.box(*points[:, :2].min(axis=0), *points[:, :2].max(axis=0))


def tile_chunks(item, classes, ground_classes):
    """A tile's (building, ground) points ((n, 3), (m, 3) float64, the tile's frame), a chunk of
    `_LAS_CHUNK` points at a time for a LAS/LAZ file (only ``classes`` and ``ground_classes``
    kept; ``classes`` None keeps every point), in one piece for points already read."""
    if not _is_las(item):
        yield np.asarray(item, dtype=np.float64), np.zeros((0, 3))
        return
    from ..io.clouds import las_chunks, las_points

    for _, chunk in las_chunks(item, _LAS_CHUNK):
        kinds = np.asarray(chunk.classification)
        wanted = np.ones(len(kinds), dtype=bool) if classes is None else np.isin(kinds, list(classes))
        on_ground = np.isin(kinds, list(ground_classes))
        kept = wanted | on_ground
        points = las_points(chunk[kept])
        yield points[wanted[kept]], points[on_ground[kept]]


def points_by_footprint(xy: np.ndarray, footprints: list, buffer: float, cell: float = 10.0) -> list[np.ndarray]:
    """Indices of the points over each footprint (grown by ``buffer`` metres).

    A grid of ``cell``-metre cells indexes the points once (one sort); each footprint tests only
    the points of the cells its box covers, with shapely's vectorised ``contains_xy``. Cost
    grows with the points near footprints, not with points times footprints.

    Parameters
    ----------
    xy : (N, 2) float64
    footprints : list of shapely Polygon
    """
    grown = [polygon.buffer(buffer) if buffer > 0 else polygon for polygon in footprints]
    out = [np.zeros(0, dtype=np.int64) for _ in footprints]
    for k, inside in _hits(xy, grown, np.arange(len(grown)), cell):
        out[k] = inside
    return out


def _hits(xy: np.ndarray, grown: list, candidates: np.ndarray, cell: float = 10.0):
    """``(k, indices)`` of the points inside ``grown[k]`` for each ``k`` of ``candidates`` that
    holds any, in ascending order (`points_by_footprint`)."""
    import shapely

    if len(xy) == 0:
        return
    origin = xy.min(axis=0)
    cells = np.floor((xy - origin) / cell).astype(np.int64)
    n_rows = int(cells[:, 1].max()) + 1
    key = cells[:, 0] * n_rows + cells[:, 1]
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    for k in candidates:
        x0, y0, x1, y1 = grown[k].bounds
        c0 = np.floor((np.array([x0, y0]) - origin) / cell).astype(np.int64)
        c1 = np.floor((np.array([x1, y1]) - origin) / cell).astype(np.int64)
        columns = np.arange(max(c0[0], 0), c1[0] + 1)
        low, high = max(c0[1], 0), min(c1[1], n_rows - 1)
        if len(columns) == 0 or low > high:
            continue
        starts = np.searchsorted(sorted_key, columns * n_rows + low, side="left")
        ends = np.searchsorted(sorted_key, columns * n_rows + high, side="right")
        near = np.concatenate([order[a:b] for a, b in zip(starts, ends)])
        inside = near[shapely.contains_xy(grown[k], xy[near, 0], xy[near, 1])]
        if len(inside):
            yield int(k), np.sort(inside)


class FootprintPoints:
    """Each footprint's building points and the heights of the ground around it, gathered chunk
    by chunk from the tiles into one file a footprint (a temporary folder, removed on `close`).

    Parameters
    ----------
    footprints : list of shapely Polygon
        The tiles' frame.
    buffer : float
        Metres a footprint is grown by when its building points are taken.
    ground_ring : float
        Ground points within this many metres of a footprint give its ground height.
    wanted : (F,) bool, optional
        The footprints to gather for (default all).
    folder : str or Path, optional
        Where the temporary folder goes (default: the system's).
    """

    def __init__(self, footprints: list, buffer: float, ground_ring: float, wanted=None, folder=None):
        wanted = np.ones(len(footprints), dtype=bool) if wanted is None else np.asarray(wanted, dtype=bool)
        self._grown = [p.buffer(buffer) if buffer > 0 else p for p in footprints]
        self._rings = [p.buffer(ground_ring) for p in footprints]
        self._wanted = np.flatnonzero(wanted)
        self._bounds = np.array([p.bounds for p in self._rings]).reshape(-1, 4)
        self._folder = tempfile.TemporaryDirectory(prefix="o3d_building_tile_", dir=folder)
        self.low = None  # (3,) the lowest building point's coordinates, each axis on its own

    def gather(self, tiles: TileSources, classes, ground_classes) -> "FootprintPoints":
        """Read every tile once, chunk by chunk (`tile_chunks`), appending each footprint's points."""
        for item in tiles.items:
            for building, ground in tile_chunks(item, classes, ground_classes):
                if len(building):
                    low = building.min(axis=0)
                    self.low = low if self.low is None else np.minimum(self.low, low)
                self._append(building, self._grown, "b", lambda p: p)
                self._append(ground, self._rings, "g", lambda p: p[:, 2])
        return self

    def _append(self, points: np.ndarray, polygons: list, kind: str, keep) -> None:
        if len(points) == 0 or len(self._wanted) == 0:
            return
        (x0, y0), (x1, y1) = points[:, :2].min(axis=0), points[:, :2].max(axis=0)
        bounds = self._bounds[self._wanted]
        near = self._wanted[(bounds[:, 0] <= x1) & (bounds[:, 2] >= x0) & (bounds[:, 1] <= y1) & (bounds[:, 3] >= y0)]
        for k, inside in _hits(points[:, :2], polygons, near):
            with open(self._path(k, kind), "ab") as handle:
                handle.write(np.ascontiguousarray(keep(points[inside]), dtype="<f8").tobytes())

    def _path(self, k: int, kind: str) -> str:
        return os.path.join(self._folder.name, f"{k}.{kind}")

    def points(self, k: int) -> np.ndarray:
        """(n, 3) float64: footprint ``k``'s building points, in the order the tiles hold them."""
        path = self._path(k, "b")
        return np.fromfile(path, dtype="<f8").reshape(-1, 3) if os.path.exists(path) else np.zeros((0, 3))

    def ground_z(self, k: int) -> float | None:
        """The median height of the ground points around footprint ``k``; None without them."""
        path = self._path(k, "g")
        return float(np.median(np.fromfile(path, dtype="<f8"))) if os.path.exists(path) else None

    def close(self) -> None:
        self._folder.cleanup()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
