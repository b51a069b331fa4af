"""Sweeps and their worker processes under hostile conditions (issue 16): a sweep killed with
SIGKILL or SIGTERM leaves no worker behind and a resume started at once completes every run;
two identical sweeps at once share the runs instead of failing each other's; a partition held
by another writer is waited for, not failed; never more workers than runs.

Worker processes are found through psutil when it is installed, else /proc (Linux)."""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml
from click.testing import CliRunner
from filelock import FileLock

from relaysim.cli import cli
from relaysim.experiment import _sweep_one, plan_sweep, run_status
from relaysim.recorder import lock_path, partition, run_status_at

from .conftest import ROOT, TINY, register_plugins, relaysim_command

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="workers are found in /proc (or with psutil on Linux)"
)

PLUGINS = """
import os
from pathlib import Path
from relaysim.strategy import Decision

def _children(pid):
    try:
        import psutil
    except ImportError:
        found = []
        for entry in Path("/proc").iterdir():
            if entry.name.isdigit():
                try:
                    fields = (entry / "stat").read_text().rpartition(")")[2].split()
                except OSError:
                    continue
                if int(fields[1]) == pid and fields[0] not in "ZX":
                    found.append(int(entry.name))
        return found
    return [c.pid for c in psutil.Process(pid).children() if c.status() != psutil.STATUS_ZOMBIE]

class Slow:
    name = "slow"
    def reset(self, ctx): pass
    def decide(self, obs):
        return Decision((1.0, 0.0))

class Census(Slow):
    '''Writes how many processes its worker's parent has running (the pool's workers).'''
    name = "census"
    def reset(self, ctx):
        with open(os.environ["CENSUS_FILE"], "a") as f:
            f.write(f"{len(_children(os.getppid()))}\\n")
"""


def processes() -> dict[int, tuple[int, int, str]]:
    """pid -> (parent pid, process group, state) of every live (not zombie) process."""
    try:
        import psutil
    except ImportError:
        table = {}
        for entry in Path("/proc").iterdir():
            if not entry.name.isdigit():
                continue
            try:
                fields = (entry / "stat").read_text().rpartition(")")[2].split()
            except OSError:
                continue  # ended while listed
            if fields[0] not in "ZX":
                table[int(entry.name)] = (int(fields[1]), int(fields[2]), fields[0])
        return table
    table = {}
    for p in psutil.process_iter(["ppid", "status"]):
        try:
            if p.info["status"] != psutil.STATUS_ZOMBIE:
                table[p.pid] = (p.info["ppid"], os.getpgid(p.pid), p.info["status"])
        except (psutil.Error, ProcessLookupError):
            continue
    return table


def children(pid: int) -> list[int]:
    return [p for p, (ppid, _, _) in processes().items() if ppid == pid]


def wait_for(condition, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout_s} s: {what}")
        time.sleep(0.02)


@pytest.fixture
def plugins(tmp_path, monkeypatch):
    """The slow and census strategies installed, for this process and the CLI's subprocesses."""
    from relaysim import registry

    register_plugins(tmp_path, "worker_plugins", PLUGINS, {"slow": "Slow", "census": "Census"}, monkeypatch)
    yield
    monkeypatch.undo()
    registry.refresh()


def sweep_file(folder: Path, strategy: str, replications: int, periods: int) -> Path:
    (folder / "base.yaml").write_text(yaml.safe_dump(TINY))
    doc = {
        "base": "base.yaml",
        "name": "workers",
        "strategies": [strategy],
        "replications": replications,
        "set": [f"duration.control_periods={periods}"],
    }
    path = folder / "sweep.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def all_complete(out: Path, sweep: Path, periods: int) -> None:
    """Every planned run complete, each once: the trace holds each seed's recorded periods once.
    (Complete as the manifest says: the run ids are the subprocesses' own, and the code hash in
    them may differ from this process's if the sources changed since it started.)"""
    runs = plan_sweep(sweep)
    assert [run_status_at(out, part_of(r)) for r in runs] == ["complete"] * len(runs)
    trace = pd.read_parquet(out / "trace", columns=["seed", "tick"])
    assert len(trace) == len(runs) * periods // TINY["record"]["every_periods"]
    assert not trace.duplicated(["seed", "tick"]).any()


def part_of(run) -> str:
    return partition(json.loads(run.scenario_json)["name"], run.strategy, run.seed)


def summary_counts(stdout: str) -> dict[str, int]:
    """The counts of the sweep's summary line (done, skipped, failed, done elsewhere)."""
    m = re.search(
        r"^done (\d+), skipped (\d+) \(complete\), failed (\d+)(?:, done elsewhere (\d+) \(by another)?",
        stdout,
        re.MULTILINE,
    )
    assert m, stdout
    return dict(
        zip(("done", "skipped", "failed", "elsewhere"), (int(g or 0) for g in m.groups()), strict=True)
    )


# Killed sweeps -------------------------------------------------------------------------------

#: A run of the slow strategy over this many periods takes about a second (event mode).
LONG = 60_000


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_killing_a_sweep_leaves_no_worker_and_a_resume_at_once_completes(tmp_path, plugins, sig):
    sweep = sweep_file(tmp_path, "slow", replications=4, periods=LONG)
    out = tmp_path / "out"
    cmd = [*relaysim_command(), "sweep", str(sweep), "--out", str(out), "-q", "-j", "2"]
    log = tmp_path / "killed.log"
    with log.open("w") as f:  # a file, not a pipe: a worker left behind would hold a pipe open
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=f, stderr=f, start_new_session=True)
    resume = None
    try:
        staging = out / ".relaysim" / "staging"
        wait_for(
            lambda: staging.is_dir() and len(list(staging.iterdir())) >= 2, 120, "both workers writing a run"
        )
        workers = children(proc.pid)
        assert len(workers) == 2, workers
        os.kill(proc.pid, sig)
        code = proc.wait(timeout=60)
        resume = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

        def left() -> list[int]:
            table = processes()
            return [p for p, (_, group, _) in table.items() if group == proc.pid or p in workers]

        wait_for(lambda: not left(), 10, f"the killed sweep's workers to end (alive: {left()})")
        stdout, stderr = resume.communicate(timeout=300)
    finally:  # what is left only if the test failed: what it started
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        if resume is not None and resume.poll() is None:
            resume.kill()
            resume.communicate()
    if sig == signal.SIGKILL:
        assert code == -signal.SIGKILL
    else:
        lines = log.read_text().strip().splitlines()
        assert code == 1 and lines[-1].startswith("error: terminated (SIGTERM): stopped the runs in progress")
        assert "Traceback" not in log.read_text()
    assert resume.returncode == 0, stdout + stderr
    counts = summary_counts(stdout)
    assert counts["failed"] == 0 and counts["done"] + counts["skipped"] == 4, stdout
    assert counts["done"] >= 2, stdout  # at least the two runs the workers were writing
    all_complete(out, sweep, LONG)


# Two sweeps at once --------------------------------------------------------------------------


@pytest.mark.slow
def test_two_identical_sweeps_at_once_share_the_runs(tmp_path, plugins):
    sweep = sweep_file(tmp_path, "slow", replications=4, periods=LONG)
    out = tmp_path / "out"
    cmd = [*relaysim_command(), "sweep", str(sweep), "--out", str(out), "-q", "-j", "1"]
    procs = [
        subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    results = [p.communicate(timeout=300) for p in procs]
    for p, (stdout, stderr) in zip(procs, results, strict=True):
        assert p.returncode == 0, stdout + stderr
        assert "  failed " not in stdout, stdout
    counts = [summary_counts(stdout) for stdout, _ in results]
    for c in counts:  # each sweep accounts for every run: its own, the complete, the other's
        assert c["failed"] == 0 and c["done"] + c["skipped"] + c["elsewhere"] == 4, counts
    assert counts[0]["done"] + counts[1]["done"] == 4, counts  # each run written once
    all_complete(out, sweep, LONG)


# A partition held by another writer ---------------------------------------------------------


@contextlib.contextmanager
def held(out: Path, run, release_after_s: float):
    """Hold ``run``'s partition lock (as another relaysim process's run would) for a while."""
    path = lock_path(out, part_of(run))
    path.parent.mkdir(parents=True, exist_ok=True)
    lock = FileLock(path, thread_local=False)  # released by the timer's thread
    lock.acquire(timeout=0)
    timer = threading.Timer(release_after_s, lock.release)
    timer.start()
    try:
        yield
    finally:
        timer.join()
        assert not lock.is_locked


def work(run, out: Path) -> tuple:
    return (run.scenario_json, run.strategy, run.seed, str(out), None, run.run_id)


def test_a_run_held_elsewhere_is_waited_for_then_run_here(tmp_path):
    """The holder ended without completing it (a killed sweep's worker): run here, not failed."""
    sweep = sweep_file(tmp_path, "fixed", replications=1, periods=300)
    out = tmp_path / "out"
    (run,) = plan_sweep(sweep)
    started = time.monotonic()
    with held(out, run, release_after_s=0.5):
        assert _sweep_one(work(run, out)) == (run.run_id, "done", None)
        assert time.monotonic() - started >= 0.5  # it waited for the lock
    assert run_status(out, run) == "complete"


def test_a_run_held_elsewhere_and_completed_there_is_not_run_again(tmp_path):
    sweep = sweep_file(tmp_path, "fixed", replications=1, periods=300)
    out = tmp_path / "out"
    (run,) = plan_sweep(sweep)
    assert _sweep_one(work(run, out))[1] == "done"  # "the other process" completes it
    manifest = out / "runs" / part_of(run) / "manifest.json"
    before = manifest.stat().st_mtime_ns
    with held(out, run, release_after_s=0.3):
        assert _sweep_one(work(run, out)) == (run.run_id, "elsewhere", None)
    assert manifest.stat().st_mtime_ns == before  # not written again


def test_the_sweep_says_what_another_process_holds(tmp_path):
    sweep = sweep_file(tmp_path, "fixed", replications=2, periods=300)
    out = tmp_path / "out"
    first, second = plan_sweep(sweep)
    with held(out, first, release_after_s=1.0):
        r = CliRunner().invoke(cli, ["sweep", str(sweep), "--out", str(out), "--dry-run"])
    assert r.exit_code == 0, r.output
    assert "2 runs (0 already complete, 1 being written by another relaysim process)" in " ".join(
        r.output.split()
    )
    rows = [
        line.split()
        for line in r.output.splitlines()
        if line.strip().startswith((first.run_id, second.run_id))
    ]
    assert {row[0]: " ".join(row[2:]) for row in rows} == {
        first.run_id: f"{first.seed} running elsewhere",
        second.run_id: f"{second.seed} missing",
    }


# Never more workers than runs -----------------------------------------------------------------


@pytest.mark.parametrize("command", ["sweep", "compare"])
def test_never_more_workers_than_runs(tmp_path, plugins, command, monkeypatch):
    census = tmp_path / "census.txt"
    monkeypatch.setenv("CENSUS_FILE", str(census))
    out = tmp_path / "out"
    if command == "sweep":
        args = ["sweep", str(sweep_file(tmp_path, "census", replications=2, periods=300)), "--jobs", "256"]
    else:
        (tmp_path / "tiny.yaml").write_text(yaml.safe_dump({**TINY, "duration": {"control_periods": 300}}))
        args = [
            "compare",
            str(tmp_path / "tiny.yaml"),
            "--strategies",
            "census,fixed",
            "-r",
            "1",
            "-j",
            "256",
        ]
    r = subprocess.run(
        [*relaysim_command(), *args, "--out", str(out), "-q"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    counts = [int(line) for line in census.read_text().split()]
    # Two runs in all (census twice, or census and fixed): two workers, not 256.
    assert len(counts) == (2 if command == "sweep" else 1) and max(counts) == 2, counts
