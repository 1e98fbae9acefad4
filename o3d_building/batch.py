"""Batch runs: reconstruct many building files, one model file each, in parallel processes.

Each file is read, reconstructed and written by one worker; a file that fails (bad input, no
closed model) is reported, not raised, so one bad building does not stop a city. Workers are
processes from the standard library, or a dask cluster with ``engine="dask"`` (the ``dask``
extra), for runs beyond one machine.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from .errors import BuildingError, require

__all__ = ["BatchItem", "reconstruct_files", "write_summary", "SUMMARY_COLUMNS"]

_FORMATS = (".obj", ".ply", ".city.json")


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
        Its quality flags (`policy.QualityGate`), ";"-joined; "" when it passes them.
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


#: Columns of the ``summary.csv`` a batch run writes beside its models.
SUMMARY_COLUMNS = ("source", "status", "error", "seconds", "faces", "volume", "rms", "flags", "output")


def write_summary(items: list, path) -> Path:
    """One row a building (`SUMMARY_COLUMNS`): status ``ok`` or ``failed``, the error for a
    failed one."""
    import csv

    path = Path(os.fspath(path))
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(SUMMARY_COLUMNS)
        for item in items:
            writer.writerow([item.source, "ok" if item.ok else "failed", "" if item.ok else item.message, f"{item.seconds:.3f}",
                             item.faces, f"{item.volume:.3f}", f"{item.rms:.4f}", item.flags, item.output or ""])
    return path


def _one(source: str, output: str, config, epsg) -> BatchItem:
    from .io import read_point_cloud, write_mesh
    from .pipeline import reconstruct

    start = time.perf_counter()
    try:
        result = reconstruct(read_point_cloud(source), config, return_result=True)
        if not result.watertight:
            return BatchItem(source, None, False, f"no closed model: {result.summary()}", time.perf_counter() - start)
        if output.endswith(".json"):
            from .export import write_cityjson

            write_cityjson(result, output, epsg=epsg, object_id=Path(source).stem)
        else:
            write_mesh(result.mesh, output)
        return BatchItem(source, output, True, result.summary(), time.perf_counter() - start, len(result.polygons),
                         float(result.volume), float(result.fit.rms), ";".join(result.flags))
    except BuildingError as exc:
        return BatchItem(source, None, False, f"{type(exc).__name__}: {exc}", time.perf_counter() - start)
    except Exception as exc:  # one building's unforeseen failure must not stop the others
        return BatchItem(source, None, False, f"unexpected {type(exc).__name__}: {exc}", time.perf_counter() - start)


def reconstruct_files(paths, output_dir, config=None, fmt: str = ".obj", workers: int = 1,
                      engine: str = "process", epsg: int | None = None) -> list[BatchItem]:
    """Reconstruct each point cloud file into ``output_dir/<stem><fmt>``.

    Parameters
    ----------
    paths : iterable of str or Path
        Point cloud files (any format `read_point_cloud` reads).
    output_dir : str or Path
        Created if missing.
    config : ReconstructionConfig, optional
    fmt : str
        ``".obj"``, ``".ply"`` or ``".city.json"`` (CityJSON 2.0, one Building a file).
    workers : int
        Parallel processes (``engine="process"``); 1 runs in this process.
    engine : str
        ``"process"`` (standard library) or ``"dask"`` (the current ``dask.distributed``
        client if one is running, else dask's local process scheduler).
    epsg : int, optional
        Recorded in CityJSON output.

    Returns
    -------
    list[BatchItem]
        In the order of ``paths``. ``output_dir/summary.csv`` holds one row each
        (`SUMMARY_COLUMNS`), failed buildings included.
    """
    if fmt not in _FORMATS:
        raise ValueError(f"fmt must be one of {_FORMATS}, not {fmt!r}")
    if engine not in ("process", "dask"):
        raise ValueError(f"engine must be 'process' or 'dask', not {engine!r}")
    sources = [os.fspath(p) for p in paths]
    out = Path(os.fspath(output_dir))
    out.mkdir(parents=True, exist_ok=True)
    outputs = [str(out / (Path(s).stem + fmt)) for s in sources]
    jobs = list(zip(sources, outputs))
    if engine == "dask":
        dask = require("dask", "dask", "a dask batch run")
        tasks = [dask.delayed(_one)(s, o, config, epsg) for s, o in jobs]
        try:
            from distributed import default_client

            default_client()
            options = {}  # a running client schedules the tasks
        except (ImportError, ValueError):
            options = {"scheduler": "processes", "num_workers": max(workers, 1)}
        items = list(dask.compute(*tasks, **options))
    elif workers <= 1:
        items = [_one(s, o, config, epsg) for s, o in jobs]
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(_one, s, o, config, epsg) for s, o in jobs]
            items = [f.result() for f in futures]
    write_summary(items, out / "summary.csv")
    return items
