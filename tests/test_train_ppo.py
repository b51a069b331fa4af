"""examples/train_ppo.py runs end to end for a few hundred steps, and its model is compared
through the safe reader (when stable-baselines3 is installed; CI does not install torch, so it
is skipped there)."""

import json
import sys

import pandas as pd
import pytest

from .conftest import ROOT

pytest.importorskip("stable_baselines3")
pytest.importorskip("gymnasium")


def test_train_ppo_example_trains_saves_and_compares(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "examples"))
    import train_ppo

    out = tmp_path / "ppo"
    code = train_ppo.main(
        ["--timesteps", "256", "--envs", "1", "--replications", "2", "--compare-periods", "3000",
         "--out", str(out)]
    )  # fmt: skip
    assert code == 0
    assert (out / "ppo_relay.zip").is_file()
    card = json.loads((out / "ppo_relay.json").read_text())
    assert card["env"] == "relaysim/PaperS2-v0" and card["scenario"] == "paper-s2"
    assert card["decision_every_periods"] == 1000 and card["gamma"] == 0.999
    assert card["timesteps"] == 256 and card["wall_s"] > 0
    summary = pd.read_parquet(out / "results" / "summary")
    assert sorted(set(summary.strategy)) == ["capf", "fixed", "policy"]
    options = summary[summary.strategy == "policy"].strategy_options.iloc[0]
    assert "ppo_relay.zip" in options
    assert "trust_policy_model" not in options  # read as data, never unpickled (docs/security.md)
    assert sys.modules.get("stable_baselines3") is not None
