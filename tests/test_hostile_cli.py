"""Hostile input at the command line: a dry run checks every strategy, what relaysim prints of
what a user gave is one line with its control characters escaped, a dangling --out link is said
so, and an interrupted run's manifest says it was interrupted."""

from __future__ import annotations

import json

import pytest
import yaml

from relaysim.display import escaped, one_line
from relaysim.engine import simulate
from tests.conftest import register_plugins, run_cli

FRAGILE = """
import numpy as np

from relaysim.strategy import Decision, Strategy


class Fragile(Strategy):
    name = "fragile"

    def __init__(self, **params):
        raise ValueError(f"cannot use {np.arange(40).reshape(4, 10)!r}")

    def decide(self, obs):
        return Decision(heading=(1.0, 0.0))
"""


@pytest.fixture
def fragile(tmp_path, monkeypatch):
    from relaysim import registry

    register_plugins(tmp_path, "fragile_plugin", FRAGILE, {"fragile": "Fragile"}, monkeypatch)
    yield
    monkeypatch.undo()
    registry.refresh()


def _sweep(tmp_path, tiny_dict, strategies, settings=()):
    (tmp_path / "base.yaml").write_text(yaml.safe_dump(tiny_dict))
    doc = {"base": "base.yaml", "strategies": strategies, "set": ["duration.control_periods=100", *settings]}
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(doc))
    return str(tmp_path / "s.yaml")


def test_a_dry_run_refuses_policy_parameters_from_a_file(tmp_path, tiny_dict):
    sweep = _sweep(tmp_path, tiny_dict, ["policy"], ["strategy_params.policy.policy=os:getcwd"])
    done = run_cli(
        "sweep", sweep, "--dry-run", "--policy", "tests.rl_policies:straight", "--out", str(tmp_path / "o")
    )
    assert done.returncode == 1 and "'policy' loads code, so a file cannot give it" in done.stderr
    assert done.stderr.count("\n") == 1 and not (tmp_path / "o").exists()


def test_a_dry_run_builds_every_strategy_and_says_why_one_fails_on_one_line(tmp_path, tiny_dict, fragile):
    sweep = _sweep(tmp_path, tiny_dict, ["fixed", "fragile"])
    done = run_cli("sweep", sweep, "--dry-run", "--out", str(tmp_path / "o"))
    assert done.returncode == 1 and done.stderr.startswith("error: sweep scenario tiny: strategy 'fragile'")
    # The numpy repr spans four lines in the message; the error is one.
    assert done.stderr.count("\n") == 1 and "[10, 11, 12" in done.stderr


def test_control_characters_in_a_folder_name_are_printed_escaped(tmp_path, tiny_file):
    out = tmp_path / "evil\x1b]0;owned\x07\x1b[2J"
    done = run_cli("run", str(tiny_file), "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert "\x1b" not in done.stdout and "\x07" not in done.stdout
    assert "evil\\x1b]0;owned\\x07\\x1b[2J/" in done.stdout


def test_a_dangling_link_as_out_is_named(tmp_path, tiny_file):
    (tmp_path / "link").symlink_to(tmp_path / "gone")
    done = run_cli("run", str(tiny_file), "--out", str(tmp_path / "link"), "-q")
    assert done.returncode == 1 and "File exists" not in done.stderr
    assert f"is a symbolic link to {tmp_path / 'gone'}, which does not exist" in done.stderr


def test_a_huge_number_is_not_echoed_whole(tmp_path, tiny_file):
    done = run_cli(
        "run", str(tiny_file), "--out", str(tmp_path / "o"), "-q", "--set", f"relay.speed_mps={'9' * 150}"
    )
    assert done.returncode == 1 and "99999999...(150 digits)" in done.stderr and "9" * 30 not in done.stderr


def test_one_line_and_escaped_by_hand():
    assert one_line("a\n   b\tc\r\n d") == "a b c d"
    assert escaped("x\x1b[31my\x9bz\u2028") == "x\\x1b[31my\\x9bz\\u2028"
    assert one_line("n=" + "1" * 24) == "n=" + "1" * 24  # 24 digits stay
    assert one_line("n=" + "1" * 25) == "n=11111111...(25 digits)"


def test_an_interrupted_runs_manifest_says_so(tiny, tmp_path):
    def interrupt(done):
        if done:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        simulate(tiny, out_dir=tmp_path, progress=interrupt)
    manifest = json.loads(next((tmp_path / "runs").rglob("manifest.json")).read_text())
    assert manifest["status"] == "failed" and manifest["error"] == "interrupted (KeyboardInterrupt)"
