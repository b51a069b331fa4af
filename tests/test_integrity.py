"""Results are never mixed or lost: runs are written aside and swapped in whole, one writer per
partition, a complete manifest lists exactly its files, and a full disk fails in one line."""

import errno
import json
import os
import signal
import subprocess
import time

import pandas as pd
import pytest
import yaml

from relaysim import registry
from relaysim.engine import simulate
from relaysim.engine.run import simulate_with
from relaysim.errors import ResultsError, ScenarioError, StrategyRuntimeError
from relaysim.experiment import plan_sweep, run_comparison
from relaysim.recorder import Recorder, partition, run_status_at
from relaysim.strategy import Decision

from .conftest import ROOT, TINY, relaysim_command, run_cli

PART = partition("tiny", "capf", 3)


def files(out):
    """Every file under ``out`` except the hidden bookkeeping folder, with its bytes."""
    return {
        p.relative_to(out): p.read_bytes()
        for p in out.rglob("*")
        if p.is_file() and ".relaysim" not in p.parts
    }


class FailsAt50:
    name = "fails"

    def reset(self, ctx):
        pass

    def decide(self, obs):
        if obs.tick == 50:
            raise RuntimeError("late failure")
        return Decision((1.0, 0.0))


def test_a_failed_rerun_keeps_the_complete_run(tiny, tmp_path):
    simulate(tiny, out_dir=tmp_path)
    before = files(tmp_path)
    with pytest.raises(StrategyRuntimeError, match="late failure"):
        simulate_with(FailsAt50(), tiny, out_dir=tmp_path, origin=registry.info("capf"))
    assert files(tmp_path) == before and run_status_at(tmp_path, PART) == "complete"
    kept = tmp_path / ".relaysim" / "failed" / PART / "runs" / "manifest.json"
    assert json.loads(kept.read_text())["status"] == "failed"  # the attempt is kept aside


def test_a_failed_first_run_is_readable_in_place(tiny, tmp_path):
    with pytest.raises(StrategyRuntimeError):
        simulate_with(FailsAt50(), tiny, out_dir=tmp_path, origin=registry.info("capf"))
    assert run_status_at(tmp_path, PART) == "failed"
    assert pd.read_parquet(tmp_path / "trace" / PART).tick.max() == 40


def test_a_killed_rerun_leaves_the_complete_run(tiny_file, tmp_path):
    out = tmp_path / "o"
    assert run_cli("run", str(tiny_file), "--out", str(out), "-q").returncode == 0
    before = files(out)
    cmd = [*relaysim_command(), "run", str(tiny_file), "--out", str(out), "-q", "--mode", "event"]
    proc = subprocess.Popen(
        [*cmd, "--set", "duration.control_periods=3000000", "--set", "name=tiny"],
        cwd=ROOT,
        start_new_session=True,
    )  # about 15 s
    staging = out / ".relaysim" / "staging"
    deadline = time.time() + 60
    while time.time() < deadline and not any(staging.glob("*/trace/part-*")):
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert any(staging.glob("*/trace/part-*")), "the re-run never wrote a part"
    assert files(out) == before and run_status_at(out, PART) == "complete"
    # The next run of the partition clears what the killed one left aside.
    assert run_cli("run", str(tiny_file), "--out", str(out), "-q").returncode == 0
    assert not any(staging.iterdir())


def test_two_writers_of_one_partition_cannot_interleave(tiny, tmp_path, tiny_file):
    rec = Recorder(
        tmp_path, scenario_name="tiny", strategy="capf", seed=3, node_ids=tiny.node_ids, provenance={},
        resolved_scenario={},
    )  # fmt: skip
    rec.open()
    try:
        with pytest.raises(ResultsError, match="is being written by another relaysim run"):
            simulate(tiny, out_dir=tmp_path)
        done = run_cli("run", str(tiny_file), "--out", str(tmp_path), "-q")
        assert done.returncode == 1 and "is being written by another relaysim run" in done.stderr
        assert done.stderr.strip().count("\n") == 0
    finally:
        rec.fail(RuntimeError("test over"))
    simulate(tiny, out_dir=tmp_path)  # the lock is released with the run
    assert run_status_at(tmp_path, PART) == "complete"


def test_concurrent_runs_never_mix(tiny_file, tmp_path):
    out = tmp_path / "o"
    base = [*relaysim_command(), "run", str(tiny_file), "--out", str(out), "-q", "--mode", "event"]
    long = ["--set", "duration.control_periods=200000", "--set", "name=tiny"]  # one name: one partition
    a = subprocess.Popen([*base, *long], cwd=ROOT, stderr=subprocess.PIPE, text=True)
    time.sleep(0.3)
    b = subprocess.Popen(
        [*base, *long, "--set", "relay.speed_mps=30"], cwd=ROOT, stderr=subprocess.PIPE, text=True
    )
    codes = []
    for p in (a, b):
        _, stderr = p.communicate(timeout=300)
        codes.append(p.returncode)
        assert p.returncode == 0 or "is being written by another relaysim run" in stderr
    assert 0 in codes
    assert run_status_at(out, PART) == "complete"
    stored = json.loads((out / "runs" / PART / "scenario.json").read_text())
    summary = pd.read_parquet(out / "summary" / PART)
    trace = pd.read_parquet(out / "trace" / PART)
    assert len(trace) == 200000 // 10 and not trace.tick.duplicated().any()
    assert summary.config_hash.iloc[0] == stored["derived"]["config_hash"]  # one run, not two


def test_a_manifest_is_complete_only_with_exactly_its_files(tiny, tmp_path):
    simulate(tiny, out_dir=tmp_path)
    folder = tmp_path / "trace" / PART
    part = sorted(folder.glob("part-*.parquet"))[-1]
    data = part.read_bytes()
    part.unlink()
    assert run_status_at(tmp_path, PART) == "partial"
    part.write_bytes(data)
    (folder / "part-99999.parquet").write_bytes(data)
    assert run_status_at(tmp_path, PART) == "partial"


def test_a_full_disk_fails_the_run_in_one_line(tiny, tmp_path, monkeypatch):
    import pyarrow.parquet as pq

    real = pq.write_table
    calls = []

    def full(table, where, **kw):
        calls.append(1)
        if len(calls) > 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(table, where, **kw)

    monkeypatch.setattr(pq, "write_table", full)
    with pytest.raises(ResultsError) as info:
        simulate(tiny, out_dir=tmp_path)
    assert "No space left on device" in str(info.value) and "\n" not in str(info.value)
    assert run_status_at(tmp_path, PART) == "failed"
    assert not list(tmp_path.rglob("*.tmp"))


def test_sweep_points_hash_the_whole_scenario(tmp_path):
    (tmp_path / "base.yaml").write_text(yaml.safe_dump(TINY))
    names = []
    for speed in (25, 30):
        doc = {
            "name": "same",
            "base": "base.yaml",
            "strategies": ["fixed"],
            "grid": {"csi.latency_s": [0.0, 0.02]},
            "set": [f"relay.speed_mps={speed}"],
        }
        (tmp_path / f"s{speed}.yaml").write_text(yaml.safe_dump(doc))
        names.append({json.loads(r.scenario_json)["name"] for r in plan_sweep(tmp_path / f"s{speed}.yaml")})
    assert len(names[0]) == len(names[1]) == 2 and not names[0] & names[1]


def test_compare_refuses_a_strategy_listed_twice(tiny, tmp_path, tiny_file):
    with pytest.raises(ScenarioError, match="'fixed' is listed twice"):
        run_comparison(tiny, ["fixed", "fixed"], [1, 2], tmp_path)
    done = run_cli("compare", str(tiny_file), "--strategies", "fixed,fixed", "--out", str(tmp_path), "-q")
    assert done.returncode == 1 and "listed twice" in done.stderr


def test_an_interrupted_swap_keeps_the_complete_run(tiny, tmp_path, monkeypatch):
    import relaysim.recorder as rec

    simulate(tiny, out_dir=tmp_path)
    before = files(tmp_path)
    real, pressed = os.replace, []

    def ctrl_c_mid_swap(src, dst):
        if str(src).endswith("/summary") and "staging" in str(src) and not pressed:
            pressed.append(src)
            raise KeyboardInterrupt  # once, after the old manifest, trace and links moved out
        return real(src, dst)

    monkeypatch.setattr(rec.os, "replace", ctrl_c_mid_swap)
    with pytest.raises(KeyboardInterrupt):
        simulate(tiny, out_dir=tmp_path)
    monkeypatch.setattr(rec.os, "replace", real)
    assert files(tmp_path) == before and run_status_at(tmp_path, PART) == "complete"


def test_a_full_disk_never_leaves_a_running_manifest(tiny, tmp_path, monkeypatch):
    import relaysim.recorder as rec

    real, calls = rec.write_atomic, []

    def full(path, write):
        calls.append(path)
        if len(calls) > 2:  # scenario.json and the "running" manifest fit, then nothing does
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(path, write)

    monkeypatch.setattr(rec, "write_atomic", full)
    with pytest.raises(ResultsError, match="No space left on device"):
        simulate(tiny, out_dir=tmp_path)
    assert run_status_at(tmp_path, PART) in ("missing", "failed")


def test_off_tick_instants_are_computed_not_listed(tiny_dict):
    from relaysim.engine.processes import next_off_tick
    from relaysim.engine.world import World
    from relaysim.scenario import scenario_from_dict

    tiny_dict["csi"] = {"period_s": 0.015, "allow_unaligned_period": True}
    world = World(scenario_from_dict(tiny_dict))
    end = 2_000_000
    listed = [t for t in range(0, end, 15_000) if t % 10_000]  # by hand: 15 ms instants off 10 ms ticks
    found, t = [], next_off_tick(world, 0, end)
    while t is not None:
        found.append(t)
        t = next_off_tick(world, t + 1, end)
    assert found == listed and next_off_tick(world, 44_000, end) == 45_000


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (
            ["run", "default", "--set", "csi.period_s=1.0e-13", "--set", "csi.allow_unaligned_period=true"],
            "csi.period_s",
        ),
        (["run", "x" * 300], "File name too long"),
        (["sweep", "s" * 300 + ".yaml", "--dry-run"], "File name too long"),
    ],
)
def test_more_bad_input_is_one_line(tmp_path, args, expected):
    done = run_cli(*args, "--out", str(tmp_path / "o"))
    assert done.returncode == 1 and expected in done.stderr and done.stderr.strip().count("\n") == 0
