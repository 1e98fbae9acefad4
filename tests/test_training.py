"""Training code (torch): the tiny config trains, exports, and matches onnxruntime."""

from dataclasses import replace

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the train extra (torch) is not installed")
pytest.importorskip("onnx", reason="the train extra (onnx) is not installed")

from training.config import get_config  # noqa: E402
from training.data import load_split, make_sample  # noqa: E402
from training.export import export_onnx, onnx_max_difference  # noqa: E402
from training.model import Generator  # noqa: E402
from training.train import train  # noqa: E402


@pytest.fixture(scope="module")
def tiny():
    return get_config("tiny")


def test_sample_shapes_and_unit_sphere(tiny):
    sample = make_sample(tiny, 3)
    assert sample["high"].shape == (tiny.n_high, 4) and sample["low"].shape == (tiny.n_low, 4)
    assert sample["fine"].shape == (tiny.n_fine, 3) and sample["coarse"].shape == (tiny.n_coarse, 3)
    assert np.linalg.norm(sample["complete"], axis=1).max() <= 1.0 + 1e-6
    curvature = sample["high"][:, 3]
    assert curvature.min() == 0.0 and curvature.max() == 1.0


def test_splits_use_disjoint_seeds(tiny):
    from training.data import split_seeds

    train, val, test = (set(split_seeds(tiny, s)) for s in ("train", "val", "test"))
    assert not (train & val) and not (train & test) and not (val & test)


def test_tiny_training_lowers_the_loss(tiny, tmp_path):
    # The wall-clock budget is far above the ~10 s this takes, so that a loaded machine (the
    # test starved beside two training runs stopped after one epoch at 2 minutes) still runs
    # all six epochs: the test is of the loss, not of the speed.
    config = get_config("tiny", epochs=6, minutes=30.0)
    summary = train(config, tmp_path / "run", quiet=True)
    rows = (tmp_path / "run" / "log.csv").read_text().splitlines()[1:]
    rec = [float(r.split(",")[1]) for r in rows]
    assert summary["epochs"] == 6
    assert min(rec[-2:]) < rec[0]
    assert (tmp_path / "run" / "best.pt").exists() and (tmp_path / "run" / "curves.png").stat().st_size > 1000


def test_a_stopped_run_is_the_full_schedules_run_cut_at_that_epoch(tmp_path):
    """stop_epoch ends the run early without shortening its schedules: its epochs are the
    first epochs of the run that goes to the end (what a time budget would have cut)."""
    full = get_config("tiny", epochs=3, minutes=30.0)
    train(full, tmp_path / "full", quiet=True)
    summary = train(replace(full, stop_epoch=2), tmp_path / "stopped", quiet=True)
    rows = {name: [r.split(",")[1:6] for r in (tmp_path / name / "log.csv").read_text().splitlines()[1:]]
            for name in ("full", "stopped")}
    assert summary["epochs"] == 2 and len(rows["full"]) == 3
    assert rows["stopped"] == rows["full"][:2]


def test_a_resumed_run_ends_with_the_uninterrupted_runs_weights(tmp_path):
    """A run stopped after one epoch and resumed (from last.pt: weights, optimisers, both random
    states) ends where the run that never stopped does: the same log and the same weights."""
    full = get_config("tiny", epochs=3, minutes=30.0)
    train(full, tmp_path / "full", quiet=True)
    first = train(replace(full, stop_epoch=1), tmp_path / "resumed", quiet=True)
    assert first["epochs"] == 1 and not first["finished"]
    summary = train(full, tmp_path / "resumed", quiet=True, resume=True)
    assert summary["epochs"] == 3 and summary["finished"]
    logs = {name: [r.split(",")[1:6] for r in (tmp_path / name / "log.csv").read_text().splitlines()[1:]]
            for name in ("full", "resumed")}
    assert logs["resumed"] == logs["full"]
    weights = {name: torch.load(tmp_path / name / "last.pt", weights_only=False)["generator"] for name in ("full", "resumed")}
    assert all(torch.equal(weights["full"][k], weights["resumed"][k]) for k in weights["full"])


def test_a_run_resumes_only_with_its_own_config(tmp_path):
    config = get_config("tiny", epochs=2, minutes=30.0, stop_epoch=1)
    train(config, tmp_path / "run", quiet=True)
    with pytest.raises(ValueError, match="w_geo"):
        train(replace(config, w_geo=0.0, stop_epoch=None), tmp_path / "run", quiet=True, resume=True)
    done = train(replace(config, stop_epoch=None), tmp_path / "run", quiet=True, resume=True)
    assert done["epochs"] == 2 and done["finished"]
    # A finished run resumed trains nothing more.
    again = train(replace(config, stop_epoch=None), tmp_path / "run", quiet=True, resume=True)
    assert again["epochs"] == 2 and again["train_seconds"] < 1.0


def test_attention_is_a_distribution_and_deterministic_in_eval(tiny):
    torch.manual_seed(0)
    generator = Generator(tiny).eval()
    x = torch.rand(3, 50, 4)
    weights = generator.attention_weights(x)
    assert torch.all(weights >= 0)
    assert torch.allclose(weights.sum(dim=1), torch.ones(3), atol=1e-6)
    assert torch.equal(generator.attention_weights(x), weights)
    generator.train()
    assert not torch.equal(generator.attention_weights(x), generator.attention_weights(x))  # Gumbel noise


def test_onnx_matches_torch_at_two_batch_sizes_and_point_counts(tiny, tmp_path):
    import onnxruntime as ort

    torch.manual_seed(1)
    generator = Generator(tiny).eval()
    path = tmp_path / "tiny.onnx"
    export_onnx(generator, path, torch.rand(2, tiny.n_high, 4), torch.rand(2, tiny.n_low, 4))
    rng = np.random.default_rng(0)
    for batch in (1, 5):
        for n_high, n_low in ((tiny.n_high, tiny.n_low), (200, 90)):
            high = rng.random((batch, n_high, 4), dtype=np.float32)
            low = rng.random((batch, n_low, 4), dtype=np.float32)
            assert onnx_max_difference(path, generator, high, low) <= 1e-4
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    high = rng.random((1, tiny.n_high, 4), dtype=np.float32)
    low = rng.random((1, tiny.n_low, 4), dtype=np.float32)
    first = session.run(["fine"], {"high": high, "low": low})[0]
    again = session.run(["fine"], {"high": high, "low": low})[0]
    np.testing.assert_array_equal(first, again)  # no Gumbel noise in the graph
    import onnx

    ops = {node.op_type for node in onnx.load(str(path)).graph.node}
    assert not ops & {"RandomUniform", "RandomUniformLike", "RandomNormal", "RandomNormalLike", "Multinomial"}


def test_cached_split_is_reused(tiny):
    first = load_split(tiny, "val")
    again = load_split(tiny, "val")
    np.testing.assert_array_equal(first["high"], again["high"])


def test_split_generated_in_processes_equals_serial(tiny):
    serial = load_split(tiny, "val", cache=False, workers=1)
    parallel = load_split(tiny, "val", cache=False, workers=2)
    assert serial.keys() == parallel.keys()
    for key in serial:
        np.testing.assert_array_equal(serial[key], parallel[key])


def test_gated_attention_starts_as_the_unweighted_encoder(tiny):
    torch.manual_seed(2)
    generator = Generator(tiny).eval()
    assert tiny.attention_gate
    high, low = torch.rand(2, tiny.n_high, 4), torch.rand(2, tiny.n_low, 4)
    before = generator(high, low)[1]
    with torch.no_grad():
        for p in generator.attention.parameters():
            p.add_(torch.randn_like(p))
    assert torch.allclose(generator(high, low)[1], before, atol=1e-6)  # gates at 0: attention has no effect yet
    with torch.no_grad():
        generator.encoders[0].gates.fill_(1.0)
    assert not torch.allclose(generator(high, low)[1], before, atol=1e-6)


def test_train_cli_overrides_reach_the_config(monkeypatch, tmp_path):
    """train.py --fusion / --resolutions (diagnostic runs) train the design they name."""
    import training.train as train_module

    seen = {}
    monkeypatch.setattr(train_module, "RUNS", tmp_path)
    monkeypatch.setattr(train_module, "train", lambda config, out_dir, quiet=False, resume=False: seen.update(config=config, out=out_dir, resume=resume) or {})
    train_module.main(["--config", "tiny", "--variant", "ours", "--fusion", "mlp", "--seed", "3", "--run", "diag"])
    config = seen["config"]
    assert (config.fusion, config.resolutions, config.attention, config.seed) == ("mlp", 2, True, 3)
    assert seen["out"] == tmp_path / "diag" and seen["resume"] is False
    coarse, fine = Generator(config).eval()(torch.rand(2, config.n_high, 4), torch.rand(2, config.n_low, 4))
    assert coarse.shape == (2, config.n_coarse, 3) and fine.shape == (2, config.n_fine, 3)


def test_checkpoint_from_before_the_latent_norm_loads_as_trained(tiny, tmp_path):
    """Runs saved before TrainConfig.latent_norm, fc_norm and lr_warmup existed have no such
    keys: they were trained without them, and must load (and predict) as that design."""
    from training.train import load_generator

    torch.manual_seed(4)
    old = Generator(replace(tiny, latent_norm=False)).eval()
    saved = tiny.to_dict()
    del saved["fc_norm"], saved["lr_warmup"], saved["latent_norm"]
    torch.save({"state_dict": old.state_dict(), "config": saved, "epoch": 0}, tmp_path / "best.pt")
    loaded = load_generator(tmp_path / "best.pt")
    assert (loaded.config.latent_norm, loaded.config.fc_norm, loaded.config.lr_warmup) == (False, False, 0.0)
    assert tiny.latent_norm
    high, low = torch.rand(2, tiny.n_high, 4), torch.rand(2, tiny.n_low, 4)
    assert torch.equal(loaded(high, low)[1], old(high, low)[1])


def test_fc_norm_puts_a_norm_in_each_fully_connected_layer(tiny):
    generator = Generator(replace(tiny, fc_norm=True))
    heads = (generator.fuse, generator.coarse, generator.detail)
    assert all(any(isinstance(m, torch.nn.BatchNorm1d) for m in head) for head in heads)
    assert not any(isinstance(m, torch.nn.BatchNorm1d) for m in Generator(tiny).fuse)


def test_learning_rate_warms_up_then_follows_torchs_cosine(tiny):
    from training.train import learning_rate_scale

    config, batches = replace(tiny, epochs=8, lr_warmup=1.0, lr_final=0.05), 10
    first = [learning_rate_scale(config, step, batches) for step in range(batches)]
    assert np.allclose(first, np.arange(1, batches + 1) / batches)  # linear over the first epoch
    # After the warm-up (and without one), epoch by epoch as torch's CosineAnnealingLR.
    opt = torch.optim.SGD([torch.zeros(1, requires_grad=True)], lr=1.0)
    cosine = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=config.epochs, eta_min=config.lr_final)
    for epoch in range(config.epochs):
        expected = opt.param_groups[0]["lr"]
        for step in range(epoch * batches, (epoch + 1) * batches):
            assert learning_rate_scale(replace(config, lr_warmup=0.0), step, batches) == pytest.approx(expected)
            if epoch >= 1:
                assert learning_rate_scale(config, step, batches) == pytest.approx(expected)
        opt.step()
        cosine.step()


def test_latent_norm_leaves_no_unit_of_v_off_for_every_building(tiny):
    """Without the norm, V's inputs (max-pooled, all positive, alike from building to building)
    put a unit of V either on for every building or off for every one, and an off unit never
    learns; the norm centres each input feature over the batch."""
    config = replace(get_config("tiny"), widths=(16, 32, 64, 128, 256), fusion_width=256)
    batch = load_split(tiny, "train")
    high, low = torch.from_numpy(batch["high"]), torch.from_numpy(batch["low"])
    dead = {}
    for norm in (False, True):
        counts = []
        for seed in range(3):
            torch.manual_seed(seed)
            generator = Generator(replace(config, latent_norm=norm)).train()
            seen = []
            generator.fuse[-1].register_forward_hook(lambda module, inputs, output: seen.append(output))
            with torch.no_grad():
                generator(high, low)
            counts.append(int((~(seen[0] > 0).any(dim=0)).sum()))
        dead[norm] = counts
    assert max(dead[True]) == 0 and max(dead[False]) > 0


def test_real_roof_samples_train_on_the_tuning_halves_and_test_on_the_held_out_ones():
    """A real_roofs config's splits draw from disjoint real buildings: the tuning halves train
    and validate, the held-out halves (what the benchmarks report as held out) are its test."""
    from training import data

    from .conftest import shared_folder

    shared_folder("building3d")
    files = {split: set(data.real_roof_files(split)) for split in ("train", "val", "test")}
    assert files["train"] and files["val"] and files["test"]
    assert not (files["train"] & files["val"]) and not (files["train"] | files["val"]) & files["test"]
    b3d = sorted((data.SHARED / "building3d" / "xyz").glob("*.xyz"))
    assert set(b3d[len(b3d) // 2:]) <= files["test"] and not set(b3d[:len(b3d) // 2]) & files["test"]
    config = get_config("cpu_roof", n_points=512, n_high=128, n_low=64, n_coarse=16, n_fine=64, real_roofs=1.0)
    sample = make_sample(config, 5)
    assert sample["high"].shape == (128, 4) and sample["fine"].shape == (64, 3)
    # Normalised on the kept points (the runtime's frame): their sphere is the unit one.
    assert np.linalg.norm(sample["high"][:, :3], axis=1).max() <= 1.0 + 1e-5
    # An airborne roof: the truth's normals were turned up, and the sample is a turned copy of
    # a real roof, not of a synthetic building (another seed gives another roof or turn).
    assert np.all(sample["fine_normals"][:, 2] >= -1e-6)
    assert not np.allclose(make_sample(config, 6)["fine"], sample["fine"])
    assert np.array_equal(make_sample(config, 5)["fine"], sample["fine"])


def test_whole_samples_put_the_truth_on_the_input_and_leave_other_configs_as_they_were():
    """``whole_share``: a sample left whole (a real roof, or a synthetic airborne scan) has its
    truth on the scanned roof itself, within the input's spacing; a crop's truth lies where
    the input has no points. With the share 0 the samples are those drawn before it existed."""

    from .conftest import shared_folder

    shared_folder("building3d")
    small = dict(n_points=512, n_high=128, n_low=64, n_coarse=16, n_fine=64)

    def gap(sample):
        # Median distance from a truth point to the nearest input point (unit-sphere frame).
        d = np.linalg.norm(sample["fine"][:, None, :] - sample["high"][None, :, :3], axis=2)
        return float(np.median(d.min(axis=1)))

    for real in (1.0, 0.0):
        whole = get_config("cpu_roof", real_roofs=real, whole_share=1.0, **small)
        cropped = get_config("cpu_roof", real_roofs=real, whole_share=0.0, **small)
        assert gap(make_sample(whole, 5)) < 0.05 < gap(make_sample(cropped, 5))
        truth = make_sample(whole, 5)
        assert truth["fine"].shape == (64, 3) and np.all(np.isfinite(truth["fine_normals"]))
    assert get_config("cpu_roof").whole_share == 0.0 and get_config("cpu_roof_whole").whole_share == 0.25


def test_a_run_export_carries_that_runs_own_training(monkeypatch, tmp_path):
    """export.py --run writes the exported run's epochs and best validation CD into the card
    (its ``training`` entry is the config's four rows, which a --run export is none of)."""
    import json

    import training.export as export_module

    runs, models = tmp_path / "runs", tmp_path / "models"
    summary = train(get_config("tiny", epochs=2, minutes=30.0), runs / "tiny_other", quiet=True)
    monkeypatch.setattr(export_module, "RUNS", runs)
    monkeypatch.setattr(export_module, "MODELS", models)
    export_module.main(["--config", "tiny", "--run", "tiny_other", "--name", "other"])
    card = json.loads((models / "other.json").read_text())
    assert card["run"]["folder"] == "tiny_other" and card["run"]["epochs"] == summary["epochs"] == 2
    assert card["run"]["best_val_cd"] == pytest.approx(summary["best_val_cd"], rel=1e-5)
    assert card["training"]["ours"] == {}  # no tiny_ours run here: the config's rows are not this run
