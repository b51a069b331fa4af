"""Sweeps: a fixed run matrix, resume after a crash, failures recorded, same bytes for any --jobs."""

import json
import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest
import yaml
from click.testing import CliRunner

from relaysim.cli import cli
from relaysim.experiment import plan_sweep, run_status

from .conftest import ROOT, TINY, register_plugins, relaysim_command

BOOM = """
from relaysim.strategy import Decision
class Boom:
    name = "boom"
    def reset(self, ctx): pass
    def decide(self, obs):
        if obs.tick == 100: raise RuntimeError("kaput")
        return Decision((1.0, 0.0))
class Exits:
    name = "exits"
    def reset(self, ctx): pass
    def decide(self, obs):
        import sys
        sys.exit(0)
class Slow:
    name = "slow"
    def reset(self, ctx): pass
    def decide(self, obs):
        return Decision((1.0, 0.0))
"""


@pytest.fixture
def sweep_file(tmp_path):
    (tmp_path / "base.yaml").write_text(yaml.safe_dump(TINY))
    doc = {
        "base": "base.yaml",
        "name": "sw",
        "strategies": ["fixed", "capf"],
        "replications": 2,
        "set": ["duration.control_periods=1500"],
        "grid": {"relay.speed_mps": [20, 30]},
        "zip": {"csi.latency_s": [0, 0.02], "csi.error_db": [0, 1]},
    }
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def test_matrix_and_ids_are_fixed_before_running(sweep_file):
    a, b = plan_sweep(sweep_file), plan_sweep(sweep_file)
    assert len(a) == 2 * 2 * 2 * 2  # grid x zipped rows x strategies x seeds
    assert [r.run_id for r in a] == [r.run_id for r in b] and len({r.run_id for r in a}) == len(a)
    points = {json.dumps(r.point, sort_keys=True) for r in a}
    assert len(points) == 4 and {"relay.speed_mps": 30, "csi.latency_s": 0.02, "csi.error_db": 1} in [
        r.point for r in a
    ]


def invoke(*args):
    return CliRunner().invoke(cli, ["sweep", *map(str, args)])


def test_resume_skips_complete_runs_and_reruns_partial_ones(sweep_file, tmp_path):
    out = tmp_path / "out"
    first = invoke(sweep_file, "--out", out, "-q", "--jobs", "1")
    assert first.exit_code == 0 and "done 16, skipped 0" in first.output
    runs = plan_sweep(sweep_file)
    assert all(run_status(out, r) == "complete" for r in runs)
    # A crashed run leaves its manifest 'running': resume runs exactly that one again.
    manifest = next((out / "runs").rglob("manifest.json"))
    doc = json.loads(manifest.read_text())
    doc["status"] = "running"
    manifest.write_text(json.dumps(doc))
    again = invoke(sweep_file, "--out", out, "-q", "--jobs", "1")
    assert "done 1, skipped 15" in again.output
    assert len(pd.read_parquet(out / "summary")) == 16


def test_same_bytes_with_one_or_two_jobs(sweep_file, tmp_path):
    for jobs in (1, 2):
        assert invoke(sweep_file, "--out", tmp_path / f"j{jobs}", "-q", "--jobs", jobs).exit_code == 0
    files = sorted(p.relative_to(tmp_path / "j1") for p in (tmp_path / "j1" / "trace").rglob("*.parquet"))
    assert len({f.parent for f in files}) == 16
    for f in files:
        assert (tmp_path / "j1" / f).read_bytes() == (tmp_path / "j2" / f).read_bytes()


@pytest.fixture
def boom(tmp_path, monkeypatch):
    """The BOOM plugins, installed (sweep files name strategies by registered name only).
    Each test installs them in a folder of its own, which is other code to relaysim.identity
    (its hash names the file): forget the module and the hash this process kept of the last
    test's copy, or the runs a subprocess writes would look stale here."""
    from relaysim import compiled, registry

    def forget() -> None:
        sys.modules.pop("boom_plugin", None)
        compiled._package_digest.cache_clear()

    forget()
    register_plugins(
        tmp_path, "boom_plugin", BOOM, {"boom": "Boom", "slow": "Slow", "exits": "Exits"}, monkeypatch
    )
    yield
    monkeypatch.undo()
    registry.refresh()
    forget()


def test_failures_are_recorded_and_the_sweep_goes_on(tmp_path, boom):
    (tmp_path / "base.yaml").write_text(yaml.safe_dump(TINY))
    doc = {
        "base": "base.yaml",
        "strategies": ["boom", "fixed"],
        "replications": 2,
        "set": ["duration.control_periods=500"],
    }
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(doc))
    r = invoke(tmp_path / "s.yaml", "--out", tmp_path / "o", "-q", "--jobs", "1")
    assert r.exit_code == 1 and "done 2, skipped 0 (complete), failed 2" in r.output
    assert "failed at control period 100: RuntimeError: kaput" in r.output
    fast = invoke(tmp_path / "s.yaml", "--out", tmp_path / "f", "-q", "--jobs", "1", "--fail-fast")
    assert fast.exit_code == 1 and "failed 1" in fast.output


@pytest.mark.slow
def test_resume_after_killing_the_sweep_mid_run(tmp_path, boom):
    (tmp_path / "base.yaml").write_text(yaml.safe_dump(TINY))
    doc = {
        "base": "base.yaml",
        "strategies": ["slow"],
        "replications": 6,
        "set": ["duration.control_periods=60000"],
    }  # event mode, about a second a run
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(doc))
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    cmd = [*relaysim_command(), "sweep", str(tmp_path / "s.yaml"), "--out", str(tmp_path / "o"), "-q"]
    proc = subprocess.Popen(
        [*cmd, "-j", "1"],
        env=env,
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    runs = plan_sweep(tmp_path / "s.yaml")
    deadline = time.time() + 120
    while time.time() < deadline and sum(run_status(tmp_path / "o", r) == "complete" for r in runs) < 2:
        time.sleep(0.2)
    time.sleep(0.5)  # now well inside a later run
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    states = [run_status(tmp_path / "o", r) for r in runs]
    # The killed run was being written aside: its partition holds nothing of it.
    assert states.count("complete") >= 2 and "missing" in states and "partial" not in states, states
    assert any((tmp_path / "o" / ".relaysim" / "staging").iterdir())
    done = subprocess.run([*cmd, "-j", "1"], env=env, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert f"skipped {states.count('complete')}" in done.stdout
    assert all(run_status(tmp_path / "o", r) == "complete" for r in runs)
    trace = pd.read_parquet(tmp_path / "o" / "trace")
    assert len(trace) == 6 * 60000 // 10 and not trace.duplicated(["seed", "tick"]).any()


@pytest.mark.slow
def test_a_dask_local_cluster_gives_the_same_bytes(sweep_file, tmp_path):
    pytest.importorskip("distributed")  # the [dask] extra, part of [test]
    for args in (["--jobs", "1"], ["--scheduler", "local", "--jobs", "2"]):
        out = tmp_path / ("dask" if "--scheduler" in args else "local")
        r = invoke(sweep_file, "--out", out, "-q", *args)
        assert r.exit_code == 0, r.output
    files = sorted(
        p.relative_to(tmp_path / "local") for p in (tmp_path / "local" / "trace").rglob("*.parquet")
    )
    assert files and all(
        (tmp_path / "local" / f).read_bytes() == (tmp_path / "dask" / f).read_bytes() for f in files
    )


def test_jsonl_progress(sweep_file, tmp_path):
    r = CliRunner().invoke(
        cli, ["sweep", str(sweep_file), "--out", str(tmp_path / "o"), "--jobs", "1", "--progress", "jsonl"]
    )
    assert r.exit_code == 0, r.output
    lines = [json.loads(x) for x in r.output.splitlines() if x.startswith("{")]
    assert len(lines) == 16 and lines[-1]["done"] == 16 and lines[-1]["running"] == 0
    assert all(line["periods_per_s"] > 0 for line in lines)


def test_bad_sweep_files_are_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("base: base.yaml\nstrategies: [capf]\ngird: {}\n")
    r = invoke(bad)
    assert r.exit_code == 1 and "unknown sweep key 'gird'; did you mean 'grid'?" in r.output
    r = invoke(tmp_path / "missing.yaml")
    assert r.exit_code == 1 and "no such sweep file" in r.output
    (tmp_path / "z.yaml").write_text(
        "base: base.yaml\nstrategies: [capf]\nzip: {seed: [1, 2], relay.speed_mps: [20]}\n"
    )
    (tmp_path / "base.yaml").write_text(yaml.safe_dump(TINY))
    r = invoke(tmp_path / "z.yaml")
    assert r.exit_code == 1 and "same length" in r.output


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_a_plugin_that_exits_fails_its_runs_and_the_sweep_goes_on(tmp_path, boom, jobs):
    (tmp_path / "base.yaml").write_text(yaml.safe_dump(TINY))
    doc = {
        "base": "base.yaml",
        "strategies": ["exits", "fixed"],
        "replications": 3,
        "set": ["duration.control_periods=300"],
    }
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(doc))
    r = invoke(tmp_path / "s.yaml", "--out", tmp_path / "o", "-q", "--jobs", jobs)
    assert r.exit_code == 1 and "done 3, skipped 0 (complete), failed 3" in r.output
    assert r.output.count("failed at control period 0: SystemExit: 0") == 3
