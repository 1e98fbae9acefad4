"""Solver limits: how many face selections stop at their wall-clock limit, and what that does.

Runs the reconstruction benchmark's buildings (`reconstruction.py`: synthetic complete and
airborne, City3D, Building3D, both energies) with `select.solve_milp` wrapped, so that every
solve is logged: its time limit, status, branch-and-bound nodes, gap and seconds. Writes
benchmarks/results/solver_limits.md: the solves that stopped at a limit, and the models whose
polygon count, flags or fit differ from the committed `reconstruction.csv`. Run it beside
other work to see what a busy machine does; the load average is recorded.

    python benchmarks/solver_limits.py            # every building (~5 minutes on 2 cores, idle)
    python benchmarks/solver_limits.py --quick    # 2 seeds a kind, a few real files
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import reconstruction as bench  # noqa: E402
from o3d_building.reconstruction import select  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
COMPARED = ("polygons", "watertight", "flags", "fit_within")


class SolveLog:
    """`select.solve_milp` with every call recorded (`select._solve` looks it up per call): a
    summary a solve in ``solves``; with ``keep_calls``, each call's arguments and outcome too,
    ``(problem, time_limit, mip_gap, upper, start, outcome)`` in ``calls``, to solve again."""

    def __init__(self, keep_calls: bool = False):
        self.solves: list[dict] = []
        self.calls: list[tuple] = []
        self._keep_calls = keep_calls
        self._milp = select.solve_milp

    def __enter__(self):
        def logged(problem, time_limit, mip_gap, upper=None, start=None, options=None):
            began = time.perf_counter()
            result = self._milp(problem, time_limit, mip_gap, upper, start, options)
            self.solves.append({"limit": time_limit, "status": result.status, "nodes": result.nodes, "gap": result.gap,
                                "seconds": time.perf_counter() - began, "variables": len(problem[0]),
                                "started": start is not None, "resolve": upper is not None})
            if self._keep_calls:
                self.calls.append((problem, time_limit, mip_gap, upper, start, result))
            return result

        select.solve_milp = logged
        return self

    def __exit__(self, *exc):
        select.solve_milp = self._milp


def _number(value) -> str:
    return "-" if value is None else f"{value:.4g}"


def _differences(rows: list[dict]) -> list[str]:
    committed = RESULTS / "reconstruction.csv"
    if not committed.exists():
        return ["(no committed reconstruction.csv to compare with)"]
    key = lambda r: (r["set"], r["building"], r.get("energy", ""))  # noqa: E731
    old = {key(r): r for r in csv.DictReader(open(committed))}
    out = []
    for row in rows:
        before = old.get(key(row))
        if before is None:
            continue
        now = {c: "" if row.get(c) is None else str(row.get(c)) for c in COMPARED}
        changed = {c: (before.get(c, ""), now[c]) for c in COMPARED if before.get(c, "") != now[c]}
        if changed:
            out.append(f"| {' '.join(key(row))} | " + "; ".join(f"{c} {a} -> {b}" for c, (a, b) in changed.items()) + " |")
    return out


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    seeds = range(2) if args.quick else range(10)
    limit = 3 if args.quick else 10**6
    load_before = os.getloadavg()
    start = time.perf_counter()
    with SolveLog() as log:
        rows = bench.synthetic_rows(seeds, "complete") + bench.synthetic_rows(seeds, "airborne") + bench.real_rows(limit)
    minutes = (time.perf_counter() - start) / 60
    load_after = os.getloadavg()
    if not log.solves:
        # The wrapping reaches only a `solve_milp` looked up on the module at call time: a table
        # of no solves would say "none stopped" about solves it never saw.
        raise SystemExit("no MILP solve was logged: select._solve no longer looks up select.solve_milp per call")
    stopped = [s for s in log.solves if s["status"] != "optimal"]
    differences = _differences(rows)
    lines = [f"# Solver limits ({time.strftime('%Y-%m-%d %H:%M')})", "",
             f"Command: `python benchmarks/solver_limits.py {' '.join(argv if argv is not None else sys.argv[1:])}`; "
             f"{len(rows)} models in {minutes:.1f} min; load average (1 min) {load_before[0]:.1f} at the start, "
             f"{load_after[0]:.1f} at the end, on {os.cpu_count()} cores.", "",
             f"{len(log.solves)} solves, {len(stopped)} stopped at their time limit "
             f"(branch-and-bound nodes at the stop: {sorted({s['nodes'] for s in stopped if s['nodes'] is not None})}).", "",
             "| time limit (s) | solves | stopped | median s of those that finished | max s of those that finished |",
             "|---|---|---|---|---|"]
    # A sliver re-solve gets the time its first solve left: one row for all of them.
    limit_of = lambda s: "the first solve's time left (sliver re-solves)" if s["resolve"] else s["limit"]  # noqa: E731
    for limit_s in sorted({limit_of(s) for s in log.solves}, key=lambda v: (isinstance(v, str), v)):
        group = [s for s in log.solves if limit_of(s) == limit_s]
        done = [s["seconds"] for s in group if s["status"] == "optimal"]
        lines.append(f"| {limit_s} | {len(group)} | {sum(1 for s in group if s['status'] != 'optimal')} | "
                     f"{np.median(done) if done else float('nan'):.3f} | {max(done) if done else float('nan'):.3f} |")
    lines += ["", "Solves that stopped (started: from the narrower arrangement's selection, `search`'s warm start):", "",
              "| time limit (s) | variables | started | nodes | gap | seconds |", "|---|---|---|---|---|---|"]
    lines += [f"| {_number(s['limit'])}{' (re-solve)' if s['resolve'] else ''} | {s['variables']} | {s['started']} | {s['nodes']} | "
              f"{_number(s['gap'])} | {s['seconds']:.2f} |"
              for s in stopped]
    lines += ["", f"Models that differ from the committed `reconstruction.csv` ({len(differences)} of {len(rows)}; "
              f"compared: {', '.join(COMPARED)}):", "", "| model | change |", "|---|---|"] + differences
    RESULTS.mkdir(parents=True, exist_ok=True)
    name = "solver_limits_quick.md" if args.quick else "solver_limits.md"
    (RESULTS / name).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
