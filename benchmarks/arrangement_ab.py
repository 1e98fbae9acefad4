"""Candidate generation side by side: a git commit's `generate_candidates` against the working tree's.

Every arrangement that the widen-and-retry search of the real buildings asks for (Building3D and
City3D, 93 buildings, ``reconstruct`` with the defaults; City3D's large block with ``--large``) is
recorded from the working tree's runs, then built by both versions, alternating which goes first.
Reports each version's total seconds and how many arrangements are the same to the bit (vertices,
faces' rings, corners and areas, segments and the faces on them).

    python benchmarks/arrangement_ab.py --base a927fb8
    python benchmarks/arrangement_ab.py --base a927fb8 --large

Writes ``benchmarks/results/arrangement_ab.md``, rewritten by each run.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import o3d_building as ob  # noqa: E402
from o3d_building.reconstruction import search  # noqa: E402
from speed_ab import DATA, RESULTS, _git, load_base  # noqa: E402


def recorded_arrangements(files: list) -> list:
    """The arguments of every `generate_candidates` call that reconstructing ``files`` makes."""
    calls = []
    generate = search.generate_candidates

    def record(*args, **kwargs):
        calls.append((args, kwargs))
        return generate(*args, **kwargs)

    search.generate_candidates = record
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for path in files:
                try:
                    ob.reconstruct(ob.read_point_cloud(path), return_result=True)
                except Exception:  # a failed building still asked for its arrangements
                    pass
    finally:
        search.generate_candidates = generate
    return calls


def same(a, b) -> bool:
    """Whether two `CandidateSet`s are equal to the bit."""
    if len(a.faces) != len(b.faces) or not np.array_equal(a.vertices, b.vertices) or a.n_pruned != b.n_pruned:
        return False
    if any(fa.plane != fb.plane or fa.area != fb.area or not np.array_equal(fa.ring, fb.ring)
           or not np.array_equal(fa.corners, fb.corners) for fa, fb in zip(a.faces, b.faces)):
        return False
    return all(np.array_equal(getattr(a, k), getattr(b, k))
               for k in ("segments", "segment_face_start", "segment_face_ids", "segment_length"))


def compare(base_candidates, calls: list) -> dict:
    """Both versions on every recorded call: seconds each, and how many results are equal
    (a failure is a result: both must fail with the same error type)."""
    seconds = {"base": 0.0, "tree": 0.0}
    equal = 0
    versions = {"base": base_candidates, "tree": importlib.import_module("o3d_building.reconstruction.candidates")}
    for k, (args, kwargs) in enumerate(calls):
        config = kwargs.get("config", args[4] if len(args) > 4 else None)
        got = {}
        for name in (("base", "tree") if k % 2 == 0 else ("tree", "base")):
            module = versions[name]
            call_args = list(args[:4]) + ([module.CandidateConfig(**vars(config))] if config is not None else [])
            start = time.perf_counter()
            try:
                got[name] = module.generate_candidates(*call_args)
            except Exception as error:
                got[name] = type(error).__name__
            seconds[name] += time.perf_counter() - start
        if isinstance(got["base"], str) or isinstance(got["tree"], str):
            equal += got["base"] == got["tree"]
        else:
            equal += same(got["base"], got["tree"])
    return {"n": len(calls), "equal": equal, **seconds}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--base", required=True, help="git commit to compare the working tree against")
    parser.add_argument("--large", action="store_true", help="City3D's large block too (its own row)")
    args = parser.parse_args(argv)
    sets = {"real buildings (Building3D, City3D)": sorted((DATA / "building3d" / "xyz").glob("*.xyz"))
            + sorted((DATA / "city3d").glob("*.ply"))}
    if args.large:
        sets["City3D large block"] = sorted((DATA / "city3d_large").glob("*.ply"))
    if not all(sets.values()):
        raise SystemExit(f"{DATA} lacks the real sets (the shared data sit beside the project)")
    tree = _git("rev-parse", "--short", "HEAD") + ("+uncommitted" if _git("status", "--porcelain", "o3d_building") else "")
    with tempfile.TemporaryDirectory() as tmp:
        load_base(args.base, Path(tmp))
        base_candidates = importlib.import_module("o3d_building_base.reconstruction.candidates")
        rows = {name: compare(base_candidates, recorded_arrangements(files)) for name, files in sets.items()}
    lines = ["# Candidate generation side by side (benchmarks/arrangement_ab.py)\n",
             f"{time.strftime('%Y-%m-%d %H:%M')}: working tree {tree} against {_git('rev-parse', '--short', args.base)}, "
             f"`python benchmarks/arrangement_ab.py --base {args.base}{' --large' if args.large else ''}`: every arrangement the "
             "search asks for, built by both versions, alternated.\n",
             "| set | arrangements | base s | working tree s | ratio | the same to the bit |", "|---|---|---|---|---|---|"]
    for name, r in rows.items():
        lines.append(f"| {name} | {r['n']} | {r['base']:.2f} | {r['tree']:.2f} | {r['tree'] / max(r['base'], 1e-12):.3f} "
                     f"| {r['equal']} of {r['n']} |")
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "arrangement_ab.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
