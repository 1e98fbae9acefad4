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
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..errors import BuildingError, MeshWriteError
from .blocks import StepConfig, height_tiers
from .gather import FootprintPoints, open_tiles, points_by_footprint, tile_paths
from .workers import ENGINES, run_jobs

__all__ = ["TileConfig", "TileBuilding", "points_by_footprint", "reconstruct_tile", "tile_paths", "LODS"]

#: The LoDs a tile writes (`TileConfig.lods`).
LODS = ("1.2", "1.3", "2.2")
# The roof-height percentile of an LoD 1.2 block (3DBAG's ``b3_h_dak_70p``).
_BLOCK_PERCENTILE = 70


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
        A footprint over fewer building points is not reconstructed (its feature says so); it
        still gets its LoD 1.2 and 1.3 blocks (and the LoD 2.2 fallback) from the heights of
        whatever building points it has, as roofer's fallback does: a height percentile needs
        no plane.
    scale : float
        Vertex quantum of the CityJSONSeq (metres).
    workers : int
        Parallel processes (of our pool, or of a dask LocalCluster).
    engine : str
        ``"process"`` (our pool) or ``"dask"`` (a ``dask.distributed`` cluster, the ``dask``
        extra: ``scheduler``'s, the client running in this process, or a LocalCluster of
        ``workers`` processes; a building past the time limit restarts its dask worker), each
        giving the same features.
    scheduler : str or None
        With ``engine="dask"``: a running scheduler's address (``"tcp://host:8786"``).
    time_limit : float or None
        Seconds one building may take (in a worker process): past it the building is stopped,
        its feature is its footprint with ``status`` ``"timeout"``, and the worker is replaced.
        None with ``workers=1`` runs in this process, with no limit.
    lods : tuple of str
        The LoDs each Building gets: ``"2.2"`` (the model), ``"1.2"`` (its footprint extruded
        to the roof's 70th-percentile height, `io.cityjson.block_geometry`, as 3DBAG's LoD 1.2)
        and ``"1.3"`` (the footprint split at the roof's height jumps, each part extruded to its
        own height, `city.blocks.height_tiers`, a CompositeSolid). A building that could not be
        modelled gets its blocks from its points.
    steps : blocks.StepConfig
        How the LoD 1.3 block is stepped.
    attributes : bool or tuple of str
        The footprint's fields carried onto its Building: all (True), none (False), or those
        named. A field whose name one of ours takes is carried as ``footprint_<name>``.
    all_footprints : bool
        Footprints that no tile covers are left out (they belong to another run); True writes
        them too, as their LoD 0 footprint with ``status`` ``"no points"``.
    walls_on_footprint : bool
        The closed LoD 2.2 model's roof is put on its footprint (`reconstruction.extrude`, the
        reconstruction config's ``on_footprint``): its walls stand on the footprint's edges, so
        that neighbours share their party walls. A model that this would leave open, or whose
        roof covers under 80% of its footprint (`reconstruction.extrude.ExtrudeConfig.max_filled`),
        stays as it was. False: the model as reconstructed (``on_footprint=None``).
    fallback : bool
        A footprint whose building could not be modelled (too few planes, explaining too little
        of its points, a time limit) still gets an LoD 2.2 solid: its LoD 1.2 block, with
        ``o3d_building_extrusion_mode`` ``"lod12_fallback"`` (as roofer's ``lod11_fallback``),
        so that every footprint with points has a solid at each LoD. A model written has
        ``"standard"``; a footprint with no building point, ``"skip"``. False: such a
        feature holds its LoD 0 footprint and blocks only.
    """

    classes: tuple | None = (6,)
    ground_classes: tuple = (2,)
    buffer: float = 0.5
    ground_ring: float = 5.0
    min_points: int = 30
    scale: float = 0.001
    workers: int = 1
    engine: str = "process"
    scheduler: str | None = None
    time_limit: float | None = 600.0
    lods: tuple = ("1.2", "1.3", "2.2")
    steps: StepConfig = StepConfig()
    attributes: bool | tuple = True
    all_footprints: bool = False
    walls_on_footprint: bool = True
    fallback: bool = True

    def __post_init__(self):
        if self.engine not in ENGINES:
            raise ValueError(f"engine must be one of {ENGINES}, not {self.engine!r}")
        if not self.lods or set(self.lods) - set(LODS):
            raise ValueError(f"lods must be some of {LODS}, not {self.lods!r}")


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


@dataclass
class _Job:
    """One footprint's work: its points (the tile's frame), footprint, ground height, fields."""

    name: str
    points: np.ndarray
    footprint: object
    ground_z: float | None
    reconstruction: object
    translate: np.ndarray
    config: TileConfig
    attributes: dict = field(default_factory=dict)
    cut: bool = False  # the tiles' edge cuts the footprint


def _building(job: _Job) -> TileBuilding:
    """One footprint's feature: its model, or its footprint with why; never raises."""
    from ..io.cityjson import building_object, cityjson_feature, model_attributes, model_status
    from ..pipeline import reconstruct

    start = time.perf_counter()
    result, status, error = None, "failed", ""
    if len(job.points) < job.config.min_points:
        error = f"{len(job.points)} building points over the footprint (at least {job.config.min_points} needed)"
    else:
        reconstruction = job.reconstruction
        if job.ground_z is not None:
            reconstruction = replace(reconstruction, walls=replace(reconstruction.walls, ground_z=float(job.ground_z)))
        if not job.config.walls_on_footprint:
            reconstruction = replace(reconstruction, on_footprint=None)
        try:
            result = reconstruct(job.points, reconstruction, return_result=True, footprint=job.footprint)
            if job.cut and result.watertight:
                # The tiles hold part of the building: its model is of that part.
                result.flags.append("cut_by_tile_edge")
            status = model_status(result)
        except BuildingError as exc:
            error = f"{type(exc).__name__}: {exc}"
        except Exception as exc:  # one building's unforeseen failure must not stop the tile
            error = f"unexpected {type(exc).__name__}: {exc}"
    seconds = time.perf_counter() - start
    if result is None or not result.usable:
        return _footprint_only(job, status, error or f"{result.unusable_reason}: {result.summary()}", seconds)
    attributes = _with_fields(model_attributes(result, seconds), job)
    try:
        building, vertices = building_object(result, job.translate, job.config.scale, attributes)
    except ValueError as exc:  # a model that collapses at the vertex scale
        return _footprint_only(job, "failed", f"cannot be written at scale {job.config.scale} m: {exc}", seconds)
    building.setdefault("attributes", {})["o3d_building_extrusion_mode"] = "standard"
    if "2.2" not in job.config.lods:
        building["geometry"], vertices = [], []
    attributes = building.get("attributes", {})
    vertices = _add_blocks(building, vertices, job, attributes.get("b3_h_maaiveld", job.ground_z), attributes.get("b3_h_dak_70p"))
    return TileBuilding(job.name, status, cityjson_feature(job.name, building, vertices), "", seconds)


def _with_fields(ours: dict, job: _Job) -> dict:
    """Our attributes and the footprint's chosen fields (`TileConfig.attributes`); a field whose
    name we use is carried as ``footprint_<name>``."""
    chosen = job.config.attributes
    if chosen is False:
        fields = {}
    elif chosen is True:
        fields = dict(job.attributes)
    else:
        fields = {name: job.attributes[name] for name in chosen if name in job.attributes}
    out = dict(ours)
    for name, value in fields.items():
        out[name if name not in ours else f"footprint_{name}"] = value
    if job.cut:
        out["o3d_building_cut_by_tile_edge"] = True
    return out


def _add_blocks(building: dict, vertices: list, job: _Job, ground_z, top_z) -> list:
    """The Building with the LoD 1 blocks `TileConfig.lods` asks for appended (`_add_block`,
    `_add_stepped`); returns the vertices of all its geometries."""
    if "1.2" in job.config.lods:
        vertices = _add_block(building, vertices, job, ground_z, top_z)
    if "1.3" in job.config.lods:
        vertices = _add_stepped(building, vertices, job, ground_z)
    return vertices


def _add_block(building: dict, vertices: list, job: _Job, ground_z, top_z, lod: str = "1.2") -> list:
    """The Building with its LoD 1.2 block (top: ``top_z``, else the 70th percentile of its
    points' heights) appended, as a geometry of ``lod``; returns the vertices of all its
    geometries."""
    from ..io.cityjson import block_geometry

    if ground_z is None:
        ground_z = float(job.points[:, 2].min()) if len(job.points) else None
    if top_z is None and len(job.points):
        top_z = float(np.percentile(job.points[:, 2], _BLOCK_PERCENTILE))
    if ground_z is None or top_z is None:
        return vertices
    try:
        geometry, block = block_geometry(job.footprint, float(ground_z), float(top_z), job.translate, job.config.scale,
                                         first_vertex=len(vertices), lod=lod)
    except ValueError:
        return vertices  # a roof at the ground, or a footprint that collapses at the scale
    building["geometry"] = [*building.get("geometry", []), geometry]
    building.setdefault("attributes", {})["o3d_building_lod12_height"] = f"b3_h_dak_{_BLOCK_PERCENTILE}p"
    return vertices + block


def _add_stepped(building: dict, vertices: list, job: _Job, ground_z) -> list:
    """The Building with its LoD 1.3 block (`blocks.height_tiers` of its points) appended;
    returns the vertices of all its geometries."""
    from ..io.cityjson import stepped_geometry

    if ground_z is None or not len(job.points):
        return vertices
    try:
        geometry, block = stepped_geometry(height_tiers(job.points, job.footprint, job.config.steps), float(ground_z),
                                           job.translate, job.config.scale, first_vertex=len(vertices))
    except ValueError:
        return vertices  # every part at the ground, or collapsed at the scale
    building["geometry"] = [*building.get("geometry", []), geometry]
    return vertices + block


def _footprint_only(job: _Job, status: str, error: str, seconds: float) -> TileBuilding:
    """A footprint's feature without a model: its LoD 0 footprint at the ground and, from its
    points, its LoD 1.2 block; and why (also for a building whose worker was stopped at the
    time limit or died)."""
    from ..io.cityjson import cityjson_feature, footprint_object

    points = job.points
    z = job.ground_z if job.ground_z is not None else (float(points[:, 2].min()) if len(points) else float(job.translate[2]))
    ours = {"status": status, "o3d_building_error": error, "points": int(len(points)), "seconds": round(seconds, 3)}
    try:
        building, vertices = footprint_object(job.footprint, z, job.translate, job.config.scale, _with_fields(ours, job))
    except ValueError as exc:  # a footprint that collapses at the vertex scale
        error = f"{error}; the footprint cannot be written at scale {job.config.scale} m: {exc}"
        building, vertices = {"type": "Building", "attributes": {**ours, "o3d_building_error": error}}, []
    if vertices:
        vertices = _add_fallback(building, vertices, job, z)
        vertices = _add_blocks(building, vertices, job, z, None)
    return TileBuilding(job.name, status, cityjson_feature(job.name, building, vertices), error, seconds)


def _add_fallback(building: dict, vertices: list, job: _Job, ground_z: float) -> list:
    """A building without a model gets, as its LoD 2.2, its LoD 1.2 block (`_add_block`) when
    `TileConfig.fallback` asks and the block can be made: ``o3d_building_extrusion_mode``
    ``"lod12_fallback"``, as 3DBAG's ``lod11_fallback``; else ``"skip"``. Returns the vertices."""
    attributes = building.setdefault("attributes", {})
    attributes["o3d_building_extrusion_mode"] = "skip"
    if not (job.config.fallback and "2.2" in job.config.lods):
        return vertices
    with_block = _add_block(building, vertices, job, ground_z, None, lod="2.2")
    if len(with_block) > len(vertices):
        attributes["o3d_building_extrusion_mode"] = "lod12_fallback"
    return with_block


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
    """Every footprint's `TileBuilding` (``done``) as they arrive in any order and, with a
    ``path``, each written to that CityJSONSeq in footprint order, each line flushed: a tile
    stopped part-way leaves every building before the first unfinished one."""

    def __init__(self, path: Path | None, header: dict, count: int):
        self.path, self.done, self.next, self.handle = path, [None] * count, 0, None
        if path is None:
            return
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
        if self.handle is None:
            return
        try:
            while self.next < len(self.done) and self.done[self.next] is not None:
                self._line(self.done[self.next].feature)
                self.next += 1
        except OSError as exc:
            raise MeshWriteError(f"{self.path}: {exc}") from exc

    def close(self) -> None:
        if self.handle is not None:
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
                     reconstruction=None, epsg: int | None = None, resume: bool = False, layer=None) -> list[TileBuilding]:
    """Reconstruct every footprint that a set of tiles covers; optionally write the CityJSONSeq.

    Parameters
    ----------
    tile : str or Path, list of them, or (N, 3) array
        Point files (`tile_paths`), each ``.las`` / ``.laz`` (classified by `TileConfig`) or
        any cloud `read_point_cloud` reads (all building points), or the building points
        themselves; gathered, so that a building over two tiles gets the points of both.
    footprints : str or Path, or list of (id, shapely Polygon) or `io.footprints.Footprint`
        See `io.footprints.read_footprint_layer`; same frame as the tiles. Footprints that no
        tile covers are left out (`TileConfig.all_footprints`); one the tiles' edge cuts is
        flagged ``cut_by_tile_edge``.
    output : str or Path, optional
        ``.city.jsonl`` to write (a header line, then a ``CityJSONFeature`` a footprint, in
        order), written as the buildings finish to ``<output>.part``, renamed at the end.
    resume : bool
        Keep what an earlier run to ``output`` finished (its ``output`` or ``.part``); run the
        rest, and the buildings it stopped at the time limit or lost with their worker.
    reconstruction : ReconstructionConfig, optional
    epsg, layer : optional
        The tiles' CRS (default: the LAS headers', which must agree), to which footprints in
        another CRS are reprojected (`io.footprints.read_footprint_layer`); the footprints' layer.

    Returns
    -------
    list[TileBuilding]
        One a footprint written, in order. A failed building's feature is its LoD 0 footprint.
    """
    from ..io.cityjson import cityjsonseq_header
    from ..pipeline import ReconstructionConfig

    reconstruction = reconstruction or ReconstructionConfig()
    tiles = open_tiles(tile)
    epsg = epsg if epsg is not None else tiles.epsg
    named, covered, cut = _covered(_footprints(footprints, id_field, layer, epsg), tiles.extent, config)
    with FootprintPoints([f.polygon for f in named], config.buffer, config.ground_ring, wanted=covered) as gathered:
        gathered.gather(tiles, config.classes, config.ground_classes)
        low = gathered.low if gathered.low is not None else np.zeros(3)
        translate = np.floor(low / config.scale) * config.scale
        # A tile is Z-up; reconstruct crops to the footprint (grown by the tile's buffer) itself.
        per_building = replace(reconstruction, footprint_buffer=config.buffer,
                               up="z" if reconstruction.up == "auto" else reconstruction.up)
        output = Path(os.fspath(output)) if output is not None else None
        earlier = _earlier_features(output, translate, config.scale) if resume and output is not None else {}
        # A resumed run reads the files it was given before it writes a new one beside them.
        path = None if output is None else _partial_paths(output)[1 if earlier else 0]
        finished = _InOrder(path, cityjsonseq_header(translate, config.scale, epsg), len(named))

        def job(k: int) -> _Job:
            f = named[k]
            return _Job(f.id, gathered.points(k), f.polygon, gathered.ground_z(k), per_building, translate, config,
                        f.attributes, cut[k])

        todo = []
        for k, footprint in enumerate(named):
            kept = _resumed(earlier[footprint.id]) if footprint.id in earlier else None
            if kept is not None and kept.status not in _RUN_AGAIN:
                finished(k, kept)
            elif covered[k]:
                todo.append(k)
            else:
                finished(k, _footprint_only(job(k), "no points", "no tile covers the footprint", 0.0))
        try:
            # Each building's points are read back as its turn comes, not all at once.
            run_jobs(_building, _footprint_only, ((k, job(k)) for k in todo), len(todo), config.engine, config.workers,
                     config.time_limit, config.scheduler, finished)
        finally:
            finished.close()
    if output is not None:
        finished.path.replace(output)
        for path in _partial_paths(output):
            path.unlink(missing_ok=True)
    return finished.done


def _footprints(footprints, id_field, layer, epsg) -> list:
    """The footprints as `Footprint` records in the tiles' CRS (``epsg``, None: unknown), their
    ids made unique."""
    from ..io.footprints import Footprint, read_footprint_layer

    if isinstance(footprints, (str, Path)):
        records = read_footprint_layer(footprints, id_field, layer, crs=epsg)
    else:
        records = [f if isinstance(f, Footprint) else Footprint(str(f[0]), f[1]) for f in footprints]
    ids = _unique_ids([(f.id, f.polygon) for f in records])
    return [Footprint(name, f.polygon, f.attributes) for (name, _), f in zip(ids, records)]


def _covered(records: list, extent, config: TileConfig) -> tuple[list, list, list]:
    """The footprints to write (those the tiles' extent reaches, or all with
    `TileConfig.all_footprints`), whether each is covered, and whether the extent's edge cuts it."""
    import shapely

    polygons = [record.polygon for record in records]
    reached = np.zeros(len(records), dtype=bool) if extent.is_empty else shapely.intersects(extent, polygons)
    cut = reached & ~shapely.contains(extent.buffer(1e-6), polygons) if len(records) else reached
    keep = np.flatnonzero(reached | config.all_footprints)
    return [records[k] for k in keep], reached[keep].tolist(), cut[keep].tolist()
