"""The PPO model committed for paper-s2 (examples/models/ppo-paper-s2.zip, docs/rl.md): small, with
its card, and when flown it leaves its start for the mission UAVs' area. Needs torch (the safe
reader; CI does not install it, so this is skipped there)."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from relaysim.cli import cli
from relaysim.loading import find_scenario, load_scenario
from relaysim.results import load_results

from .conftest import ROOT

MODEL = ROOT / "examples" / "models" / "ppo-paper-s2.zip"


def test_the_model_is_small_and_its_card_says_how_it_was_trained():
    assert MODEL.stat().st_size < 1_000_000
    card = json.loads(MODEL.with_suffix(".json").read_text())
    assert card["env"] == "relaysim/PaperS2-v0" and card["decision_every_periods"] == 1000
    assert card["timesteps"] > 0 and card["seed"] == 0 and card["wall_s"] < 15 * 60


def test_flown_as_a_strategy_it_heads_for_the_mission_area(tmp_path):
    pytest.importorskip("torch")
    r = CliRunner().invoke(
        cli,
        ["run", "paper-s2", "--strategy", "policy", "--policy-model", str(MODEL), "--set",
         "strategy_params.policy.decision_every_periods=1000", "--set", "duration.control_periods=600000",
         "--set", "record.every_periods=10000", "--out", str(tmp_path), "-q"],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    xy = load_results(tmp_path, tables=("trace",)).trace[["relay_x_m", "relay_y_m"]].to_numpy()
    s = load_scenario(find_scenario("paper-s2"))
    area = np.mean([u.path.center_xy_m for u in s.mission_uavs], axis=0)  # (356.7, 3.3) km
    start = np.array(s.relay.start_xy_m)  # (150, 0) km: 207 km from the area
    before, after = np.linalg.norm(start - area), np.linalg.norm(xy[-1] - area)
    # 6,000 s at 25 m/s is at most 150 km: it must have spent most of it closing on the area
    assert before - after > 100_000
    assert np.linalg.norm(xy[-1] - start) > 100_000
