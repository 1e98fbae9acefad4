"""Side-by-side reconstruction speed: a git commit's runtime against the working tree's.

This machine's speed drifts by 20% and more from one hour to the next, so a time measured today
cannot be held against one measured yesterday. This script runs both versions in one process,
building after building, alternating which goes first, and reports the median of the per-building
time ratios (working tree / base) beside each version's median time.

    python benchmarks/speed_ab.py --base 955106b            # Building3D and City3D, 2 runs each
    python benchmarks/speed_ab.py --base HEAD~3 --reps 3 --set building3d
    python benchmarks/speed_ab.py --base f4869fe --set building3d city3d city3d_large roofless

``roofless`` is synthetic: every kind with its roof cropped away (`roofless_scans`), the roof
inferred from the walls' tops, as a terrestrial scan's is. A cold-start row times
``o3d-building reconstruct`` of the first real set's first building in a fresh process, each
version (``--cold`` runs each).

The base's ``o3d_building`` is extracted with ``git archive`` into a temporary folder and imported
as ``o3d_building_base`` (the package uses relative imports only). Writes
``benchmarks/results/speed_ab.md``, rewritten by each run: its command, both commits, the table.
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
SETS = {"building3d": ("building3d/xyz", "*.xyz"), "city3d": ("city3d", "*.ply"),
        # City3D's large block (57 k points) without its footprint: one row of one building.
        "city3d_large": ("city3d_large", "*.ply")}
# The sets run by default: the large block is asked for by name (it takes seconds a run).
DEFAULT_SETS = ("building3d", "city3d")


def _git(*args) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, check=True, capture_output=True, text=True).stdout.strip()


def load_base(commit: str, folder: Path):
    """Import ``o3d_building`` as it is at ``commit``, under the name ``o3d_building_base``."""
    # models/ comes too: the runtime looks for the bundled generator beside the package, and a
    # base without it would skip the completion that ``complete="auto"`` runs.
    paths = [p for p in ("o3d_building", "models") if _git("ls-tree", commit, p)]
    archive = subprocess.run(["git", "archive", commit, *paths], cwd=ROOT, check=True, capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(folder, filter="data")
    (folder / "o3d_building").rename(folder / "o3d_building_base")
    sys.path.insert(0, str(folder))
    return importlib.import_module("o3d_building_base")


def _model(result, points: np.ndarray) -> tuple[int, float, bool]:
    """Polygon count, RMS from the input points to the model (metres), closed: one measure for both versions."""
    from o3d_building.geometry.evaluate import points_to_mesh

    mesh = result.mesh
    distances = points_to_mesh(points, np.asarray(mesh.vertices), np.asarray(mesh.triangles))
    return len(result.polygons), float(np.sqrt(np.mean(distances ** 2))), bool(result.watertight)


def roofless_scans() -> list[tuple[str, np.ndarray]]:
    """The ``roofless`` set: (name, (N, 3) points) per scan, every kind whose roof no scan saw
    (`synthetic.crop_roof`; seeds 0-2, 20 000 points, 2 cm noise, no ground)."""
    from o3d_building import synthetic

    scans = []
    for kind in synthetic.KINDS:
        for seed in range(3):
            building = synthetic.make_building(kind, seed=seed)
            scan = synthetic.sample_surface(building, 20000, seed=seed, noise=0.02, include_ground=False)
            scans.append((f"{kind}-{seed}", synthetic.crop_roof(scan, building)[0].points))
    return scans


# Synthetic sets, made here: name -> the function that makes its (name, points) scans.
SYNTHETIC_SETS = {"roofless": roofless_scans}


def compare(base, scans, reps: int) -> dict:
    """Per building (``scans``: (name, (N, 3) points) pairs): the median of ``reps`` timed runs
    of each version, alternating the order, and whether both gave the same model (polygon
    count, RMS within 1%)."""
    times = {"base": [], "tree": []}
    stages = {"base": [], "tree": []}  # per building, each stage's median seconds over the runs
    models = []
    for k, (label, points) in enumerate(scans):
        runs = {"base": [], "tree": []}
        stage_runs = {"base": [], "tree": []}
        results = {}
        for rep in range(reps):
            order = (("base", base), ("tree", ob)) if (k + rep) % 2 == 0 else (("tree", ob), ("base", base))
            for name, lib in order:
                start = time.perf_counter()
                try:
                    results[name] = lib.reconstruct(points, return_result=True)
                except Exception as error:  # a failure is a model too: it is compared, not timed away
                    results[name] = error
                runs[name].append(time.perf_counter() - start)
                stage_runs[name].append(dict(getattr(results[name], "timings", None) or {}))
        for name in times:
            times[name].append(statistics.median(runs[name]))
            named = {stage for run in stage_runs[name] for stage in run}
            stages[name].append({stage: statistics.median(run.get(stage, 0.0) for run in stage_runs[name]) for stage in named})
        row = {"building": label}
        for name in ("base", "tree"):
            got = results[name]
            faces, rms, closed = (0, float("nan"), False) if isinstance(got, Exception) else _model(got, points)
            row.update({f"{name}_faces": faces, f"{name}_rms": rms, f"{name}_closed": closed,
                        f"{name}_attempts": _attempts(got)})
        models.append(row)
    ratios = np.array(times["tree"]) / np.array(times["base"])
    same = [m for m in models if m["base_faces"] == m["tree_faces"] and m["base_closed"] == m["tree_closed"]
            and abs(m["tree_rms"] - m["base_rms"]) <= 0.01 * m["base_rms"] + 1e-9]
    # Fewer faces at the same RMS (within 1%) is a simpler model of the same points: better.
    better = [m for m in models if m not in same and m["tree_closed"]
              and (not m["base_closed"] or m["tree_rms"] < m["base_rms"]
                   or (m["base_closed"] and m["tree_faces"] < m["base_faces"] and m["tree_rms"] <= 1.01 * m["base_rms"] + 1e-9))]
    worse = [m for m in models if m not in same and m not in better]
    attempts = {name: np.array([m[f"{name}_attempts"] for m in models if m[f"{name}_attempts"]]) for name in times}
    return {"attempts": {name: (len(a), int(np.sum(a == 1)), int(np.sum(a == 2)), int(np.sum(a >= 3)), float(a.mean()) if len(a) else 0.0)
                         for name, a in attempts.items()},
            "n": len(scans), "base_median_s": statistics.median(times["base"]), "tree_median_s": statistics.median(times["tree"]),
            "ratio_median": float(np.median(ratios)), "ratio_q25": float(np.quantile(ratios, 0.25)),
            "ratio_q75": float(np.quantile(ratios, 0.75)), "same": len(same), "better": better, "worse": worse,
            "stages": stages}


def stage_table(rows: dict) -> list[str]:
    """Per set and stage (`ReconstructionResult.timings`): the median over buildings of each
    version's seconds in it, and the median of the per-building ratios where both spent time."""
    lines = ["| set | stage | base median ms | working tree median ms | ratio median |", "|---|---|---|---|---|"]
    for name, r in rows.items():
        base, tree = r["stages"]["base"], r["stages"]["tree"]
        for stage in sorted({s for b in base + tree for s in b}):
            b = np.array([x.get(stage, 0.0) for x in base])
            t = np.array([x.get(stage, 0.0) for x in tree])
            both = (b > 0) & (t > 0)
            ratio = f"{np.median(t[both] / b[both]):.3f}" if both.any() else "-"
            lines.append(f"| {name} | {stage} | {1000 * np.median(b):.1f} | {1000 * np.median(t):.1f} | {ratio} |")
    return lines


def _attempts(result) -> int:
    """Arrangements the search tried for the model returned (`SolverReport.attempts`); 0 where
    the version reports none or failed."""
    return int(getattr(getattr(result, "solver", None), "attempts", 0) or 0)


def cold_start(folder: Path, path: Path, reps: int) -> dict:
    """Seconds of ``o3d-building reconstruct PATH -o model.obj`` in a fresh process, each version
    (the base's CLI from ``folder``), alternating; the median of ``reps`` runs each."""
    runs = {"base": [], "tree": []}
    code = {"base": f"import sys; sys.path.insert(0, {str(folder)!r}); from o3d_building_base.cli import main; main(sys.argv[1:])",
            "tree": "import sys; from o3d_building.cli import main; main(sys.argv[1:])"}
    with tempfile.TemporaryDirectory() as out:
        for rep in range(reps):
            for name in (("base", "tree") if rep % 2 == 0 else ("tree", "base")):
                start = time.perf_counter()
                subprocess.run([sys.executable, "-c", code[name], "reconstruct", str(path), "-o", str(Path(out) / f"{name}.obj")],
                               cwd=ROOT, check=True, capture_output=True)
                runs[name].append(time.perf_counter() - start)
    base, tree = statistics.median(runs["base"]), statistics.median(runs["tree"])
    return {"base_s": base, "tree_s": tree, "ratio": tree / base}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--base", required=True, help="git commit to compare the working tree against")
    parser.add_argument("--reps", type=int, default=2, help="timed runs of each version per building")
    parser.add_argument("--set", choices=sorted([*SETS, *SYNTHETIC_SETS]), nargs="+", default=list(DEFAULT_SETS))
    parser.add_argument("--cold", type=int, default=3, help="fresh-process runs of each version for the cold-start row (0: none)")
    args = parser.parse_args(argv)
    file_sets, scan_sets = {}, {}
    for name in args.set:
        if name in SYNTHETIC_SETS:
            scan_sets[name] = SYNTHETIC_SETS[name]()
            continue
        folder, pattern = SETS[name]
        files = sorted((DATA / folder).glob(pattern))
        if not files:
            raise SystemExit(f"{DATA / folder} is absent (the shared data sit beside the project)")
        file_sets[name] = files
        scan_sets[name] = [(path.name, np.asarray(ob.read_point_cloud(path).points)) for path in files]
    base_commit = _git("rev-parse", "--short", args.base)
    tree = _git("rev-parse", "--short", "HEAD") + ("+uncommitted" if _git("status", "--porcelain", "o3d_building") else "")
    with tempfile.TemporaryDirectory() as tmp:
        base = load_base(args.base, Path(tmp))
        warm = next(iter(scan_sets.values()))[0][1]
        for lib in (base, ob):  # Open3D's first call pays for its own initialisation
            lib.reconstruct(warm, return_result=True)
        rows = {name: compare(base, scans, args.reps) for name, scans in scan_sets.items()}
        # The cold start reads a file: the first real set's first building, if any.
        cold_file = next(iter(file_sets.values()))[0] if file_sets else None
        cold = cold_start(Path(tmp), cold_file, args.cold) if args.cold and cold_file else None
    lines = ["# Side-by-side reconstruction speed (benchmarks/speed_ab.py)\n",
             f"{time.strftime('%Y-%m-%d %H:%M')}: working tree {tree} against {base_commit}, "
             f"`python benchmarks/speed_ab.py --base {args.base} --reps {args.reps}"
             f"{' --set ' + ' '.join(args.set) if list(args.set) != list(DEFAULT_SETS) else ''}"
             f"{f' --cold {args.cold}' if args.cold != 3 else ''}`; per building the median of "
             f"{args.reps} runs of each version, alternated; ratio = working tree / base.\n",
             "Same model: equal polygon count and closedness, RMS from the input points within 1%. Better: "
             "closed where the base is not, lower RMS, or fewer faces at an RMS within 1%.\n",
             "| set | buildings | base median s | working tree median s | ratio median | ratio quartiles "
             "| same model | better | worse |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        lines.append(f"| {name} | {r['n']} | {r['base_median_s']:.3f} | {r['tree_median_s']:.3f} | {r['ratio_median']:.3f} "
                     f"| {r['ratio_q25']:.3f} to {r['ratio_q75']:.3f} | {r['same']} | {len(r['better'])} | {len(r['worse'])} |")
    lines += ["", "Arrangements the widen-and-retry search tried for each model returned (`result.solver.attempts`; "
              "a completion's second pass counts its own): buildings with 1 / 2 / 3 or more, and the mean.", "",
              "| set | base | working tree |", "|---|---|---|"]
    for name, r in rows.items():
        cells = [f"{n1} / {n2} / {n3}, mean {mean:.2f}" if n else "-" for n, n1, n2, n3, mean in
                 (r["attempts"]["base"], r["attempts"]["tree"])]
        lines.append(f"| {name} | {cells[0]} | {cells[1]} |")
    lines += ["", "Time per stage (`result.timings`; the stages a version does not time are absent from its column):", "",
              *stage_table(rows)]
    if cold is not None:
        lines += ["", f"Cold start: `o3d-building reconstruct {cold_file.name} -o model.obj` in a fresh process, the median of "
                  f"{args.cold} runs each, alternated: base {cold['base_s']:.2f} s, working tree {cold['tree_s']:.2f} s, "
                  f"ratio **{cold['ratio']:.3f}**."]
    changed = [(name, m) for name, r in rows.items() for m in r["better"] + r["worse"]]
    if changed:
        lines += ["", "Models that changed (faces, RMS m, closed):", "",
                  "| set | building | base | working tree | |", "|---|---|---|---|---|"]
        for name, m in changed:
            verdict = "better" if m in rows[name]["better"] else "worse"
            lines.append(f"| {name} | {m['building']} | {m['base_faces']}, {m['base_rms']:.3f}, {m['base_closed']} "
                         f"| {m['tree_faces']}, {m['tree_rms']:.3f}, {m['tree_closed']} | {verdict} |")
    text = "\n".join(lines) + "\n"
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "speed_ab.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
