"""Parameter probes on the real airborne sets: median roof RMS and time under config overrides.

    python benchmarks/ablate_real.py                                   # defaults
    python benchmarks/ablate_real.py --override '{"planes": {"distance": 0.12}}'
    python benchmarks/ablate_real.py --set building3d --override '{"walls": {"step_min": 0.6}}'

An override is JSON: a stage name of `ReconstructionConfig` (optimize, planes, walls,
candidates, energy, select) mapped to that stage's fields (nested: ``{"walls": {"outline": {...}}}``). Each run appends one row to
``benchmarks/results/ablate_real.csv`` (commit, set, override, watertight, median / max time,
median roof RMS over all points above the model's ground + 1.5 m, and over the planar ones,
also on each half of the files by sorted position: "calibration" (0, 2, 4, ...) to choose
parameters on, "held_out" (1, 3, 5, ...) to check them on).
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import tables  # noqa: E402

import o3d_building as ob  # noqa: E402
from o3d_building.geometry.evaluate import roof_distances  # noqa: E402

DATA = ROOT.parent / "shared" / "data"
SETS = {"city3d": ("city3d", "*.ply"), "building3d": ("building3d/xyz", "*.xyz")}


def _replaced(config, override: dict):
    """``config`` with fields replaced; a dict value replaces fields of a nested config."""
    return replace(config, **{name: _replaced(getattr(config, name), value) if isinstance(value, dict) else value
                              for name, value in override.items()})


def configured(override: dict) -> ob.ReconstructionConfig:
    config = _replaced(ob.ReconstructionConfig(), override)
    return config


def run(set_name: str, config) -> dict:
    folder, pattern = SETS[set_name]
    files = sorted((DATA / folder).glob(pattern))
    if not files:
        raise SystemExit(f"{DATA / folder} is absent")
    times, rms, rms_planar, tight = [], [], [], 0
    rms_planar_by_file = []
    for path in files:
        rms_planar_by_file.append(None)
        points = np.asarray(ob.read_point_cloud(path).points)
        start = time.perf_counter()
        try:
            result = ob.reconstruct(points, config, return_result=True)
        except ob.BuildingError:
            continue
        times.append(time.perf_counter() - start)
        tight += result.watertight
        if not result.watertight:
            continue
        vertices, triangles = np.asarray(result.mesh.vertices), np.asarray(result.mesh.triangles)
        gap, planar = roof_distances(points, vertices, triangles)
        rms.append(float(np.sqrt(np.mean(gap**2))))
        if planar.any():
            rms_planar.append(float(np.sqrt(np.mean(gap[planar] ** 2))))
            rms_planar_by_file[-1] = rms_planar[-1]
    summary = {"buildings": len(files), "watertight": tight, "median_s": round(statistics.median(times), 3),
               "max_s": round(max(times), 2), "median_rms": round(statistics.median(rms), 4),
               "median_rms_planar": round(statistics.median(rms_planar), 4)}
    # Halves by sorted position: parameters are chosen on the first and checked on the second.
    for half, name in ((0, "calibration"), (1, "held_out")):
        picked = [v for k, v in enumerate(rms_planar_by_file) if k % 2 == half and v is not None]
        summary[f"median_rms_planar_{name}"] = round(statistics.median(picked), 4) if picked else ""
    return summary


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--set", choices=sorted(SETS), nargs="+", default=sorted(SETS))
    parser.add_argument("--override", default="{}", help="JSON: {stage: {field: value}}")
    args = parser.parse_args(argv)
    override = json.loads(args.override)
    config = configured(override)
    commit = tables.commit()
    # Rows measured on uncommitted library code say so.
    if subprocess.run(["git", "status", "--porcelain", "--", "o3d_building"], cwd=ROOT, capture_output=True, text=True).stdout.strip():
        commit += "+dirty"
    out = ROOT / "benchmarks" / "results" / "ablate_real.csv"
    out.parent.mkdir(parents=True, exist_ok=True)
    rows = list(csv.DictReader(open(out))) if out.exists() else []
    for set_name in args.set:
        row = {"commit": commit, "set": set_name, "override": json.dumps(override, sort_keys=True), **run(set_name, config)}
        print(row)
        rows.append(row)
    fields = list(dict.fromkeys(k for r in rows for k in r))
    with open(out, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields, restval="")
        writer.writeheader()
        writer.writerows(rows)


if __name__ == "__main__":
    main()
