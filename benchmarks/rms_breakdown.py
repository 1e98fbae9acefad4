"""Where the roof RMS of real airborne buildings comes from.

    python benchmarks/rms_breakdown.py [--set city3d|building3d]

For each building: the optimised cloud's planar roof points (`evaluate.planar_roof_points`,
more than 1.5 m above the model's ground) and their squared distances to the model, split by
the point's fate in plane detection: on no plane; on a detected plane that the model leaves out
(fewer than half its inliers within 0.3 m of the model); on a plane the model has. Writes
``benchmarks/results/rms_breakdown_<set>.md``: the share of the summed squared error in each
part over the whole set, and the buildings with the largest RMS.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import o3d_building as ob  # noqa: E402
from ablate_real import DATA, SETS  # noqa: E402  (the scripts sit side by side)
from o3d_building.geometry.evaluate import planar_roof_points, points_to_mesh  # noqa: E402
from o3d_building.reconstruction.optimize import optimize_cloud  # noqa: E402
from o3d_building.reconstruction.planes import detect_planes  # noqa: E402
PARTS = ("on no plane", "plane left out", "plane in the model")


def breakdown(path, config):
    points_world = np.asarray(ob.read_point_cloud(path).points)
    result = ob.reconstruct(points_world, config, return_result=True)
    if not result.watertight:
        return None
    local = result.frame.to_local(points_world)
    points, normals, spacing = optimize_cloud(local, config.optimize, seed=config.seed)
    planes = detect_planes(points, normals, spacing, config.planes, seed=config.seed)
    vertices = result.frame.to_local(np.asarray(result.mesh.vertices))
    gap = points_to_mesh(points, vertices, np.asarray(result.mesh.triangles))
    plane_of = np.full(len(points), -1)
    for k, plane in enumerate(planes):
        plane_of[plane.inliers] = k
    present = np.array([np.mean(gap[p.inliers] < 0.3) >= 0.5 for p in planes] + [False])
    part = np.where(plane_of < 0, 0, np.where(present[plane_of], 2, 1))
    roof = (points[:, 2] > vertices[:, 2].min() + 1.5) & planar_roof_points(points)
    squared = gap[roof] ** 2
    return np.array([squared[part[roof] == k].sum() for k in range(3)]), float(np.sqrt(squared.mean()))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--set", choices=sorted(SETS), default="city3d")
    args = parser.parse_args(argv)
    folder, pattern = SETS[args.set]
    files = sorted((DATA / folder).glob(pattern))
    if not files:
        raise SystemExit(f"{DATA / folder} is absent")
    config = ob.ReconstructionConfig()
    totals, worst = np.zeros(3), []
    for path in files:
        outcome = breakdown(path, config)
        if outcome is None:
            continue
        parts, rms = outcome
        totals += parts
        worst.append((rms, path.stem, parts / max(parts.sum(), 1e-12)))
    worst.sort(reverse=True)
    lines = [f"# Roof RMS breakdown ({args.set})\n", f"`python benchmarks/rms_breakdown.py --set {args.set}`; "
             "planar roof points of the optimised cloud, squared distance to the model.\n",
             "| part | share of the summed squared error |", "|---|---|"]
    lines += [f"| {name} | {100 * totals[k] / totals.sum():.1f}% |" for k, name in enumerate(PARTS)]
    lines += ["\n| building | RMS (m) | " + " | ".join(PARTS) + " |", "|---|---|---|---|---|"]
    lines += [f"| {stem} | {rms:.3f} | " + " | ".join(f"{100 * s:.0f}%" for s in shares) + " |" for rms, stem, shares in worst[:10]]
    text = "\n".join(lines) + "\n"
    out = ROOT / "benchmarks" / "results" / f"rms_breakdown_{args.set}.md"
    out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
