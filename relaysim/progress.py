"""Progress of a campaign of runs: a rich bar, JSON lines for scripts, or nothing."""

from __future__ import annotations

import json
import time

import click
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn


class Campaign:
    """Progress of many runs: a rich bar (done / running / failed / done elsewhere, periods per
    second, ETA), a JSON line per finished run (``--progress jsonl``), or nothing (``--quiet``)."""

    def __init__(self, total: int, jobs: int, mode: str, console: Console) -> None:
        self.total, self.jobs, self.mode, self.console = total, jobs, mode, console
        self.started = time.perf_counter()
        self.periods = 0
        self.bar = None

    def __enter__(self):
        if self.mode == "bar":
            columns = (
                TextColumn("[bold]runs"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[state]}"),
                TimeRemainingColumn(),
            )
            self.bar = Progress(*columns, console=self.console, transient=True)
            self.bar.__enter__()
            self.task = self.bar.add_task("", total=self.total, state="")
        return self

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.__exit__(*exc)

    def update(self, report, periods: int) -> None:
        """After each finished run: ``report`` as :func:`relaysim.experiment.run_sweep` keeps
        it, ``periods`` the run's control periods (0 for a run done by another process)."""
        self.periods += periods
        done, failed = len(report["done"]), len(report["failed"])
        elsewhere = len(report.get("elsewhere", ()))
        elapsed = time.perf_counter() - self.started
        rate = self.periods / elapsed if elapsed > 0 else 0.0
        running = min(self.jobs, self.total - done - failed - elsewhere)
        if self.mode == "jsonl":
            click.echo(
                json.dumps(
                    {
                        "done": done,
                        "failed": failed,
                        "elsewhere": elsewhere,
                        "running": running,
                        "total": self.total,
                        "periods_per_s": round(rate),
                        "elapsed_s": round(elapsed, 3),
                    }
                ),
                err=True,
            )
        elif self.bar is not None:
            by_other = f", {elsewhere} done elsewhere" if elsewhere else ""
            self.bar.update(
                self.task,
                completed=done + failed + elsewhere,
                state=f"{running} running, {failed} failed{by_other}, {rate / 1e6:.2f} M periods/s",
            )
