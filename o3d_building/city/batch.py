"""Batch runs: reconstruct many building files, one model file each, in parallel processes.

Each file is read, reconstructed and written by one worker; a file that fails (bad input, no
closed model, a crash inside a dependency) is reported, not raised, so one bad building does
not stop a city. Each building has a wall-clock limit: a worker stuck past it is stopped, the
building reported, and the worker replaced. ``summary.csv`` lists every building, also after
Ctrl-C (what had finished). Workers are processes of our own pool, or a dask cluster with
``engine="dask"`` (the ``dask`` extra), for runs beyond one machine.
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import BuildingError
from .workers import ENGINES, run_jobs

__all__ = ["BatchItem", "reconstruct_files", "write_summary", "SUMMARY_COLUMNS", "SEQUENCE_NAME", "MERGED_NAME"]

_FORMATS = (".obj", ".ply", ".city.json", ".city.jsonl")
#: The one CityJSONSeq a batch with ``fmt=".city.jsonl"`` writes in its output folder.
SEQUENCE_NAME = "buildings.city.jsonl"
#: The one CityJSON file a batch with ``fmt=".city.json", merge=True`` writes there.
MERGED_NAME = "buildings.city.json"
# Vertex quantum (metres) of the CityJSON a batch writes, one file a building or collected.
_SCALE = 0.001


@dataclass(frozen=True)
class BatchItem:
    """The outcome for one input file.

    Attributes
    ----------
    source : str
        Input path.
    output : str or None
        Model written (None when the building failed).
    ok : bool
    message : str
        The model's one-line summary, or the error (its type and text).
    seconds : float
        Wall-clock time of read + reconstruct + write.
    faces, volume, rms : int, float, float
        The model's polygons, volume (m^3) and RMS of its points to it (m); 0 / NaN on failure.
    flags : str
        Its quality flags (`quality.QualityGate`), ";"-joined; "" when it passes them.
    status : str
        ``"ok"``, ``"failed"``, ``"timeout"`` (stopped at the time limit), ``"crashed"`` (its
        worker died) or ``"resumed"`` (a valid output from an earlier run was kept).
    """

    source: str
    output: str | None
    ok: bool
    message: str
    seconds: float
    faces: int = 0
    volume: float = float("nan")
    rms: float = float("nan")
    flags: str = ""
    status: str = ""

    def __post_init__(self):
        if not self.status:
            object.__setattr__(self, "status", "ok" if self.ok else "failed")


#: Columns of the ``summary.csv`` a batch run writes beside its models.
SUMMARY_COLUMNS = ("source", "status", "error", "seconds", "faces", "volume", "rms", "flags", "output")


def write_summary(items: list, path) -> Path:
    """One row a building (`SUMMARY_COLUMNS`): its status (`BatchItem.status`), the error for one
    that did not succeed."""
    import csv

    path = Path(os.fspath(path))
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(SUMMARY_COLUMNS)
        for item in items:
            writer.writerow([item.source, item.status, "" if item.ok else item.message, f"{item.seconds:.3f}",
                             item.faces, f"{item.volume:.3f}", f"{item.rms:.4f}", item.flags, item.output or ""])
    return path


def _one(job) -> BatchItem:
    """Read, reconstruct and write one building; never raises."""
    from ..io.clouds import read_point_cloud, write_mesh
    from ..pipeline import reconstruct

    source, output, config, epsg, reader = job
    start = time.perf_counter()
    try:
        cloud = (reader or read_point_cloud)(source)
        result = reconstruct(cloud, config, return_result=True)
        if not result.usable:
            return BatchItem(source, None, False, f"{result.unusable_reason}: {result.summary()}", time.perf_counter() - start)
        seconds = time.perf_counter() - start
        if output.endswith(".jsonl"):
            # One line of the folder's file, in this building's own transform; the parent re-bases
            # it onto the file's (`_write_collected`).
            from ..io.cityjson import building_object, model_attributes, model_translate

            translate = model_translate(result.polygons, _SCALE)
            building, vertices = building_object(result, translate, _SCALE, model_attributes(result, seconds))
            output = json.dumps({"id": Path(source).stem, "translate": translate.tolist(), "building": building,
                                 "vertices": vertices})
        elif output.endswith(".json"):
            from ..io.cityjson import write_cityjson

            write_cityjson(result, output, epsg=epsg, object_id=Path(source).stem)
        else:
            write_mesh(result.mesh, output)
        return BatchItem(source, output, True, result.summary(), time.perf_counter() - start, len(result.polygons),
                         float(result.volume), float(result.fit.rms), ";".join(result.flags))
    except BuildingError as exc:
        return BatchItem(source, None, False, f"{type(exc).__name__}: {exc}", time.perf_counter() - start)
    except Exception as exc:  # one building's unforeseen failure must not stop the others
        return BatchItem(source, None, False, f"unexpected {type(exc).__name__}: {exc}", time.perf_counter() - start)


def _lost(payload, status: str, message: str, seconds: float) -> BatchItem:
    """The item of a building whose worker was stopped at the time limit or died."""
    return BatchItem(payload[0], None, False, message, seconds, status=status)


def _valid_output(path: Path) -> bool:
    """An output an earlier run left complete: a mesh that reads with triangles, or a CityJSON
    document with a Building."""
    if not path.is_file() or path.stat().st_size == 0:
        return False
    try:
        if path.name.endswith(".json"):
            document = json.loads(path.read_text())
            return document.get("type") == "CityJSON" and bool(document.get("CityObjects"))
        from ..io.clouds import read_mesh

        return len(read_mesh(path).triangles) > 0
    except (BuildingError, OSError, ValueError):
        return False


def _earlier_rows(folder: Path) -> dict:
    import csv

    summary = folder / "summary.csv"
    if not summary.is_file():
        return {}
    with open(summary, newline="") as handle:
        return {row["source"]: row for row in csv.DictReader(handle)}


def _resumed(source: str, output: str, row: dict | None) -> BatchItem:
    def number(key, kind, empty):
        try:
            return kind(row[key]) if row and row.get(key) not in (None, "") else empty
        except ValueError:
            return empty

    return BatchItem(source, output, True, "resumed: the output of an earlier run is valid", number("seconds", float, 0.0),
                     number("faces", int, 0), number("volume", float, float("nan")), number("rms", float, float("nan")),
                     (row or {}).get("flags", ""), status="resumed")


def _write_collected(items: list, lines: dict, folder: Path, epsg, merged: bool) -> Path | None:
    """The folder's CityJSONSeq (or, ``merged``, one CityJSON file) from the workers' lines
    (``lines[index]``), re-based onto one transform; the items written get its path as output."""
    from dataclasses import replace

    from ..io.cityjson import cityjson_feature, merge_features, write_cityjsonseq, write_document

    if not lines:
        return None
    parsed = {k: json.loads(line) for k, line in sorted(lines.items())}
    translate = np.min([line["translate"] for line in parsed.values()], axis=0)
    features = []
    for line in parsed.values():
        # Both translations are multiples of the quantum: the shift is a whole number of them.
        shift = np.round((np.asarray(line["translate"]) - translate) / _SCALE).astype(np.int64)
        vertices = (np.asarray(line["vertices"], dtype=np.int64).reshape(-1, 3) + shift).tolist()
        features.append(cityjson_feature(line["id"], line["building"], vertices))
    if merged:
        path = write_document(merge_features(features, translate, _SCALE, epsg), _collected_path(folder, merged))
    else:
        path = write_cityjsonseq(features, _collected_path(folder, merged), translate, _SCALE, epsg)
    for k in parsed:
        items[k] = replace(items[k], output=str(path))
    return path


def _collected_path(folder: Path, merged: bool) -> Path:
    """The folder's one file: `MERGED_NAME` (merged CityJSON) or `SEQUENCE_NAME` (CityJSONSeq)."""
    return folder / (MERGED_NAME if merged else SEQUENCE_NAME)


def _earlier_lines(folder: Path, merged: bool) -> dict:
    """Building id -> its line (as the workers send them) from the folder's CityJSONSeq (or
    merged CityJSON file) of an earlier run; {} when there is none or it does not read."""
    from ..io.cityjson import _shifted

    try:
        text = _collected_path(folder, merged).read_text()
        if merged:
            document = json.loads(text)
            translate, vertices = document["transform"]["translate"], document["vertices"]
            # merge_features put each building's vertices in one block: cut it back out.
            out = {}
            for name, city_object in document["CityObjects"].items():
                geometry = city_object.get("geometry", [])
                ids = [v for g in geometry for v in _flat(g["boundaries"])]
                if not ids:
                    continue
                first, last = min(ids), max(ids)
                building = {**city_object, "geometry": [{**g, "boundaries": _shifted(g["boundaries"], -first)} for g in geometry]}
                out[name] = {"id": name, "translate": translate, "building": building, "vertices": vertices[first:last + 1]}
            return out
        lines = text.splitlines()
        translate = json.loads(lines[0])["transform"]["translate"]
        out = {}
        for line in lines[1:]:
            feature = json.loads(line)
            out[feature["id"]] = {"id": feature["id"], "translate": translate, "building": feature["CityObjects"][feature["id"]],
                                  "vertices": feature["vertices"]}
        return out
    except (OSError, ValueError, KeyError, IndexError, TypeError):
        return {}


def _flat(boundaries) -> list:
    """Every vertex id of nested boundary lists."""
    if isinstance(boundaries, list):
        return [v for b in boundaries for v in _flat(b)]
    return [boundaries]


def _outputs(sources: list, out: Path, fmt: str, merge: bool) -> tuple[bool, bool, list]:
    """Whether the buildings are collected into one file, whether that is a merged CityJSON, and
    each building's output path. A collected building comes back as its CityJSONSeq line (the
    ".jsonl" ending tells the worker so); the parent writes the one file."""
    collect = fmt == ".city.jsonl" or (fmt == ".city.json" and merge)
    return collect, collect and fmt == ".city.json", [str(out / (Path(s).stem + (".city.jsonl" if collect else fmt))) for s in sources]


def _check_run(fmt: str, engine: str, time_limit: float | None) -> None:
    if fmt not in _FORMATS:
        raise ValueError(f"fmt must be one of {_FORMATS}, not {fmt!r}")
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, not {engine!r}")
    if time_limit is not None and not time_limit > 0:
        raise ValueError(f"time_limit must be a positive number of seconds or None, not {time_limit!r}")


def _progress_bar(total: int, done: int):
    """A tqdm bar with ETA on stderr."""
    from tqdm import tqdm

    return tqdm(total=total, initial=done, unit="building", file=sys.stderr)


def _resumed_items(sources: list, outputs: list, out: Path, collect: bool, merged: bool) -> tuple[list, dict]:
    """The buildings an earlier run finished (their `BatchItem`, None for the others) and, when
    collected into one file, their CityJSONSeq lines by index."""
    items: list = [None] * len(sources)
    lines: dict = {}
    earlier = _earlier_rows(out)
    if collect:
        # A building the earlier run wrote into the folder's one file (its summary row says
        # so) keeps its feature; the file is written anew with every building's.
        written = _earlier_lines(out, merged)
        for k, source in enumerate(sources):
            row = earlier.get(source)
            if row and row.get("status") in ("ok", "resumed") and Path(source).stem in written:
                lines[k] = json.dumps(written[Path(source).stem])
                items[k] = _resumed(source, str(_collected_path(out, merged)), row)
    else:
        for k, (source, output) in enumerate(zip(sources, outputs)):
            if _valid_output(Path(output)):
                items[k] = _resumed(source, output, earlier.get(source))
    return items, lines


def reconstruct_files(paths, output_dir, config=None, fmt: str = ".obj", workers: int = 1,
                      engine: str = "process", epsg: int | None = None, time_limit: float | None = 600.0,
                      resume: bool = False, progress: bool = False, reader=None,
                      scheduler: str | None = None, merge: bool = False) -> list[BatchItem]:
    """Reconstruct each point cloud file into ``output_dir/<stem><fmt>``.

    Parameters
    ----------
    paths : iterable of str or Path
        Point cloud files (any format `read_point_cloud` reads).
    output_dir : str or Path
        Created if missing.
    config : ReconstructionConfig, optional
    fmt : str
        ``".obj"``, ``".ply"``, ``".city.json"`` (CityJSON 2.0, one Building a file) or
        ``".city.jsonl"`` (one CityJSONSeq for the folder, `SEQUENCE_NAME`, a feature a building).
    workers : int
        Parallel processes (``engine="process"``).
    engine : str
        ``"process"`` (our pool) or ``"dask"`` (a ``dask.distributed`` cluster: see
        ``scheduler``; a building past the time limit restarts its dask worker).
    epsg : int, optional
        Recorded in CityJSON output.
    time_limit : float or None
        Wall-clock seconds a building may take (read, reconstruct, write): past it, its worker is
        stopped and replaced and the building reported as ``"timeout"``. None with
        ``workers=1`` runs in this process.
    resume : bool
        Skip buildings whose output exists and is valid (their summary row is kept from the
        earlier run's ``summary.csv`` where it has one). With one file for the folder
        (``.city.jsonl``, or ``merge``), the buildings the earlier run's summary lists as done
        and its file holds are kept, and the file is written anew with them and the rest.
    progress : bool
        A tqdm progress bar with ETA on stderr.
    reader : callable, optional
        ``reader(path) -> cloud`` in place of `read_point_cloud` (it must be importable by
        the worker processes: a module-level function).
    merge : bool
        With ``fmt=".city.json"``: one CityJSON file for the folder (`MERGED_NAME`) holding every
        building, instead of a file each.
    scheduler : str, optional
        With ``engine="dask"``: the address of a running scheduler (``"tcp://host:8786"``). None
        uses the client already running in this process, or starts a LocalCluster of
        ``workers`` processes for the run.

    Returns
    -------
    list[BatchItem]
        In the order of ``paths``. ``output_dir/summary.csv`` holds one row each
        (`SUMMARY_COLUMNS`), failed buildings included; after Ctrl-C it holds those that had
        finished, and the KeyboardInterrupt goes on to the caller.
    """
    _check_run(fmt, engine, time_limit)
    sources = [os.fspath(p) for p in paths]
    out = Path(os.fspath(output_dir))
    out.mkdir(parents=True, exist_ok=True)
    collect, merged, outputs = _outputs(sources, out, fmt, merge)
    items, lines = _resumed_items(sources, outputs, out, collect, merged) if resume else ([None] * len(sources), {})
    jobs = [(k, (s, o, config, epsg, reader)) for k, (s, o) in enumerate(zip(sources, outputs)) if items[k] is None]
    bar = _progress_bar(len(sources), len(sources) - len(jobs)) if progress else None

    def done(index: int, item: BatchItem) -> None:
        if collect and item.ok:
            from dataclasses import replace

            lines[index], item = item.output, replace(item, output=None)
        items[index] = item
        if bar is not None:
            bar.update(1)

    try:
        run_jobs(_one, _lost, jobs, len(jobs), engine, workers, time_limit, scheduler, done)
        if collect:
            _write_collected(items, lines, out, epsg, merged=merged)
    finally:
        if bar is not None:
            bar.close()
        # Always a summary: after an interruption, of the buildings that finished.
        write_summary([item for item in items if item is not None], out / "summary.csv")
    return items
