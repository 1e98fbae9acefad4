"""How long `ob.complete` takes a call, for each exported completion model (issue 41's target: under
50 ms a call after the first).

    python benchmarks/complete_speed.py                  # every model found, 20 real scans x 5 calls
    python benchmarks/complete_speed.py --scans 6 --calls 3

Scans: the first ``--scans`` / 2 of City3D and of Building3D in `../shared/data` (file order),
each cropped by 25% from the top viewpoint as `benchmarks/incomplete.py` crops them (the synthetic
generator's houses where the data are absent). A model: `network.CompletionModel.load` once, then
the first call on the first scan (onnxruntime's session warms up), then ``--calls`` calls on every
scan, each timed alone; the median, p90 and max of those, in milliseconds. Writes
``benchmarks/results/complete_speed.md``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import tables  # noqa: E402

import o3d_building as ob  # noqa: E402
from o3d_building import synthetic  # noqa: E402
from o3d_building.completion.network import CompletionModel  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
SHARED = ROOT.parent / "shared" / "data"
MODELS = ("cpu_mix.onnx", "cpu_roof.onnx", "cpu.onnx", "ablations/cpu_general.onnx", "ablations/cpu_general_1024.onnx")


def scans(count: int) -> list[np.ndarray]:
    """The cropped scans the models are timed on."""
    files = sorted((SHARED / "city3d").glob("*.ply"))[: count // 2] + sorted((SHARED / "building3d" / "xyz").glob("*.xyz"))[: count - count // 2]
    clouds = [np.asarray(ob.read_point_cloud(str(f)).points) for f in files]
    if not clouds:  # no shared data: the generator's buildings
        clouds = [synthetic.sample_surface(synthetic.make_building(kind, seed=k), 3000, seed=k).points
                  for k, kind in enumerate(synthetic.KINDS[:count])]
    out = []
    for points in clouds:
        scan = synthetic.Scan(points, np.zeros_like(points), np.zeros(len(points), dtype=np.int64))
        out.append(synthetic.crop_viewpoint(scan, 0.25, seed=0)[0].points)
    return out


def time_model(path: Path, clouds: list, calls: int) -> dict:
    """First call and per-call milliseconds of `ob.complete` with one loaded model."""
    start = time.perf_counter()
    model = CompletionModel.load(path)
    loaded = time.perf_counter() - start
    start = time.perf_counter()
    ob.complete(clouds[0], model=model)
    first = time.perf_counter() - start
    each = []
    for cloud in clouds:
        for call in range(calls):
            start = time.perf_counter()
            ob.complete(cloud, model=model, seed=call)
            each.append(time.perf_counter() - start)
    each = 1000.0 * np.array(each)
    return {"model": str(path.relative_to(ROOT / "models")), "inputs": model.n_high, "load_ms": 1000.0 * loaded,
            "first_ms": 1000.0 * first, "median_ms": float(np.median(each)), "p90_ms": float(np.percentile(each, 90)),
            "max_ms": float(each.max()), "calls": len(each)}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scans", type=int, default=20)
    parser.add_argument("--calls", type=int, default=5, help="timed calls a scan (seeds 0 ...)")
    args = parser.parse_args(argv)
    clouds = scans(args.scans)
    rows = [time_model(ROOT / "models" / name, clouds, args.calls) for name in MODELS if (ROOT / "models" / name).exists()]
    lines = [f"# `ob.complete` a call (benchmarks/complete_speed.py, {time.strftime('%Y-%m-%d')}, {tables.commit()})", "",
             f"`python benchmarks/complete_speed.py --scans {args.scans} --calls {args.calls}`: {len(clouds)} real scans "
             f"(25% top crops, {int(np.median([len(c) for c in clouds]))} points median), {args.calls} calls each after "
             "a first call; one process, the models one after another. Target: under 50 ms a call after the first.", "",
             "| model | input points | load ms | first call ms | median ms | p90 ms | max ms | calls |", "|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r['model']} | {r['inputs']} | {r['load_ms']:.0f} | {r['first_ms']:.0f} | {r['median_ms']:.1f} | "
              f"{r['p90_ms']:.1f} | {r['max_ms']:.1f} | {r['calls']} |" for r in rows]
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "complete_speed.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
