"""The completion benchmark's seed statistics (benchmarks/completion.py: ratio_interval)."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "completion.py"
_spec = importlib.util.spec_from_file_location("completion_benchmark", _PATH)
completion = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(completion)


def test_ratio_of_a_row_scaled_by_a_constant_is_that_constant_in_every_draw():
    rng = np.random.default_rng(1)
    other = rng.gamma(2.0, 5.0, size=(1, 200))
    result = completion.ratio_interval(0.7 * other, other, draws=2000)
    assert result["ratio"] == pytest.approx(0.7)
    assert result["low"] == pytest.approx(0.7) and result["high"] == pytest.approx(0.7)
    assert result["share_below_1"] == 1.0


def test_seed_spread_widens_the_interval_and_equal_rows_straddle_one():
    rng = np.random.default_rng(2)
    buildings = rng.gamma(2.0, 5.0, size=200)
    # Same buildings, seeds that shift the whole row by up to +-20%: the ratio's interval must
    # hold 1 and be wider than with seeds that agree.
    spread = buildings * rng.uniform(0.8, 1.2, size=(4, 1))
    agree = np.tile(buildings, (4, 1))
    wide = completion.ratio_interval(spread, spread[::-1], draws=4000)
    narrow = completion.ratio_interval(agree, agree, draws=4000)
    assert wide["low"] < 1 < wide["high"]
    assert 0.2 < wide["share_below_1"] < 0.8
    assert wide["high"] - wide["low"] > 10 * (narrow["high"] - narrow["low"])
    assert wide["seeds"] == [4, 4]


def test_ratio_interval_is_seeded_and_refuses_different_test_sets():
    rng = np.random.default_rng(3)
    a, b = rng.gamma(2.0, 5.0, size=(3, 50)), rng.gamma(2.0, 5.0, size=(2, 50))
    assert completion.ratio_interval(a, b, seed=5) == completion.ratio_interval(a, b, seed=5)
    with pytest.raises(ValueError, match="different test sets"):
        completion.ratio_interval(a, b[:, :40])
