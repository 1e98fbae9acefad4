"""Completion passes with a footprint given: what `CompletionPolicy.footprint_hole_only` saves.

    python benchmarks/footprint_passes.py

Every City3D and Building3D scan is given the plan of its whole scan's default model (as
`rules.py`'s ``real_whole_footprint`` cases: a cadastre's outline) and reconstructed with
``complete="auto"``, the rule on (the default) and off. Per variant: the scans whose first model
sent them to a completion pass (`completion.policy.reconstruct_auto`'s second pass, kept or
not), the models kept from it, the models that differ from the default's (faces, or volume by
more than 0.1%), and the seconds in all. Writes ``benchmarks/results/footprint_passes.md``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import tables  # noqa: E402
from rules import whole_plan  # noqa: E402

import o3d_building as ob  # noqa: E402
from o3d_building.completion import policy  # noqa: E402

DATA = ROOT.parent / "shared" / "data"
VARIANTS = {"default": True, "footprint_hole_only off": False}


def second_pass(result) -> bool:
    """Whether ``"auto"`` ran its completion pass for ``result``: kept (it then holds the
    network's points) or not (its ``completion`` says so)."""
    return result.predictions_given > 0 or policy.NOT_KEPT in (result.completion or "")


def main() -> None:
    files = sorted((DATA / "city3d").glob("*.ply")) + sorted((DATA / "building3d" / "xyz").glob("*.xyz"))
    if not files:
        raise SystemExit(f"no scans under {DATA}")
    start = time.perf_counter()
    seconds = dict.fromkeys(VARIANTS, 0.0)
    passes, kept, models = dict.fromkeys(VARIANTS, 0), dict.fromkeys(VARIANTS, 0), dict.fromkeys(VARIANTS, 0)
    changed = dict.fromkeys(VARIANTS, 0)
    scans = 0
    for path in files:
        points = np.asarray(ob.read_point_cloud(str(path)).points)
        plan = whole_plan(points)
        if plan is None:
            continue
        scans += 1
        outcome = {}
        for name, on in VARIANTS.items():
            config = ob.ReconstructionConfig(completion_policy=ob.CompletionPolicy(footprint_hole_only=on))
            began = time.perf_counter()
            try:
                result = ob.reconstruct(points, config, return_result=True, footprint=plan)
            except ob.BuildingError:
                outcome[name] = None
                continue
            seconds[name] += time.perf_counter() - began
            models[name] += 1
            passes[name] += second_pass(result)
            kept[name] += result.predictions_given > 0
            outcome[name] = (len(result.polygons), result.volume)
        base = outcome["default"]
        for name, got in outcome.items():
            changed[name] += (base is None) != (got is None) or (got is not None and base is not None and (
                got[0] != base[0] or abs(got[1] - base[1]) > 1e-3 * abs(base[1])))
    lines = [f"# Completion passes with a footprint ({time.strftime('%Y-%m-%d')}, {tables.commit()})", "",
             f"Command: `python benchmarks/footprint_passes.py`, {time.perf_counter() - start:.0f} s. The {scans} City3D and "
             "Building3D scans whose whole scan has a closed default model, each given that model's plan as its "
             "footprint, with `complete=\"auto\"`.", "",
             "| variant | models | completion passes | models kept from one | models changed against the default | seconds |",
             "|---|---|---|---|---|---|"]
    lines += [f"| {name} | {models[name]} | {passes[name]} | {kept[name]} | {changed[name]} | {seconds[name]:.1f} |"
              for name in VARIANTS]
    out = ROOT / "benchmarks" / "results" / "footprint_passes.md"
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
