"""Completion on airborne roofs: the exported generators on the ``cpu_roof`` config's splits.

    python benchmarks/completion_real.py

The ``cpu_roof`` config's validation and test splits (`training.data.load_split`, 200 samples
each): three samples in four a real airborne roof cropped from a viewpoint above it (validation:
8 roofs of the tuning halves of City3D, Building3D and RoofN3D; test: the 53 of their held-out
halves, `training.data.real_roof_files`), the fourth a synthetic airborne scan with a part of its
roof cropped. Every generator in ``models/`` that this project exported (the bundled ones and the
ablation rows under ``models/ablations/``), through ONNX (`complete.CompletionModel`), on the
same network inputs. Missing region only, PF-Net's convention: Gt->Pre and Pre->Gt mean squared
nearest-neighbour distances x 1000 in the unit sphere, CD their sum; the median and the share of
samples on which each model beats ``cpu_mix`` (the default generator) beside the mean.

Needs torch only to build a split not cached yet (``training/cache/``). Writes
``benchmarks/results/completion_real.md`` and ``.json``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import statistics
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from completion import region_metrics  # noqa: E402  (benchmarks/completion.py: the same convention)
from o3d_building.completion.network import CompletionModel  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
# Row name -> file under models/; rows whose file is missing are skipped.
MODELS = {"cpu_2025": "cpu.onnx", "cpu_mix": "cpu_mix.onnx", "cpu_roof": "cpu_roof.onnx",
          "cpu_roof_seed1": "ablations/cpu_roof_seed1.onnx",
          "cpu_roof_no_attention": "ablations/cpu_roof_no_attention.onnx",
          "cpu_roof_no_geometric_loss": "ablations/cpu_roof_no_geometric_loss.onnx",
          "cpu_roof_pfnet_like": "ablations/cpu_roof_pfnet_like.onnx",
          "cpu_roof_whole": "ablations/cpu_roof_whole.onnx"}


def model_rows(samples: dict, models: dict) -> dict:
    """Per model, the per-sample (Gt->Pre, Pre->Gt) of a split's samples."""
    out = {}
    for name, model in models.items():
        _, fine = model.predict_normalised(samples["high"], samples["low"])
        out[name] = [region_metrics(fine[i].astype(np.float64), samples["fine"][i].astype(np.float64)) for i in range(len(fine))]
    return out


def summary(per_sample: dict, reference: str = "cpu_mix") -> list[dict]:
    rows = []
    ref = [a + b for a, b in per_sample.get(reference, [])]
    for name, values in per_sample.items():
        cd = [a + b for a, b in values]
        rows.append({"model": name, "n": len(cd), "gt_pre": statistics.fmean(a for a, _ in values),
                     "pre_gt": statistics.fmean(b for _, b in values), "cd": statistics.fmean(cd), "cd_median": statistics.median(cd),
                     "beats_reference": (float(np.mean(np.array(cd) < np.array(ref))) if ref and name != reference else None)})
    return rows


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", default="cpu_roof", help="the training config whose splits are used")
    args = parser.parse_args(argv)
    from training.config import CONFIGS
    from training.data import load_split

    config = CONFIGS[args.config]
    models = {name: CompletionModel.load(ROOT / "models" / path) for name, path in MODELS.items() if (ROOT / "models" / path).exists()}
    tables = {split: summary(model_rows(load_split(config, split), models)) for split in ("val", "test")}
    stamp = datetime.datetime.now().strftime("%Y-%m-%d %H:%M")
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "completion_real.json").write_text(json.dumps({"date": stamp, "config": args.config, "tables": tables}, indent=1))
    lines = [f"# Completion on airborne roofs ({stamp})", "",
             f"`python benchmarks/completion_real.py --config {args.config}`: the `{args.config}` config's splits (three "
             "samples in four a real roof cropped from above: validation = 8 roofs of the tuning halves, test = the 53 of the "
             "held-out halves; the fourth a synthetic airborne crop), every exported generator through ONNX. Missing region, "
             "PF-Net's convention (x 1000, unit sphere); `beats cpu_mix`: the share of samples with a lower CD than the default "
             "generator's.", ""]
    for split, rows in tables.items():
        lines += [f"## {split} ({rows[0]['n'] if rows else 0} samples)", "",
                  "| model | Gt->Pre | Pre->Gt | CD mean | CD median | beats cpu_mix |", "|---|---|---|---|---|---|"]
        for r in sorted(rows, key=lambda r: r["cd"]):
            beats = "-" if r["beats_reference"] is None else f"{r['beats_reference']:.0%}"
            lines.append(f"| {r['model']} | {r['gt_pre']:.1f} | {r['pre_gt']:.1f} | {r['cd']:.1f} | {r['cd_median']:.1f} | {beats} |")
        lines.append("")
    (RESULTS / "completion_real.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
