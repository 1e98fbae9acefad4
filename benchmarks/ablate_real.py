"""Parameter probes on the real airborne sets: median roof RMS and time under config overrides.

    python benchmarks/ablate_real.py                                   # defaults
    python benchmarks/ablate_real.py --override '{"planes": {"distance": 0.12}}'
    python benchmarks/ablate_real.py --set building3d --override '{"walls": {"step_min": 0.6}}'

An override is JSON: a stage name of `ReconstructionConfig` (optimize, planes, walls,
candidates, energy, select) mapped to that stage's fields. Each run appends one row to
``benchmarks/results/ablate_real.csv`` (commit, set, override, watertight, median / max time,
median roof RMS over all points above the model's ground + 1.5 m, and over the planar ones).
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

import o3d_building as ob  # noqa: E402
from o3d_building.evaluate import planar_roof_points, points_to_mesh  # noqa: E402

DATA = ROOT.parent / "shared" / "data"
SETS = {"city3d": ("city3d", "*.ply"), "building3d": ("building3d/xyz", "*.xyz")}


def configured(override: dict) -> ob.ReconstructionConfig:
    config = ob.ReconstructionConfig()
    for stage, fields in override.items():
        config = replace(config, **{stage: replace(getattr(config, stage), **fields)})
    return config


def run(set_name: str, config) -> dict:
    folder, pattern = SETS[set_name]
    files = sorted((DATA / folder).glob(pattern))
    if not files:
        raise SystemExit(f"{DATA / folder} is absent")
    times, rms, rms_planar, tight = [], [], [], 0
    for path in files:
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
        above = points[:, 2] > vertices[:, 2].min() + 1.5
        gap = points_to_mesh(points[above], vertices, triangles)
        rms.append(float(np.sqrt(np.mean(gap**2))))
        planar = planar_roof_points(points)[above]
        if planar.any():
            rms_planar.append(float(np.sqrt(np.mean(gap[planar] ** 2))))
    return {"buildings": len(files), "watertight": tight, "median_s": round(statistics.median(times), 3),
            "max_s": round(max(times), 2), "median_rms": round(statistics.median(rms), 4),
            "median_rms_planar": round(statistics.median(rms_planar), 4)}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--set", choices=sorted(SETS), nargs="+", default=sorted(SETS))
    parser.add_argument("--override", default="{}", help="JSON: {stage: {field: value}}")
    args = parser.parse_args(argv)
    override = json.loads(args.override)
    config = configured(override)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    out = ROOT / "benchmarks" / "results" / "ablate_real.csv"
    out.parent.mkdir(parents=True, exist_ok=True)
    new = not out.exists()
    with open(out, "a", newline="") as handle:
        writer = None
        for set_name in args.set:
            row = {"commit": commit, "set": set_name, "override": json.dumps(override, sort_keys=True), **run(set_name, config)}
            print(row)
            if writer is None:
                writer = csv.DictWriter(handle, fieldnames=list(row))
                if new:
                    writer.writeheader()
            writer.writerow(row)


if __name__ == "__main__":
    main()
