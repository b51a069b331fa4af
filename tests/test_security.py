"""Scenario, sweep and stored-run files are data: they cannot make relaysim import or run code.
Importing ``module:attr`` is something a person asks for on the command line."""

import json
import os
import pickle
import sys
import textwrap

import pytest
import yaml

from relaysim.engine import simulate
from relaysim.errors import ScenarioError, StrategyLoadError, StrategyRuntimeError
from relaysim.experiment import plan_sweep
from relaysim.loading import find_scenario
from relaysim.scenario import load_scenario
from relaysim_strategies.policy import load_model
from relaysim_strategies.sb3_safe import pickle_globals, pickled_reference

from .conftest import run_cli
from .model_files import Opener, data_json, model_zip, reference, torch_file


def hostile(tmp_path, tiny_dict):
    """A scenario that, if names could import, would run a shell command."""
    marker = tmp_path / "PWNED"
    doc = {
        **tiny_dict,
        "strategy": "os:system",
        "strategy_params": {"os:system": {"command": f"touch {marker}"}},
    }
    path = tmp_path / "hostile.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path, marker


def test_a_scenario_file_cannot_name_a_module(tmp_path, tiny_dict):
    path, marker = hostile(tmp_path, tiny_dict)
    with pytest.raises(ScenarioError, match=r"strategy: 'os:system' would import code"):
        load_scenario(path)
    for command in (["validate", str(path)], ["run", str(path), "--out", str(tmp_path / "o")]):
        done = run_cli(*command)
        assert done.returncode == 1 and "would import code" in done.stderr
        assert "--strategy os:system" in done.stderr and "Traceback" not in done.stderr
    assert not marker.exists() and not (tmp_path / "o").exists()


def test_strategy_params_keys_cannot_name_a_module(tmp_path, tiny_dict):
    tiny_dict["strategy_params"] = {"os:system": {"command": "true"}}
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(tiny_dict))
    with pytest.raises(ScenarioError, match=r"strategy_params\.os:system: 'os:system' would import code"):
        load_scenario(path)


def test_an_override_cannot_name_a_module(tiny_file):
    with pytest.raises(ScenarioError, match="would import code"):
        load_scenario(tiny_file, ["strategy=os:system"])


def test_a_sweep_file_cannot_name_a_module(tmp_path, tiny_file):
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(yaml.safe_dump({"base": str(tiny_file), "strategies": ["capf", "os:system"]}))
    with pytest.raises(ScenarioError, match="would import code"):
        plan_sweep(sweep)
    sweep.write_text(
        yaml.safe_dump({"base": str(tiny_file), "strategies": ["capf"], "set": ["strategy=os:system"]})
    )
    with pytest.raises(ScenarioError, match="would import code"):
        plan_sweep(sweep)


PLUGIN = textwrap.dedent('''
    from relaysim.strategy import Decision

    class East:
        """Fly east."""
        name = "east"
        def reset(self, ctx):
            pass
        def decide(self, obs):
            return Decision((1.0, 0.0))
''')


def test_a_module_strategy_asked_for_on_the_command_line_runs_and_reruns(tmp_path, tiny_file):
    (tmp_path / "cmdplug.py").write_text(PLUGIN)
    env = {**__import__("os").environ, "PYTHONPATH": str(tmp_path)}
    out = tmp_path / "out"
    done = run_cli("run", str(tiny_file), "--strategy", "cmdplug:East", "--out", str(out), "-q", env=env)
    assert done.returncode == 0, done.stderr
    stored = next(out.glob("runs/**/scenario.json"))
    assert json.loads(stored.read_text())["strategy"] == "cmdplug:East"
    # The stored file is data: re-running it needs the person to ask for the import again.
    refused = run_cli("run", str(stored), "--out", str(tmp_path / "again"), "-q", env=env)
    assert refused.returncode == 1 and "--strategy cmdplug:East" in refused.stderr
    again = run_cli(
        "run", str(stored), "--strategy", "cmdplug:East", "--out", str(tmp_path / "again"), "-q", env=env
    )
    assert again.returncode == 0, again.stderr


def test_compare_with_a_module_strategy(tmp_path, tiny_file):
    (tmp_path / "cmpplug.py").write_text(PLUGIN)
    env = {**__import__("os").environ, "PYTHONPATH": str(tmp_path)}
    done = run_cli(
        "compare", str(tiny_file), "--strategies", "fixed,cmpplug:East", "-r", "2", "--jobs", "1",
        "--out", str(tmp_path / "c"), "-q", env=env,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "cmpplug:East" in done.stdout and "fixed" in done.stdout


# --------------------------------------------------------------------------- policy model files
# A --policy-model file is data: it is read without unpickling (strategies/sb3_safe.py), and a
# file that needs unpickling is refused unless the command line says --trust-policy-model.
# These tests need neither torch nor stable-baselines3 (they block torch where it matters).


def run_policy(tmp_path, *args: str, out: str = "o"):
    """``relaysim run`` of a 300-period tiny scenario with the policy strategy and ``args``
    (modules written into ``tmp_path`` are importable)."""
    from .conftest import TINY

    scenario = tmp_path / "tiny-policy.yaml"
    if not scenario.exists():
        scenario.write_text(yaml.safe_dump({**TINY, "duration": {"control_periods": 300}}))
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join(filter(None, [str(tmp_path), os.environ.get("PYTHONPATH")])),
    }
    command = ["run", str(scenario), "--strategy", "policy", *args, "-q", "--out", str(tmp_path / out)]
    return run_cli(*command, env=env)


def one_error_line(done) -> str:
    assert done.returncode == 1 and "Traceback" not in done.stderr, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), done.stderr
    return lines[0]


def test_a_crafted_policy_pth_is_refused_before_anything_runs(tmp_path, monkeypatch):
    control = tmp_path / "CONTROL"
    pickle.loads(pickle.dumps(Opener(control), protocol=2)).close()
    assert control.exists()  # the crafted pickle does run code when unpickled
    marker = tmp_path / "PWNED"
    path = model_zip(tmp_path / "evil.zip", policy_pth=torch_file(pickle.dumps(Opener(marker), protocol=2)))
    monkeypatch.setitem(sys.modules, "torch", None)  # refused without torch: it is never imported
    with pytest.raises(ValueError, match=r"policy\.pth holds more than tensors \(it names io\.open\)"):
        load_model(path)
    line = one_error_line(run_policy(tmp_path, "--policy-model", path))
    assert "holds more than tensors" in line and line.endswith(
        "pass --trust-policy-model to load it with stable-baselines3, which unpickles it and so can run "
        "any code"
    )
    assert not marker.exists()


def test_a_crafted_policy_class_is_refused_unless_trusted(tmp_path, monkeypatch):
    marker = tmp_path / "PWNED"
    path = model_zip(tmp_path / "evil.zip", data_json(policy_class=pickle.dumps(Opener(marker), protocol=2)))
    monkeypatch.setitem(sys.modules, "torch", None)
    with pytest.raises(
        ValueError, match=r"policy class is not a plain reference to a class.*--trust-policy-model"
    ):
        load_model(path)
    assert "--trust-policy-model" in one_error_line(run_policy(tmp_path, "--policy-model", path))
    assert not marker.exists()


def test_trusting_a_crafted_file_unpickles_it_with_stable_baselines3(tmp_path):
    # The other side of the line: --trust-policy-model is stable-baselines3's own load, which
    # runs what the file holds (so the file above is hostile, and the flag means what it says).
    pytest.importorskip("stable_baselines3")
    marker = tmp_path / "PWNED"
    path = model_zip(tmp_path / "evil.zip", data_json(policy_class=pickle.dumps(Opener(marker), protocol=2)))
    line = one_error_line(run_policy(tmp_path, "--policy-model", path, "--trust-policy-model"))
    assert marker.exists() and "not a stable-baselines3 model" in line


@pytest.mark.parametrize(
    ("policy_kwargs", "message"),
    [
        ({"activation_fn": "<class 'my.module.Evil'>"}, r"activation function <class 'my\.module\.Evil'>"),
        ({"features_extractor_class": "<class 'my.Extractor'>"}, "feature extractor <class 'my.Extractor'>"),
        ({"lstm_hidden_size": 64}, "policy_kwargs lstm_hidden_size are not read"),
    ],
)
def test_what_the_safe_reader_does_not_know_it_refuses(tmp_path, monkeypatch, policy_kwargs, message):
    monkeypatch.setitem(sys.modules, "torch", None)
    path = model_zip(tmp_path / "m.zip", data_json(policy_kwargs=policy_kwargs))
    with pytest.raises(ValueError, match=message + ".*--trust-policy-model"):
        load_model(path)


def test_a_policy_class_the_safe_reader_does_not_know_is_refused(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "torch", None)
    recurrent = reference("sb3_contrib.ppo_recurrent.policies", "RecurrentActorCriticPolicy")
    with pytest.raises(ValueError, match=r"policy class sb3_contrib\.ppo_recurrent\.policies\.Recurrent"):
        load_model(model_zip(tmp_path / "r.zip", data_json(policy_class=recurrent)))


def test_a_model_that_passes_every_check_then_needs_torch(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "torch", None)
    with pytest.raises(ValueError, match=r"reading a model needs torch"):
        load_model(model_zip(tmp_path / "m.zip"))


def test_the_pickle_scan_reads_names_without_running_anything():
    # Protocol 2 (GLOBAL) and 4, 5 (STACK_GLOBAL of two memoised strings) name the same global.
    for protocol in (2, 4, 5):
        assert pickle_globals(pickle.dumps(os.system, protocol=protocol)) == [("posix", "system")]
        assert pickled_reference(pickle.dumps(os.system, protocol=protocol)) == ("posix", "system")
    # Names fetched back from the memo are followed; a name that is not a string pushed just
    # before (here an integer) cannot be spelled out: None, which the reader refuses.
    memo = b"\x80\x04\x8c\x05posix\x94\x8c\x06system\x94(h\x00h\x01\x93."
    assert pickle_globals(memo) == [("posix", "system")]
    assert pickle_globals(b"\x80\x04\x8c\x05posix\x94K\x01\x93.") is None
    assert pickle_globals(b"\x80\x02\x82\x01.") is None  # EXT1: the copyreg registry, not spelled out
    assert pickled_reference(pickle.dumps([os.system], protocol=2)) is None  # more than a reference
    with pytest.raises(ValueError, match="not a pickle"):
        pickle_globals(b"\xff\xfe")


def test_a_file_cannot_trust_a_policy_model(tmp_path):
    s = load_scenario(find_scenario("default"), ["strategy_params.policy.trust_policy_model=true"])
    with pytest.raises(StrategyLoadError, match=r"'trust_policy_model' loads code.*\(--trust-policy-model\)"):
        simulate(s, strategy="policy", out_dir=tmp_path, options={"policy_model": "m.zip"})


def test_trust_is_only_for_a_policy_model(tmp_path):
    done = run_policy(tmp_path, "--policy", "a:b", "--trust-policy-model")
    assert done.returncode == 2 and "--trust-policy-model is for --policy-model" in done.stderr


@pytest.mark.parametrize(
    ("kind", "what"),
    [
        ("folder", "is a folder; give the model's .zip file"),
        ("fifo", "not a regular file (a FIFO, a device or a socket); give the model's .zip file"),
        ("device", "not a regular file (a FIFO, a device or a socket); give the model's .zip file"),
        ("missing", "no such file"),
    ],
)
def test_a_policy_model_that_is_not_a_regular_file_is_named_for_what_it_is(tmp_path, kind, what):
    path = {"folder": tmp_path, "fifo": tmp_path / "fifo", "device": "/dev/zero", "missing": tmp_path / "no"}[
        kind
    ]
    if kind == "fifo":
        os.mkfifo(path)  # opening it would wait for a writer (and hang): it must never be opened
    line = one_error_line(run_policy(tmp_path, "--policy-model", str(path)))
    assert line == f"error: strategy 'policy': --policy-model {path}: {what}"


# --------------------------------------------------------------------------- policy functions


@pytest.mark.parametrize(
    ("fn", "cause"),
    [("base", "BaseException: x"), ("exits", "SystemExit: 3"), ("generator_exit", "GeneratorExit: g"),
     ("its_own_interrupt", "Mine: m")],
)  # fmt: skip
def test_a_policy_raising_a_base_exception_fails_its_run(tmp_path, tiny, fn, cause):
    run = {"strategy": "policy", "out_dir": tmp_path}
    simulate(tiny, **run, options={"policy": "tests.hostile_policies:straight"})
    with pytest.raises(
        StrategyRuntimeError, match=rf"control period 0: PolicyFailed: the policy raised {cause}$"
    ):
        simulate(tiny, **run, options={"policy": f"tests.hostile_policies:{fn}"})
    # The output is not corrupted: the complete run of that partition is still the one there.
    (manifest,) = (tmp_path / "runs").glob("**/manifest.json")
    manifest = json.loads(manifest.read_text())
    assert manifest["status"] == "complete"
    assert manifest["strategy_options"]["policy"] == "tests.hostile_policies:straight"


def test_a_policy_raising_a_base_exception_is_one_line_and_ctrl_c_still_stops(tmp_path):
    line = one_error_line(run_policy(tmp_path, "--policy", "tests.hostile_policies:base"))
    cause = "PolicyFailed: the policy raised BaseException: x"
    assert line == f"error: strategy 'policy' failed at control period 0: {cause}"
    done = run_policy(tmp_path, "--policy", "tests.hostile_policies:ctrl_c")
    assert done.returncode == 130 and "Traceback" not in done.stderr  # a real Ctrl-C (exit status 130)


def test_a_policy_module_raising_a_base_exception_on_import_is_one_line(tmp_path):
    (tmp_path / "raises_on_import.py").write_text("raise BaseException('no')\n")
    line = one_error_line(run_policy(tmp_path, "--policy", "raises_on_import:f"))
    assert (
        line == "error: strategy 'policy': --policy 'raises_on_import:f' cannot be loaded: BaseException: no"
    )
