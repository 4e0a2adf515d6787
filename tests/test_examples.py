"""The README's runnable example (examples/mackey_glass.py) keeps doing what the README says."""

import importlib.util
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "mackey_glass.py"


def _load():
    spec = importlib.util.spec_from_file_location("mackey_glass_example", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_mackey_glass_example_learns(capsys):
    # measured 2026-12-14 (seeds 0-4: 0.024, 0.045, 0.030, 0.053, 0.035); the naive predictor
    # s(k+1) = s(k) scores 0.147 on the same samples
    nrmse = _load().main(seed=0)
    assert nrmse < 0.035
    assert "NRMSE" in capsys.readouterr().out


def test_mackey_glass_series_is_the_standard_one():
    s = _load().mackey_glass(600)
    assert s.shape == (600,)
    assert 0.2 < s.min() < 0.6 and 1.2 < s.max() < 1.5   # the tau = 17 attractor's range
