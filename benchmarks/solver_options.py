"""HiGHS's options on the face selections of the real buildings: what each costs and changes.

Every selection MILP that reconstructing the City3D and Building3D scans (the defaults) asks
for is recorded, then each one whose linear relaxation is fractional (the ones that go on to
HiGHS's branch and bound) is solved again under each variant of `VARIANTS`, the variants
alternated, ``--reps`` times; a solve's time is its median. Against the recorded outcome (the
defaults'), a variant's selection is the same, or another one (its objective given), and at a
solve stopped by its time limit the incumbent's objective is compared. Writes
benchmarks/results/solver_options.md.

    python benchmarks/solver_options.py            # about 4 minutes on 2 cores
    python benchmarks/solver_options.py --quick    # ten files a set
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
from o3d_building.reconstruction import select  # noqa: E402

from solver_limits import SolveLog  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
DATA = ROOT.parent / "shared" / "data"

#: Branch-and-bound options over HiGHS's defaults (`select.solve_milp`'s ``options``).
VARIANTS = {
    "defaults": {},
    "feasibility jump off": {"mip_heuristic_run_feasibility_jump": False},
    "presolve off": {"presolve": "off"},
    "both off": {"presolve": "off", "mip_heuristic_run_feasibility_jump": False},
}


def record_solves(files: list) -> list[tuple]:
    """(problem, time limit, gap, upper, start, outcome) of every `select.solve_milp` call made
    while reconstructing ``files`` with the defaults."""
    with SolveLog(keep_calls=True) as log:
        for path in files:
            try:
                ob.reconstruct(ob.read_point_cloud(str(path)), return_result=True)
            except ob.BuildingError:
                pass
    return log.calls


def compare(solves: list, reps: int) -> list[dict]:
    """Per variant: the recorded branch-and-bound solves re-solved, timed and compared."""
    mip = [s for s in solves if s[5].message not in ("integral linear relaxation", "no variables")]
    seconds = {name: np.zeros((len(mip), reps)) for name in VARIANTS}
    outcomes = {name: [None] * len(mip) for name in VARIANTS}
    for rep in range(reps):
        for i, (problem, limit, gap, upper, start, _) in enumerate(mip):
            for name, options in VARIANTS.items():
                began = time.perf_counter()
                outcomes[name][i] = select.solve_milp(problem, limit, gap, upper, start, options)
                seconds[name][i, rep] = time.perf_counter() - began
    base = np.median(seconds["defaults"], axis=1)
    rows = []
    for name in VARIANTS:
        median = np.median(seconds[name], axis=1)
        same, other, limited = 0, [], []
        for (problem, *_, recorded), got in zip(mip, outcomes[name]):
            if recorded.status == "time_limit":
                limited.append((recorded.objective, got.objective))
            elif got.x is not None and np.array_equal(problem.selection(got.x), problem.selection(recorded.x)):
                same += 1
            else:
                other.append(abs(got.objective - recorded.objective))
        rows.append({"variant": name, "solves": len(mip), "median_ms": 1000 * float(np.median(median)),
                     "ratio": float(np.median(median / base)), "total_s": float(median.sum()), "same": same,
                     "other": other, "limited": limited})
    return rows


def table(rows: list, solves: list, reps: int, seconds: float, argv: list) -> list[str]:
    integral = [s for s in solves if s[5].message == "integral linear relaxation"]
    lines = [f"# HiGHS options on the real buildings' selections (benchmarks/solver_options.py, {tables.commit()})", "",
             f"`python benchmarks/solver_options.py {' '.join(argv)}`".replace(" `", "`"), "",
             f"{len(solves)} selection MILPs (City3D and Building3D, the defaults), {seconds:.0f} s: {len(integral)} "
             "ended at an integral linear relaxation (no branch and bound); the others, solved again under each "
             f"variant, {reps} times alternated (a solve's time: its median). Same: the defaults' selection; "
             "other: a different selection (the largest objective difference); at the time limit: the "
             "incumbents' objectives (lower is better; nan: none within the limit), the recorded run's first.", "",
             "| variant | solves | median ms | median ratio | total s | same | other | at the time limit |",
             "|---|---|---|---|---|---|---|---|"]
    for row in rows:
        other = f"{len(row['other'])} (up to {max(row['other']):.1e})" if row["other"] else "0"
        limited = "; ".join(f"{a:.4f} -> {b:.4f}" for a, b in row["limited"]) or "-"
        lines.append(f"| {row['variant']} | {row['solves']} | {row['median_ms']:.1f} | {row['ratio']:.3f} | "
                     f"{row['total_s']:.2f} | {row['same']} | {other} | {limited} |")
    return lines


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="ten files a set")
    args = parser.parse_args(argv)
    sets = [sorted((DATA / "city3d").glob("*.ply")), sorted((DATA / "building3d" / "xyz").glob("*.xyz"))]
    if not all(sets):
        sys.exit(f"no City3D or Building3D scans under {DATA}")
    files = [path for paths in sets for path in (paths[:10] if args.quick else paths)]
    began = time.perf_counter()
    solves = record_solves(files)
    rows = compare(solves, args.reps)
    lines = table(rows, solves, args.reps, time.perf_counter() - began, sys.argv[1:] if argv is None else argv)
    if not args.quick:
        (RESULTS / "solver_options.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
