"""The command line, as a user meets it: help everywhere, runs, and one-line errors."""

import json
import os

import pandas as pd
import pytest
import yaml
from click.testing import CliRunner

from relaysim.cli import cli

from .conftest import run_cli

COMMANDS = [
    "run",
    "compare",
    "sweep",
    "query",
    "report",
    "validate",
    "strategies",
    "bench",
    "cache",
    "schema",
]


@pytest.mark.parametrize("command", [[], *[[c] for c in COMMANDS], ["cache", "clear"]])
def test_help_everywhere(command):
    result = CliRunner().invoke(cli, [*command, "--help"])
    assert result.exit_code == 0 and "Usage:" in result.output


def test_run_prints_a_summary_and_writes_parquet(tiny_file, tmp_path):
    out = tmp_path / "out"
    result = CliRunner().invoke(
        cli,
        ["run", str(tiny_file), "--out", str(out), "--seed", "11", "--set", "duration.control_periods=1500"],
    )
    assert result.exit_code == 0, result.output
    for text in ("mean throughput", "link m1 mean rate", "wall time", "1,500", str(out)):
        assert text in result.output
    summary = pd.read_parquet(out / "summary")
    assert summary.seed.tolist() == [11] and summary.periods.tolist() == [1500]


def test_run_quiet_and_strategy(tiny_file, tmp_path):
    result = CliRunner().invoke(cli, ["run", str(tiny_file), "-q", "-s", "fixed", "--out", str(tmp_path)])
    assert result.exit_code == 0 and result.output == ""
    assert (tmp_path / "trace" / "scenario=tiny" / "strategy=fixed" / "seed=3").is_dir()


def test_validate_prints_resolved_values(tiny_file):
    result = CliRunner().invoke(cli, ["validate", str(tiny_file), "--set", "csi.latency_s=0.02"])
    assert result.exit_code == 0
    doc = yaml.safe_load(result.output)
    assert doc["csi"]["latency_s"] == 0.02 and doc["derived"]["snr_ref"] == 7.84
    as_json = json.loads(CliRunner().invoke(cli, ["validate", str(tiny_file), "--json"]).output)
    assert as_json["channel"]["range_m"] == 300000.0


def test_strategies_lists_builtins():
    result = CliRunner().invoke(cli, ["strategies"])
    for name in ("fixed", "capf", "capf-game", "relaysim"):
        assert name in result.output


def test_channels_lists_the_channel_models():
    result = CliRunner().invoke(cli, ["channels"])
    assert result.exit_code == 0
    assert "relaysim.channels" in result.output
    assert "paper" in result.output and "relaysim.channel_models:Paper" in result.output


def test_schema_is_json_schema():
    doc = json.loads(CliRunner().invoke(cli, ["schema"]).output)
    assert doc["title"] == "Scenario" and "relay" in doc["properties"]


def test_bench_small():
    result = CliRunner().invoke(
        cli,
        [
            "bench",
            "--scenario",
            "default",
            "--periods",
            "2000",
            "--repeat",
            "1",
            "--strategies",
            "fixed,capf",
        ],
    )
    assert result.exit_code == 0, result.output
    for text in (
        "event ns",
        "fused ns",
        "floor ns",
        "fused/floor",
        "event/floor",
        "event/fused",
        "capf",
        "fixed",
    ):
        assert text in result.output


def write(tmp_path, text, name="s.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


BAD = [
    (["run", "/nonexistent/scenario.yaml"], "no such scenario file"),
    (["run", "no-such-bundled-name"], "not a bundled scenario"),
    (["run", "{tiny}", "--strategy", "nope"], "unknown strategy 'nope'"),
    (["run", "{tiny}", "--strategy", "no_mod_xyz:Cls"], "cannot load strategy"),
    (["run", "{tiny}", "--set", "relay.speed_mps=-3"], "relay.speed_mps"),
    (["run", "{tiny}", "--set", "relay.sped_mps=3"], "did you mean 'speed_mps'"),
    (["run", "{tiny}", "--set", "rates.thresholds=[3,2,1]"], "rates"),
    (["run", "{tiny}", "--set", "channel.range_m=.nan"], "finite"),
    (["run", "{tiny}", "--set", "duration"], "KEY.PATH=VALUE"),
    (["run", "{tiny}", "--out", "{blocked}/results"], "cannot write results"),
    (["validate", "{broken}"], "while parsing a flow sequence started at line 2"),
]


@pytest.mark.parametrize(("args", "expected"), BAD)
def test_bad_input_is_one_line_and_a_non_zero_exit(tmp_path, tiny_file, args, expected):
    blocked = tmp_path / "blocked"
    blocked.write_text("")
    broken = write(tmp_path, "name: x\nrelay: [1, 2\n")
    args = [a.format(tiny=tiny_file, blocked=blocked, broken=broken) for a in args]
    result = run_cli(*args, cwd=tmp_path)
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and expected in lines[0], result.stderr
    assert "Traceback" not in result.stderr + result.stdout


def test_a_failing_plugin_is_one_line(tmp_path, tiny_file):
    (tmp_path / "boom.py").write_text(
        "from relaysim.strategy import Decision\n"
        "class Boom:\n    name = 'boom'\n    def reset(self, ctx): pass\n"
        "    def decide(self, obs):\n        if obs.tick == 50: raise RuntimeError('kaput')\n"
        "        return Decision((1.0, 0.0))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    result = run_cli(
        "run", str(tiny_file), "--strategy", "boom:Boom", "--out", str(tmp_path / "o"), cwd=tmp_path, env=env
    )
    assert result.returncode == 1
    assert result.stderr.strip() == (
        "error: strategy 'boom:Boom' failed at control period 50: RuntimeError: kaput"
    )
    manifest = json.loads(next((tmp_path / "o" / "runs").rglob("manifest.json")).read_text())
    assert manifest["status"] == "failed"


def test_default_run_through_the_console_script(tmp_path):
    result = run_cli("run", "--set", "duration.control_periods=3000", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    # A shorter run is another configuration: stored under a name of its own, and said so.
    [folder] = (tmp_path / "results" / "summary").iterdir()
    name = folder.name.removeprefix("scenario=")
    assert name.startswith("default.") and len(name) == len("default.") + 8
    assert f"{name} / capf / seed 1" in result.stdout and f"stored as scenario '{name}'" in result.stderr


@pytest.mark.parametrize("mode", ["event", "fused"])
def test_run_mode_option(tiny_file, tmp_path, mode):
    result = CliRunner().invoke(cli, ["run", str(tiny_file), "--mode", mode, "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert "mode" in result.output and pd.read_parquet(tmp_path / "summary")["mode"].tolist() == [mode]


INTERRUPT = """
from relaysim.strategy import Decision
class CtrlC:
    name = "ctrl-c"
    def reset(self, ctx): pass
    def decide(self, obs):
        raise KeyboardInterrupt
"""


def test_ctrl_c_exits_130_without_a_traceback(tmp_path, tiny_file):
    (tmp_path / "ctrlc_plugin.py").write_text(INTERRUPT)
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    done = run_cli(
        "run", str(tiny_file), "--strategy", "ctrlc_plugin:CtrlC", "--out", str(tmp_path / "o"), env=env
    )
    assert done.returncode == 130 and done.stderr.strip() == "interrupted"


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["compare", "{tiny}", "--jobs", "100000"], "--jobs"),
        (["sweep", "{tiny}", "--jobs", "0"], "--jobs"),
        (["compare", "{tiny}", "-r", "100000000"], "--replications"),
        (["run", "{tiny}", "--out", ""], "'--out': is empty"),
        (["sweep", "{tiny}", "--out", " "], "'--out': is empty"),
        (["report", "results", "--out", ""], "'--out': is empty"),
        (
            ["run", "{tiny}", "--set", "strategy_params.fixed.radius_m=-5"],
            "strategy_params.fixed: strategy 'fixed'",
        ),
        (["validate", "{tiny}", "--set", "strategy_params.fixed.radius_m=.nan"], "strategy_params.fixed"),
        (
            ["validate", "{tiny}", "--set", "strategy_params.nope={}"],
            "strategy_params.nope: unknown strategy",
        ),
    ],
)
def test_bounds_and_other_strategies_params_are_one_line(tmp_path, tiny_file, args, expected):
    done = run_cli(*[a.replace("{tiny}", str(tiny_file)) for a in args], cwd=tmp_path)
    assert done.returncode in (1, 2) and expected in done.stderr and "Traceback" not in done.stderr
    assert done.stderr.strip().count("\n") == 0 and done.stderr.startswith("error: ")
    assert not (tmp_path / "trace").exists()  # --out '' wrote nothing into the working folder


def test_strategies_fits_80_columns():
    done = run_cli("strategies", env={**os.environ, "COLUMNS": "80"})
    assert done.returncode == 0 and "capf" in done.stdout
    assert max(len(line) for line in done.stdout.splitlines()) <= 80


@pytest.mark.parametrize("address", ["tcp://127.0.0.1:1", "not-a-scheduler::", "inproc://nope"])
def test_an_unreachable_scheduler_is_one_line_and_quick(tmp_path, tiny_file, address):
    import time

    started = time.perf_counter()
    done = run_cli(
        "compare", str(tiny_file), "--strategies", "fixed,capf", "-r", "1", "--scheduler", address,
        "--connect-timeout", "1", "--out", str(tmp_path), "-q",
    )  # fmt: skip
    assert done.returncode == 1 and done.stderr.strip().count("\n") == 0, done.stderr
    assert "cannot reach a Dask scheduler" in done.stderr or "scheduler" in done.stderr
    assert time.perf_counter() - started < 25


def test_the_library_writes_the_comparison_table(tiny, tmp_path):
    from relaysim.experiment import compare

    table, path = compare(tiny, ["fixed", "capf"], [1, 2], tmp_path)
    assert path == tmp_path / "compare" / "tiny.parquet"
    pd.testing.assert_frame_equal(pd.read_parquet(path), table)
    assert table.strategy.tolist() == ["fixed", "capf"]
