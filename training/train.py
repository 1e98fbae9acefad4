"""Train the completion GAN: ``python training/train.py --config cpu [--variant ours]``.

Writes to ``training/runs/<config>_<variant>/``: ``log.csv`` (one row an epoch: losses, val
CD), ``best.pt`` (best checkpoint by val CD, with its config), ``last.pt`` (the whole run's state
after its last finished epoch), ``curves.png``. Seeded: for a seed and a thread count, a run stopped
(by ``--minutes``, ``--stop-epoch`` or a kill) and resumed with ``--resume`` ends with the weights of
the uninterrupted run, so that one run can go on for hours across sessions.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from training.config import CONFIGS, TrainConfig, get_config  # noqa: E402
from training.data import load_split  # noqa: E402
from training.losses import adversarial, chamfer_distance, geometric  # noqa: E402
from training.model import Discriminator, Generator  # noqa: E402

RUNS = ROOT / "training" / "runs"


def _batch(data: dict, index) -> dict:
    return {k: torch.from_numpy(v[index]) for k, v in data.items()}


def _forward(generator, batch):
    return generator(batch["high"], batch["low"], batch["lowest"])


def validate(generator, data: dict, batch_size: int = 64) -> float:
    """Mean Chamfer distance (squared, PF-Net convention) of the fine level on a split."""
    generator.eval()
    total, count = 0.0, 0
    with torch.no_grad():
        for start in range(0, len(data["high"]), batch_size):
            batch = _batch(data, slice(start, start + batch_size))
            _, fine = _forward(generator, batch)
            n = len(batch["high"])
            total += float(chamfer_distance(fine, batch["fine"])) * n
            count += n
    return total / max(count, 1)


def learning_rate_scale(config: TrainConfig, step: int, batches: int) -> float:
    """Multiplier of the base learning rate at a training step (``batches`` steps an epoch):
    a cosine decay over the epochs, epoch by epoch, to ``lr_final`` (as torch's
    CosineAnnealingLR), times a linear warm-up over the first ``lr_warmup`` epochs."""
    epoch = step // batches
    cosine = config.lr_final + (1.0 - config.lr_final) * 0.5 * (1.0 + math.cos(math.pi * epoch / max(config.epochs, 1)))
    warmup_steps = config.lr_warmup * batches
    return cosine * (min(1.0, (step + 1) / warmup_steps) if warmup_steps > 0 else 1.0)


@dataclass
class TrainState:
    """Everything a run needs to go on where it stopped: saved as ``last.pt`` after every epoch.

    Attributes
    ----------
    generator, discriminator : torch.nn.Module
    opt_g, opt_d : torch.optim.Adam
    rng : numpy.random.Generator
        The batch order's generator (its state is saved with torch's, so that a resumed run
        draws what the uninterrupted one would have).
    rows : list of dict
        One log row an epoch so far.
    best : float
        Best validation Chamfer distance so far.
    """

    generator: Generator
    discriminator: Discriminator
    opt_g: torch.optim.Adam
    opt_d: torch.optim.Adam
    rng: np.random.Generator
    rows: list = field(default_factory=list)
    best: float = float("inf")

    @property
    def next_epoch(self) -> int:
        return len(self.rows)

    @property
    def seconds(self) -> float:
        """Training seconds of the run so far (its last logged epoch's, summed over invocations)."""
        return self.rows[-1]["seconds"] if self.rows else 0.0


# Config fields a resumed run may change: they stop a run, they do not change what it computes.
_RESUMABLE_CHANGES = ("minutes", "stop_epoch")


def new_state(config: TrainConfig) -> TrainState:
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    generator, discriminator = Generator(config), Discriminator()
    opt_g = torch.optim.Adam(generator.parameters(), lr=config.lr, betas=(0.9, 0.999))
    opt_d = torch.optim.Adam(discriminator.parameters(), lr=config.lr * config.d_lr_ratio, betas=(0.9, 0.999))
    return TrainState(generator, discriminator, opt_g, opt_d, rng)


def save_state(state: TrainState, config: TrainConfig, path: Path) -> None:
    """Write the run's state atomically (a run killed while saving keeps its last checkpoint)."""
    payload = {"config": config.to_dict(), "rows": state.rows, "best": state.best,
               "generator": state.generator.state_dict(), "discriminator": state.discriminator.state_dict(),
               "opt_g": state.opt_g.state_dict(), "opt_d": state.opt_d.state_dict(),
               "rng": state.rng.bit_generator.state, "torch_rng": torch.get_rng_state()}
    partial = path.with_suffix(".tmp")
    torch.save(payload, partial)
    partial.replace(path)


def load_state(config: TrainConfig, path: Path) -> TrainState:
    """The state saved at ``path``; raises ValueError where the run's config differs from ``config``
    in anything but `_RESUMABLE_CHANGES`."""
    saved = torch.load(path, map_location="cpu", weights_only=False)
    ours = {k: v for k, v in config.to_dict().items() if k not in _RESUMABLE_CHANGES}
    theirs = {k: _as_tuple(v) for k, v in saved["config"].items() if k not in _RESUMABLE_CHANGES}
    differ = sorted(k for k in set(ours) | set(theirs) if _as_tuple(ours.get(k)) != theirs.get(k))
    if differ:
        raise ValueError(f"{path} was trained with another config (differs in {', '.join(differ)}); "
                         "resume it with the config it started with, or start a new run")
    state = new_state(config)
    state.generator.load_state_dict(saved["generator"])
    state.discriminator.load_state_dict(saved["discriminator"])
    state.opt_g.load_state_dict(saved["opt_g"])
    state.opt_d.load_state_dict(saved["opt_d"])
    state.rng.bit_generator.state = saved["rng"]
    torch.set_rng_state(saved["torch_rng"])
    state.rows, state.best = list(saved["rows"]), saved["best"]
    return state


def _train_epoch(state: TrainState, config: TrainConfig, train_data: dict, epoch: int) -> dict:
    """One pass over the training split; returns the epoch's mean losses."""
    generator, discriminator, opt_g, opt_d = state.generator, state.discriminator, state.opt_g, state.opt_d
    generator.train()
    discriminator.train()
    n_train = len(train_data["high"])
    batches = max(n_train // config.batch, 1)
    # PF-Net ramps the coarse level's weight up during training.
    w_coarse = 0.01 + (config.w_coarse_max - 0.01) * min(1.0, epoch / max(config.epochs * 0.3, 1))
    adversarial_on = epoch >= config.adv_start * config.epochs
    order = state.rng.permutation(n_train)
    sums = {"rec": 0.0, "adv_g": 0.0, "adv_d": 0.0, "geo": 0.0}
    for b in range(batches):
        scale = learning_rate_scale(config, epoch * batches + b, batches)
        for opt, base in ((opt_g, config.lr), (opt_d, config.lr * config.d_lr_ratio)):
            for group in opt.param_groups:
                group["lr"] = base * scale
        batch = _batch(train_data, order[b * config.batch:(b + 1) * config.batch])
        coarse, fine = _forward(generator, batch)
        opt_d.zero_grad()
        d_loss = adversarial(discriminator(batch["fine"]), True, config.label_smooth) + adversarial(discriminator(fine.detach()), False)
        if adversarial_on:
            d_loss.backward()
            opt_d.step()
        opt_g.zero_grad()
        geo = geometric(fine, batch["fine"], batch["fine_normals"])
        rec = config.w_fine * chamfer_distance(fine, batch["fine"]) + w_coarse * chamfer_distance(coarse, batch["coarse"]) + config.w_geo * geo
        adv_g = adversarial(discriminator(fine), True)
        loss = (1.0 - config.w_adv) * rec + (config.w_adv * adv_g if adversarial_on else 0.0)
        loss.backward()
        opt_g.step()
        for key, value in (("rec", rec), ("adv_g", adv_g), ("adv_d", d_loss), ("geo", geo)):
            sums[key] += value.item() / batches
    return sums


def train(config: TrainConfig, out_dir: Path, quiet: bool = False, resume: bool = False) -> dict:
    """Train one model; returns a summary (best val CD, epochs, seconds, paths).

    With ``resume``, a run whose ``last.pt`` is in ``out_dir`` goes on from its last finished
    epoch, its random state restored, so that it ends with the weights the uninterrupted run
    would have (``config.minutes`` is this invocation's budget; the log's seconds add up).
    """
    start = time.perf_counter()
    train_data, val_data = load_split(config, "train"), load_split(config, "val")
    data_seconds = time.perf_counter() - start
    out_dir.mkdir(parents=True, exist_ok=True)
    last = out_dir / "last.pt"
    state = load_state(config, last) if resume and last.exists() else new_state(config)
    train_start, earlier = time.perf_counter(), state.seconds
    for epoch in range(state.next_epoch, config.epochs):
        if time.perf_counter() - train_start > config.minutes * 60 or epoch == config.stop_epoch:
            break
        sums = _train_epoch(state, config, train_data, epoch)
        val_cd = validate(state.generator, val_data)
        row = {"epoch": epoch, **{k: round(v, 6) for k, v in sums.items()}, "val_cd": round(val_cd, 6),
               "seconds": round(earlier + time.perf_counter() - train_start, 1)}
        state.rows.append(row)
        if val_cd < state.best:
            state.best = val_cd
            torch.save({"state_dict": state.generator.state_dict(), "config": config.to_dict(), "epoch": epoch}, out_dir / "best.pt")
        _write_log(state.rows, out_dir / "log.csv")
        save_state(state, config, last)
        if not quiet:
            done = int(20 * (epoch + 1) / config.epochs)
            print(f"\r[{'#' * done}{'.' * (20 - done)}] epoch {epoch + 1}/{config.epochs} rec {sums['rec']:.5f} "
                  f"val CD {val_cd:.5f} best {state.best:.5f} {row['seconds']:.0f}s", end="", flush=True)
    if not quiet:
        print()
    if state.rows:
        _plot(state.rows, out_dir / "curves.png", config)
    return {"best_val_cd": state.best, "epochs": len(state.rows), "train_seconds": time.perf_counter() - train_start,
            "data_seconds": data_seconds, "checkpoint": str(out_dir / "best.pt"), "last": str(last),
            "finished": len(state.rows) >= config.epochs}


def _write_log(rows, path: Path) -> None:
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def _plot(rows, path: Path, config: TrainConfig) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    epochs = [r["epoch"] for r in rows]
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.5))
    ax[0].plot(epochs, [r["rec"] for r in rows], label="reconstruction")
    ax[0].plot(epochs, [r["geo"] for r in rows], label="geometric")
    ax[0].plot(epochs, [r["val_cd"] for r in rows], label="val CD")
    ax[0].set_yscale("log")
    ax[0].set_xlabel("epoch")
    ax[0].legend()
    ax[1].plot(epochs, [r["adv_g"] for r in rows], label="G adversarial")
    ax[1].plot(epochs, [r["adv_d"] for r in rows], label="D")
    ax[1].set_xlabel("epoch")
    ax[1].legend()
    fig.suptitle(f"{config.name} completion training")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _as_tuple(value):
    """JSON-style lists (a saved config) back to the config's tuples, nested ones too."""
    return tuple(_as_tuple(v) for v in value) if isinstance(value, (list, tuple)) else value


def load_generator(checkpoint: Path) -> Generator:
    state = torch.load(checkpoint, map_location="cpu", weights_only=False)
    # Checkpoints from before TrainConfig.latent_norm, fc_norm and lr_warmup existed were trained without them.
    saved = {"fc_norm": False, "lr_warmup": 0.0, "latent_norm": False, **state["config"]}
    config = TrainConfig(**{k: _as_tuple(v) for k, v in saved.items()})
    generator = Generator(config)
    generator.load_state_dict(state["state_dict"])
    generator.eval()
    return generator


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--config", default="cpu", choices=list(CONFIGS))
    parser.add_argument("--variant", default="ours", choices=["ours", "no_attention", "no_geometric_loss", "pfnet_like"])
    parser.add_argument("--minutes", type=float, default=None, help="wall-clock budget (overrides the config)")
    parser.add_argument("--epochs", type=int, default=None)
    parser.add_argument("--stop-epoch", type=int, default=None,
                        help="stop after this many epochs of the --epochs schedule (see TrainConfig.stop_epoch)")
    parser.add_argument("--tau", type=float, default=None, help="attention temperature (overrides the config)")
    parser.add_argument("--attention-gate", action=argparse.BooleanOptionalAction, default=None,
                        help="gated attention (see model.CMLP; the config's default is gated)")
    parser.add_argument("--seed", type=int, default=None,
                        help="seed of the weights' initialisation and the batch order (the data split is fixed)")
    parser.add_argument("--fusion", choices=["mlp", "conv1x1"], default=None,
                        help="fusion of the resolutions' vectors (overrides the variant; for diagnostic runs)")
    parser.add_argument("--resolutions", type=int, choices=[2, 3], default=None,
                        help="input resolutions (overrides the variant; for diagnostic runs)")
    parser.add_argument("--fc-norm", action=argparse.BooleanOptionalAction, default=None,
                        help="BatchNorm in the generator's fully connected layers (see TrainConfig.fc_norm)")
    parser.add_argument("--latent-norm", action=argparse.BooleanOptionalAction, default=None,
                        help="BatchNorm on the fused layer's input (see TrainConfig.latent_norm)")
    parser.add_argument("--lr-warmup", type=float, default=None,
                        help="epochs of linear learning-rate warm-up (see TrainConfig.lr_warmup)")
    parser.add_argument("--w-geo", type=float, default=None,
                        help="weight of the geometric term (overrides the variant; for diagnostic runs)")
    parser.add_argument("--threads", type=int, default=2, help="torch threads (two runs side by side: 1 each)")
    parser.add_argument("--run", default=None, help="run folder name under training/runs (default: <config>_<variant>)")
    parser.add_argument("--resume", action="store_true",
                        help="go on from the run folder's last.pt (same config; --minutes is this invocation's budget)")
    args = parser.parse_args(argv)
    given = (("minutes", args.minutes), ("epochs", args.epochs), ("stop_epoch", args.stop_epoch), ("tau", args.tau),
             ("seed", args.seed), ("fusion", args.fusion), ("resolutions", args.resolutions), ("lr_warmup", args.lr_warmup),
             ("w_geo", args.w_geo))
    overrides = {k: v for k, v in given if v is not None}
    if args.attention_gate is not None:
        overrides["attention_gate"] = args.attention_gate
    if args.fc_norm is not None:
        overrides["fc_norm"] = args.fc_norm
    if args.latent_norm is not None:
        overrides["latent_norm"] = args.latent_norm
    config = get_config(args.config, args.variant, **overrides)
    torch.set_num_threads(args.threads)
    summary = train(config, RUNS / (args.run or f"{args.config}_{args.variant}"), resume=args.resume)
    print(summary)


if __name__ == "__main__":
    main()
