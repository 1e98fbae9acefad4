"""Export a trained generator to ONNX with its model card: ``python training/export.py --config cpu``.

Writes ``models/<name>.onnx`` (opset 17, dynamic batch and point counts; the graph is the
eval-mode generator: softmax(logit / tau) attention, ``amax`` pooling, no sampling or
eigen-decomposition inside) and ``models/<name>.json`` (config, data seeds, parameter count,
file size, the exported run's own training (``run``), the config's four rows' training time and
test metrics, sha256). Before writing the card, onnxruntime is checked against torch on the test
set (max abs difference).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from training import data  # noqa: E402
from training.data import load_split, split_seeds  # noqa: E402
from training.train import RUNS, load_generator  # noqa: E402

MODELS = ROOT / "models"


class _Exported(torch.nn.Module):
    """Input wrapper: (high, low) for the two-resolution generator, (high, low, lowest) for the
    three-resolution PF-Net-like one (the runtime builds ``lowest`` as training does)."""

    def __init__(self, generator):
        super().__init__()
        self.generator = generator

    def forward(self, high, low, lowest=None):
        return self.generator(high, low, lowest)


def _lowest(low: torch.Tensor) -> torch.Tensor:
    """The third resolution of a batch, as `complete.network_inputs` makes it at run time."""
    from o3d_building.completion.network import lowest_resolution

    return torch.from_numpy(np.stack([lowest_resolution(x) for x in low.numpy()]))


def export_onnx(generator, path: Path, example_high: torch.Tensor, example_low: torch.Tensor) -> None:
    generator.eval()
    path.parent.mkdir(parents=True, exist_ok=True)
    three = generator.config.resolutions == 3
    inputs = (example_high, example_low) + ((_lowest(example_low),) if three else ())
    names = ["high", "low"] + (["lowest"] if three else [])
    axes = {"high": {0: "batch", 1: "n_high"}, "low": {0: "batch", 1: "n_low"}, "coarse": {0: "batch"}, "fine": {0: "batch"}}
    if three:
        axes["lowest"] = {0: "batch", 1: "n_lowest"}
    torch.onnx.export(
        _Exported(generator).eval(), inputs, str(path),
        input_names=names, output_names=["coarse", "fine"], dynamic_axes=axes,
        opset_version=17, dynamo=False,
    )


def onnx_max_difference(path: Path, generator, high: np.ndarray, low: np.ndarray, batch: int = 16) -> float:
    """Largest |onnxruntime - torch| over the given inputs, both outputs."""
    import onnxruntime as ort

    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    worst = 0.0
    with torch.no_grad():
        for start in range(0, len(high), batch):
            h, lo = high[start:start + batch], low[start:start + batch]
            feeds = {"high": h, "low": lo}
            if generator.config.resolutions == 3:
                feeds["lowest"] = _lowest(torch.from_numpy(lo)).numpy()
            ref = generator(torch.from_numpy(h), torch.from_numpy(lo), torch.from_numpy(feeds["lowest"]) if "lowest" in feeds else None)
            out = session.run(["coarse", "fine"], feeds)
            worst = max(worst, *(float(np.abs(o - r.numpy()).max()) for o, r in zip(out, ref)))
    return worst


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--config", default="cpu")
    parser.add_argument("--name", default=None, help="model file name (default: the config name, with the variant unless ours)")
    parser.add_argument("--variant", default="ours", help="which row's run to export (training/runs/<config>_<variant>)")
    parser.add_argument("--run", default=None, help="the run folder under training/runs (default: <config>_<variant>)")
    args = parser.parse_args(argv)
    name = args.name or (args.config if args.variant == "ours" else f"{args.config}_{args.variant}")
    run = RUNS / (args.run or f"{args.config}_{args.variant}")
    generator = load_generator(run / "best.pt")
    config = generator.config
    test = load_split(config, "test")
    path = MODELS / f"{name}.onnx"
    export_onnx(generator, path, torch.from_numpy(test["high"][:2]), torch.from_numpy(test["low"][:2]))
    difference = onnx_max_difference(path, generator, test["high"], test["low"])
    if difference > 1e-4:
        raise SystemExit(f"onnxruntime differs from torch by {difference:.2e} (> 1e-4)")
    metrics_file = ROOT / "benchmarks" / "results" / f"completion_{args.config}.json"
    metrics = json.loads(metrics_file.read_text()) if metrics_file.exists() else {}
    logs = {v: _log_summary(RUNS / f"{args.config}_{v}") for v in ("ours", "no_attention", "no_geometric_loss", "pfnet_like")}
    card = {
        "name": name,
        "config": config.to_dict(),
        "data_seeds": {split: [split_seeds(config, split).start, split_seeds(config, split).stop] for split in ("train", "val", "test")},
        "parameters": int(sum(p.numel() for p in generator.parameters())),
        "file_bytes": path.stat().st_size,
        # The exported run's own training (``training`` is the config's four rows, as the
        # completion benchmark's table is: a --run export is none of them, or another seed).
        "run": {"folder": run.name, **_log_summary(run)},
        "training": logs,
        "onnx_max_abs_difference": difference,
        "opset": 17,
        "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
        "test_metrics": {row: {k: v for k, v in values.items() if k != "cd_each"} for row, values in metrics.get("table", {}).items()},
        # Every trained seed of every row (benchmarks/completion.py): the rows above are one seed each.
        # ours_ratio: ours / that row over all seeds and test buildings, with its bootstrap interval.
        "test_cd_over_seeds": {row: {"seeds": len(values["seeds"]), "cd_mean": values["cd_mean"], "cd_sd": values["cd_sd"],
                                     **({"ours_ratio": values["ours_ratio"]} if "ours_ratio" in values else {})}
                               for row, values in metrics.get("seeds", {}).items()},
        # The real buildings a real_roofs config drew from, by split (paths under ../shared/data).
        **({"real_roof_files": {split: [str(f.relative_to(data.SHARED)) for f in data.real_roof_files(split)]
                                for split in ("train", "val", "test")}} if config.real_roofs else {}),
        "exported": time.strftime("%Y-%m-%d"),
        # The choices are written from the config, so the card cannot drift from the model.
        "choices": "geometric term: squared distance to the nearest truth point's plane plus the truth->prediction "
                   "Chamfer direction weighted to the truth's crease points; "
                   + ("gated attention: pooled features scaled by 1 + g (N w - 1), g learnt from 0; "
                      if config.attention_gate else "attention weights scaled by N before max-pooling; ")
                   + f"attention temperature {config.tau:g}; PF-Net coarse-weight ramp 0.01 -> {config.w_coarse_max:g} "
                   f"over the first 30% of epochs; adversarial term from {config.adv_start:.0%} of the epochs, "
                   f"discriminator at {config.d_lr_ratio:g} x the generator's learning rate with real labels "
                   f"{1 - config.label_smooth:g}; cosine learning-rate decay to {config.lr_final:.0%}",
    }
    path.with_suffix(".json").write_text(json.dumps(card, indent=2) + "\n")
    print(f"wrote {path} ({card['file_bytes'] / 1e6:.2f} MB, {card['parameters']} parameters, max |ort - torch| {difference:.1e})")


def _log_summary(run: Path) -> dict:
    log = run / "log.csv"
    if not log.exists():
        return {}
    import csv

    rows = list(csv.DictReader(open(log)))
    return {"epochs": len(rows), "train_seconds": float(rows[-1]["seconds"]), "best_val_cd": min(float(r["val_cd"]) for r in rows)}


if __name__ == "__main__":
    main()
