"""The training-cost benchmark (benchmarks/training_cost.py) on the tiny config."""

import importlib.util
from pathlib import Path

import pytest

pytest.importorskip("torch")

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "training_cost.py"
_spec = importlib.util.spec_from_file_location("training_cost_benchmark", _PATH)
training_cost = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(training_cost)


def test_projection_is_seconds_a_step_times_the_full_configs_steps():
    from training.config import get_config

    row = training_cost.step_seconds("tiny", steps=2, threads=1)
    tiny = get_config("tiny")
    assert row["step_s"] > 0 and row["steps"] == 2
    assert row["steps_per_epoch"] == tiny.n_train // tiny.batch
    assert row["run_h"] * 3600 == pytest.approx(row["step_s"] * row["steps_per_epoch"] * tiny.epochs)
    assert "| tiny | 128 | 8-16-32-64-128 | 8 |" in training_cost.render([row], threads=1)
