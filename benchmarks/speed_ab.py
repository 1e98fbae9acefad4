"""Side-by-side reconstruction speed: a git commit's runtime against the working tree's.

This machine's speed drifts by 20% and more from one hour to the next, so a time measured today
cannot be held against one measured yesterday. This script runs both versions in one process,
building after building, alternating which goes first, and reports the median of the per-building
time ratios (working tree / base) beside each version's median time.

    python benchmarks/speed_ab.py --base 955106b            # Building3D and City3D, 2 runs each
    python benchmarks/speed_ab.py --base HEAD~3 --reps 3 --set building3d

The base's ``o3d_building`` is extracted with ``git archive`` into a temporary folder and imported
as ``o3d_building_base`` (the package uses relative imports only). Writes
``benchmarks/results/speed_ab.md`` (appends one section a run).
"""

from __future__ import annotations

import argparse
import importlib
import io
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import o3d_building as ob  # noqa: E402

DATA = ROOT.parent / "shared" / "data"
RESULTS = ROOT / "benchmarks" / "results"
SETS = {"building3d": ("building3d/xyz", "*.xyz"), "city3d": ("city3d", "*.ply")}


def _git(*args) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, check=True, capture_output=True, text=True).stdout.strip()


def load_base(commit: str, folder: Path):
    """Import ``o3d_building`` as it is at ``commit``, under the name ``o3d_building_base``."""
    archive = subprocess.run(["git", "archive", commit, "o3d_building"], cwd=ROOT, check=True, capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(folder, filter="data")
    (folder / "o3d_building").rename(folder / "o3d_building_base")
    sys.path.insert(0, str(folder))
    return importlib.import_module("o3d_building_base")


def compare(base, files, reps: int) -> dict:
    """Per building: the median of ``reps`` timed runs of each version, alternating the order."""
    times = {"base": [], "tree": []}
    for k, path in enumerate(files):
        points = np.asarray(ob.read_point_cloud(path).points)
        runs = {"base": [], "tree": []}
        for rep in range(reps):
            order = (("base", base), ("tree", ob)) if (k + rep) % 2 == 0 else (("tree", ob), ("base", base))
            for name, lib in order:
                start = time.perf_counter()
                lib.reconstruct(points, return_result=True)
                runs[name].append(time.perf_counter() - start)
        for name in times:
            times[name].append(statistics.median(runs[name]))
    ratios = np.array(times["tree"]) / np.array(times["base"])
    return {"n": len(files), "base_median_s": statistics.median(times["base"]), "tree_median_s": statistics.median(times["tree"]),
            "ratio_median": float(np.median(ratios)), "ratio_q25": float(np.quantile(ratios, 0.25)),
            "ratio_q75": float(np.quantile(ratios, 0.75))}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--base", required=True, help="git commit to compare the working tree against")
    parser.add_argument("--reps", type=int, default=2, help="timed runs of each version per building")
    parser.add_argument("--set", choices=sorted(SETS), nargs="+", default=sorted(SETS))
    args = parser.parse_args(argv)
    file_sets = {}
    for name in args.set:
        folder, pattern = SETS[name]
        files = sorted((DATA / folder).glob(pattern))
        if not files:
            raise SystemExit(f"{DATA / folder} is absent (the shared data sit beside the project)")
        file_sets[name] = files
    base_commit = _git("rev-parse", "--short", args.base)
    tree = _git("rev-parse", "--short", "HEAD") + ("+uncommitted" if _git("status", "--porcelain", "o3d_building") else "")
    with tempfile.TemporaryDirectory() as tmp:
        base = load_base(args.base, Path(tmp))
        warm = np.asarray(ob.read_point_cloud(next(iter(file_sets.values()))[0]).points)
        for lib in (base, ob):  # Open3D's first call pays for its own initialisation
            lib.reconstruct(warm, return_result=True)
        rows = {name: compare(base, files, args.reps) for name, files in file_sets.items()}
    lines = [f"\n## {time.strftime('%Y-%m-%d %H:%M')}: working tree {tree} against {base_commit}\n",
             f"`python benchmarks/speed_ab.py --base {args.base} --reps {args.reps}`; per building the median of "
             f"{args.reps} runs of each version, alternated; ratio = working tree / base.\n",
             "| set | buildings | base median s | working tree median s | ratio median | ratio quartiles |",
             "|---|---|---|---|---|---|"]
    for name, r in rows.items():
        lines.append(f"| {name} | {r['n']} | {r['base_median_s']:.3f} | {r['tree_median_s']:.3f} | {r['ratio_median']:.3f} "
                     f"| {r['ratio_q25']:.3f} to {r['ratio_q75']:.3f} |")
    text = "\n".join(lines) + "\n"
    RESULTS.mkdir(parents=True, exist_ok=True)
    out = RESULTS / "speed_ab.md"
    if not out.exists():
        out.write_text("# Side-by-side reconstruction speed (benchmarks/speed_ab.py)\n")
    with open(out, "a") as handle:
        handle.write(text)
    print(text)


if __name__ == "__main__":
    main()
