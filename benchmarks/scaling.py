"""Scaling: reconstruction time by stage against the point count, and against the arrangement.

Part 1 samples one synthetic gable house (2 cm noise) at growing density, from 10 k to 10 M
points, generated here (nothing large is committed), and reconstructs each in a fresh process,
so that its peak memory (``resource.getrusage``, the whole process, the generation included)
belongs to that size alone. Reading is timed apart: the same cloud written as PLY (read by
Open3D) and as LAZ (laspy + lazrs), then read back with `read_point_cloud`.

Part 2 times the arrangement-bound stages (candidates, energy, selection) against the number
of planes and candidate faces: synthetic kinds with more and more planes (L, U, multi, courtyard)
and City3D's large real block (with its footprint and without) where ``../shared/data`` has it.

Writes ``benchmarks/results/scaling.md`` and ``benchmarks/results/scaling.png`` (log-log).

    python benchmarks/scaling.py                  # up to 10 M points (~3 minutes, 2 cores)
    python benchmarks/scaling.py --max-points 2e6 # a quicker run
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

DATA = ROOT.parent / "shared" / "data"
RESULTS = ROOT / "benchmarks" / "results"
SIZES = (10_000, 17_000, 100_000, 300_000, 1_000_000, 1_700_000, 3_000_000, 10_000_000)
STAGES = ("input", "optimize", "planes", "roof", "walls", "candidates", "energy", "select", "mesh")
ARRANGEMENTS = (("gable", 0), ("L", 0), ("U", 0), ("multi", 0), ("multi", 1), ("courtyard", 0), ("courtyard", 1))


def run_size(n_points: int, read: bool, repeats: int = 3) -> dict:
    """One density of the gable house, in this process (called in a child process): the
    reconstruction timed ``repeats`` times, the run of median total reported (one timing of
    the thinning of millions of points varied by a third between two runs of the table)."""
    import resource

    import o3d_building as ob
    from o3d_building import synthetic

    building = synthetic.make_building("gable", seed=0)
    warm = synthetic.sample_surface(building, 5000, seed=1, noise=0.02).points
    ob.reconstruct(warm, return_result=True)  # Open3D's and HiGHS's first calls pay their own start
    points = synthetic.sample_surface(building, n_points, seed=0, noise=0.02).points
    row = {"points": n_points}
    if read:
        with tempfile.TemporaryDirectory() as folder:
            ply = ob.write_point_cloud(points, Path(folder) / "cloud.ply")
            start = time.perf_counter()
            ob.read_point_cloud(ply)
            row["read_ply"] = time.perf_counter() - start
            try:
                import laspy

                header = laspy.LasHeader(point_format=3, version="1.4")
                header.scales = [0.001] * 3
                header.offsets = points.min(axis=0)
                las = laspy.LasData(header)
                las.x, las.y, las.z = points[:, 0], points[:, 1], points[:, 2]
                laz = Path(folder) / "cloud.laz"
                las.write(str(laz))
                start = time.perf_counter()
                ob.read_point_cloud(laz)
                row["read_laz"] = time.perf_counter() - start
            except ImportError:
                pass
    runs = []
    for _ in range(max(repeats, 1)):
        start = time.perf_counter()
        result = ob.reconstruct(points, return_result=True)
        runs.append((time.perf_counter() - start, result))
    runs.sort(key=lambda run: run[0])
    row["total"], result = runs[len(runs) // 2]
    row["runs"] = len(runs)
    row.update({stage: result.timings.get(stage, 0.0) for stage in STAGES})
    row.update(faces=len(result.polygons), volume=result.volume, truth_volume=building.volume,
               closed=result.watertight, status=result.solver.status,
               peak_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)
    return row


def run_arrangement(label: str, points: np.ndarray, footprint=None, truth_volume=None) -> dict:
    """Arrangement size against the time of the stages it drives."""
    import o3d_building as ob

    start = time.perf_counter()
    result = ob.reconstruct(points, return_result=True, footprint=footprint)
    total = time.perf_counter() - start
    return {"case": label, "points": len(points), "planes": len(result.planes), "candidates": result.n_candidates,
            "variables": result.solver.n_variables, "attempts": result.solver.attempts,
            "candidates_s": result.timings.get("candidates", 0.0), "energy_s": result.timings.get("energy", 0.0),
            "select_s": result.timings.get("select", 0.0), "total": total, "status": result.solver.status,
            "gap": result.solver.gap, "closed": result.watertight, "rms": result.fit.rms, "faces": len(result.polygons),
            "volume_error": None if truth_volume is None else result.volume / truth_volume - 1.0}


def arrangements() -> list[dict]:
    import o3d_building as ob
    from o3d_building import synthetic

    rows = []
    warm = synthetic.sample_surface(synthetic.make_building("gable", seed=0), 5000, seed=1, noise=0.02).points
    ob.reconstruct(warm, return_result=True)
    for kind, seed in ARRANGEMENTS:
        building = synthetic.make_building(kind, seed=seed)
        points = synthetic.sample_surface(building, 20000, seed=seed, noise=0.02).points
        rows.append(run_arrangement(f"{kind} seed {seed} (synthetic, complete)", points, truth_volume=building.volume))
    block = DATA / "city3d_large"
    if (block / "001.ply").exists():
        points = np.asarray(ob.read_point_cloud(block / "001.ply").points)
        rows.append(run_arrangement("City3D large block, with footprint", points, footprint=block / "001_footprint.obj"))
        rows.append(run_arrangement("City3D large block, without footprint", points))
    else:
        print(f"{block} is absent: the large block's rows are left out", file=sys.stderr)
    return rows


def _child(args) -> None:
    if args.child_size:
        print(json.dumps(run_size(args.child_size, read=not args.no_read)))
    else:
        print(json.dumps(arrangements()))


def _in_child(extra: list[str]) -> object:
    out = subprocess.run([sys.executable, __file__, *extra], check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def _plot(rows: list[dict], path: Path) -> bool:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is absent (pip install '.[train]'): no plot", file=sys.stderr)
        return False
    n = np.array([r["points"] for r in rows], dtype=float)
    figure, axes = plt.subplots(figsize=(6.4, 4.4))
    axes.loglog(n, [r["total"] for r in rows], "k-o", label="total")
    for stage in STAGES:
        values = np.array([r[stage] for r in rows])
        if values.max() > 0.01:
            axes.loglog(n, np.maximum(values, 1e-3), "--.", label=stage)
    axes.loglog(n, rows[0]["total"] * n / n[0], ":", color="grey", label="linear in points")
    axes.set_xlabel("points")
    axes.set_ylabel("seconds")
    axes.set_title("One gable house at growing density (reading excluded)")
    axes.legend(fontsize=7, ncol=2)
    axes.grid(True, which="both", alpha=0.3)
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    return True


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--max-points", type=float, default=1e7)
    parser.add_argument("--no-read", action="store_true", help="skip timing the PLY and LAZ readers")
    parser.add_argument("--child-size", type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument("--child-arrangements", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child_size or args.child_arrangements:
        _child(args)
        return
    sizes = [n for n in SIZES if n <= args.max_points]
    rows = []
    for n in sizes:
        rows.append(_in_child(["--child-size", str(n)] + (["--no-read"] if args.no_read else [])))
        print(f"{n} points: {rows[-1]['total']:.2f} s", file=sys.stderr)
    arrangement_rows = _in_child(["--child-arrangements"])
    RESULTS.mkdir(parents=True, exist_ok=True)
    plotted = _plot(rows, RESULTS / "scaling.png")
    by_size = {r["points"]: r for r in rows}
    lines = ["# Scaling (benchmarks/scaling.py)", "",
             f"{time.strftime('%Y-%m-%d %H:%M')}, `python benchmarks/scaling.py"
             + (f" --max-points {args.max_points:g}" if args.max_points != 1e7 else "") + "`, one process a size. "
             "Seconds, wall-clock, the median of three reconstructions after one warm-up (the stages of that run); "
             "reading excluded from `total` and timed apart. "
             "Peak memory is the child process's maximum resident size, generating the cloud included.", "",
             "## One gable house at growing density", ""]
    if 17_000 in by_size and 1_700_000 in by_size:
        lines += [f"t(1.7 M) / t(17 k) = **{by_size[1_700_000]['total'] / by_size[17_000]['total']:.2f}** (target <= 6).", ""]
    header = ["points", "total", *STAGES, "read PLY", "read LAZ", "faces", "volume error", "closed", "peak MB"]
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        cells = [f"{r['points']:,}", f"{r['total']:.2f}", *(f"{r[s]:.2f}" for s in STAGES),
                 f"{r['read_ply']:.2f}" if "read_ply" in r else "-", f"{r['read_laz']:.2f}" if "read_laz" in r else "-",
                 str(r["faces"]), f"{r['volume'] / r['truth_volume'] - 1:+.2%}", str(r["closed"]), f"{r['peak_mb']:.0f}"]
        lines.append("| " + " | ".join(cells) + " |")
    if plotted:
        lines += ["", "![time by stage against points](scaling.png)"]
    lines += ["", "## Time against the arrangement", "",
              "| case | points | planes | candidates | MILP variables | attempts | candidates s | energy s | select s "
              "| total s | solver | gap | closed | faces | RMS m | volume error |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in arrangement_rows:
        gap = "-" if r["gap"] is None else f"{r['gap']:.1e}"
        volume = "-" if r["volume_error"] is None else f"{r['volume_error']:+.2%}"
        lines.append(f"| {r['case']} | {r['points']:,} | {r['planes']} | {r['candidates']} | {r['variables']} | {r['attempts']} "
                     f"| {r['candidates_s']:.2f} | {r['energy_s']:.2f} | {r['select_s']:.2f} | {r['total']:.2f} | {r['status']} "
                     f"| {gap} | {r['closed']} | {r['faces']} | {r['rms']:.3f} | {volume} |")
    text = "\n".join(lines) + "\n"
    (RESULTS / "scaling.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
