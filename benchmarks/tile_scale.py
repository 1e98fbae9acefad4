"""A tile at growing numbers of buildings: is the time linear, and what memory does it take?

    python benchmarks/tile_scale.py                          # 100, 300 and 1000 buildings
    python benchmarks/tile_scale.py --sizes 100 1000 10000 --workers 2

Each size is a synthetic classified tile (`synthetic.make_tile`: a row of airborne-scanned
buildings of five roof kinds, ``--points`` points each, on ground points every 2 m), written as
LAZ with its footprints as GeoJSON, then run through `reconstruct_tile` to a CityJSONSeq in a
fresh process, ``--workers`` workers, a 60 s limit a building. Per size: the seconds for the
whole tile and per building, the buildings closed, the tile's points, and the peak resident
memory of the main process and of its largest worker (its own high-water mark, polled). Writes ``benchmarks/results/tile_scale.md``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import tables  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
KINDS = ("gable", "hip", "flat", "shed", "pyramid")

# The child: reconstruct the tile, then print what it measured as one JSON line. Peaks are each
# process's own VmHWM (a worker's polled): ru_maxrss is not one, as a forked child starts with its
# parent's resident set (this child counted the synthetic tile its parent held; a worker
# replaced late counted the parent's).
_CHILD = """
import json, os, sys, threading, time
from o3d_building.city.tile import TileConfig, reconstruct_tile
las, footprints, out, workers = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
peaks = {}
def poll():
    me = os.getpid()
    while True:
        try:
            children = open(f"/proc/{me}/task/{me}/children").read().split()
        except OSError:
            children = []
        for pid in children:
            try:
                status = open(f"/proc/{pid}/status").read()
                cmd = open(f"/proc/{pid}/cmdline").read()
            except OSError:
                continue
            if "resource_tracker" in cmd or "VmHWM" not in status:
                continue
            hwm = int(status.split("VmHWM:")[1].split()[0]) / 1024
            peaks[pid] = max(peaks.get(pid, 0.0), hwm)
        time.sleep(0.5)
threading.Thread(target=poll, daemon=True).start()
start = time.perf_counter()
buildings = reconstruct_tile(las, footprints, out, config=TileConfig(workers=workers, time_limit=60.0))
seconds = time.perf_counter() - start
print(json.dumps({"seconds": seconds, "buildings": len(buildings), "ok": sum(b.status in ("ok", "doubtful") for b in buildings),
                  "main_mb": int(open("/proc/self/status").read().split("VmHWM:")[1].split()[0]) / 1024,
                  "worker_mb": max(peaks.values(), default=0.0), "worker_processes": len(peaks)}))
"""


def run_size(n: int, points: int, workers: int, folder: Path) -> dict:
    from o3d_building import synthetic

    tile = synthetic.make_tile(kinds=[KINDS[k % len(KINDS)] for k in range(n)], points_per_building=points,
                               ground_spacing=2.0, seed=0)
    las = tile.write_las(folder / f"tile_{n}.laz", epsg=28992)
    footprints = tile.write_footprints(folder / f"footprints_{n}.geojson")
    done = subprocess.run([sys.executable, "-c", _CHILD, str(las), str(footprints), str(folder / f"tile_{n}.city.jsonl"), str(workers)],
                          cwd=ROOT, check=True, capture_output=True, text=True)
    measured = json.loads(done.stdout.strip().splitlines()[-1])
    return {"n": n, "points": len(tile.points), **measured}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[100, 300, 1000])
    parser.add_argument("--points", type=int, default=2000, help="points a building")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for n in args.sizes:
            rows.append(run_size(n, args.points, args.workers, Path(folder)))
            print(rows[-1], flush=True)
    commit = tables.commit()
    lines = [f"# A tile at growing numbers of buildings ({time.strftime('%Y-%m-%d')}, {commit})", "",
             f"Command: `{' '.join(['python benchmarks/tile_scale.py', *(argv if argv is not None else sys.argv[1:])])}`; "
             f"{args.points} points a building, {args.workers} workers. Seconds are wall-clock for the whole tile "
             "(reading, every building, writing the CityJSONSeq).", "",
             "| buildings | tile points | seconds | seconds a building | closed | main process peak MB | largest worker peak MB |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['n']} | {r['points']:,} | {r['seconds']:.1f} | {r['seconds'] / r['n']:.3f} | {r['ok']} of {r['buildings']} | "
                     f"{r['main_mb']:.0f} | {r['worker_mb']:.0f} |")
    if len(rows) > 1:
        first, last = rows[0], rows[-1]
        lines += ["", f"Seconds a building at {last['n']} over at {first['n']}: "
                  f"**{(last['seconds'] / last['n']) / (first['seconds'] / first['n']):.2f}** (1: linear)."]
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "tile_scale.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
