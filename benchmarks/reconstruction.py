"""Reconstruction benchmark: synthetic (complete and airborne scans) and real airborne sets.

Writes benchmarks/results/reconstruction.csv (one row a building and energy) and
benchmarks/results/reconstruction.md (summary). Rows are computed with the paper's energy
(with the building-geometry term) and with PolyFit's (geometry weight 0), side by side.

    python benchmarks/reconstruction.py            # everything (~5 minutes on 2 cores)
    python benchmarks/reconstruction.py --quick    # 2 seeds a kind, a few real files

Times are wall-clock seconds per stage after one warm-up run (Open3D's first call pays for
its own initialisation). Distances: symmetric Hausdorff / RMS between model and truth surfaces
(area samples, exact point-to-triangle distances); for real data, RMS from the input's roof
points (more than 1.5 m above the model's ground) to the model; also over the 95% nearest of
them, and over those with a planar, non-vertical neighbourhood (`evaluate.planar_roof_points`:
no trees, antennas or wall points; chosen from the points alone, not from the model).
"""

from __future__ import annotations

import argparse
import csv
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import o3d_building as ob  # noqa: E402
from o3d_building import synthetic  # noqa: E402
from o3d_building.reconstruction.energy import EnergyConfig  # noqa: E402
from o3d_building.geometry.evaluate import roof_distances, surface_distance  # noqa: E402

DATA = ROOT.parent / "shared" / "data"
RESULTS = ROOT / "benchmarks" / "results"
ENERGIES = {"paper": EnergyConfig(), "polyfit": EnergyConfig(geometry=0.0)}
STAGES = ("optimize", "planes", "walls", "candidates", "energy", "select", "mesh")


def _row(set_name, name, kind, energy, result, n_input, truth=None, real_points=None, wireframe=None, error=""):
    row = {"set": set_name, "building": name, "kind": kind, "energy": energy, "input_points": n_input, "error": error}
    if result is None:
        row.update({"watertight": False})
        return row
    vertices = np.asarray(result.mesh.vertices)
    triangles = np.asarray(result.mesh.triangles)
    row.update({
        "points": result.n_points,
        "planes": len(result.planes),
        "inferred_walls": result.walls.inferred_walls + result.walls.step_walls,
        "candidates": result.n_candidates,
        "polygons": len(result.polygons),
        "truth_polygons": truth.n_polygons if truth is not None else "",
        **{f"t_{s}": round(result.timings.get(s, 0.0), 4) for s in STAGES},
        "t_total": round(sum(result.timings.values()), 4),
        "solver": result.solver.status,
        "attempts": result.solver.attempts,
        "watertight": result.watertight,
        "flags": ";".join(result.flags),
        "fit_within": round(result.fit.within, 4),
        "fit_rms": round(result.fit.rms, 4),
    })
    if truth is not None and result.watertight:
        lo, hi = truth.vertices.min(axis=0), truth.vertices.max(axis=0)
        diagonal = float(np.linalg.norm(hi - lo))
        distance = surface_distance((vertices, triangles), (truth.vertices, truth.triangles), n_samples=10000)
        row.update({
            "volume_error": round((result.volume - truth.volume) / truth.volume, 5),
            "hausdorff": round(distance.hausdorff, 4),
            "rms": round(distance.rms, 4),
            "hausdorff_over_diagonal": round(distance.hausdorff / diagonal, 5),
        })
    if real_points is not None and result.watertight:
        distances, planar = roof_distances(real_points, vertices, triangles)
        if planar.any():
            row["rms_planar_roof_points"] = round(float(np.sqrt(np.mean(distances[planar] ** 2))), 4)
            row["planar_share"] = round(float(planar.mean()), 4)
        if len(distances):
            gap = np.sort(distances)
            row["rms_roof_points"] = round(float(np.sqrt(np.mean(gap**2))), 4)
            # Stray returns (trees, antennas) a few metres off the roof dominate an RMS; the
            # trimmed figure leaves out the 5% farthest points.
            row["rms_roof_points_trim95"] = round(float(np.sqrt(np.mean(gap[: max(1, int(0.95 * len(gap)))] ** 2))), 4)
            row["median_roof_distance"] = round(float(np.median(gap)), 4)
    if wireframe is not None and result.watertight:
        from scipy.spatial import cKDTree

        gap, _ = cKDTree(vertices).query(wireframe)
        row["corner_share_0.5m"] = round(float(np.mean(gap <= 0.5)), 4)
    return row


COMPLETE = {"complete": "auto"}  # set by --complete (main)


def _run(cloud, energy):
    # PolyFit's energy throughout: its weights on roof-only scans too, and no geometry term.
    config = ob.ReconstructionConfig(energy=ENERGIES[energy], **COMPLETE)
    if energy == "polyfit":
        config = replace(config, roof_only_weights=None)
    try:
        return ob.reconstruct(cloud, config, return_result=True), ""
    except ob.BuildingError as exc:
        return None, f"{type(exc).__name__}: {exc}"


def synthetic_rows(seeds, scan):
    rows = []
    for kind in synthetic.KINDS:
        for seed in seeds:
            truth = synthetic.make_building(kind, seed=seed)
            if scan == "complete":
                cloud = synthetic.sample_surface(truth, 20000, seed=seed, noise=0.02)
            else:
                cloud = synthetic.scan_airborne(truth, 8000, seed=seed, noise=0.03, wall_density=0.02)
            for energy in ENERGIES:
                result, error = _run(cloud.points, energy)
                rows.append(_row(f"synthetic_{scan}", f"{kind}-{seed}", kind, energy, result, len(cloud), truth=truth, error=error))
    return rows


def real_rows(limit):
    rows = []
    sets = [
        ("city3d", sorted((DATA / "city3d").glob("*.ply"))),
        ("building3d", sorted((DATA / "building3d" / "xyz").glob("*.xyz"))),
    ]
    for set_name, files in sets:
        if not files:
            rows.append({"set": set_name, "building": "-", "error": f"{DATA / set_name} absent"})
            continue
        for path in files[:limit]:
            cloud = ob.read_point_cloud(path)
            points = np.asarray(cloud.points)
            wireframe = None
            if set_name == "building3d":
                frame_file = DATA / "building3d" / "wireframe" / f"{path.stem}.obj"
                if frame_file.exists():
                    wireframe = np.asarray(ob.read_mesh(frame_file).vertices)
            for energy in ENERGIES:
                result, error = _run(points, energy)
                rows.append(_row(set_name, path.stem, "real", energy, result, len(points), real_points=points, wireframe=wireframe, error=error))
    return rows


def _median(values):
    values = [v for v in values if v != "" and v is not None]
    return statistics.median(values) if values else float("nan")


def flag_table(rows) -> str:
    """How many models each quality flag (`policy.QualityGate`) catches, by set, and how many
    unflagged closed models still have a roof RMS over 1 m (returned as success)."""
    names = ("misses_points", "rms_over_1m", "roof_guessed", "shape_from_completion",
             "rests_on_predictions", "outline_oblique", "outline_unfilled", "completion_extends", "plan_unobserved")
    lines = ["Quality flags (`ReconstructionResult.flags`, thresholds in `policy.QualityGate`): models flagged doubtful, "
             "and closed unflagged models whose roof RMS is over 1 m.", "",
             "| set | energy | closed | flagged | " + " | ".join(names) + " | unflagged with roof RMS > 1 m |",
             "|---|---|---|---|" + "---|" * len(names) + "---|"]
    for set_name, energy in sorted({(r["set"], r.get("energy", "")) for r in rows}):
        group = [r for r in rows if r["set"] == set_name and r.get("energy", "") == energy and r.get("watertight") is True]
        flagged = [r for r in group if r.get("flags")]
        bad = sum(1 for r in group if not r.get("flags") and r.get("rms_roof_points", 0) > 1.0)
        lines.append(f"| {set_name} | {energy} | {len(group)} | {len(flagged)} | "
                     + " | ".join(str(sum(1 for r in group if n in r.get("flags", "").split(";"))) for n in names)
                     + f" | {bad} |")
    return "\n".join(lines) + "\n"


def summary(rows) -> str:
    lines = [
        "| set | energy | buildings | watertight | polygons = truth | median t (s) | max t (s) | mean Hausdorff / diag | median abs volume error | median roof RMS (m) | median roof RMS, 95% nearest (m) | median roof RMS, planar points (m) | corners within 0.5 m |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    keys = sorted({(r["set"], r.get("energy", "")) for r in rows})
    for set_name, energy in keys:
        group = [r for r in rows if r["set"] == set_name and r.get("energy", "") == energy]
        n = len(group)
        tight = sum(1 for r in group if r.get("watertight") is True)
        with_truth = [r for r in group if r.get("truth_polygons") not in ("", None)]
        match = sum(1 for r in with_truth if r.get("polygons") == r["truth_polygons"])
        times = [r["t_total"] for r in group if "t_total" in r]
        haus = [r["hausdorff_over_diagonal"] for r in group if "hausdorff_over_diagonal" in r]
        vol = [abs(r["volume_error"]) for r in group if "volume_error" in r]
        rms = [r["rms_roof_points"] for r in group if "rms_roof_points" in r]
        trimmed = [r["rms_roof_points_trim95"] for r in group if "rms_roof_points_trim95" in r]
        planar = [r["rms_planar_roof_points"] for r in group if "rms_planar_roof_points" in r]
        corners = [r["corner_share_0.5m"] for r in group if "corner_share_0.5m" in r]
        lines.append(
            f"| {set_name} | {energy} | {n} | {tight}/{n} ({100 * tight / max(n, 1):.0f}%) | "
            + (f"{match}/{len(with_truth)} ({100 * match / max(len(with_truth), 1):.0f}%)" if with_truth else "-")
            + f" | {_median(times):.3f} | {max(times) if times else float('nan'):.3f} | "
            + (f"{100 * np.mean(haus):.2f}%" if haus else "-") + " | "
            + (f"{100 * _median(vol):.2f}%" if vol else "-") + " | "
            + (f"{_median(rms):.3f}" if rms else "-") + " | "
            + (f"{_median(trimmed):.3f}" if trimmed else "-") + " | "
            + (f"{_median(planar):.3f}" if planar else "-") + " | "
            + (f"{100 * np.mean(corners):.0f}%" if corners else "-") + " |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--seeds", type=int, default=10, help="seeds a kind (10 kinds)")
    parser.add_argument("--complete", choices=["off", "auto", "on"], default="auto",
                        help="ReconstructionConfig.complete (default auto, the library's; others write reconstruction_complete_<mode>.*)")
    parser.add_argument("--completion-model", default=None,
                        help="generator .onnx (default: the bundled one; another writes reconstruction_model_<its stem>.*)")
    parser.add_argument("--complete-extending", action="store_true",
                        help="CompletionPolicy(complete_extending=True) (writes reconstruction_complete_extending.*)")
    args = parser.parse_args(argv)
    COMPLETE.update(complete={"auto": "auto", "on": True, "off": False}[args.complete], completion_model=args.completion_model)
    if args.complete_extending:
        COMPLETE.update(completion_policy=ob.CompletionPolicy(complete_extending=True))
    seeds = range(2) if args.quick else range(args.seeds)
    limit = 3 if args.quick else 10**6
    warm = synthetic.sample_surface(synthetic.make_building("gable", seed=99), 5000, seed=0)
    ob.reconstruct(warm.points)
    start = time.perf_counter()
    rows = synthetic_rows(seeds, "complete") + synthetic_rows(seeds, "airborne") + real_rows(limit)
    RESULTS.mkdir(parents=True, exist_ok=True)
    fields = []
    for row in rows:
        fields += [k for k in row if k not in fields]
    suffix = (("_quick" if args.quick else "") + (f"_complete_{args.complete}" if args.complete != "auto" else "")
              + ("_complete_extending" if args.complete_extending else "")
              + (f"_model_{Path(args.completion_model).stem}" if args.completion_model else ""))
    with open(RESULTS / f"reconstruction{suffix}.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    table = summary(rows) + "\n" + flag_table(rows)
    header = (
        "# Reconstruction benchmark\n\n"
        f"`python benchmarks/reconstruction.py{' --quick' if args.quick else ''}"
        f"{f' --complete {args.complete}' if args.complete != 'auto' else ''}"
        f"{f' --completion-model {args.completion_model}' if args.completion_model else ''}"
        f"{' --complete-extending' if args.complete_extending else ''}` on this machine "
        f"({time.strftime('%Y-%m-%d')}, {time.perf_counter() - start:.0f} s in all). Synthetic: "
        f"{len(seeds)} seeds x {len(synthetic.KINDS)} kinds; complete = 20000 uniform points, 2 cm noise; "
        "airborne = 8000 points, roofs dense, walls at 2% density, 3 cm noise, no ground. "
        "Energy 'paper' has the building-geometry term, 'polyfit' has it off.\n\n"
    )
    (RESULTS / f"reconstruction{suffix}.md").write_text(header + table)
    print(header + table)


if __name__ == "__main__":
    main()
