"""Scenario, sweep and stored-run files are data: they cannot make relaysim import or run code.
Importing ``module:attr`` is something a person asks for on the command line."""

import json
import textwrap

import pytest
import yaml

from relaysim.errors import ScenarioError
from relaysim.experiment import plan_sweep
from relaysim.scenario import load_scenario

from .conftest import run_cli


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
