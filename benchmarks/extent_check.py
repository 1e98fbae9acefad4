"""The extent check (``completion_extends``) on crops and whole buildings, for each airborne model.

    python benchmarks/extent_check.py                       # every bundled / ablation airborne model
    python benchmarks/extent_check.py --models cpu_roof.onnx --limit 5

`policy.CompletionPolicy.check_extent` asks an airborne completion model where a closed airborne
model's building goes on, and flags the model when more than ``max_outside`` of the network's
points lie off the scan and outside the model's footprint (`policy.predictions_outside`). This
script measures that share, for each model given, on the scan's own model (``"auto"`` without
the check) of:

- every real airborne building of City3D and Building3D cropped by 25% from each of PF-Net's
  five viewpoints (`benchmarks/incomplete.py`'s real cases, ``--views 5``): a crop's model more
  than 5% off the whole scan's volume should be flagged, one within 5% should not;
- every whole real building (none should be flagged);
- `benchmarks/reconstruction.py`'s 100 synthetic airborne buildings (10 kinds x seeds 0-9, 8000
  points, walls at 2%; none should be flagged).

Only models the check applies to count (`CompletionPolicy.checks_extent`: closed, walls not
seen, roof seen, nothing else sent to completion). Per set half (first: tuned on; second: held
out), the flagged counts at several thresholds, and for pairs of models the count where both
agree. Writes ``benchmarks/results/extent_check.md`` and ``extent_check.csv``.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import o3d_building as ob  # noqa: E402
from incomplete import real_cases  # noqa: E402
from o3d_building import synthetic  # noqa: E402
from o3d_building.completion import policy  # noqa: E402
from o3d_building.completion.network import CompletionModel, default_model_path  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
DATA = ROOT.parent / "shared" / "data"
MODELS = ("cpu_roof.onnx", "ablations/cpu_roof_seed1.onnx", "ablations/cpu_roof_no_attention.onnx",
          "ablations/cpu_roof_no_geometric_loss.onnx", "ablations/cpu_roof_whole.onnx",
          # The candidate network of training/config.py's cpu_general (512 inputs, 40% real roofs).
          "ablations/cpu_general.onnx")
THRESHOLDS = (0.02, 0.05, 0.1, 0.15)


def shares(points: np.ndarray, result, models: dict, config: ob.ReconstructionConfig) -> list[float]:
    """Each model's share of points off the scan and beyond ``result``'s footprint: the
    pipeline's own measure (`completion.policy.extent_share`, on the same sample of the points)."""
    observed = policy.observed_sample(points, config.seed)
    return [policy.extent_share(observed, result.polygons, model, config)[1] for model in models.values()]


def cases(limit: int):
    """(set, case, should_flag, points, true volume or None) of every scan measured."""
    for kind in synthetic.KINDS:
        for seed in range(min(limit, 10)):
            truth = synthetic.make_building(kind, seed=seed)
            cloud = synthetic.scan_airborne(truth, 8000, seed=seed, noise=0.03, wall_density=0.02)
            yield "synthetic_airborne", f"{kind}-{seed}", None, cloud.points, truth.volume
    for label, files in (("city3d", sorted((DATA / "city3d").glob("*.ply"))),
                         ("building3d", sorted((DATA / "building3d" / "xyz").glob("*.xyz")))):
        half = len(files) // 2
        # The first ``limit`` of each half (every file when ``limit`` covers a half).
        for index in (range(len(files)) if limit >= half else [*range(limit), *range(half, half + limit)]):
            path = files[index]
            yield (f"{label}_{'first' if index < half else 'second'}_whole", path.stem, None,
                   np.asarray(ob.read_point_cloud(str(path)).points), None)
    for set_, _, kind, view, kept, _, _, volume, _ in real_cases(limit, 5):
        yield set_, f"{kind}:{view}", "crop", kept, volume


def measure(models: dict, limit: int) -> list[dict]:
    # The scan's own model, as "auto" gives it before the check.
    config = ob.ReconstructionConfig(completion_policy=ob.CompletionPolicy(check_extent=False))
    policy = ob.CompletionPolicy()
    rows = []
    for set_, name, crop, points, volume in cases(limit):
        try:
            result = ob.reconstruct(points, config, return_result=True)
        except ob.BuildingError:
            continue
        if not policy.checks_extent(result):
            continue
        error = result.volume / volume - 1.0 if volume else 0.0
        group = (f"{set_} {'wrong' if abs(error) > 0.05 else 'right'}" if crop else
                 ("synthetic_airborne" if set_ == "synthetic_airborne" else set_))
        rows.append({"group": group, "case": name, "volume_error": error,
                     **dict(zip(models, shares(points, result, models, config)))})
        print(group, name, " ".join(f"{rows[-1][m]:.3f}" for m in models), flush=True)
    return rows


def table(rows: list[dict], models: list[str]) -> list[str]:
    groups = sorted({r["group"] for r in rows}, key=lambda g: (g.startswith("synthetic"), g))
    head = "| model | threshold | " + " | ".join(f"{g} (n={sum(r['group'] == g for r in rows)})" for g in groups) + " |"
    lines = [head, "|---|---|" + "---|" * len(groups)]
    columns = [(m,) for m in models] + list(itertools.combinations(models[:3], 2))
    for combo in columns:
        for threshold in THRESHOLDS:
            counts = [sum(all(r[m] > threshold for m in combo) for r in rows if r["group"] == g) for g in groups]
            lines.append(f"| {' & '.join(Path(m).stem for m in combo)} | {threshold:.2f} | " + " | ".join(map(str, counts)) + " |")
    return lines


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--models", nargs="+", default=list(MODELS), help="files under models/ (missing ones skipped)")
    parser.add_argument("--limit", type=int, default=10**6, help="buildings a set half (and synthetic seeds a kind)")
    args = parser.parse_args(argv)
    models = {m: CompletionModel.load(default_model_path(m)) for m in args.models if default_model_path(m).exists()}
    start = time.perf_counter()
    rows = measure(models, args.limit)
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(RESULTS / "extent_check.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=["group", "case", "volume_error", *models])
        writer.writeheader()
        writer.writerows(rows)
    lines = ["# The extent check on crops and whole buildings (benchmarks/extent_check.py)", "",
             f"{time.strftime('%Y-%m-%d %H:%M')}, `python benchmarks/extent_check.py "
             f"{' '.join(argv if argv is not None else sys.argv[1:])}`, {time.perf_counter() - start:.0f} s. "
             "Models flagged (share of the network's points off the scan and beyond the footprint grown by 1 m above "
             "the threshold; the library's is `cpu_roof` at 0.05), of the models the check applies to. "
             "`wrong`: a 25% crop's model more than 5% off the whole scan's volume (should be flagged); `right`: "
             "within 5%; `_whole`: the whole real scan; `synthetic_airborne`: whole synthetic buildings "
             "(none of these three should be flagged). `A & B`: both models above the threshold. First halves: "
             "tuned on; second: held out. Per scan in `extent_check.csv`.", ""]
    lines += table(rows, list(models))
    (RESULTS / "extent_check.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
