"""A city tile: a LiDAR tile and a footprint layer in, one CityJSONSeq feature a footprint out.

The way roofer and geoflow (3DBAG's tools) work: the tile's points are cut by footprint (a grid
index of the points, then shapely's vectorised point-in-polygon for the cells a footprint's
box covers), each building is reconstructed with its footprint as the outline and its ground
from nearby ground-class points, and every footprint gets a feature: its LoD 2.2 model, or,
when it fails, its LoD 0 footprint with attributes that say why. Coordinates stay in the
tile's frame; the CityJSONSeq's transform is shared by all lines.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..errors import BuildingError, MeshWriteError
from ..io.clouds import LAS_CHUNK_POINTS
from ..io.footprints import read_footprints

__all__ = ["TileConfig", "TileBuilding", "points_by_footprint", "reconstruct_tile"]


@dataclass(frozen=True)
class TileConfig:
    """Parameters of a tile run.

    Attributes
    ----------
    classes : tuple of int or None
        LAS classes of building points (ASPRS 6); None keeps every point (a PLY tile).
    ground_classes : tuple of int
        LAS classes of ground points (ASPRS 2), for each building's ground height.
    buffer : float
        Metres a footprint is grown by when its points are taken (roof overhangs).
    ground_ring : float
        Ground points within this many metres of the footprint give its ground height (their
        median).
    min_points : int
        A footprint over fewer building points is not reconstructed (its feature says so).
    scale : float
        Vertex quantum of the CityJSONSeq (metres).
    workers : int
        Parallel processes.
    time_limit : float or None
        Seconds one building may take (in a worker process): past it the building is stopped,
        its feature is its footprint with ``status`` ``"timeout"``, and the worker is replaced.
        None with ``workers=1`` runs in this process, with no limit.
    """

    classes: tuple | None = (6,)
    ground_classes: tuple = (2,)
    buffer: float = 0.5
    ground_ring: float = 5.0
    min_points: int = 30
    scale: float = 0.001
    workers: int = 1
    time_limit: float | None = 600.0


@dataclass
class TileBuilding:
    """One footprint's outcome.

    Attributes
    ----------
    id : str
    status : str
        ``"ok"``, ``"doubtful"`` (closed but flagged), ``"not closed"``, ``"explains little"``
        (closed but explaining too few of its points to be the building: written as its
        footprint, `quality.QualityGate.min_explained`), ``"failed"``, or ``"timeout"`` /
        ``"crashed"`` (its worker was stopped at the time limit, or died).
    feature : dict
        Its ``CityJSONFeature``.
    error : str
        Why it failed ("" otherwise).
    seconds : float
    """

    id: str
    status: str
    feature: dict
    error: str = ""
    seconds: float = 0.0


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
    import shapely

    if len(xy) == 0:
        return [np.zeros(0, dtype=np.int64) for _ in footprints]
    origin = xy.min(axis=0)
    cells = np.floor((xy - origin) / cell).astype(np.int64)
    n_rows = int(cells[:, 1].max()) + 1
    key = cells[:, 0] * n_rows + cells[:, 1]
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    out = []
    for polygon in footprints:
        grown = polygon.buffer(buffer) if buffer > 0 else polygon
        x0, y0, x1, y1 = grown.bounds
        c0 = np.floor((np.array([x0, y0]) - origin) / cell).astype(np.int64)
        c1 = np.floor((np.array([x1, y1]) - origin) / cell).astype(np.int64)
        columns = np.arange(max(c0[0], 0), c1[0] + 1)
        low, high = max(c0[1], 0), min(c1[1], n_rows - 1)
        if len(columns) == 0 or low > high:
            out.append(np.zeros(0, dtype=np.int64))
            continue
        starts = np.searchsorted(sorted_key, columns * n_rows + low, side="left")
        ends = np.searchsorted(sorted_key, columns * n_rows + high, side="right")
        near = np.concatenate([order[a:b] for a, b in zip(starts, ends)]) if len(columns) else np.zeros(0, np.int64)
        inside = shapely.contains_xy(grown, xy[near, 0], xy[near, 1])
        out.append(np.sort(near[inside]))
    return out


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


# Points a LAS/LAZ tile is read in at a time (`io.clouds.LAS_CHUNK_POINTS`): only the building and
# ground classes of each chunk are kept, so a tile costs the memory of those points, not of
# every point and dimension.
_LAS_CHUNK = LAS_CHUNK_POINTS


def _read_tile(path: Path, config: TileConfig):
    """Building points and ground points of a tile, and its CRS's EPSG code (or None)."""
    suffix = path.suffix.lower()
    if suffix in (".las", ".laz"):
        return _read_las_tile(path, config)
    from ..io.clouds import read_point_cloud

    return np.asarray(read_point_cloud(path).points), np.zeros((0, 3)), None


def _read_las_tile(path: Path, config: TileConfig):
    """`_read_tile` of a LAS/LAZ file, in chunks of `_LAS_CHUNK` points."""
    from ..io.clouds import las_chunks, las_points

    building, ground, header = [], [], None
    for header, chunk in las_chunks(path, _LAS_CHUNK):
        classes = np.asarray(chunk.classification)
        wanted = np.ones(len(classes), dtype=bool) if config.classes is None else np.isin(classes, list(config.classes))
        on_ground = np.isin(classes, list(config.ground_classes))
        kept = wanted | on_ground
        points = las_points(chunk[kept])
        building.append(points[wanted[kept]])
        ground.append(points[on_ground[kept]])
    # One header a file: its coordinate system is read once, not once a chunk.
    epsg = _las_epsg(header) if header is not None else None
    return (np.concatenate(building) if building else np.zeros((0, 3)),
            np.concatenate(ground) if ground else np.zeros((0, 3)), epsg)


def _building(job) -> TileBuilding:
    """One footprint's feature: its model, or its footprint with why; never raises."""
    from ..io.cityjson import building_object, cityjson_feature, model_attributes, model_status
    from ..pipeline import reconstruct

    name, points, footprint, ground_z, reconstruction, translate, config = job
    start = time.perf_counter()
    result, status, error = None, "failed", ""
    if len(points) < config.min_points:
        error = f"{len(points)} building points over the footprint (at least {config.min_points} needed)"
    else:
        if ground_z is not None:
            reconstruction = replace(reconstruction, walls=replace(reconstruction.walls, ground_z=float(ground_z)))
        try:
            result = reconstruct(points, reconstruction, return_result=True, footprint=footprint)
            status = model_status(result)
        except BuildingError as exc:
            error = f"{type(exc).__name__}: {exc}"
        except Exception as exc:  # one building's unforeseen failure must not stop the tile
            error = f"unexpected {type(exc).__name__}: {exc}"
    seconds = time.perf_counter() - start
    if result is None or not result.usable:
        return _footprint_only(job, status, error or f"{result.unusable_reason}: {result.summary()}", seconds)
    try:
        building, vertices = building_object(result, translate, config.scale, model_attributes(result, seconds))
    except ValueError as exc:  # a model that collapses at the vertex scale
        return _footprint_only(job, "failed", f"cannot be written at scale {config.scale} m: {exc}", seconds)
    return TileBuilding(name, status, cityjson_feature(name, building, vertices), "", seconds)


def _footprint_only(job, status: str, error: str, seconds: float) -> TileBuilding:
    """A footprint's feature without a model: its LoD 0 footprint at the ground, and why
    (also for a building whose worker was stopped at the time limit or died)."""
    from ..io.cityjson import cityjson_feature, footprint_object

    name, points, footprint, ground_z, _, translate, config = job
    z = ground_z if ground_z is not None else (float(points[:, 2].min()) if len(points) else float(translate[2]))
    try:
        building, vertices = footprint_object(footprint, z, translate, config.scale,
                                              {"status": status, "o3d_building_error": error,
                                               "points": int(len(points)), "seconds": round(seconds, 3)})
    except ValueError as exc:  # a footprint that collapses at the vertex scale
        error = f"{error}; the footprint cannot be written at scale {config.scale} m: {exc}"
        building, vertices = {"type": "Building", "attributes": {"status": status, "o3d_building_error": error}}, []
    return TileBuilding(name, status, cityjson_feature(name, building, vertices), error, seconds)


def _run(jobs: list, config: TileConfig, on_done) -> None:
    """``on_done(k, TileBuilding)`` for every footprint's job as it ends: in this process when
    there is no time limit and one worker, else in a `workers.WorkerPool` that stops a building
    at the limit."""
    if not jobs or (config.time_limit is None and config.workers <= 1):
        for k, job in jobs:
            on_done(k, _building(job))
        return
    from .workers import WorkerPool

    with WorkerPool(min(max(config.workers, 1), len(jobs)), config.time_limit, _building, _footprint_only) as pool:
        pool.run(jobs, on_done)


# What a resumed tile runs again: the buildings whose worker was stopped or died.
_RUN_AGAIN = ("timeout", "crashed")


def _partial_paths(output: Path) -> tuple[Path, Path]:
    """The CityJSONSeq a run writes as it goes (renamed to ``output`` when the tile is done), and
    the one a resumed run writes while it reads the first."""
    return output.with_name(output.name + ".part"), output.with_name(output.name + ".part.new")


def _earlier_features(output: Path, translate: np.ndarray, scale: float) -> dict:
    """Footprint id -> its feature, from the CityJSONSeq files an earlier run of this tile left
    (finished, or stopped while it wrote). `BuildingError` when they were written with another
    transform (another tile, or another scale): their vertices would land elsewhere."""
    found: dict = {}
    for path in (output, *_partial_paths(output)):
        if not path.exists():
            continue
        lines = path.read_text(encoding="utf-8").splitlines()
        if not lines:
            continue
        try:
            transform = json.loads(lines[0])["transform"]
        except (ValueError, KeyError) as exc:
            raise BuildingError(f"{path}: not a CityJSONSeq this command wrote, cannot resume from it ({exc})") from exc
        if not (np.allclose(transform["translate"], translate) and np.isclose(transform["scale"][0], scale)):
            raise BuildingError(f"{path}: written with translate {transform['translate']} and scale {transform['scale'][0]}, "
                                f"this tile needs {translate.tolist()} and {scale}: another tile? (move the file to start anew)")
        for line in lines[1:]:
            try:
                feature = json.loads(line)
            except ValueError:
                break  # the last line of a run that was stopped while writing it
            found[feature["id"]] = feature
    return found


def _resumed(feature: dict) -> TileBuilding:
    attributes = feature["CityObjects"][feature["id"]].get("attributes", {})
    return TileBuilding(feature["id"], attributes.get("status", "ok"), feature, attributes.get("o3d_building_error", ""),
                        float(attributes.get("seconds", 0.0)))


class _InOrder:
    """Writes features to a CityJSONSeq in footprint order as they arrive in any order, each line
    flushed: a tile stopped part-way leaves every building before the first unfinished one."""

    def __init__(self, path: Path, header: dict, count: int):
        self.path, self.done, self.next = path, [None] * count, 0
        try:
            self.handle = open(path, "w", encoding="utf-8")
            self._line(header)
        except OSError as exc:
            raise MeshWriteError(f"{path}: {exc}") from exc

    def _line(self, item: dict) -> None:
        self.handle.write(json.dumps(item, separators=(",", ":")) + "\n")
        self.handle.flush()

    def __call__(self, k: int, building: TileBuilding) -> None:
        self.done[k] = building
        try:
            while self.next < len(self.done) and self.done[self.next] is not None:
                self._line(self.done[self.next].feature)
                self.next += 1
        except OSError as exc:
            raise MeshWriteError(f"{self.path}: {exc}") from exc

    def close(self) -> None:
        self.handle.close()


def _unique_ids(named: list) -> list:
    """The footprints with ids made unique (a repeated id gets ``-2``, ``-3``, ...): a CityJSONSeq
    feature's id names its object, and two features must not share one."""
    seen: dict = {}
    out = []
    for name, polygon in named:
        seen[name] = seen.get(name, 0) + 1
        out.append((name if seen[name] == 1 else f"{name}-{seen[name]}", polygon))
    return out


def reconstruct_tile(tile, footprints, output=None, id_field: str | None = None, config: TileConfig = TileConfig(),
                     reconstruction=None, epsg: int | None = None, resume: bool = False) -> list[TileBuilding]:
    """Reconstruct every footprint of a tile; optionally write the CityJSONSeq.

    Parameters
    ----------
    tile : str or Path, or (N, 3) array
        ``.las`` / ``.laz`` (classified: ``config.classes`` are building points,
        ``config.ground_classes`` ground), or any cloud `read_point_cloud` reads (all points
        are building points, no ground), or the building points themselves.
    footprints : str or Path, or list of (id, shapely Polygon)
        See `read_footprints`; same frame as the tile.
    output : str or Path, optional
        ``.city.jsonl`` to write: a header line with ``transform`` and ``referenceSystem``,
        then one ``CityJSONFeature`` a footprint, in the footprints' order. It is written as
        the buildings finish, to ``<output>.part``, renamed to ``output`` at the end.
    resume : bool
        Keep the buildings that an earlier run of this tile to ``output`` finished (its
        ``output``, or the ``.part`` a stopped run left), and reconstruct the others, and those
        it stopped at the time limit or lost with their worker.
    reconstruction : ReconstructionConfig, optional
    epsg : int, optional
        The tile's CRS; by default the LAS header's (when pyproj can read it).

    Returns
    -------
    list[TileBuilding]
        One a footprint, in order. A failed building's feature is its LoD 0 footprint.
    """
    from ..io.cityjson import cityjsonseq_header
    from ..pipeline import ReconstructionConfig

    reconstruction = reconstruction or ReconstructionConfig()
    if isinstance(tile, (str, Path)):
        building_points, ground_points, crs = _read_tile(Path(os.fspath(tile)), config)
    else:
        building_points, ground_points, crs = np.asarray(tile, dtype=np.float64), np.zeros((0, 3)), None
    epsg = epsg if epsg is not None else crs
    named = read_footprints(footprints, id_field) if isinstance(footprints, (str, Path)) else list(footprints)
    named = _unique_ids(named)
    polygons = [polygon for _, polygon in named]
    index = points_by_footprint(building_points[:, :2], polygons, config.buffer)
    rings = points_by_footprint(ground_points[:, :2], polygons, config.ground_ring) if len(ground_points) else None
    low = building_points.min(axis=0) if len(building_points) else np.zeros(3)
    translate = np.floor(low / config.scale) * config.scale
    # A tile is Z-up; reconstruct crops to the footprint (grown by the tile's buffer) itself.
    per_building = replace(reconstruction, footprint_buffer=config.buffer,
                           up="z" if reconstruction.up == "auto" else reconstruction.up)
    output = Path(os.fspath(output)) if output is not None else None
    earlier = _earlier_features(output, translate, config.scale) if resume and output is not None else {}
    done: list = [None] * len(named)
    writer = None
    if output is not None:
        partial, fresh = _partial_paths(output)
        # A resumed run reads the files it was given before it writes a new one beside them.
        writer = _InOrder(fresh if earlier else partial, cityjsonseq_header(translate, config.scale, epsg), len(named))

    def finished(k: int, building: TileBuilding) -> None:
        done[k] = building
        if writer is not None:
            writer(k, building)

    jobs = []
    for k, (name, polygon) in enumerate(named):
        kept = _resumed(earlier[name]) if name in earlier else None
        if kept is not None and kept.status not in _RUN_AGAIN:
            finished(k, kept)
            continue
        ground_z = float(np.median(ground_points[rings[k], 2])) if rings is not None and len(rings[k]) else None
        jobs.append((k, (name, building_points[index[k]], polygon, ground_z, per_building, translate, config)))
    try:
        _run(jobs, config, finished)
    finally:
        if writer is not None:
            writer.close()
    if writer is not None:
        writer.path.replace(output)
        for path in _partial_paths(output):
            path.unlink(missing_ok=True)
    return done
