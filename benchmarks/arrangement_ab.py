"""Candidate generation and energy side by side: a git commit's `generate_candidates` and
`compute_energy` against the working tree's.

Every arrangement that the widen-and-retry search of the real buildings asks for (Building3D and
City3D, 93 buildings, ``reconstruct`` with the defaults; City3D's large block with ``--large``), and
every energy of one, is recorded from the working tree's runs, then computed by both versions,
alternating which goes first. Reports each version's total seconds and how many results are the
same to the bit (an arrangement's vertices, faces' rings, corners and areas, segments and the faces
on them; an energy's four per-face terms and its point count). The energies are computed without
the search's per-plane cache, so both pay for every plane's samples.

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


def recorded_calls(files: list) -> dict:
    """The arguments of every `generate_candidates` and `compute_energy` call that reconstructing
    ``files`` makes (the energy's cache left out)."""
    calls = {"generate_candidates": [], "compute_energy": []}
    originals = {name: getattr(search, name) for name in calls}

    def recorder(name):
        def record(*args, **kwargs):
            calls[name].append((args, {k: v for k, v in kwargs.items() if k != "cache"}))
            return originals[name](*args, **kwargs)
        return record

    for name in calls:
        setattr(search, name, recorder(name))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for path in files:
                try:
                    ob.reconstruct(ob.read_point_cloud(path), return_result=True)
                except Exception:  # a failed building still asked for its arrangements
                    pass
    finally:
        for name, function in originals.items():
            setattr(search, name, function)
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


def same_energy(a, b) -> bool:
    """Whether two `FaceEnergy`s are equal to the bit."""
    return a.n_points == b.n_points and all(np.array_equal(getattr(a, k), getattr(b, k))
                                            for k in ("support", "covered", "area", "geometry"))


def compare(call, equal, calls: list) -> dict:
    """``call(version, args, kwargs)`` for both versions on every recorded call: seconds each,
    and how many results ``equal`` says are the same (a failure is a result: both must fail
    with the same error type)."""
    seconds = {"base": 0.0, "tree": 0.0}
    ratios = []
    agree = 0
    for k, (args, kwargs) in enumerate(calls):
        got, took = {}, {}
        for name in (("base", "tree") if k % 2 == 0 else ("tree", "base")):
            start = time.perf_counter()
            try:
                got[name] = call(name, args, kwargs)
            except Exception as error:
                got[name] = type(error).__name__
            took[name] = time.perf_counter() - start
            seconds[name] += took[name]
        ratios.append(took["tree"] / max(took["base"], 1e-12))
        if isinstance(got["base"], str) or isinstance(got["tree"], str):
            agree += got["base"] == got["tree"]
        else:
            agree += equal(got["base"], got["tree"])
    return {"n": len(calls), "equal": agree, "median_ratio": float(np.median(ratios)) if ratios else float("nan"), **seconds}


def calls_of(base: dict):
    """The two recorded functions of both versions, ``base`` the base's modules by name."""
    tree = {name: importlib.import_module(f"o3d_building.reconstruction.{name}") for name in ("candidates", "energy")}
    versions = {"base": base, "tree": tree}

    def candidates(version, args, kwargs):
        module = versions[version]["candidates"]
        config = kwargs.get("config", args[4] if len(args) > 4 else None)
        extra = [module.CandidateConfig(**vars(config))] if config is not None else []
        return module.generate_candidates(*args[:4], *extra)

    def energy(version, args, kwargs):
        return versions[version]["energy"].compute_energy(*args, **kwargs)

    return {"generate_candidates": (candidates, same), "compute_energy": (energy, same_energy)}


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
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        load_base(args.base, Path(tmp))
        base = {name: importlib.import_module(f"o3d_building_base.reconstruction.{name}") for name in ("candidates", "energy")}
        functions = calls_of(base)
        for name, files in sets.items():
            recorded = recorded_calls(files)
            for function, (call, equal) in functions.items():
                rows[(name, function)] = compare(call, equal, recorded[function])
    lines = ["# Candidate generation side by side (benchmarks/arrangement_ab.py)\n",
             f"{time.strftime('%Y-%m-%d %H:%M')}: working tree {tree} against {_git('rev-parse', '--short', args.base)}, "
             f"`python benchmarks/arrangement_ab.py --base {args.base}{' --large' if args.large else ''}`: every arrangement the "
             "search asks for and every energy of one, computed by both versions, alternated.\n",
             "| set | function | calls | base s | working tree s | ratio of the totals | median ratio a call | the same to the bit |",
             "|---|---|---|---|---|---|---|---|"]
    for (name, function), r in rows.items():
        lines.append(f"| {name} | `{function}` | {r['n']} | {r['base']:.2f} | {r['tree']:.2f} | "
                     f"{r['tree'] / max(r['base'], 1e-12):.3f} | {r['median_ratio']:.3f} | {r['equal']} of {r['n']} |")
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "arrangement_ab.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
