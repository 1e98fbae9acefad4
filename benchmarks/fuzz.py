"""Fuzz at scale: many awkward scans, counted by outcome; an untyped error or a hang is a bug.

The cases follow `tests/test_fuzz.py`'s distribution, drawn from numpy generators (one seed a
case, so any case can be re-run alone with ``--case N``): synthetic buildings of every kind,
random incompleteness patterns, noise, outliers, duplicated points, a second building, any
rotation (Y-up included), scales from millimetres to kilometres, projected offsets, and a
quarter of clouds with 0-50 points (the others 300-2000). Each case runs `reconstruct` with its defaults and a 1 s
MILP limit; a case past ``--cap`` seconds counts as a hang.

    python benchmarks/fuzz.py --cases 20000 --workers 2     # about an hour on 2 cores
    python benchmarks/fuzz.py --case 1234                   # one case, in this process

Writes ``benchmarks/results/fuzz.md``.
"""

from __future__ import annotations

import argparse
import collections
import multiprocessing
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

RESULTS = ROOT / "benchmarks" / "results"


class _Hang(Exception):
    pass


def make_case(case: int) -> tuple[np.ndarray, str]:
    """The points of case ``case`` and a short description of how they were made."""
    from o3d_building import synthetic
    from o3d_building.geometry.frame import UP_AXES

    rng = np.random.default_rng(case)
    kind = str(rng.choice(synthetic.KINDS))
    seed = int(rng.integers(0, 10_000))
    building = synthetic.make_building(kind, seed=seed)
    tiny = rng.random() < 0.25
    n = int(rng.integers(0, 51)) if tiny else int(rng.integers(300, 2001))
    if n == 0:
        return np.zeros((0, 3)), f"{kind}, 0 points"
    noise, outliers = float(rng.choice([0.0, 0.02, 0.2])), float(rng.choice([0.0, 0.05, 0.3]))
    scan = synthetic.sample_surface(building, n, seed=seed, noise=noise, outliers=outliers, include_ground=bool(rng.random() < 0.5))
    pattern = str(rng.choice(("none",) + tuple(synthetic.PATTERNS)))
    if pattern != "none" and len(scan) > 20:
        try:
            scan, _ = synthetic.crop_pattern(scan, building, pattern, seed=seed, fraction=float(rng.uniform(0.1, 0.5)))
        except ValueError:
            pattern += " (not applicable)"
    points = scan.points
    notes = [kind, f"{n} points", f"noise {noise}", f"outliers {outliers}", pattern]
    if rng.random() < 0.5 and len(points):
        points = np.concatenate([points, points[rng.choice(len(points), max(len(points) // 3, 1))]])
        notes.append("duplicates")
    if rng.random() < 0.5 and len(points):
        other = synthetic.make_building(str(rng.choice(synthetic.KINDS)), seed=seed + 1)
        points = np.concatenate([points, synthetic.sample_surface(other, max(len(points) // 2, 1), seed=seed + 1).points + [60.0, 0, 0]])
        notes.append("two buildings")
    if rng.random() < 0.5:
        points = points @ synthetic.rotation_matrix(rng.uniform(-np.pi, np.pi, 3)).T
        notes.append("any rotation")
    elif rng.random() < 0.5:
        points = points @ UP_AXES["y"]
        notes.append("Y-up")
    scale = float(rng.choice([1e-3, 1.0, 1.0, 1e3]))
    offset = float(rng.choice([0.0, 5e5]))
    notes += [f"scale {scale:g}", f"offset {offset:g}"]
    return points * scale + offset, ", ".join(notes)


def run_case(job) -> tuple:
    """(case, outcome, detail, seconds) for one case, in a worker."""
    import signal

    import o3d_building as ob

    case, cap = job
    points, how = make_case(case)

    def alarm(signum, frame):
        raise _Hang()

    signal.signal(signal.SIGALRM, alarm)
    start = time.perf_counter()
    signal.alarm(int(cap))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = ob.reconstruct(points, ob.ReconstructionConfig(select=ob.SelectConfig(time_limit=1.0)), return_result=True)
        if not result.watertight:
            outcome, detail = "returned, not closed", ""
        elif not result.usable:  # reconstruct alone raises ReconstructionFailed for it
            outcome, detail = "closed, explains little (refused)", ";".join(result.flags)
        elif result.flags:
            outcome, detail = "closed, flagged", ";".join(result.flags)
        else:
            outcome, detail = "closed", ""
    except _Hang:
        outcome, detail = "HANG", how
    except ob.BuildingError as error:
        outcome, detail = f"typed error: {type(error).__name__}", ""
    except Exception as error:  # the bug this benchmark looks for
        outcome, detail = "UNTYPED ERROR", f"{type(error).__name__}: {error} [{how}]"
    finally:
        signal.alarm(0)
    return case, outcome, detail, time.perf_counter() - start


def _commit() -> str:
    """The commit the cases ran on (short hash; "with local changes" when the library differs)."""
    import subprocess

    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                                timeout=10).stdout.strip() or "unknown"
        changed = subprocess.run(["git", "status", "--porcelain", "o3d_building"], cwd=ROOT, capture_output=True,
                                 text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return commit + (" with local changes" if changed else "")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", type=int, default=20000)
    parser.add_argument("--first", type=int, default=0, help="seed of the first case")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--cap", type=float, default=120.0, help="seconds a case may take before it counts as a hang")
    parser.add_argument("--case", type=int, default=None, help="run one case here and print its outcome")
    parser.add_argument("--append", action="store_true", help="add this run's section to fuzz.md instead of replacing it")
    args = parser.parse_args(argv)
    if args.case is not None:
        print(make_case(args.case)[1])
        print(run_case((args.case, args.cap)))
        return
    start = time.perf_counter()
    counts = collections.Counter()
    bugs, seconds, flags, slowest = [], [], collections.Counter(), []
    alone = collections.Counter()  # a flag a model carries with no other: its standing rests on that one
    jobs = [(case, args.cap) for case in range(args.first, args.first + args.cases)]
    with multiprocessing.get_context("spawn").Pool(args.workers, maxtasksperchild=500) as pool:
        for k, (case, outcome, detail, took) in enumerate(pool.imap_unordered(run_case, jobs, chunksize=4), 1):
            counts[outcome] += 1
            seconds.append(took)
            slowest = sorted(slowest + [(took, case, outcome)], reverse=True)[:10]
            if outcome == "closed, flagged":
                flags.update(detail.split(";"))
                alone.update([detail] if ";" not in detail else [])
            if outcome in ("HANG", "UNTYPED ERROR"):
                bugs.append((case, outcome, detail))
            if k % 500 == 0:
                print(f"{k} cases, {time.perf_counter() - start:.0f} s: {dict(counts)}", file=sys.stderr, flush=True)
    total = time.perf_counter() - start
    seconds = np.array(seconds)
    out = RESULTS / "fuzz.md"
    commit = _commit()
    lines = [] if args.append and out.exists() else ["# Fuzz at scale (benchmarks/fuzz.py)"]
    lines += ["", f"## Cases {args.first} to {args.first + args.cases - 1}", "",
             f"{time.strftime('%Y-%m-%d %H:%M')}, `python benchmarks/fuzz.py --cases {args.cases} --first {args.first} "
             f"--workers {args.workers}` at commit {commit}: {args.cases} cases in {total / 60:.1f} min; per case median {np.median(seconds):.2f} s, "
             f"max {seconds.max():.1f} s (hang cap {args.cap:g} s). Each case is re-run alone with `--case N`.", "",
             "| outcome | cases | share |", "|---|---|---|"]
    for outcome, count in sorted(counts.items(), key=lambda kv: -kv[1]):
        lines.append(f"| {outcome} | {count} | {count / args.cases:.1%} |")
    if flags:
        lines += ["", "Flags of the closed, flagged models: " + ", ".join(f"{f} {n}" for f, n in flags.most_common()) + "."]
        lines += ["", "Of them, the only flag a model carries: " + (", ".join(f"{f} {n}" for f, n in alone.most_common()) or "none") + "."]
    lines += ["", f"**{counts['UNTYPED ERROR']} untyped errors, {counts['HANG']} hangs.**"]
    if bugs:
        lines += ["", "| case | outcome | detail |", "|---|---|---|"]
        lines += [f"| {case} | {outcome} | {detail[:300]} |" for case, outcome, detail in sorted(bugs)[:50]]
    lines += ["", "Slowest cases: " + ", ".join(f"{case} ({took:.1f} s, {outcome})" for took, case, outcome in slowest) + "."]
    text = "\n".join(lines) + "\n"
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(out, "a" if args.append and out.exists() else "w") as handle:
        handle.write(text)
    print(text)


if __name__ == "__main__":
    main()
