"""Incomplete scans end to end: what completion does to the LoD-2 model a user gets.

    python benchmarks/incomplete.py                  # every kind x pattern, 3 test seeds
    python benchmarks/incomplete.py --seeds 1 --kinds gable hip --patterns crop25 roof

Scans: every synthetic kind (`synthetic.KINDS`) x {crop 10/25/40% (PF-Net's viewpoint crop),
one wall gone, two walls gone, roof gone, occlusion band}, 15 000 points with 2 cm noise and no
ground, in projected coordinates (offset 5e5, 6.5e6). Building seeds start at 3 000 000: the
completion models train on 0-5999 and validate / test on 1e6 / 2e6 and up, so no scan here was
seen in training. Real roofs: the City3D and Building3D airborne scans of `../shared/data` with
a viewpoint crop of 25%; their truth is the model of the uncropped scan (skipped where absent).

Rows: ``plain`` (no completion), each completion model found in ``models/`` through the
``predicted=`` door, always (``ours`` = ``cpu_mix.onnx``, trained on these patterns;
``ours_no_attention``, ``ours_no_geometric_loss``, ``ours_pfnet_like`` = its ablation rows;
``cpu_2025`` = the earlier ``cpu.onnx``; ``ours_roof`` = ``cpu_roof.onnx``, the network for
airborne scans, ``ours_roof_seed1`` its second training seed, ``ours_roof_no_attention`` and
``ours_roof_no_geometric_loss``, ``ours_roof_pfnet_like`` its ablation rows), ``<row>_auto`` (``complete="auto"`` with that row's model: completed only when
the plain model shows a hole; ``ours_auto`` is the default path, the library's own choice of
model: ``cpu_roof.onnx`` for an airborne scan whose outline looks cut, ``cpu_mix.onnx`` for the others),
``ours_auto_extending`` (the default path with ``CompletionPolicy(complete_extending=True)``: a model
flagged ``completion_extends`` is completed with the airborne model's points), ``ours_auto_holes``
(the same with ``complete_extending="holes"``: only where those points fall into a hole of its plan),
``ours_true`` (``complete=True``, the library's own choice of model: ``cpu_roof.onnx`` for a scan
whose planes hold hardly any wall, ``cpu_mix.onnx`` for the others),
``ours_auto_cpu_general`` and ``ours_true_cpu_general`` (the same two with
``ablations/cpu_general.onnx``, 512 input points and real roofs in two samples of five, as
`CompletionPolicy.airborne_model`: tried as the default, not made it; run with the extent check
left on ``cpu_roof`` through a field since removed, so run again only their flags would differ),
``<row>_x3``, ``<row>_x3_draw3``, ``<row>_x3_draw6`` (a door row with three samplings of the
network's input together, `complete.predict_missing`'s ``draws``: seeds 0-2, 3-5 and 6-8) and
``ours_auto_x3`` (the default path with ``ReconstructionConfig(completion_draws=3)``),
``ours_no_snap``, ``ours_no_wall_drop``, ``ours_unrefined`` (ours through the door with its run-time
refinement off in part: no snapping onto observed planes; no drop of a wall's scatter under a roof
the scan saw whole; none of those, nor the drops of predictions on seen surfaces and on a roof
the walls show),
``oracle256`` (the true missing points at the generator's output size, through ``predicted=``)
and ``oracle_dense`` (all of them).

Scans from elsewhere (houses of another generator, real crops by half and by viewpoint, with
and without a footprint) are `benchmarks/generalisation.py`'s, through this module's `_run`.

Columns: closed (watertight and usable: a model that explains under
`policy.QualityGate.min_explained` of its points is refused by ``reconstruct`` and counts as none,
with the error ``explains_little``), within 3% / 5% of the true volume, polygons equal to the truth's,
mean |volume error|, median symmetric Hausdorff distance over the truth's diagonal, median
seconds; and what the user is told: the share of closed models more than 5% off with no quality
flag (silently wrong) and the share flagged. Writes ``benchmarks/results/incomplete.md`` and ``incomplete.csv``.
"""

from __future__ import annotations

import argparse
import csv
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
from o3d_building import synthetic  # noqa: E402
from o3d_building.completion.network import CompletionModel, farthest_point_sample, predict_missing  # noqa: E402
from o3d_building.geometry.evaluate import surface_distance  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
SHARED = ROOT.parent / "shared" / "data"
PATTERNS = {"crop10": ("viewpoint", 0.10), "crop25": ("viewpoint", 0.25), "crop40": ("viewpoint", 0.40),
            "wall": ("wall", 0.0), "two_walls": ("two_walls", 0.0), "roof": ("roof", 0.0), "band": ("band", 0.25)}
MODELS = {"ours": "cpu_mix.onnx", "ours_no_attention": "ablations/cpu_mix_no_attention.onnx",
          "ours_no_geometric_loss": "ablations/cpu_mix_no_geometric_loss.onnx",
          "ours_pfnet_like": "ablations/cpu_mix_pfnet_like.onnx",
          "cpu_2025": "cpu.onnx",
          # Second training seeds (the seed spread of a row).
          "ours_seed1": "ablations/cpu_mix_seed1.onnx", "ours_pfnet_like_seed1": "ablations/cpu_mix_pfnet_like_seed1.onnx",
          "ours_no_attention_seed1": "ablations/cpu_mix_no_attention_seed1.onnx",
          "ours_no_geometric_loss_seed1": "ablations/cpu_mix_no_geometric_loss_seed1.onnx",
          # The same network trained 3.5 times as many epochs (69 of 80 in 60 min:
          # train.py --config cpu_mix --epochs 80 --minutes 60 --run cpu_mix_long), and its
          # ablation rows trained as long (the same 69 epochs of the 80-epoch schedule:
          # train.py --config cpu_mix --variant V --epochs 80 --stop-epoch 69 --run cpu_mix_V_long).
          "ours_long": "ablations/cpu_mix_long.onnx",
          "ours_no_attention_long": "ablations/cpu_mix_no_attention_long.onnx",
          "ours_no_geometric_loss_long": "ablations/cpu_mix_no_geometric_loss_long.onnx",
          "ours_pfnet_like_long": "ablations/cpu_mix_pfnet_like_long.onnx",
          # The network for airborne scans, trained on the real roofs' tuning halves (training/config.py cpu_roof).
          "ours_roof": "cpu_roof.onnx", "ours_roof_seed1": "ablations/cpu_roof_seed1.onnx",
          # Its ablation rows (the same config, one part of the paper's method off).
          "ours_roof_no_attention": "ablations/cpu_roof_no_attention.onnx",
          "ours_roof_no_geometric_loss": "ablations/cpu_roof_no_geometric_loss.onnx",
          "ours_roof_pfnet_like": "ablations/cpu_roof_pfnet_like.onnx"}
# Door rows also run at draws 1 and 2 (their network's input sampled with seeds 1 and 2, rows
# <name>_draw1 and <name>_draw2): one draw cannot tell two networks apart (incomplete.md).
DRAW_ROWS = ("ours", "ours_no_attention", "ours_no_geometric_loss", "ours_pfnet_like",
             "ours_long", "ours_no_attention_long", "ours_no_geometric_loss_long", "ours_pfnet_like_long")
DRAWS = (1, 2)
SEED0 = 3_000_000
OFFSET = (5e5, 6.5e6, 30.0)


def _models() -> dict:
    found = {}
    for row, name in MODELS.items():
        path = ROOT / "models" / name
        if path.exists():
            found[row] = CompletionModel.load(path)
    return found


def _run(cloud, truth_mesh, truth_volume, truth_faces, predicted=None, model=None, auto=None, always=False,
         policy=None, door=None, draw=0, seed=0, draws=1, footprint=None, changes: dict | None = None) -> dict:
    """One scan through one row. ``draw`` seeds the sampling of the network's input
    (`complete.predict_missing`); ``seed`` is the whole pipeline's (`ReconstructionConfig.seed`,
    which seeds the completion's input too); ``footprint`` is handed to `reconstruct`;
    ``changes``: other `ReconstructionConfig` fields."""
    start = time.perf_counter()
    try:
        # Every row but ours_auto without the library's default completion: plain is the scan
        # alone, the door rows take exactly the points they are given.
        config = ob.ReconstructionConfig(complete=False)
        if model is not None:
            predicted = predict_missing(cloud, model, seed=draw, draws=draws)
        if auto is not None:
            # "default": the library's own choice of model, as a user gets it.
            config = ob.ReconstructionConfig(complete="auto", completion_model=None if auto == "default" else str(auto.path))
        if always:
            config = ob.ReconstructionConfig(complete=True)
        if policy is not None:
            config = replace(config, completion_policy=policy)
        if door is not None:
            config = replace(config, predicted=door)
        if seed:
            config = replace(config, seed=seed)
        if draws != 1:
            config = replace(config, completion_draws=draws)
        if changes:
            config = replace(config, **changes)
        result = ob.reconstruct(cloud, config, return_result=True, predicted=predicted, footprint=footprint)
    except ob.BuildingError as error:
        return {"closed": False, "error": type(error).__name__, "seconds": time.perf_counter() - start}
    seconds = time.perf_counter() - start
    # A closed model that explains too few of its points is refused without return_result:
    # the user gets an error, and so does the table.
    row = {"closed": result.usable, "seconds": seconds, "faces": len(result.polygons),
           "predicted_faces": result.predicted_faces, "predictions_kept": result.predictions_kept,
           "error": "explains_little" if result.watertight and not result.usable else "", "completion": result.completion,
           "fit_within": result.fit.within, "flags": ";".join(result.flags) or "none", "solver": result.solver.status}
    if result.watertight:
        row["volume_error"] = result.volume / truth_volume - 1.0
        row["faces_equal"] = len(result.polygons) == truth_faces
        lo, hi = truth_mesh[0].min(axis=0), truth_mesh[0].max(axis=0)
        distance = surface_distance((np.asarray(result.mesh.vertices), np.asarray(result.mesh.triangles)), truth_mesh, 4000)
        row["hausdorff"] = distance.hausdorff / float(np.linalg.norm(hi - lo))
    return row


def synthetic_cases(kinds, patterns, seeds):
    for kind in kinds:
        for i in range(seeds):
            seed = SEED0 + 100 * synthetic.KINDS.index(kind) + i
            building = synthetic.make_building(kind, seed=seed, offset=OFFSET)
            scan = synthetic.sample_surface(building, 15000, seed=seed, noise=0.02, include_ground=False)
            for name in patterns:
                pattern, fraction = PATTERNS[name]
                try:
                    kept, removed = synthetic.crop_pattern(scan, building, pattern, seed=seed, fraction=fraction)
                except ValueError:
                    continue
                yield ("synthetic", name, kind, seed, kept.points, removed.points,
                       (building.vertices, building.triangles), building.volume, building.n_polygons)


def real_cases(seeds_per_set: int, views: int = 1, first_view: int = 0):
    """Real airborne roofs cropped by 25% from a viewpoint; truth: the uncropped scan's model
    (``complete="auto"`` without `CompletionPolicy.complete_cut_outlines`).

    ``views`` 1: the viewpoint ``crop_viewpoint`` draws with seed 0 (the top); more: each of
    PF-Net's first ``views`` viewpoints in turn (`synthetic.PFNET_VIEWPOINTS`) from
    ``first_view`` on, the case's seed the viewpoint's index."""
    sets = []
    city = sorted((SHARED / "city3d").glob("*.ply"))
    b3d = sorted((SHARED / "building3d" / "xyz").glob("*.xyz"))
    for label, files in (("city3d", city), ("building3d", b3d)):
        half = len(files) // 2
        # Both halves reported, the first (the half parameters are tuned on) marked; a count
        # over a half's size takes the whole half.
        sets += [(label + "_first", path) for path in files[:min(seeds_per_set, half)]]
        sets += [(label + "_second", path) for path in files[half:half + seeds_per_set]]
    # The truth is the library's model of the whole scan, but without the rule that completes an
    # airborne scan whose outline looks cut: it fires on whole buildings with walls at odd
    # angles too, and would move the truth with the policy under test.
    truth_config = ob.ReconstructionConfig(completion_policy=ob.CompletionPolicy(complete_cut_outlines=False))
    for label, path in sets:
        points = np.asarray(ob.read_point_cloud(str(path)).points)
        try:
            truth = ob.reconstruct(points, truth_config, return_result=True)
        except ob.BuildingError:
            continue
        if not truth.watertight:
            continue
        scan = synthetic.Scan(points, np.zeros_like(points), np.zeros(len(points), dtype=np.int64))
        truth_mesh = (np.asarray(truth.mesh.vertices), np.asarray(truth.mesh.triangles))
        for view in range(first_view, views):
            if views == 1:
                kept, removed = synthetic.crop_viewpoint(scan, 0.25, seed=0)
            else:
                kept, removed = synthetic.crop_viewpoint(scan, 0.25, viewpoints=synthetic.PFNET_VIEWPOINTS[view:view + 1])
            yield (label, "crop25", path.stem, view, kept.points, removed.points, truth_mesh, truth.volume, len(truth.polygons))


def _case(row: dict) -> tuple:
    """A result row's scan: (set, pattern, kind, seed), the seed as text (as the CSV holds it)."""
    return row["set"], row["pattern"], row["kind"], str(row["seed"])


def _typed(row: dict) -> dict:
    """A CSV row back to the types `summarise` reads."""
    out = dict(row)
    out["closed"] = row["closed"] == "True"
    out["faces_equal"] = row.get("faces_equal") == "True"
    for key in ("volume_error", "hausdorff", "seconds", "fit_within", "predictions_kept"):
        if row.get(key) not in (None, ""):
            out[key] = float(row[key])
        else:
            out.pop(key, None)
    return out


def summarise(rows: list[dict]) -> list[dict]:
    table = {}
    for row in rows:
        table.setdefault((row["set"], row["pattern"], row["row"]), []).append(row)
        if row["set"] == "synthetic":
            table.setdefault(("synthetic", "all", row["row"]), []).append(row)
    out = []
    for (set_, pattern, name), items in sorted(table.items()):
        closed = [r for r in items if r["closed"]]
        errors = np.array([abs(r["volume_error"]) for r in closed]) if closed else np.zeros(0)
        # Rows run before flags were recorded have none; a failed reconstruction has none either
        # (it is not closed, so it counts in neither share).
        recorded = any(r.get("flags") for r in items)
        out.append({
            "set": set_, "pattern": pattern, "row": name, "n": len(items),
            "closed": len(closed) / len(items),
            "within_3pct": float(np.sum(errors <= 0.03)) / len(items),
            "within_5pct": float(np.sum(errors <= 0.05)) / len(items),
            "faces_equal": sum(bool(r.get("faces_equal")) for r in items) / len(items),
            "mean_abs_volume_error": float(errors.mean()) if len(errors) else float("nan"),
            # A model that is not closed counts as a 100% volume error: the user got nothing.
            "mean_abs_volume_error_open_1": float(np.mean([min(abs(r["volume_error"]), 1.0) if r["closed"] and "volume_error" in r
                                                           else 1.0 for r in items])),
            "median_hausdorff_over_diagonal": float(np.median([r["hausdorff"] for r in closed])) if closed else float("nan"),
            "median_seconds": float(np.median([r["seconds"] for r in items])),
            "mean_kept": float(np.mean([r.get("predictions_kept", 0) for r in items])),
            # What a user is not told: a closed model more than 5% off the true volume with no
            # quality flag. NaN where a row was run before flags were recorded.
            "silently_wrong": (float(np.mean([r["closed"] and abs(r["volume_error"]) > 0.05 and r["flags"] == "none" for r in items]))
                               if recorded else float("nan")),
            "flagged": float(np.mean([r["closed"] and r["flags"] != "none" for r in items])) if recorded else float("nan"),
        })
    return out


ROW_ORDER = ("plain", "ours_auto", "ours_auto_extending", "ours_true", "ours_auto_cpu_general", "ours_true_cpu_general", "ours_seed1_auto", "ours_no_attention_auto",
             "ours_no_attention_seed1_auto", "ours_no_geometric_loss_auto", "ours_no_geometric_loss_seed1_auto",
             "ours_pfnet_like_auto", "ours_pfnet_like_seed1_auto", "cpu_2025_auto",
             "ours_auto_pipeline_seed1", "ours_auto_pipeline_seed2", "plain_pipeline_seed1",
             "ours_long_auto", "ours_no_attention_long_auto", "ours_no_geometric_loss_long_auto", "ours_pfnet_like_long_auto",
             # Each door row at draw 0, then at the other draws (DRAWS), in DRAW_ROWS' order.
             *(f"{row}{suffix}" for row in DRAW_ROWS for suffix in ("", *(f"_draw{k}" for k in DRAWS))),
             "ours_seed1", "ours_no_attention_seed1", "ours_no_geometric_loss_seed1", "ours_pfnet_like_seed1",
             "cpu_2025", "ours_no_snap", "ours_no_wall_drop", "ours_unrefined", "oracle256", "oracle_dense")


def _grid(title: str, rows: list, columns: list, text) -> list[str]:
    """A markdown table: a row per method, ``text(row, column)`` in each cell."""
    out = [title, "", "| row | " + " | ".join(columns) + " |", "|---|" + "---|" * len(columns)]
    return out + [f"| {r} | " + " | ".join(text(r, c) for c in columns) + " |" for r in rows]


def _synthetic_grid(summary: list[dict]):
    """(rows, patterns, cells) of the synthetic scans: each method with an "all" cell in
    `ROW_ORDER`, then the rest; "all" and the patterns present."""
    patterns = ["all"] + [p for p in PATTERNS if any(s["pattern"] == p for s in summary)]
    cell = {(s["row"], s["pattern"]): s for s in summary if s["set"] == "synthetic"}
    rows = [r for r in ROW_ORDER if (r, "all") in cell] + sorted({r for r, _ in cell} - set(ROW_ORDER))
    return rows, patterns, cell


def _told(cell: dict, key) -> str:
    """Silently wrong / flagged share of one summary cell; "-" where flags were not recorded."""
    s = cell.get(key)
    return f"{s['silently_wrong']:.0%} / {s['flagged']:.0%}" if s is not None and np.isfinite(s["silently_wrong"]) else "-"


def headline(summary: list[dict]) -> list[str]:
    """Synthetic scans, a row per method and a column per pattern: share within 5% of the true
    volume / mean |volume error| with an open model counted as 1."""
    rows, patterns, cell = _synthetic_grid(summary)
    return _grid("Synthetic scans: within 5% of the true volume / mean |volume error| (a model that is not closed counts as 1).",
                 rows, patterns, lambda r, p: f"{cell[(r, p)]['within_5pct']:.0%} / {cell[(r, p)]['mean_abs_volume_error_open_1']:.3f}"
                 if (r, p) in cell else "-")


def honesty(summary: list[dict]) -> list[str]:
    """The share of closed models more than 5% off the true volume that carry no quality flag /
    the share flagged: synthetic scans a column per pattern, then the real crops a column per set."""
    rows, patterns, cell = _synthetic_grid(summary)
    out = _grid("Synthetic scans: closed, more than 5% off the true volume and not flagged (silently wrong) / flagged "
                "(`result.flags`, any flag); `-` where the row was run before flags were recorded.",
                rows, patterns, lambda r, p: _told(cell, (r, p)))
    real_sets = sorted({s["set"] for s in summary if s["set"] != "synthetic"})
    if real_sets:
        real = {(s["row"], s["set"]): s for s in summary if s["set"] != "synthetic"}
        rows = sorted({r for r, _ in real}, key=lambda r: (ROW_ORDER.index(r) if r in ROW_ORDER else len(ROW_ORDER), r))
        out += [""] + _grid("Real 25% crops, the same measure (truth: the uncropped scan's model):",
                            rows, real_sets, lambda r, t: _told(real, (r, t)))
    return out


# (ours, the variant) pairs of `ablation_intervals`, each with the rows whose per-scan errors
# are pooled: its draws where both were run at them.
ABLATION_PAIRS = (
    *((f"ours{length}", f"ours_{variant}{length}") for length in ("", "_long")
      for variant in ("no_attention", "no_geometric_loss", "pfnet_like")),
    *(("ours_auto", f"ours_{variant}_auto") for variant in ("no_attention", "no_geometric_loss", "pfnet_like")),
    ("ours", "ours_seed1"), ("ours_auto", "ours_seed1_auto"),
)


def ablation_intervals(rows: list[dict], resamples: int = 2000, seed: int = 0) -> list[str]:
    """Ours against each ablation, paired scan by scan over the synthetic scans: the mean of
    (ours' |volume error| - the variant's), each scan's error the mean over the draws both rows
    were run at (a model that is not closed counts as 1), with a 95% bootstrap interval over
    scans (``resamples`` draws of the scans with replacement, ``seed``). Below zero: ours is
    better. Ours against its own second training seed gives the spread two trainings of one
    network show."""
    error = {}
    for r in rows:
        if r["set"] == "synthetic":
            value = min(abs(r["volume_error"]), 1.0) if r["closed"] and r.get("volume_error") is not None else 1.0
            error[(r["row"], _case(r))] = value
    present = {row for row, _ in error}
    rng = np.random.default_rng(seed)
    lines = ["Ours against each ablation, paired over the synthetic scans: mean of (ours' |volume error| - the "
             "variant's), each scan's error averaged over the draws both rows ran at (open = 1), with a 95% bootstrap "
             "interval over scans (2000 resamples, seed 0). Below zero: ours better. `ours_seed1`: the same network "
             "trained from another seed, the spread of two trainings.", "",
             "| ours | variant | draws | scans | mean difference | 95% interval | ours better on / worse on (scans) |",
             "|---|---|---|---|---|---|---|"]
    for ours, variant in ABLATION_PAIRS:
        suffixes = [suffix for suffix in ("", *(f"_draw{k}" for k in DRAWS))
                    if f"{ours}{suffix}" in present and f"{variant}{suffix}" in present]
        if not suffixes:
            continue
        cases = sorted({case for row, case in error if row == f"{ours}{suffixes[0]}"})
        pairs = [(np.mean([error[(f"{ours}{x}", case)] for x in suffixes]), np.mean([error[(f"{variant}{x}", case)] for x in suffixes]))
                 for case in cases if all((f"{ours}{x}", case) in error and (f"{variant}{x}", case) in error for x in suffixes)]
        difference = np.array([a - b for a, b in pairs])
        means = difference[rng.integers(0, len(difference), (resamples, len(difference)))].mean(axis=1)
        low, high = np.percentile(means, [2.5, 97.5])
        lines.append(f"| `{ours}` | `{variant}` | {len(suffixes)} | {len(difference)} | {difference.mean():+.4f} | "
                     f"[{low:+.4f}, {high:+.4f}] | {int(np.sum(difference < -0.01))} / {int(np.sum(difference > 0.01))} |")
    return lines


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--kinds", nargs="+", default=list(synthetic.KINDS))
    parser.add_argument("--patterns", nargs="+", default=list(PATTERNS))
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--real", type=int, default=5, help="real scans from each half of City3D and Building3D (0: none)")
    parser.add_argument("--views", type=int, default=1,
                        help="real crops a building: 1, the top viewpoint (seed 0); up to 5, each of PF-Net's viewpoints")
    parser.add_argument("--out", default="incomplete")
    parser.add_argument("--rows", nargs="*", default=None, help="run only these rows (default: all)")
    parser.add_argument("--append", action="store_true",
                        help="keep the other (case, row) pairs of an existing <out>.csv and rewrite the table")
    parser.add_argument("--table-only", action="store_true",
                        help="run nothing: rewrite <out>.md from the (case, row) pairs of <out>.csv")
    args = parser.parse_args(argv)
    if args.table_only:
        rows = [_typed(r) for r in csv.DictReader(open(RESULTS / f"{args.out}.csv"))]
        _write_table(rows, args, argv)
        return
    models = _models()
    rows = []
    cases = list(synthetic_cases(args.kinds, args.patterns, args.seeds))
    if args.real and SHARED.exists():
        cases += list(real_cases(args.real, args.views))
    for case in cases:
        set_, pattern, kind, seed, kept, removed, truth_mesh, volume, faces = case
        runs = {"plain": {}, **{name: {"model": model} for name, model in models.items()},
                # complete="auto" (the default path) with each model: what a user of each gets.
                **{f"{name}_auto": {"auto": model} for name, model in models.items() if not name.startswith("ours_roof")},
                "ours_auto": {"auto": "default"},
                "ours_auto_extending": {"auto": "default", "policy": ob.CompletionPolicy(complete_extending=True)},
                "ours_auto_holes": {"auto": "default", "policy": ob.CompletionPolicy(complete_extending="holes")},
                "ours_true": {"always": True},
                # The same two with a general network for airborne scans (tried as the default).
                **{f"ours_{row}_cpu_general": {**extra, "policy": ob.CompletionPolicy(airborne_model="ablations/cpu_general.onnx")}
                   for row, extra in (("auto", {"auto": "default"}), ("true", {"always": True}))},
                # The run-time geometric refinement of the door, part by part off (ours' points):
                # no snapping onto observed planes, no drop of the scatter of a wall under a
                # roof the scan saw whole; and none of those nor the drops of points on seen
                # surfaces and on a roof the walls show: the points as they come, densified.
                **({"ours_no_snap": {"model": models["ours"], "door": ob.PredictedConfig(snap_distance=0.0)},
                    "ours_no_wall_drop": {"model": models["ours"], "door": ob.PredictedConfig(roofless_margin=None)},
                    "ours_unrefined": {"model": models["ours"], "door": ob.PredictedConfig(
                        snap_distance=0.0, roofless_margin=None, keep_out=0.0, shown_roof_band=None)}}
                   if "ours" in models else {}),
                # The spread of one trained network: its input sampled with other seeds (draws),
                # and the default path and the plain scan with another pipeline seed.
                **{f"{row}_draw{k}": {"model": models[row], "draw": k} for row in DRAW_ROWS if row in models for k in DRAWS},
                **{f"ours_auto_pipeline_seed{k}": {"auto": "default", "seed": k} for k in (1, 2)},
                "plain_pipeline_seed1": {"seed": 1},
                # Three samplings of the network's input together (`complete.predict_missing`'s
                # draws): seeds 0-2, and 3-5 and 6-8 for their spread; and the default path so.
                **{f"{row}_x3{'' if k == 0 else f'_draw{k}'}": {"model": models[row], "draw": k, "draws": 3}
                   for row in DRAW_ROWS if row in models for k in (0, 3, 6)},
                "ours_auto_x3": {"auto": "default", "draws": 3},
                "oracle256": {"predicted": removed[farthest_point_sample(removed, 256, seed)]},
                "oracle_dense": {"predicted": removed}}
        runs = {k: v for k, v in runs.items() if args.rows is None or k in args.rows}
        for name, extra in runs.items():
            result = _run(kept, truth_mesh, volume, faces, **extra)
            rows.append({"set": set_, "pattern": pattern, "kind": kind, "seed": seed, "row": name, **result})
        print(set_, pattern, kind, seed, " ".join(f"{r['row']}:{r.get('volume_error', float('nan')):+.3f}" for r in rows[-len(runs):]),
              flush=True)
    RESULTS.mkdir(parents=True, exist_ok=True)
    if args.append and (RESULTS / f"{args.out}.csv").exists():
        # A re-run replaces its own (case, row) pairs; every other row of the file stays.
        done = {(*_case(r), r["row"]) for r in rows}
        old = [_typed(r) for r in csv.DictReader(open(RESULTS / f"{args.out}.csv")) if (*_case(r), r["row"]) not in done]
        rows = old + rows
    keys = ["set", "pattern", "kind", "seed", "row", "closed", "volume_error", "faces", "faces_equal", "predicted_faces",
            "hausdorff", "fit_within", "predictions_kept", "seconds", "completion", "flags", "error", "solver"]
    tables.write_csv(RESULTS / f"{args.out}.csv", rows, keys)
    _write_table(rows, args, argv)


def _write_table(rows: list[dict], args, argv) -> None:
    """``<out>.md``: the command, the commit, and the tables of ``rows`` (every (case, row) pair
    of ``<out>.csv``; with ``--append`` or ``--table-only`` the other pairs were run earlier)."""
    commit = tables.commit()
    summary = summarise(rows)
    lines = [f"# Incomplete scans end to end ({time.strftime('%Y-%m-%d')}, {commit})", "",
             f"Command: `python benchmarks/incomplete.py {' '.join(argv if argv is not None else sys.argv[1:])}`; "
             f"{len({_case(r) for r in rows})} scans; rows: {', '.join(sorted({r['row'] for r in rows}))}. "
             "Synthetic scans: test seeds from 3 000 000 (never in training). Real: 25% viewpoint crops of "
             "City3D / Building3D airborne scans, truth = the uncropped scan's model (first half: the half the "
             f"project's parameters were tuned on; second half: held out). Per-scan rows in `{args.out}.csv`"
             + ("; the rows not run by this command were run earlier (`git log` on that file says when)." if args.append or args.table_only
                else "."), "",
             ]
    lines += headline(summary) + [""] + honesty(summary) + [""] + ablation_intervals(rows) + ["", "All rows:", "",
                                  "| set | pattern | row | n | closed | within 3% | within 5% | faces equal | mean abs dV | mean abs dV (open = 1) | Hausdorff / diag | s (median) | predictions kept (mean) |",
                                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    summary = sorted(summary, key=lambda s: (s["set"] != "synthetic", s["pattern"] != "all", s["set"], s["pattern"], s["row"]))
    for s in summary:
        lines.append(f"| {s['set']} | {s['pattern']} | {s['row']} | {s['n']} | {s['closed']:.0%} | {s['within_3pct']:.0%} | "
                     f"{s['within_5pct']:.0%} | {s['faces_equal']:.0%} | {s['mean_abs_volume_error']:.3f} | {s['mean_abs_volume_error_open_1']:.3f} | "
                     f"{s['median_hausdorff_over_diagonal']:.3f} | {s['median_seconds']:.2f} | {s['mean_kept']:.0f} |")
    (RESULTS / f"{args.out}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
