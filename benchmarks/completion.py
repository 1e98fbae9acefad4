"""Completion benchmark: the paper's table on the held-out synthetic test set, real roofs,
robustness to missing share and noise, and inference speed.

    python benchmarks/completion.py --config cpu

Needs the four trained runs ``training/runs/<config>_<variant>/best.pt`` (training/train.py)
and, for the speed row, ``models/<config>.onnx`` (training/export.py). Writes
``benchmarks/results/completion_<config>.md`` and ``.json``.

Runs of the seed and diagnostic tables whose checkpoints are not here (training/runs/ is not
kept from one machine to the next) are carried from the previous ``.json``, marked "record",
but only where that record is of the same test set and every run measured now that it also
holds reproduces its per-building CDs (`carry_record`). Training is deterministic for a seed
and thread count, so a carried run is one that ``train.py`` with its seed rebuilds exactly.

Conventions (PF-Net, the paper): clouds in the unit sphere; on the missing region only,
Gt->Pre and Pre->Gt are mean squared nearest-neighbour distances x 1000 and CD is their sum.
On the whole shape (every input point + the prediction, against a dense 16384-point sample of
the complete surface): CD-L1 = mean of the two directions' mean Euclidean NN distance x 1000
(Building-PCC), F-score at 1% of the radius and, beside it, at 5%.

Why 5% too: at the cpu config's sizes an input's points lie about 0.02 of the radius apart (the
median nearest-neighbour spacing), so few points of even a perfect completion come within 1% of
the radius of a point of the dense truth sample. The row "truth's missing points" (the input with
the true missing region in place of a prediction) measures that ceiling with the same metric;
F-score at 5% is the threshold at which the rows can differ.
"""

from __future__ import annotations

import argparse
import datetime
import fnmatch
import hashlib
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from scipy.spatial import cKDTree  # noqa: E402

from o3d_building.completion.network import farthest_point_sample, network_inputs, normalise  # noqa: E402
from o3d_building.io.clouds import read_point_cloud  # noqa: E402

VARIANTS = ("ours", "no_attention", "no_geometric_loss", "pfnet_like")
RESULTS = ROOT / "benchmarks" / "results"
DATA = ROOT.parent / "shared" / "data"


def _nn(a, b):
    return cKDTree(b).query(a)[0]


def region_metrics(pred, truth):
    gt_pre = float(np.mean(_nn(truth, pred) ** 2) * 1000)
    pre_gt = float(np.mean(_nn(pred, truth) ** 2) * 1000)
    return gt_pre, pre_gt


def shape_metrics(shape, complete, thresholds=(0.01, 0.05)):
    """Whole-shape CD-L1 (x1000) and the F-score at each threshold (unit-sphere radii)."""
    d_sg, d_gs = _nn(shape, complete), _nn(complete, shape)
    cd_l1 = float((d_sg.mean() + d_gs.mean()) / 2 * 1000)
    fscores = []
    for threshold in thresholds:
        precision, recall = float(np.mean(d_sg < threshold)), float(np.mean(d_gs < threshold))
        fscores.append(2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0)
    return cd_l1, *fscores


def predict(generator, samples):
    import torch

    with torch.no_grad():
        _, fine = generator(torch.from_numpy(samples["high"]), torch.from_numpy(samples["low"]), torch.from_numpy(samples["lowest"]))
    return fine.numpy()


def table_rows(generators, test, config):
    from training.data import make_sample

    dense = [make_sample(config, seed, dense=True) for seed in range(config.test_seed, config.test_seed + len(test["high"]))]
    table = {}
    for variant, generator in generators.items():
        fine = predict(generator, test)
        rows = []
        for k in range(len(fine)):
            gp, pg = region_metrics(fine[k], test["fine"][k])
            shape = np.concatenate([dense[k]["partial_dense"], fine[k]])
            cd_l1, fs, fs5 = shape_metrics(shape, dense[k]["complete_dense"])
            rows.append((gp, pg, gp + pg, cd_l1, fs, fs5))
        mean = np.mean(rows, axis=0)
        table[variant] = dict(zip(("gt_pre", "pre_gt", "cd", "cd_l1", "fscore", "fscore_5"), map(float, mean)))
        # Per-building CDs are heavy-tailed (a few crops the model misplaces dominate the
        # mean): the median and the paired comparison below are the robust companions.
        table[variant]["cd_median"] = float(np.median([r[2] for r in rows]))
        table[variant]["cd_each"] = [float(r[2]) for r in rows]
    references = {
        "no_prediction": [shape_metrics(d["partial_dense"], d["complete_dense"]) for d in dense],
        "truth_missing_points": [shape_metrics(np.concatenate([d["partial_dense"], test["fine"][k]]), d["complete_dense"])
                                 for k, d in enumerate(dense)],
    }
    for name, values in references.items():
        table[name] = dict(zip(("cd_l1", "fscore", "fscore_5"), map(float, np.mean(values, axis=0))))
    return table


def _finished(folder: Path) -> bool:
    """A run that ended: train.py writes ``best.pt`` from the first epoch on, ``log.csv`` at the end."""
    return (folder / "best.pt").exists() and (folder / "log.csv").exists()


def seed_runs(config_name: str) -> dict:
    """{variant: [run folder, ...]}: ``<config>_<variant>`` and every ``<config>_<variant>_seed<k>``
    that finished (train.py --seed K --run ...).

    Finished means it has its ``log.csv`` as well as ``best.pt``: train.py writes the checkpoint
    from the first epoch on but the log only at the end, so a run still training is left out."""
    from training.train import RUNS

    found = {}
    for variant in VARIANTS:
        folders = [RUNS / f"{config_name}_{variant}"] + sorted(RUNS.glob(f"{config_name}_{variant}_seed*"))
        found_here = [folder for folder in folders if _finished(folder)]
        if found_here:
            found[variant] = found_here
    return found


def summarise_seeds(results: dict) -> dict:
    """{variant: [run row (`_run_cd`), ...]} -> every trained seed of every row (the seed read
    from its checkpoint's config), each row's mean and standard deviation over its seeds, and
    ours / each row (`ratio_interval`)."""
    out = {}
    for variant in [v for v in VARIANTS if results.get(v)]:
        per_seed = {str(row["seed"]): row for row in sorted(results[variant], key=lambda row: row["seed"])}
        if len(per_seed) < len(results[variant]):
            raise ValueError(f"{variant}: two runs of the same seed")
        means = [v["cd"] for v in per_seed.values()]
        out[variant] = {"seeds": per_seed, "cd_mean": float(np.mean(means)),
                        "cd_sd": float(np.std(means, ddof=1)) if len(means) > 1 else 0.0}
    if "ours" in out:
        ours = [row["cd_each"] for row in out["ours"]["seeds"].values()]
        for variant in [v for v in out if v != "ours"]:
            out[variant]["ours_ratio"] = ratio_interval(ours, [row["cd_each"] for row in out[variant]["seeds"].values()])
    return out


def _run_rows(result: dict) -> list:
    """[(variant, or None for a diagnostic run; its row)] of every run of a result: seeds, then
    diagnostic runs."""
    return ([(variant, row) for variant, entry in result.get("seeds", {}).items() for row in entry["seeds"].values()]
            + [(None, row) for row in result.get("diagnostic", [])])


def _record_runs(record: dict) -> dict:
    """{run name: (variant or None for a diagnostic run, its row)} of an earlier result."""
    return {row["run"]: (variant, row) for variant, row in _run_rows(record)}


def carry_record(record: dict | None, measured: list, fingerprint: str, present: set, atol: float = 1e-6) -> tuple:
    """The runs of an earlier result that may stand in for checkpoints not here.

    Parameters
    ----------
    record : dict or None
        The previous ``completion_<config>.json``.
    measured : list of dict
        Run rows measured now (`_run_cd`), with their ``run`` names.
    fingerprint : str
        `split_fingerprint` of the test set measured now.
    present : set of str
        Run names whose checkpoints are here (never carried: they are measured).
    atol : float
        Largest difference of a building's CD (x1000) that still counts as reproduced.

    Returns
    -------
    carried : dict
        {run name: (variant or None, row marked ``"source": "record"``)}; empty where the record
        may not be carried.
    reason : str
        Why the record was or was not carried, for the table's notes.

    Notes
    -----
    A record is carried only if it names the same test set (``test_fingerprint``, where it has
    one) and at least one run measured now is also in it (a record without a fingerprint needs
    that check), with every such run's per-building CDs reproduced within ``atol``: a changed
    metric, test set or training code then shows as a mismatch instead of mixing two benchmarks
    in one table.
    """
    if not record:
        return {}, "no earlier result"
    if record.get("test_fingerprint") not in (None, fingerprint):
        return {}, "the earlier result is of another test set"
    runs = _record_runs(record)
    overlap = [row for row in measured if row["run"] in runs]
    if not overlap and "test_fingerprint" not in record:
        return {}, "no run measured now is in the earlier result, and it names no test set"
    worst = 0.0
    for row in overlap:
        then = np.asarray(runs[row["run"]][1]["cd_each"])
        now = np.asarray(row["cd_each"])
        if then.shape != now.shape:
            return {}, f"{row['run']} was measured on {then.size} buildings then and {now.size} now"
        worst = max(worst, float(np.max(np.abs(then - now))))
        if worst > atol:
            return {}, f"{row['run']} does not reproduce its record (a building's CD differs by {worst:.3g})"
    carried = {name: (variant, {**row, "source": "record"}) for name, (variant, row) in runs.items() if name not in present}
    return carried, (f"{len(overlap)} runs measured now reproduce their record (largest difference of a building's "
                     f"CD x1000: {worst:.1e})")


def split_fingerprint(test) -> str:
    """sha256 (first 16 hex digits) of a test split's arrays, rounded to 1e-6 so that the last
    bits of a platform's floating point don't change it."""
    digest = hashlib.sha256()
    for key in sorted(test):
        digest.update(key.encode())
        digest.update(np.round(np.asarray(test[key], np.float64), 6).tobytes())
    return digest.hexdigest()[:16]


def ratio_interval(ours, other, draws: int = 20000, level: float = 0.90, seed: int = 0) -> dict:
    """Ratio of two rows' mean CDs over their seeds and test buildings, with a bootstrap interval.

    Parameters
    ----------
    ours, other : array_like, shape (n_seeds, n_buildings)
        Per-building missing-region CDs of each trained seed of a row, on the same test
        buildings in the same order (the seed counts may differ).
    draws : int
        Bootstrap draws.
    level : float
        Central share of the draws the interval holds.
    seed : int
        Seed of the resampling.

    Returns
    -------
    dict
        ``ratio`` (mean of ``ours`` over its seeds and buildings / the same of ``other``),
        ``low`` and ``high`` (the interval), ``share_below_1`` (share of draws in which ours
        has the lower mean) and the seed counts.

    Notes
    -----
    Two levels, because both vary: the buildings are drawn with replacement once a draw, the
    same for both rows (the rows are paired on them), and each row's seeds are drawn with
    replacement within that row. With few seeds the seed level understates the spread (a
    bootstrap over k values has a variance (k - 1) / k of theirs), so read the interval as
    narrow rather than conservative.
    """
    ours, other = np.atleast_2d(np.asarray(ours, float)), np.atleast_2d(np.asarray(other, float))
    if ours.shape[1] != other.shape[1]:
        raise ValueError(f"rows measured on different test sets: {ours.shape[1]} and {other.shape[1]} buildings")
    rng = np.random.default_rng(seed)
    n_buildings = ours.shape[1]
    building_weights = _draw_counts(rng, draws, n_buildings)
    means = []
    for row in (ours, other):
        seed_weights = _draw_counts(rng, draws, len(row))
        means.append(np.einsum("ds,sn,dn->d", seed_weights, row, building_weights) / (len(row) * n_buildings))
    ratios = means[0] / means[1]
    tail = (1 - level) / 2
    return {"ratio": float(ours.mean() / other.mean()), "low": float(np.quantile(ratios, tail)),
            "high": float(np.quantile(ratios, 1 - tail)), "share_below_1": float(np.mean(ratios < 1)),
            "level": level, "seeds": [len(ours), len(other)], "draws": draws}


def _draw_counts(rng, draws: int, n: int) -> np.ndarray:
    """(draws, n): how often each of n items is drawn in each of `draws` resamples of size n."""
    picks = rng.integers(0, n, size=(draws, n))
    counts = np.zeros((draws, n))
    np.add.at(counts, (np.arange(draws)[:, None], picks), 1.0)
    return counts


def _run_cd(folder: Path, test) -> dict:
    """One trained run's missing-region CD (x1000) on the test set: mean, median and each
    building's (``cd_each``, in test order, for `ratio_interval`), with its seed, its best
    validation CD and the design choices it was trained with."""
    from training.train import load_generator

    generator = load_generator(folder / "best.pt")
    cds = _region_cds(generator, test)
    config = generator.config
    design = {"resolutions": config.resolutions, "fusion": config.fusion, "latent_norm": config.latent_norm, "fc_norm": config.fc_norm, "lr_warmup": config.lr_warmup, "attention": config.attention,
              "w_geo": config.w_geo}
    val = _val_cds(folder)
    return {"seed": int(config.seed), "cd": float(np.mean(cds)), "cd_median": float(np.median(cds)), "cd_each": [float(c) for c in cds], "run": folder.name,
            "best_val_cd": min(val) if val else None, "first_val_cd": val[0] if val else None, "design": design,
            "dead_v": dead_units(generator, test), "dead_v_init": dead_units_at_init(config, test), "width_v": config.fusion_width,
            "attention_use": attention_use(generator, test), "source": "measured", "measured": datetime.datetime.now(datetime.timezone.utc).date().isoformat()}


def attention_use(generator, samples) -> dict | None:
    """How far a run's gated attention moves the features it pools (None without attention).

    Each pooled layer l scales a point's features by 1 + g_l (N w - 1) (model.CMLP), with w the
    point's attention weight over the N points of its cloud and g_l the layer's learnt gate.
    Returns, over both resolutions and the stacked samples: the quantiles (1%, 50%, 99%) of N w,
    the gates, the range of that scale over the layers between N w's 1% and 99% quantiles (1 means
    the attention changes nothing), and the median over the clouds of the correlation of N w with
    the point's curvature (channel 3 of the input)."""
    import torch

    if generator.attention is None:
        return None
    nw, correlations, gates = [], [], []
    for key, encoder in zip(("high", "low", "lowest"), generator.encoders):
        x = torch.from_numpy(samples[key])
        with torch.no_grad():
            weights = generator.attention_weights(x).numpy() * x.shape[1]
        nw.append(weights.ravel())
        curvature = samples[key][..., 3]
        correlations += [np.corrcoef(w, c)[0, 1] for w, c in zip(weights, curvature) if np.ptp(c) > 0]
        if encoder.gates is not None:
            gates += encoder.gates.detach().numpy().tolist()
    q01, q50, q99 = np.quantile(np.concatenate(nw), [0.01, 0.5, 0.99])
    scales = [1 + g * (q - 1) for g in (gates or [1.0]) for q in (q01, q99)]
    return {"nw_quantiles": [float(q01), float(q50), float(q99)], "gates": [float(g) for g in gates],
            "scale_range": [float(min(scales)), float(max(scales))],
            "corr_curvature": float(np.median(correlations)) if correlations else None}


def _val_cds(folder) -> list:
    """A run's per-epoch validation CDs, in epoch order (empty without a log)."""
    import csv

    log = folder / "log.csv"
    if not log.exists():
        return []
    with open(log) as handle:
        return [float(row["val_cd"]) for row in csv.DictReader(handle)]


def real_rows(generators, config, limit=60):
    """Real roofs with the viewpoint crop: the cropped points are the truth."""
    from o3d_building.synthetic import Scan, crop_viewpoint

    files = sorted((DATA / "roofn3d").rglob("*.pts")) + sorted((DATA / "building3d" / "xyz").glob("*.xyz"))
    if not files:
        return {"note": f"{DATA} absent"}
    out = {}
    per_set = {"roofn3d": [], "building3d": []}
    for index, path in enumerate(files[:limit]):
        points = np.asarray(read_point_cloud(path).points)
        if len(points) < config.n_high:
            points = points[farthest_point_sample(points, config.n_high, seed=index)]
        points, _, _ = normalise(points)
        scan = Scan(points, np.zeros_like(points), np.zeros(len(points), dtype=np.int64))
        kept, removed = crop_viewpoint(scan, 0.25, seed=index)
        high, low = network_inputs(kept.points, config.n_high, config.n_low, seed=index)
        lowest = low[farthest_point_sample(low[:, :3], max(config.n_low // 2, 8), seed=index)]
        sample = {"high": high[None], "low": low[None], "lowest": lowest[None]}
        per_set["roofn3d" if "roofn3d" in str(path) else "building3d"].append((sample, removed.points))
    for set_name, items in per_set.items():
        if not items:
            continue
        out[set_name] = {}
        for variant in ("ours", "pfnet_like"):
            cds = []
            for sample, truth in items:
                fine = predict(generators[variant], sample)[0]
                gp, pg = region_metrics(fine, truth)
                cds.append(gp + pg)
            out[set_name][variant] = {"cd": float(np.mean(cds)), "n": len(cds)}
    return out


def robustness_rows(generators, config, n=100):
    from training.data import make_sample

    seeds = range(config.test_seed, config.test_seed + n)
    out = {"missing": {}, "noise": {}}
    for fraction in (0.10, 0.25, 0.40, 0.50):
        samples = [make_sample(config, s, fraction=fraction, mode="viewpoint") for s in seeds]
        out["missing"][f"{int(fraction * 100)}%"] = _cd_by_variant(generators, samples)
    for noise in (0.0, 0.005, 0.01, 0.02):
        samples = [make_sample(config, s, fraction=0.25, noise=noise, mode="viewpoint") for s in seeds]
        out["noise"][f"{noise * 100:g}%"] = _cd_by_variant(generators, samples)
    return out


def _cd_by_variant(generators, samples):
    stacked = {k: np.stack([s[k] for s in samples]) for k in samples[0]}
    result = {}
    for variant in ("ours", "pfnet_like"):
        result[variant] = float(np.mean(_region_cds(generators[variant], stacked)))
    return result


def _region_cds(generator, samples) -> list:
    """Missing-region CD (x1000) of each stacked sample's prediction."""
    fine = predict(generator, samples)
    return [sum(region_metrics(fine[k], samples["fine"][k])) for k in range(len(fine))]


def dead_units(generator, samples) -> int:
    """Units of the fused vector V (after its activation) that are not positive on any stacked
    sample, with the generator in the mode it is in: a run whose V died stays far behind (see
    TrainConfig.latent_norm)."""
    import torch

    seen = []
    handle = generator.fuse[-1].register_forward_hook(lambda module, inputs, output: seen.append(output))
    try:
        with torch.no_grad():
            generator(*(torch.from_numpy(samples[key]) for key in ("high", "low", "lowest")))
    finally:
        handle.remove()
    return int((~(seen[0] > 0).any(dim=0)).sum())


def dead_units_at_init(config, samples) -> int:
    """`dead_units` of a run's generator as initialised (its config's seed, batch statistics):
    the training start that decides how far a run gets without TrainConfig.latent_norm."""
    import torch

    from training.model import Generator

    torch.manual_seed(config.seed)
    return dead_units(Generator(config).train(), samples)


def speed_rows(generator, config, onnx_path: Path, runs=100):
    import onnxruntime as ort
    import torch

    from training.data import make_sample

    sample = make_sample(config, config.test_seed)
    high, low = sample["high"][None], sample["low"][None]
    options = ort.SessionOptions()
    options.intra_op_num_threads = 2
    session = ort.InferenceSession(str(onnx_path), options, providers=["CPUExecutionProvider"])
    ort_times, torch_times = [], []
    th, tl = torch.from_numpy(high), torch.from_numpy(low)
    for _ in range(10):
        session.run(["fine"], {"high": high, "low": low})
    for _ in range(runs):
        t = time.perf_counter()
        session.run(["fine"], {"high": high, "low": low})
        ort_times.append(time.perf_counter() - t)
        with torch.no_grad():
            t = time.perf_counter()
            generator(th, tl)
            torch_times.append(time.perf_counter() - t)
    return {"onnxruntime_ms_median": 1000 * statistics.median(ort_times), "torch_ms_median": 1000 * statistics.median(torch_times),
            "runs": runs, "batch": 1, "onnx_mb": onnx_path.stat().st_size / 1e6}


def main(argv=None) -> None:
    import torch

    from training.config import get_config
    from training.data import load_split
    from training.train import RUNS, load_generator

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--config", default="cpu")
    parser.add_argument("--diagnostic", nargs="*", default=[], metavar="RUN",
                        help="further runs under training/runs (e.g. a design change trained with train.py "
                             "--fusion), by name or quoted shell-style pattern, measured on the same test set in a "
                             "table of their own; one whose checkpoint is not here is carried from the record")
    parser.add_argument("--no-record", action="store_true",
                        help="carry nothing from the previous result: measure only the runs whose checkpoints are here")
    args = parser.parse_args(argv)
    torch.set_num_threads(2)
    config = get_config(args.config)
    present = [v for v in VARIANTS if (RUNS / f"{args.config}_{v}" / "best.pt").exists()]
    if "ours" not in present or "pfnet_like" not in present:
        raise SystemExit(f"needs training/runs/{args.config}_ours and _pfnet_like (training/train.py); found {present}")
    json_path = RESULTS / f"completion_{args.config}.json"
    record = None if args.no_record or not json_path.exists() else json.loads(json_path.read_text())
    here = sorted(folder.name for folder in RUNS.iterdir() if _finished(folder))
    diagnostic = _match_runs(args.diagnostic, here + [row["run"] for row in (record or {}).get("diagnostic", [])])
    generators = {v: load_generator(RUNS / f"{args.config}_{v}" / "best.pt") for v in present}
    test = load_split(config, "test")
    fingerprint = split_fingerprint(test)
    result = {"config": args.config, "n_test": len(test["high"]), "test_fingerprint": fingerprint,
              "table": table_rows(generators, test, config)}
    measured = {variant: [_run_cd(folder, test) for folder in folders] for variant, folders in seed_runs(args.config).items()}
    measured_diagnostic = {name: _run_cd(RUNS / name, test) for name in diagnostic if name in here}
    carried, reason = carry_record(record, [row for rows in measured.values() for row in rows]
                                   + list(measured_diagnostic.values()), fingerprint, set(here))
    result["record"] = {"carried": bool(carried), "reason": reason}
    seeds = {variant: list(rows) for variant, rows in measured.items()}
    for variant, row in carried.values():
        if variant is not None and row["seed"] not in {r["seed"] for r in seeds.get(variant, [])}:
            seeds.setdefault(variant, []).append(row)
    result["seeds"] = summarise_seeds(seeds)
    lost = [name for name in diagnostic if name not in measured_diagnostic and name not in carried]
    if lost:
        raise SystemExit(f"--diagnostic: no checkpoint training/runs/<run>/best.pt for {lost}, and the record was not "
                         f"carried ({reason})")
    if diagnostic:
        result["diagnostic"] = [measured_diagnostic[name] if name in measured_diagnostic else carried[name][1] for name in diagnostic]
    result["real"] = real_rows(generators, config)
    result["robustness"] = robustness_rows(generators, config)
    onnx_path = ROOT / "models" / f"{args.config}.onnx"
    if onnx_path.exists():
        result["speed"] = speed_rows(generators["ours"], config, onnx_path)
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / f"completion_{args.config}.json").write_text(json.dumps(result, indent=2) + "\n")
    (RESULTS / f"completion_{args.config}.md").write_text(render(result))
    print(render(result))


def _match_runs(patterns, names) -> list:
    """The run names matching each name or shell-style pattern, in order, each once."""
    matched, names = [], list(dict.fromkeys(names))  # a run both here and in the record is one run
    for pattern in patterns:
        hits = [name for name in names if fnmatch.fnmatchcase(name, pattern)]
        if not hits:
            raise SystemExit(f"--diagnostic: no run under training/runs and none in the record matches {pattern!r}")
        matched += [name for name in hits if name not in matched]
    return matched


def _run_label(m) -> str:
    """A run's name, and where its figures come from when not measured in this run."""
    if m.get("source") != "record":
        return m["run"]
    return f"{m['run']} (record{', measured ' + m['measured'] if 'measured' in m else ''})"


def _all_runs(result) -> list:
    """Every run row of a result measured in this run (seeds, then diagnostic runs)."""
    return [row for _, row in _run_rows(result) if row.get("source") != "record"]


def _milli(value) -> str:
    return "-" if value is None else f"{1000 * value:.2f}"


def _dead(m) -> str:
    """Dead units of V: at initialisation -> trained."""
    return f"{m['dead_v_init']} -> {m['dead_v']} of {m['width_v']}" if "dead_v" in m else "-"


def render(result) -> str:
    t = result["table"]
    lines = [f"# Completion benchmark ({result['config']} config)\n",
             f"`python benchmarks/completion.py --config {result['config']}`; {result['n_test']} held-out synthetic test buildings "
             "(seeds never seen in training), unit sphere, PF-Net convention (x1000); CD is the mean over the buildings, "
             "CD median its median.\n",
             "| model | Gt->Pre | Pre->Gt | CD | CD median | CD-L1 (whole) | F-score@1% | F-score@5% |",
             "|---|---|---|---|---|---|---|---|"]
    for variant in [v for v in VARIANTS if v in t]:
        m = t[variant]
        lines.append(f"| {variant} | {m['gt_pre']:.3f} | {m['pre_gt']:.3f} | {m['cd']:.3f} | {m.get('cd_median', float('nan')):.3f} "
                     f"| {m['cd_l1']:.2f} | {m['fscore']:.3f} | {m['fscore_5']:.3f} |")
    for name, label in (("no_prediction", "no prediction (input only)"), ("truth_missing_points", "truth's missing points (ceiling)")):
        m = t[name]
        lines.append(f"| {label} | - | - | - | - | {m['cd_l1']:.2f} | {m['fscore']:.3f} | {m['fscore_5']:.3f} |")
    lines.append(f"\nF-score@1% is bounded by the point spacing (about 0.02 of the radius here): the ceiling row, the input "
                 f"with the true missing points, scores {t['truth_missing_points']['fscore']:.3f} and no prediction "
                 f"{t['no_prediction']['fscore']:.3f}. F-score@5% is where the rows can differ.")
    lines.append(f"\nours / pfnet_like CD ratio, this table's runs (one seed a row): {t['ours']['cd'] / t['pfnet_like']['cd']:.3f} (mean), "
                 f"{t['ours']['cd_median'] / t['pfnet_like']['cd_median']:.3f} (median). The ratio over every trained seed is "
                 "in the next section; one seed a row does not settle it.\n")
    ours_each = np.array(t["ours"]["cd_each"])
    for variant in [v for v in VARIANTS if v in t and v != "ours"]:
        other = np.array(t[variant]["cd_each"])
        lines.append(f"- ours has the lower CD than {variant} on {np.mean(ours_each < other):.0%} of the test buildings")
    lines.append("")
    if "seeds" in result:
        seeds = result["seeds"]
        lines.append("## Training seeds (missing-region CD x1000 on the same test set)\n")
        lines.append("The table above is each row's run in `training/runs/<config>_<variant>`; here every trained seed "
                     "(weight initialisation and batch order; the data are the same), and each row's mean over them. "
                     "Dead units of V: units of the fused vector that are zero on every test building, as initialised "
                     "(batch statistics) -> trained.\n")
        record = result.get("record")
        if record and record["carried"]:
            lines.append("Runs marked \"record\" have no checkpoint here (training/runs/ is not kept from one machine to the "
                         "next): their figures are carried from the previous result, because "
                         f"{record['reason']} (`carry_record`). Without a date they were measured before 2026-12-15.\n")
        elif record:
            lines.append(f"Nothing was carried from the previous result: {record['reason']}.\n")
        lines.append("| model | seed | CD | CD median | best val CD (x1000) | first epoch's val CD (x1000) | dead units of V | run |\n"
                     "|---|---|---|---|---|---|---|---|")
        for variant in [v for v in VARIANTS if v in seeds]:
            for seed, m in seeds[variant]["seeds"].items():
                lines.append(f"| {variant} | {seed} | {m['cd']:.3f} | {m['cd_median']:.3f} | {_milli(m.get('best_val_cd'))} "
                             f"| {_milli(m.get('first_val_cd'))} | {_dead(m)} | {_run_label(m)} |")
        lines.append("\n| model | seeds | CD mean over seeds | sd |\n|---|---|---|---|")
        for variant in [v for v in VARIANTS if v in seeds]:
            lines.append(f"| {variant} | {len(seeds[variant]['seeds'])} | {seeds[variant]['cd_mean']:.3f} | {seeds[variant]['cd_sd']:.3f} |")
        ratios = {v: seeds[v]["ours_ratio"] for v in VARIANTS if "ours_ratio" in seeds.get(v, {})}
        if ratios:
            level = next(iter(ratios.values()))["level"]
            lines.append(f"\nours / each row: the ratio of mean CDs over all seeds and test buildings, with a {level:.0%} bootstrap "
                         "interval (`ratio_interval`: test buildings drawn with replacement, the same for both rows; each row's seeds "
                         "drawn with replacement; with few seeds the interval is on the narrow side). The targets: <= 0.75 against "
                         "pfnet_like, < 1 against each ablation.\n")
            lines.append(f"| ours / row | seeds (ours, row) | ratio | {level:.0%} interval | draws with ours lower |\n|---|---|---|---|---|")
            for variant, r in ratios.items():
                lines.append(f"| ours / {variant} | {r['seeds'][0]}, {r['seeds'][1]} | {r['ratio']:.3f} | {r['low']:.3f} - {r['high']:.3f} "
                             f"| {r['share_below_1']:.0%} |")
            lines.append("")
    used = [m for m in _all_runs(result) if m.get("attention_use")]
    if used:
        lines.append("## How much of the attention the runs take (runs measured now that have it)\n")
        lines.append("A pooled layer scales a point's features by 1 + g (N w - 1): w the point's attention weight, N the "
                     "cloud's points, g the layer's learnt gate (`attention_use`). Scale range: that factor over the layers, "
                     "between N w's 1% and 99% quantiles (1.00 - 1.00 would be no effect).\n")
        lines.append("| run | N w at 1% / 50% / 99% | gates (high, then low resolution) | scale range | corr(N w, curvature) |\n"
                     "|---|---|---|---|---|")
        for m in used:
            a = m["attention_use"]
            corr = "-" if a["corr_curvature"] is None else f"{a['corr_curvature']:.2f}"
            lines.append(f"| {m['run']} | {' / '.join(f'{q:.2f}' for q in a['nw_quantiles'])} | "
                         f"{', '.join(f'{g:+.2f}' for g in a['gates'])} | {a['scale_range'][0]:.2f} - {a['scale_range'][1]:.2f} | {corr} |")
        lines.append("")
    if result.get("diagnostic"):
        lines.append("## Diagnostic runs (design changes, not rows of the paper's table), CD x1000 on the same test set\n")
        lines.append("| run | seed | resolutions | fusion | latent_norm | fc_norm | lr_warmup | attention | w_geo | CD | CD median | best val CD (x1000) "
                     "| first epoch's val CD (x1000) | dead units of V |")
        lines.append("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
        for m in result["diagnostic"]:
            d = m["design"]
            lines.append(f"| {_run_label(m)} | {m['seed']} | {d['resolutions']} | {d['fusion']} | {d['latent_norm']} | {d['fc_norm']} | {d['lr_warmup']} | {d['attention']} | {d['w_geo']} "
                         f"| {m['cd']:.3f} | {m['cd_median']:.3f} | {_milli(m.get('best_val_cd'))} | {_milli(m.get('first_val_cd'))} | {_dead(m)} |")
        groups: dict = {}
        for m in result["diagnostic"]:
            groups.setdefault(tuple(m["design"].values()), []).append(m["cd"])
        lines.append("\n| design: resolutions, fusion, latent_norm, fc_norm, lr_warmup, attention, w_geo | runs | CD mean over them | sd |\n|---|---|---|---|")
        for design, cds in groups.items():
            sd = f"{np.std(cds, ddof=1):.3f}" if len(cds) > 1 else "-"
            lines.append(f"| {', '.join(map(str, design))} | {len(cds)} | {np.mean(cds):.3f} | {sd} |")
        lines.append("")
    lines.append("## Real roofs (25% viewpoint crop; the cropped points are the truth), CD x1000\n")
    lines.append("| set | n | ours | pfnet_like |\n|---|---|---|---|")
    for set_name, rows in result.get("real", {}).items():
        if isinstance(rows, dict) and "ours" in rows:
            lines.append(f"| {set_name} | {rows['ours']['n']} | {rows['ours']['cd']:.3f} | {rows['pfnet_like']['cd']:.3f} |")
    lines.append("\n## Robustness (100 test buildings, viewpoint crop), CD x1000\n")
    lines.append("| condition | ours | pfnet_like |\n|---|---|---|")
    for group, rows in result.get("robustness", {}).items():
        for level, values in rows.items():
            lines.append(f"| {group} {level} | {values['ours']:.3f} | {values['pfnet_like']:.3f} |")
    if "speed" in result:
        s = result["speed"]
        lines.append(f"\n## Speed (batch 1, median of {s['runs']} runs, 2 threads)\n")
        lines.append(f"onnxruntime {s['onnxruntime_ms_median']:.2f} ms, torch {s['torch_ms_median']:.2f} ms; ONNX file {s['onnx_mb']:.2f} MB\n")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
