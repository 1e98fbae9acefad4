"""What a completion config costs to train on this machine: seconds a training step, projected
to the config's full run.

    python benchmarks/training_cost.py                    # cpu and paper, 6 steps each
    python benchmarks/training_cost.py --configs paper --steps 4

Each config trains one short epoch with ``training/train.py``'s own loop (`train`): ``steps``
batches of its real shapes (points, widths, batch size) on freshly generated buildings, every
loss on (the adversarial term from the first step, so that the discriminator's step is in the
time), then a validation pass on ``batch`` buildings. The first step is the slowest (allocation),
so the per-step figure is the epoch's time over its steps: an upper side estimate. The projection
is that figure times the config's steps an epoch (n_train / batch) times its epochs; it leaves out
validation and data generation. Writes ``benchmarks/results/training_cost.md``.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

RESULTS = ROOT / "benchmarks" / "results"


def step_seconds(name: str, steps: int, threads: int) -> dict:
    """Seconds a training step of config ``name`` (the mean over one epoch of ``steps`` batches)."""
    import torch

    from training.config import get_config
    from training.train import train

    torch.set_num_threads(threads)
    full = get_config(name)
    short = replace(full, n_train=full.batch * steps, n_val=full.batch, epochs=1, adv_start=0.0, minutes=600.0)
    with tempfile.TemporaryDirectory() as folder:
        summary = train(short, Path(folder), quiet=True)
    per_step = summary["train_seconds"] / steps
    steps_per_epoch = full.n_train // full.batch
    return {"config": name, "batch": full.batch, "n_high": full.n_high, "widths": full.widths, "steps": steps,
            "step_s": per_step,
            "steps_per_epoch": steps_per_epoch, "epochs": full.epochs,
            "epoch_min": per_step * steps_per_epoch / 60, "run_h": per_step * steps_per_epoch * full.epochs / 3600}


def render(rows, threads: int) -> str:
    lines = ["# Training cost of the completion configs on this machine\n",
             f"`python benchmarks/training_cost.py` ({os.cpu_count()} cores, {threads} torch threads, one config at a time). "
             "A step: the generator's and the discriminator's forward and backward passes on one batch, every loss on. "
             "Projected: seconds a step x the config's steps an epoch x its epochs (no validation, no data generation).\n",
             "| config | input points | CMLP widths | batch | s a step | steps an epoch | min an epoch | epochs | projected run (h) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['config']} | {r['n_high']} | {'-'.join(map(str, r['widths']))} | {r['batch']} | {r['step_s']:.3f} "
                     f"| {r['steps_per_epoch']} | {r['epoch_min']:.1f} | {r['epochs']} | {r['run_h']:.2f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    from training.config import CONFIGS

    parser.add_argument("--configs", nargs="+", default=["cpu", "cpu_general", "cpu_general_1024", "paper"],
                        choices=list(CONFIGS))
    parser.add_argument("--steps", type=int, default=6, help="training steps timed a config")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    rows = [step_seconds(name, args.steps, args.threads) for name in args.configs]
    text = render(rows, args.threads)
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "training_cost.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
