"""One name, one configuration: the identity hashes, the folder's refusal of a second
configuration under one name, ``--set`` naming, stale sweep runs, and the comparison table's
advantage ratio and oracle flag."""

from __future__ import annotations

import json
import shutil
import warnings

import pandas as pd
import pytest
import yaml

from relaysim.engine import simulate
from relaysim.errors import ResultsError
from relaysim.experiment import compare_table, paired_table
from relaysim.identity import config_hash, model_hash
from relaysim.results import ResultsWarning, load_results
from relaysim.scenario import scenario_from_dict
from tests.conftest import register_plugins, run_cli


def _doc(d):
    return scenario_from_dict(d).model_dump(mode="json")


def test_the_model_hash_ignores_what_is_not_the_model(tiny_dict):
    base = _doc(tiny_dict)
    same = {
        **tiny_dict,
        "name": "other",
        "description": "words",
        "seed": 99,
        "strategy": "fixed",
        "mode": "event",
        "record": {"every_periods": 3},
        "strategy_params": {"fixed": {"radius_m": 9000.0}},
    }
    assert model_hash(_doc(same)) == model_hash(base)
    # capf's configuration ignores the parameters given for fixed, but not its own.
    assert config_hash(_doc(same), "capf") == config_hash(base, "capf")
    assert config_hash(_doc(same), "fixed") != config_hash(base, "fixed")
    for key, value in (("channel", {"k_factor_gs_db": 3.0}), ("duration", {"control_periods": 2001})):
        changed = {**tiny_dict, key: value}
        assert model_hash(_doc(changed)) != model_hash(base), key


def test_a_second_configuration_under_one_name_is_refused_and_nothing_is_lost(tiny, tiny_dict, tmp_path):
    simulate(tiny, out_dir=tmp_path)
    simulate(tiny, strategy="fixed", out_dir=tmp_path)  # the same configuration: fine
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file() and ".relaysim" not in p.parts}
    other = scenario_from_dict({**tiny_dict, "channel": {"k_factor_gs_db": 3.0}})
    with pytest.raises(ResultsError) as refused:
        simulate(other, strategy="fixed", seed=4, out_dir=tmp_path)
    message = str(refused.value)
    assert "\n" not in message and "scenario 'tiny' there holds runs of another model" in message
    assert "channel.k_factor_gs_db: 3.0 there, 12.0 here" not in message  # the order: there = stored
    assert "channel.k_factor_gs_db: 12.0 there, 3.0 here" in message
    after = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file() and ".relaysim" not in p.parts}
    assert after == before
    # The same strategy with other parameters is another configuration too.
    params = scenario_from_dict({**tiny_dict, "strategy_params": {"fixed": {"radius_m": 9000.0}}})
    with pytest.raises(ResultsError, match="strategy 'fixed' with other parameters"):
        simulate(params, strategy="fixed", seed=5, out_dir=tmp_path)
    # Parameters of a strategy that did not run here do not matter.
    simulate(params, strategy="capf", seed=5, out_dir=tmp_path)


def test_a_run_written_before_the_hashes_is_checked_from_its_stored_scenario(tiny, tiny_dict, tmp_path):
    simulate(tiny, out_dir=tmp_path)
    manifest = next((tmp_path / "runs").rglob("manifest.json"))
    doc = json.loads(manifest.read_text())
    for key in ("model_hash", "config_hash"):
        del doc[key]
    manifest.write_text(json.dumps(doc))
    shutil.rmtree(tmp_path / ".relaysim" / "models")
    other = scenario_from_dict({**tiny_dict, "relay": {**tiny_dict["relay"], "speed_mps": 30.0}})
    with pytest.raises(ResultsError, match=r"relay.speed_mps: 25.0 there, 30.0 here"):
        simulate(other, seed=8, out_dir=tmp_path)


def test_deleted_runs_free_the_name(tiny, tiny_dict, tmp_path):
    simulate(tiny, out_dir=tmp_path)
    for table in ("trace", "links", "summary", "link_summary", "runs"):
        shutil.rmtree(tmp_path / table)
    other = scenario_from_dict({**tiny_dict, "channel": {"k_factor_gs_db": 3.0}})
    simulate(other, out_dir=tmp_path)  # the claim was stale: the manifests decide


def test_set_overrides_store_another_configuration_under_its_own_name(tiny_file, tmp_path):
    out = str(tmp_path / "o")
    first = run_cli("run", str(tiny_file), "--out", out, "--set", "channel.k_factor_gs_db=3")
    again = run_cli("run", str(tiny_file), "--out", out, "-s", "fixed", "--set", "channel.k_factor_gs_db=3")
    plain = run_cli("run", str(tiny_file), "--out", out, "-q", "--set", "record.every_periods=20")
    named = run_cli(
        "run", str(tiny_file), "--out", out, "-q", "--set", "name=k3", "--set", "channel.k_factor_gs_db=3"
    )
    assert all(p.returncode == 0 for p in (first, again, plain, named)), first.stderr + again.stderr
    names = sorted(p.name for p in (tmp_path / "o" / "summary").iterdir())
    derived = [n for n in names if n.startswith("scenario=tiny.")]
    # k = 3 dB twice (two strategies, one name); record settings are not the model; a chosen name.
    assert names == sorted(["scenario=k3", "scenario=tiny", *derived]) and len(derived) == 1
    name = derived[0].removeprefix("scenario=")
    assert f"stored as scenario '{name}'" in first.stderr and f"stored as scenario '{name}'" in again.stderr
    summary = pd.read_parquet(tmp_path / "o" / "summary")
    assert summary.groupby("scenario").model_hash.nunique().max() == 1
    ks = summary.groupby("scenario").model_hash.first()
    assert ks[name] == ks["k3"] != ks["tiny"]


def test_reading_a_folder_of_mixed_configurations_never_averages_silently(tiny, tiny_dict, tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    simulate(tiny, out_dir=a)
    simulate(tiny, strategy="fixed", out_dir=a)
    other = scenario_from_dict({**tiny_dict, "channel": {"k_factor_gs_db": 3.0}})
    simulate(other, strategy="fixed", seed=4, out_dir=b)
    # Merged by hand, as an older relaysim let happen.
    for table in ("summary", "trace", "runs"):
        shutil.copytree(b / table, a / table, dirs_exist_ok=True)
    with pytest.raises(ResultsError, match="holds runs of 2 configurations"):
        compare_table(a, "tiny", ["fixed", "capf"], [3, 4])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        load_results(a)
    assert any("2 configurations" in str(w.message) and w.category is ResultsWarning for w in caught)


def test_advantage_is_over_the_periods_both_recorded():
    # fixed was lost after tick 40: it has ticks 0..40; capf beats it at 10 and 30 of those and
    # recorded 100 ticks. Counted over common ticks: 2 / 5, over 5 periods (not 2 / 10).
    summary = pd.DataFrame(
        {
            "strategy": ["fixed", "capf"],
            "seed": [1, 1],
            "mean_throughput_bps": [1.0, 2.0],
            "oracle": [False, False],
        }
    )
    ticks = list(range(0, 100, 10))
    trace = pd.DataFrame(
        {
            "strategy": ["fixed"] * 5 + ["capf"] * 10,
            "seed": [1] * 15,
            "tick": ticks[:5] + ticks,
            "throughput_bps": [5, 5, 5, 5, 5] + [4, 6, 5, 6, 4] + [9] * 5,
        }
    )
    table = paired_table(summary, trace, ["fixed", "capf"]).set_index("strategy")
    assert table.loc["capf", "advantage_ratio"] == pytest.approx(2 / 5)
    assert table.loc["capf", "advantage_ticks"] == 5 and table.loc["fixed", "advantage_ticks"] == 5


def test_the_oracle_is_flagged_in_the_comparison(tiny_file, tmp_path):
    done = run_cli(
        "compare", str(tiny_file), "--strategies", "static-best,fixed", "-r", "2", "-j", "1",
        "--out", str(tmp_path / "o"), "-q",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "static-best *" in done.stdout and "* oracle: knows the mission UAVs' future paths" in done.stdout
    assert "fixed *" not in done.stdout
    table = pd.read_parquet(tmp_path / "o" / "compare" / "tiny.parquet").set_index("strategy")
    assert table.oracle.to_dict() == {"static-best": True, "fixed": False}


PLUGIN = """
import math

from relaysim.strategy import Decision, Strategy


class Turn(Strategy):
    name = "turn"

    def decide(self, obs):
        a = math.atan2(obs.heading[1], obs.heading[0]) + TURN
        return Decision(heading=(math.cos(a), math.sin(a)))


TURN = 0.001
"""


def test_a_resumed_sweep_reruns_what_the_code_or_options_made_stale(tiny_dict, tmp_path, monkeypatch):
    register_plugins(tmp_path, "turn_plugin", PLUGIN, {"turn": "Turn"}, monkeypatch)
    (tmp_path / "base.yaml").write_text(yaml.safe_dump({**tiny_dict, "duration": {"control_periods": 300}}))
    sweep = {"base": "base.yaml", "strategies": ["turn", "fixed"], "replications": 2}
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(sweep))
    args = ("sweep", str(tmp_path / "s.yaml"), "--out", str(tmp_path / "o"), "-q", "-j", "1")
    assert run_cli(*args).returncode == 0
    again = run_cli(*args)
    assert again.returncode == 0 and "done 0, skipped 4 (complete)" in again.stdout
    (tmp_path / "turn_plugin.py").write_text(PLUGIN.replace("TURN = 0.001", "TURN = 0.002"))
    fixed = run_cli(*args)
    assert fixed.returncode == 0, fixed.stderr
    assert "4 runs (2 already complete, 2 stale: run again)" in fixed.stdout
    assert "done 2, skipped 2 (complete)" in fixed.stdout and "the code changed (2)" in fixed.stdout
    summary = pd.read_parquet(tmp_path / "o" / "summary")
    assert summary.code_hash.nunique() == 2  # the plugin's and relaysim's own strategy's


def test_another_policy_makes_a_sweep_run_stale(tiny_dict, tmp_path):
    (tmp_path / "base.yaml").write_text(yaml.safe_dump({**tiny_dict, "duration": {"control_periods": 300}}))
    (tmp_path / "s.yaml").write_text(yaml.safe_dump({"base": "base.yaml", "strategies": ["policy"]}))
    args = ("sweep", str(tmp_path / "s.yaml"), "--out", str(tmp_path / "o"), "-q", "-j", "1")
    assert run_cli(*args, "--policy", "tests.rl_policies:straight").returncode == 0
    same = run_cli(*args, "--policy", "tests.rl_policies:straight")
    assert "done 0, skipped 1" in same.stdout, same.stdout + same.stderr
    other = run_cli(*args, "--policy", "tests.rl_policies:left_half")
    assert "the command-line options changed (1)" in other.stdout, other.stdout + other.stderr
