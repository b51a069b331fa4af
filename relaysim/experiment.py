"""Paired comparisons over replications: every strategy runs on the same seeds.

Because fading and CSI noise depend only on the seed (common random numbers), the runs of two
strategies with the same seed see the same channel, so per-seed differences are fair pairs. For
each strategy the table reports the mean throughput with a 95 % t-interval across replications,
the paired gain over the first strategy (per-seed percentage gains, with their own t-interval),
and the advantage ratio: the share of the periods both recorded in which the strategy's
throughput is strictly higher than the first strategy's at the same tick and seed.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow.dataset as ds
from scipy import stats

from relaysim.errors import RelaysimError
from relaysim.layout import TraceBase
from relaysim.results import TableRuns, one_configuration, read_table
from relaysim.scenario import Scenario


@dataclass(frozen=True, slots=True)
class Interval:
    mean: float
    low: float
    high: float

    def __str__(self) -> str:
        return f"{self.mean:.4f} [{self.low:.4f}, {self.high:.4f}]"


def t_interval(values, confidence: float = 0.95) -> Interval:
    """Mean and two-sided t confidence interval (NaN bounds for fewer than two values)."""
    x = np.asarray(values, dtype=float)
    mean = float(x.mean())
    if len(x) < 2:
        return Interval(mean, math.nan, math.nan)
    half = float(stats.t.ppf(0.5 + confidence / 2, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x)))
    return Interval(mean, mean - half, mean + half)


def _connect(client_class, address, timeout_s: float):
    """A Dask client connected to ``address`` within ``timeout_s``, or one line saying why not
    (Dask's own errors run to dozens of lines)."""
    from relaysim.errors import RelaysimError

    try:
        return client_class(address, timeout=timeout_s)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        first = next((line for line in str(exc).splitlines() if line.strip()), type(exc).__name__)
        raise RelaysimError(
            f"cannot reach a Dask scheduler at {address!r} within {timeout_s:g} s "
            f"({type(exc).__name__}: {first[:200]}); check the address or --connect-timeout"
        ) from None


def map_unordered(
    fn, items: list, jobs: int = 1, scheduler: str | None = None, connect_timeout_s: float = 10.0
):
    """Yield ``fn(item)`` for every item as runs finish: in this process (``jobs`` 1), on a
    local process pool, or on a Dask distributed cluster (``scheduler`` an address, or "local"
    for a ``LocalCluster`` of ``jobs`` workers; ``connect_timeout_s`` to reach it). Results do
    not depend on which. Never more workers start than there are items; local workers die with
    this process, and SIGTERM stops them (:func:`_pool_map`)."""
    jobs = max(1, min(jobs, len(items)))
    if scheduler is not None:
        try:
            from distributed import Client, LocalCluster, as_completed
        except ImportError:
            raise RelaysimError("a Dask scheduler needs the dask extra: pip install -e '.[dask]'") from None
        local = scheduler == "local"
        cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True) if local else None
        client = _connect(Client, cluster if cluster is not None else scheduler, connect_timeout_s)
        with client:
            futures = [client.submit(fn, item, pure=False) for item in items]
            for future in as_completed(futures):
                yield future.result()
        if cluster is not None:
            cluster.close()
        return
    if jobs <= 1:
        for item in items:
            yield fn(item)
        return
    yield from _pool_map(fn, items, jobs)


class Terminated(RelaysimError):
    """SIGTERM stopped a pool of local runs (the runs in progress were stopped, written aside)."""


#: prctl(2) option: the signal a process gets when the thread that started it ends (Linux).
_PR_SET_PDEATHSIG = 1


def _worker_start(parent: int, method: str) -> None:
    """Initializer of every local worker: SIGTERM back to its default (a forked worker inherits
    the pool owner's handler), and die with the process that started it: on Linux the kernel
    sends SIGKILL when it ends (PR_SET_PDEATHSIG), elsewhere a thread watches the parent id. A
    worker left behind would wait on its pipe for good, and a run it still writes would hold
    its partition's lock against a resumed sweep."""
    import ctypes
    import os
    import signal
    import sys
    import threading
    import time

    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    started_by = os.getppid()  # a fork server's children (method "forkserver") are its own
    armed = False
    if sys.platform.startswith("linux"):
        try:
            armed = ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
        except (OSError, AttributeError):
            armed = False
    if method != "forkserver" and started_by != parent:  # the parent ended before prctl
        os._exit(1)
    if armed:
        return

    def watch() -> None:
        while os.getppid() == started_by:
            time.sleep(0.5)
        os.kill(os.getpid(), signal.SIGKILL)

    threading.Thread(target=watch, name="relaysim-parent-watch", daemon=True).start()


def _pool_map(fn, items: list, jobs: int):
    """:func:`map_unordered` on a pool of ``jobs`` local processes that die with this one
    (:func:`_worker_start`). A SIGTERM to this process while it waits (in the main thread, with
    no SIGTERM handler of the caller's own) stops the workers, their runs in progress with
    them, and raises :class:`Terminated`; otherwise, leaving early (``--fail-fast``, Ctrl-C)
    cancels what has not started and waits for the runs in progress."""
    import multiprocessing
    import os
    import signal
    import threading
    from concurrent.futures import as_completed

    context = multiprocessing.get_context()
    pool = ProcessPoolExecutor(
        max_workers=jobs,
        mp_context=context,
        initializer=_worker_start,
        initargs=(os.getpid(), context.get_start_method()),
    )
    fired = []

    def on_sigterm(signum, frame):
        if not fired:  # once: a second SIGTERM does not break off the stopping
            fired.append(signum)
            raise Terminated(
                "terminated (SIGTERM): stopped the runs in progress; the finished ones are kept "
                "(run the same command again to do the rest)"
            )

    previous = None
    futures = []
    try:
        futures = [pool.submit(fn, item) for item in items]  # the workers start here
        main = threading.current_thread() is threading.main_thread()
        if main and signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:
            previous = signal.signal(signal.SIGTERM, on_sigterm)
        for future in as_completed(futures):
            yield future.result()
    finally:
        try:
            for f in futures:
                f.cancel()
            if not fired:
                pool.shutdown(wait=True)  # the runs in progress finish (a SIGTERM here stops them)
        finally:
            if fired:
                _stop(pool)
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)


def _stop(pool: ProcessPoolExecutor) -> None:
    """Stop a pool's workers now: SIGTERM, then SIGKILL any still alive after 5 s. A run in
    progress was being written aside, so its partition is left as it was."""
    processes = list((getattr(pool, "_processes", None) or {}).values())  # before shutdown clears it
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(5)
        if process.is_alive():
            process.kill()
            process.join(5)


def _run_one(args) -> None:
    from relaysim.engine import simulate

    scenario_json, strategy, seed, out_dir, options = args
    simulate(
        Scenario.model_validate_json(scenario_json),
        strategy=strategy,
        seed=seed,
        out_dir=out_dir,
        options=options,
    )


def check_strategies(strategies: list[str]) -> None:
    """Refuse a comparison that names a strategy twice: both would write the same partitions."""
    twice = sorted({n for n in strategies if strategies.count(n) > 1})
    if twice:
        from relaysim.errors import ScenarioError

        raise ScenarioError(
            f"strategy '{twice[0]}' is listed twice: each strategy runs once per seed "
            "(to compare parameter settings, use a sweep)"
        )


def run_comparison(
    scenario: Scenario,
    strategies: list[str],
    seeds: list[int],
    out_dir: str | Path,
    jobs: int = 1,
    progress=None,
    scheduler: str | None = None,
    connect_timeout_s: float = 10.0,
    options: dict[str, dict] | None = None,
) -> None:
    """Run every strategy on every seed into one results folder (``options``: each
    strategy's command-line-only parameters, by strategy name, e.g. ``--policy``)."""
    check_strategies(strategies)
    opts = options or {}
    work = [
        (scenario.model_dump_json(), st, seed, str(out_dir), opts.get(st))
        for seed in seeds
        for st in strategies
    ]
    for _ in map_unordered(_run_one, work, jobs, scheduler, connect_timeout_s):
        if progress is not None:
            progress()


#: The metrics a comparison can be made on: summary column (every period), trace column
#: (recorded periods). psi is eq. 10; flow and fair are end-to-end (docs/model.md).
METRICS = {
    "psi": ("mean_throughput_bps", "throughput_bps"),
    "flow": ("mean_flow_bps", "flow_bps"),
    "fair": ("mean_fair_bps", "fair_bps"),
}


def paired_ticks(
    side: Iterable[pd.DataFrame], base: Iterable[pd.DataFrame], column: str
) -> Iterator[pd.DataFrame]:
    """The rows of one seed's ``side`` at the ticks both it and ``base`` recorded ``column`` at
    (not NaN), in ``side``'s order: ``side``'s columns and ``base``'s value as ``column_base``.

    ``side`` and ``base`` are batches of rows in ``tick`` order (a run read a batch at a time,
    or one DataFrame in a list); the pairs come a few batches at a time, as a merge of the two
    on ``tick`` would give them (every pair of rows of a tick, in ``side``'s order), without
    either run being in memory whole."""
    streams = (iter(side), iter(base))
    pending: list[pd.DataFrame | None] = [None, None]
    done = [False, False]

    def pull(i: int) -> None:
        for batch in streams[i]:
            batch = (batch if i == 0 else batch[["tick", column]]).dropna(subset=[column])
            if len(batch):
                old = pending[i]
                pending[i] = batch if old is None or old.empty else pd.concat([old, batch], ignore_index=True)
                return
        done[i] = True

    def empty(i: int) -> bool:
        return pending[i] is None or pending[i].empty

    while True:
        for i in (0, 1):
            if empty(i) and not done[i]:
                pull(i)
        if (done[0] and empty(0)) or (done[1] and empty(1)):
            return  # one side has no rows left: no more pairs
        # Rows below the smaller of the last ticks held are final on both sides (both are in
        # tick order); more rows of that tick may follow on a side not yet done.
        lasts = [math.inf if done[i] else pending[i].tick.iat[-1] for i in (0, 1)]
        bound = min(lasts)
        cuts = [
            len(pending[i]) if bound == math.inf else int(pending[i].tick.searchsorted(bound)) for i in (0, 1)
        ]
        if cuts == [0, 0]:
            for i in (0, 1):
                if lasts[i] == bound:
                    pull(i)
            continue
        ready = [pending[i].iloc[: cuts[i]] for i in (0, 1)]
        pending[0], pending[1] = (pending[i].iloc[cuts[i] :] for i in (0, 1))
        if len(ready[0]) and len(ready[1]):
            yield ready[0].merge(ready[1], on="tick", suffixes=("", "_base"))


def _advantage_counts(
    trace: pd.DataFrame | TableRuns, strategies: list[str], base: str, column: str, combine: str | None = None
) -> dict[str, tuple[int, int]]:
    """(periods beating ``base``, periods compared) of each strategy, summed over the seeds:
    from a DataFrame, or from a table read a run and a batch at a time (``tick`` and ``column``).
    ``combine``: several relays' rows of a tick made one (``"sum"`` or ``"first"``); such a
    run's rows are not in tick order on disk (a relay's rows of a stretch, then the next's), so
    it is read whole."""
    if isinstance(trace, TableRuns):
        runs: dict[str, set] = {}
        for scenario, st, seed in trace.runs():
            runs.setdefault(st, set()).add((scenario, seed))

        def side(st, key):
            return trace.batches((key[0], st, key[1]), ["tick", column])
    else:
        needed = trace[["strategy", "seed", "tick", column]]
        groups = dict(tuple(needed.groupby(["strategy", "seed"]))) if len(needed) else {}
        runs = {}
        for st, seed in groups:
            runs.setdefault(st, set()).add(seed)

        def side(st, key):
            return [groups[(st, key)].sort_values("tick", kind="stable")]

    if combine is not None:
        read = side

        def side(st, key):
            whole = pd.concat(list(read(st, key)), ignore_index=True)
            return [whole.groupby("tick", sort=True, as_index=False)[column].agg(combine)]

    counts = dict.fromkeys(strategies, (0, 0))
    for key in sorted(runs.get(base, ())):
        for st in strategies:
            if key not in runs.get(st, ()):
                continue
            wins, ticks = counts[st]
            for both in paired_ticks(side(st, key), side(base, key), column):
                wins += int((both[column] > both[f"{column}_base"]).sum())
                ticks += len(both)
            counts[st] = (wins, ticks)
    return counts


def paired_table(
    summary: pd.DataFrame,
    trace: pd.DataFrame | TableRuns,
    strategies: list[str],
    metric: str = "psi",
    baseline: str | None = None,
) -> pd.DataFrame:
    """The comparison table (one row per strategy, gains against ``baseline``, default the
    first strategy) on ``metric`` from the summary and trace rows of one scenario. ``trace``
    is a DataFrame (``strategy``, ``seed``, ``tick`` and the metric's column), or the trace
    table as :class:`relaysim.results.TableRuns` narrowed to the scenario, read then one run
    at a time (two runs' ``tick`` and metric in memory, whatever the size of the trace).

    The advantage ratio is over the (seed, tick) pairs both the strategy and the baseline
    recorded (a relay lost early records fewer), and ``advantage_ticks`` says how many those
    are. ``oracle`` marks a strategy that knows the future (``wants_oracle``)."""
    mean_col, trace_col = metric_columns(metric)
    base = strategies[0] if baseline is None else baseline
    per_seed = summary.pivot_table(index="seed", columns="strategy", values=mean_col)
    oracle = _oracle_flags(summary)
    fleet = "n_relays" in summary.columns and summary.n_relays.fillna(1).max() > 1
    combine = None
    if fleet:  # several relays: a row a relay and tick (docs/model.md, "Several relays")
        if trace_col != TraceBase.throughput_bps.name:  # the network's, the same in every relay's row
            trace_col = f"network_{trace_col}"
        combine = "sum" if trace_col == TraceBase.throughput_bps.name else "first"
    counts = _advantage_counts(trace, strategies, base, trace_col, combine)
    rows = []
    for st in strategies:
        mean = t_interval(per_seed[st].dropna())
        gain = t_interval((100.0 * (per_seed[st] - per_seed[base]) / per_seed[base]).dropna())
        wins, ticks = counts[st]
        rows.append(
            {
                "strategy": st,
                "oracle": bool(oracle.get(st, False)),
                "metric": metric,
                "baseline": base,
                "replications": int(per_seed[st].count()),
                "mean_throughput_bps": mean.mean,
                "ci_low": mean.low,
                "ci_high": mean.high,
                "gain_pct": gain.mean,
                "gain_ci_low": gain.low,
                "gain_ci_high": gain.high,
                "advantage_ratio": wins / ticks if ticks else math.nan,
                "advantage_ticks": ticks,
            }
        )
    return pd.DataFrame(rows)


#: The footnote of every table with an ``oracle`` column.
ORACLE_NOTE = "oracle: knows the mission UAVs' future paths (a reference, not an online strategy)"


def _oracle_flags(summary: pd.DataFrame) -> dict[str, bool]:
    """Whether each strategy of a summary ran with the oracle (False where not recorded)."""
    if "oracle" not in summary.columns or summary.empty:
        return {}
    flags = summary.groupby("strategy")["oracle"]
    return flags.agg(lambda v: bool(v.fillna(False).astype(bool).any())).to_dict()


def metric_columns(metric: str) -> tuple[str, str]:
    """(summary column, trace column) of a metric name, or one line naming the choices."""
    if metric not in METRICS:
        from relaysim.errors import ScenarioError

        raise ScenarioError(f"unknown metric {metric!r}; choose one of {', '.join(METRICS)}")
    return METRICS[metric]


def check_table_options(strategies: list[str], metric: str, baseline: str | None) -> None:
    """One line if the metric is unknown or the baseline is not among the strategies."""
    metric_columns(metric)
    if baseline is not None and baseline not in strategies:
        from relaysim.errors import ScenarioError

        raise ScenarioError(
            f"--baseline {baseline!r} is not one of the strategies compared ({', '.join(strategies)})"
        )


def compare_table(
    out_dir: str | Path,
    scenario_name: str,
    strategies: list[str],
    seeds: list[int],
    metric: str = "psi",
    baseline: str | None = None,
) -> pd.DataFrame:
    """:func:`paired_table` for one scenario and these seeds, read from a results folder."""
    from relaysim.recorder import partition_value

    check_table_options(strategies, metric, baseline)
    summary = read_table(out_dir, "summary")
    summary = summary[(summary.scenario == scenario_name) & summary.seed.isin(seeds)]
    one_configuration(summary, str(out_dir))
    chosen = [int(x) for x in seeds]  # pyarrow cannot type an empty value set
    runs = ds.field("seed").isin(chosen) if chosen else ds.scalar(False)
    trace = TableRuns(out_dir, "trace").narrowed((ds.field("scenario") == scenario_name) & runs)
    stored = [partition_value(st) for st in strategies]  # names as the partitions hold them
    table = paired_table(
        summary, trace, stored, metric, None if baseline is None else partition_value(baseline)
    )
    names = dict(zip(stored, strategies, strict=True))
    table["strategy"] = table["strategy"].map(names)
    table["baseline"] = table["baseline"].map(names)
    return table


def compare(
    scenario: Scenario,
    strategies: list[str],
    seeds: list[int],
    out_dir: str | Path,
    jobs: int = 1,
    progress=None,
    scheduler: str | None = None,
    connect_timeout_s: float = 10.0,
    metric: str = "psi",
    baseline: str | None = None,
    options: dict[str, dict] | None = None,
) -> tuple[pd.DataFrame, Path]:
    """A paired comparison, run and tabulated: the table (see :func:`paired_table`) and where
    it was written (``OUT/compare/<scenario>.parquet``), as `relaysim compare` prints them."""
    from relaysim.errors import ResultsError

    check_table_options(strategies, metric, baseline)  # before anything runs
    run_comparison(
        scenario, strategies, seeds, out_dir, jobs, progress, scheduler, connect_timeout_s, options
    )
    table = compare_table(out_dir, scenario.name, strategies, seeds, metric, baseline)
    path = Path(out_dir) / "compare" / f"{scenario.name}.parquet"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        table.to_parquet(path, index=False)
    except OSError as exc:
        raise ResultsError(f"cannot write {path}: {exc.strerror or exc}") from None
    return table, path


# Sweeps ----------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class PlannedRun:
    """One run of a sweep, fixed before anything runs."""

    run_id: str
    point: dict  # the swept values, key path -> value
    strategy: str
    seed: int
    scenario_json: str
    #: config_hash, code_hash and options_hash (relaysim.identity): what a stale run differs in
    hashes: dict = field(default_factory=dict, compare=False)


#: The most replications a sweep file may ask for, and the most runs it may plan in all (grid
#: points x zipped rows x strategies x replications). Both are checked before anything is
#: expanded, so a typo such as ``replications: 100000000`` fails at once instead of hanging.
MAX_REPLICATIONS = 10_000
MAX_SWEEP_RUNS = 100_000
#: Seeds are stored as 64-bit integers in every results table.
MAX_SEED = 2**63 - 1

_SWEEP_KEYS = ("base", "grid", "name", "replications", "seed", "set", "strategies", "zip")
_NAME = re.compile(r"^[A-Za-z0-9_.-]+$")  # what Scenario.name accepts


def load_sweep(path: str | Path) -> tuple[dict, Path]:
    """The checked sweep document and its folder (``base`` is relative to it).

    Every key is checked for its type and range, so a malformed file fails here with one line
    naming the file and the key. The document comes back normalised: ``strategies`` a list,
    ``grid`` and ``zip`` mappings, ``set`` a list, ``replications`` an int, ``seed`` an int or
    None (the base scenario's), ``name`` a string or None.
    """
    from relaysim.errors import ScenarioError
    from relaysim.scenario import read_yaml

    path = Path(path)
    try:
        exists, regular = path.exists(), path.is_file()
    except (OSError, ValueError) as exc:  # a name too long, a NUL byte
        raise ScenarioError(
            f"{str(path)[:80]}: cannot read ({getattr(exc, 'strerror', None) or exc})"
        ) from None
    if not exists:
        raise ScenarioError(f"{path}: no such sweep file")
    if not regular:  # /dev/zero, a FIFO or a folder: never read it
        raise ScenarioError(f"{path}: not a regular file; a sweep file is a YAML file")
    doc = read_yaml(path)
    unknown = sorted((k for k in doc if k not in _SWEEP_KEYS), key=str)  # YAML keys need not be strings
    if unknown:
        near = difflib.get_close_matches(str(unknown[0]), _SWEEP_KEYS, n=1)
        hint = f"did you mean '{near[0]}'?" if near else f"valid keys: {', '.join(_SWEEP_KEYS)}"
        raise ScenarioError(f"{path}: unknown sweep key '{unknown[0]}'; {hint}")
    for key in ("base", "strategies"):
        if key not in doc:
            raise ScenarioError(f"{path}: a sweep needs '{key}'")
    base = doc["base"]
    if not isinstance(base, str) or not base.strip():
        raise ScenarioError(
            f"{path}: base: expected the path of a scenario file (relative to the sweep file), got {base!r}"
        )
    name = doc.get("name")
    if "name" in doc and (not isinstance(name, str) or not _NAME.match(name)):
        raise ScenarioError(
            f"{path}: name: expected a scenario name (letters, digits, '.', '_', '-'), got {name!r}"
        )
    checked = {
        "base": base,
        "name": name,
        "strategies": _sweep_strategies(doc["strategies"], path),
        "replications": _whole_number(doc, "replications", path, 1, MAX_REPLICATIONS, default=1),
        "seed": _whole_number(doc, "seed", path, 0, MAX_SEED, default=None),
        "set": _sweep_set(doc.get("set"), path),
        "grid": _sweep_axis(doc, "grid", path),
        "zip": _sweep_axis(doc, "zip", path),
    }
    both = sorted(set(checked["grid"]) & set(checked["zip"]))
    if both:
        raise ScenarioError(f"{path}: '{both[0]}' is under both 'grid' and 'zip'; sweep it on one of them")
    lengths = {len(v) for v in checked["zip"].values()}
    if len(lengths) > 1:
        raise ScenarioError(f"{path}: every list under 'zip' needs the same length, got {sorted(lengths)}")
    _repeated_zip_row(checked["zip"], path)
    return checked, path.parent


def _sweep_strategies(value: Any, path: Path) -> list[str]:
    """The strategy names: a list of registered names, or one comma-separated string."""
    from relaysim.errors import ScenarioError
    from relaysim.scenario import check_strategy_names

    names = [s.strip() for s in value.split(",")] if isinstance(value, str) else value
    if not isinstance(names, list) or not names or not all(isinstance(n, str) and n.strip() for n in names):
        raise ScenarioError(
            f"{path}: strategies: expected a list of registered strategy names (or one comma-separated "
            f"string), got {value!r}"
        )
    names = [n.strip() for n in names]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        # Both entries would plan the same run ids and write the same partitions.
        raise ScenarioError(
            f"{path}: strategies: '{twice[0]}' is listed twice; each runs once per point and seed"
        )
    for name in names:
        check_strategy_names({"strategy": name}, f"{path}: strategies")
    return names


def _whole_number(doc: dict, key: str, path: Path, low: int, high: int, default: int | None) -> int | None:
    """``doc[key]`` as an int in [low, high] (``default`` when absent). Strings, floats (2.7
    would silently become 2) and booleans (a YAML ``yes`` is True, an int in Python) are refused."""
    from relaysim.errors import ScenarioError

    if key not in doc:
        return default
    value = doc[key]
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        what = f"a whole number from {low:,} to {high:,}" if high < MAX_SEED else f"a whole number >= {low}"
        raise ScenarioError(f"{path}: {key}: expected {what}, got {value!r}")
    return value


def _sweep_set(value: Any, path: Path) -> list[str]:
    """The fixed overrides: a list of ``KEY.PATH=VALUE`` strings."""
    from relaysim.errors import ScenarioError

    if value is None:
        return []
    if not isinstance(value, list):
        raise ScenarioError(
            f"{path}: 'set' must be a list of KEY.PATH=VALUE strings, got {type(value).__name__} {value!r}"
        )
    for item in value:
        if not isinstance(item, str) or not item.partition("=")[0].strip() or "=" not in item:
            raise ScenarioError(f"{path}: set: item {item!r} is not a KEY.PATH=VALUE string")
    return value


def _sweep_axis(doc: dict, axis: str, path: Path) -> dict[str, list]:
    """``grid`` or ``zip``: a mapping of key path -> non-empty list of plain values."""
    import json

    from relaysim.errors import ScenarioError

    value = doc.get(axis)
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ScenarioError(
            f"{path}: '{axis}' must be a mapping of KEY.PATH -> list of values "
            f"(e.g. relay.speed_mps: [20, 30]), got {type(value).__name__} {value!r}"
        )
    for key, values in value.items():
        # A key is applied as the override "KEY=VALUE": it cannot hold '=' or an empty part.
        if not isinstance(key, str) or "=" in key or not all(p.strip() == p and p for p in key.split(".")):
            raise ScenarioError(
                f"{path}: {axis}: {key!r} is not a KEY.PATH (dotted keys, e.g. relay.speed_mps)"
            )
        if not isinstance(values, list):
            raise ScenarioError(
                f"{path}: {axis}: {key}: expected a list of values, got {type(values).__name__} {values!r}"
            )
        if not values:
            raise ScenarioError(
                f"{path}: {axis}: {key}: the list is empty; give at least one value or drop the key"
            )
        for item in values:
            try:
                json.dumps(item, allow_nan=True)  # applied as JSON; a YAML date or a set is not
            except (TypeError, ValueError):
                raise ScenarioError(
                    f"{path}: {axis}: {key}: '{item}' is not a number, string, boolean, null, list or "
                    "mapping (quote it to pass it as a string)"
                ) from None
        if axis == "grid":  # a zip column may repeat a value; its rows are checked whole
            seen: set = set()
            for item in values:
                if _same(item) in seen:
                    raise ScenarioError(
                        f"{path}: grid: {key}: {_shown(item)} is listed twice; each value is one point "
                        "(the same runs twice would overwrite each other)"
                    )
                seen.add(_same(item))
    return value


def _same(value: Any) -> tuple:
    """What makes two swept values the same point, as a hashable key: equal numbers (20 and
    20.0, in lists and mappings too; a boolean is not a number here), NaN and NaN, equal text."""
    if isinstance(value, bool):
        return ("bool", value)
    if isinstance(value, int | float):
        return ("nan",) if value != value else ("number", value)
    if isinstance(value, list):
        return ("list", tuple(_same(v) for v in value))
    if isinstance(value, dict):
        return ("map", tuple(sorted(((str(k), _same(v)) for k, v in value.items()), key=lambda kv: kv[0])))
    return ("text", value) if isinstance(value, str) else ("other", repr(value))


def _shown(value: Any) -> str:
    """A swept value as a message shows it (JSON, shortened)."""
    import json

    text = json.dumps(value, allow_nan=True)
    return text if len(text) <= 60 else f"{text[:57]}..."


def _repeated_zip_row(zipped: dict[str, list], path: Path) -> None:
    """One line if two rows of ``zip`` are the same values throughout (one point twice)."""
    from relaysim.errors import ScenarioError

    first: dict[tuple, int] = {}
    for number, row in enumerate(zip(*zipped.values(), strict=True), start=1):
        same = tuple(_same(v) for v in row)
        if same in first:
            values = ", ".join(f"{k}={_shown(v)}" for k, v in zip(zipped, row, strict=True))
            raise ScenarioError(
                f"{path}: zip: row {number} ({values}) repeats row {first[same]}; each row is one point"
            )
        first[same] = number


def _override(raw: dict, item: str, source: str) -> None:
    """``apply_override`` with its error naming the sweep file and key instead of ``--set``."""
    from relaysim.errors import ScenarioError
    from relaysim.scenario import apply_override

    try:
        apply_override(raw, item)
    except ScenarioError as exc:
        raise ScenarioError(f"{source}: {str(exc).removeprefix('--set ')}") from None


def plan_sweep(path: str | Path, options: dict[str, dict] | None = None) -> list[PlannedRun]:
    """Expand a sweep file into its run matrix (grid x zipped rows x strategies x seeds). Each
    run's id covers the exact scenario, strategy, parameters, seed, the strategy's
    command-line-only ``options`` and the code (relaysim.identity)."""
    import copy
    import hashlib
    import itertools
    import json

    from relaysim import identity, registry
    from relaysim.errors import ScenarioError
    from relaysim.scenario import check_strategy_names, read_yaml, resolve_extends, scenario_from_dict

    doc, folder = load_sweep(path)
    grid, zipped, strategies = doc["grid"], doc["zip"], doc["strategies"]
    replications = doc["replications"]
    zip_length = len(next(iter(zipped.values()))) if zipped else 1
    points = math.prod(len(v) for v in grid.values()) * zip_length
    total = points * len(strategies) * replications
    if total > MAX_SWEEP_RUNS:  # counted before anything is expanded
        raise ScenarioError(
            f"{path}: the sweep plans {total:,} runs ({points:,} points x {len(strategies)} strategies x "
            f"{replications:,} replications); at most {MAX_SWEEP_RUNS:,} per sweep file: split it or "
            "shrink the grid"
        )
    base_path = folder / doc["base"]
    try:
        exists, regular = base_path.exists(), base_path.is_file()
    except (OSError, ValueError) as exc:  # a name too long, a NUL byte
        raise ScenarioError(f"{path}: base: cannot read ({getattr(exc, 'strerror', None) or exc})") from None
    if not exists:
        raise ScenarioError(f"{path}: base: no such scenario file {base_path}")
    if not regular:  # /dev/zero, a FIFO or a folder: never read it
        raise ScenarioError(f"{path}: base: {base_path} is not a regular file; name a scenario YAML file")
    try:
        base = resolve_extends(read_yaml(base_path), base_path)
    except ScenarioError as exc:
        raise ScenarioError(f"{path}: base: {exc}") from None
    code = {st: identity.code_hash(registry.info(st).target.partition(":")[0]) for st in strategies}
    zip_rows = [dict(zip(zipped, row, strict=True)) for row in zip(*zipped.values(), strict=True)] or [{}]
    grid_rows = [dict(zip(grid, combo, strict=True)) for combo in itertools.product(*grid.values())] or [{}]
    runs = []
    points_seen: dict[str, dict] = {}
    for g in grid_rows:
        for z in zip_rows:
            point = {**g, **z}
            raw = copy.deepcopy(base)
            for item in doc["set"]:
                _override(raw, item, f"{path}: set")
            for key, value in point.items():
                _override(raw, f"{key}={json.dumps(value)}", f"{path}: {'grid' if key in g else 'zip'}")
            # The point's id hashes the whole resolved scenario (not only the swept values), so
            # two sweeps with the same name and grid but different `set:` never share a run.
            content = {k: v for k, v in raw.items() if k != "name"}
            point_id = hashlib.sha256(json.dumps(content, sort_keys=True, default=str).encode()).hexdigest()[
                :8
            ]
            if point_id in points_seen:  # e.g. two keys that set the same value
                raise ScenarioError(
                    f"{path}: the points {points_seen[point_id]} and {point} give the same scenario "
                    "(the same runs twice); drop one"
                )
            points_seen[point_id] = point
            base_name = doc["name"] if doc["name"] is not None else raw.get("name", "sweep")
            raw["name"] = f"{base_name}.{point_id}" if point else base_name
            check_strategy_names(raw, f"{path} at {point}")
            s = scenario_from_dict(raw, source=f"{path} at {point}")
            seed0 = doc["seed"] if doc["seed"] is not None else s.seed
            if seed0 + replications - 1 > MAX_SEED:
                raise ScenarioError(
                    f"{path}: seed: seeds {seed0} .. {seed0 + replications - 1} do not fit a results table "
                    "(the largest seed is 2**63 - 1)"
                )
            resolved = s.model_dump(mode="json")
            for strategy in strategies:
                opts = (options or {}).get(strategy)
                hashes = {
                    "config_hash": identity.config_hash(resolved, strategy),
                    "code_hash": code[strategy],
                    "options_hash": identity.options_hash(opts),
                }
                for seed in range(seed0, seed0 + replications):
                    run_id = identity.run_id(s.to_json(), strategy, seed, opts, code[strategy])
                    runs.append(PlannedRun(run_id, point, strategy, seed, s.to_json(), hashes))
    return runs


def check_runs(runs: list[PlannedRun], options: dict[str, dict] | None = None) -> None:
    """Build every strategy of every point once, as its runs will, so a parameter a file may not
    give (one that loads code), a bad value or a strategy whose constructor fails is one line
    before anything runs (and in a ``--dry-run``), not a failed run per seed."""
    from relaysim import registry
    from relaysim.engine.run import check_strategy_params
    from relaysim.errors import RelaysimError

    seen: set[tuple[str, str]] = set()
    for run in runs:
        if (run.scenario_json, run.strategy) in seen:
            continue
        seen.add((run.scenario_json, run.strategy))
        s = Scenario.model_validate_json(run.scenario_json)
        where = f"at {run.point}" if run.point else f"scenario {s.name}"
        try:
            check_strategy_params(s)
            registry.create(run.strategy, s.params_for(run.strategy), (options or {}).get(run.strategy))
        except RelaysimError as exc:
            raise type(exc)(f"sweep {where}: {exc}") from None


def sweep_table(runs: list[PlannedRun]) -> pd.DataFrame:
    """The sweep table: one row per planned run (``run_id``, ``strategy``, ``seed``) and a
    ``param.<key>`` column per swept key, to join with the result tables on ``run_id``.

    A column whose values are all of one kind (numbers, strings or booleans; nulls allowed)
    keeps that type. Any other column (values of mixed kinds, such as ``[1.0, null,
    from_bank]``, lists, mappings, or integers beyond 64 bits) holds every value as its JSON
    text, since a Parquet column has one type: read it back with ``json.loads``.
    """
    import json

    keys = list(dict.fromkeys(k for r in runs for k in r.point))
    columns: dict[str, Any] = {
        "run_id": [r.run_id for r in runs],
        "strategy": [r.strategy for r in runs],
        "seed": pd.Series([r.seed for r in runs], dtype="int64"),
    }
    for key in keys:
        values = [r.point.get(key) for r in runs]
        kinds = {_kind(v) for v in values if v is not None}
        if len(kinds) > 1 or kinds & {"json"}:
            values = [json.dumps(v, sort_keys=True) for v in values]
        columns[f"param.{key}"] = pd.Series(values, dtype=object if kinds == {"bool"} else None)
    return pd.DataFrame(columns)


def _kind(value: Any) -> str:
    """The kind of a swept value for the sweep table: bool, number, str or json."""
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "number" if -(2**63) <= value < 2**63 else "json"
    if isinstance(value, float):
        return "number"
    return "str" if isinstance(value, str) else "json"


def write_sweep_table(runs: list[PlannedRun], out_dir: str | Path, name: str) -> Path:
    """Write :func:`sweep_table` to ``<out_dir>/sweeps/<name>.parquet``; returns its path."""
    from relaysim.errors import ResultsError

    path = Path(out_dir) / "sweeps" / f"{name}.parquet"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        sweep_table(runs).to_parquet(path, index=False)
    except OSError as exc:
        raise ResultsError(f"{path}: cannot write the sweep table ({exc.strerror or exc})") from None
    return path


def run_status(out_dir: str | Path, run: PlannedRun) -> str:
    """``complete`` if the folder holds this exact run (its run id), finished, with exactly
    the files its manifest lists; ``stale`` if it holds a complete run of this partition that
    is not this one (:func:`stale_reason` says why); else ``missing`` or ``partial``."""
    return _status(out_dir, run)[0]


def stale_reason(out_dir: str | Path, run: PlannedRun) -> str:
    """Why the complete run stored for ``run``'s partition is not ``run`` ('' if it is)."""
    return _status(out_dir, run)[1]


def _status(out_dir: str | Path, run: PlannedRun) -> tuple[str, str]:
    import json

    from relaysim.identity import stale_reason as why
    from relaysim.recorder import partition, run_status_at

    name = json.loads(run.scenario_json)["name"]
    part = partition(name, run.strategy, run.seed)
    status = run_status_at(Path(out_dir), part)
    if status == "missing":
        return "missing", ""
    if status != "complete":
        return "partial", ""
    try:
        doc = json.loads((Path(out_dir) / "runs" / part / "manifest.json").read_text())
    except (OSError, ValueError):
        return "partial", ""
    if doc.get("run_id") == run.run_id:
        return "complete", ""
    return "stale", why(doc, run.hashes)


def held_elsewhere(out_dir: str | Path, run: PlannedRun) -> bool:
    """Whether ``run``'s partition is being written now by another writer (another relaysim
    process): its partition lock is held (:func:`relaysim.recorder.partition_busy`)."""
    import json

    from relaysim.recorder import partition, partition_busy

    return partition_busy(
        Path(out_dir), partition(json.loads(run.scenario_json)["name"], run.strategy, run.seed)
    )


#: How often a run whose partition another process is writing looks again (seconds).
_BUSY_POLL_S = 0.2


def _sweep_one(args) -> tuple[str, str, str | None]:
    """Run one planned run: ``(run_id, "done" | "failed" | "elsewhere", error)``. A run whose
    partition another process is writing (another sweep of the same file, or a worker of a
    killed one that has not ended yet) is waited for, not failed: ``elsewhere`` if that left
    this very run complete, else it is run here."""
    import json
    import time

    from relaysim.engine import simulate
    from relaysim.errors import RelaysimError
    from relaysim.recorder import PartitionBusy, partition, partition_busy

    scenario_json, strategy, seed, out_dir, options, run_id = args
    out = Path(out_dir)
    part = partition(json.loads(scenario_json)["name"], strategy, seed)
    while True:
        while partition_busy(out, part):
            time.sleep(_BUSY_POLL_S)
        if _status(out, PlannedRun(run_id, {}, strategy, seed, scenario_json))[0] == "complete":
            return run_id, "elsewhere", None  # written by another process since the sweep began
        try:
            result = simulate(
                Scenario.model_validate_json(scenario_json),
                strategy=strategy,
                seed=seed,
                out_dir=out_dir,
                options=options,
            )
        except PartitionBusy:
            continue  # taken by another process since it was free: wait for that one
        except RelaysimError as exc:
            return run_id, "failed", str(exc)
        except Exception as exc:  # noqa: BLE001 - a sweep records any failure of a run and goes on
            return run_id, "failed", f"internal error: {type(exc).__name__}: {exc}"
        if result.summary["run_id"] != run_id:  # the plan and the run must agree on identity
            planned = f"internal error: the run's id {result.summary['run_id']} is not the planned one"
            return run_id, "failed", planned
        return run_id, "done", None


def run_sweep(
    runs: list[PlannedRun],
    out_dir: str | Path,
    jobs: int = 1,
    fail_fast: bool = False,
    progress=None,
    scheduler: str | None = None,
    connect_timeout_s: float = 10.0,
    options: dict[str, dict] | None = None,
) -> dict[str, list]:
    """Run what is not complete yet; returns ids ``{"done": [...], "skipped": [...],
    "stale": [(id, reason), ...], "elsewhere": [...], "failed": [(id, error), ...]}``
    (``elsewhere``: runs another relaysim process was writing, waited for and found complete;
    see :func:`_sweep_one`). ``progress(report, periods)`` is called after each run;
    ``options``: command-line-only strategy parameters by strategy name (``--policy``)."""
    status = {r.run_id: _status(out_dir, r) for r in runs}
    todo = [r for r in runs if status[r.run_id][0] != "complete"]
    report: dict[str, list] = {
        "done": [],
        "skipped": [r.run_id for r in runs if status[r.run_id][0] == "complete"],
        "stale": [(r.run_id, status[r.run_id][1]) for r in todo if status[r.run_id][0] == "stale"],
        "elsewhere": [],
        "failed": [],
    }
    periods = {r.run_id: Scenario.model_validate_json(r.scenario_json).duration.control_periods for r in todo}
    opts = options or {}
    work = [(r.scenario_json, r.strategy, r.seed, str(out_dir), opts.get(r.strategy), r.run_id) for r in todo]
    results = map_unordered(_sweep_one, work, jobs, scheduler, connect_timeout_s)
    try:
        for run_id, outcome, error in results:
            report[outcome].append((run_id, error) if outcome == "failed" else run_id)
            if progress is not None:
                progress(report, 0 if outcome == "elsewhere" else periods[run_id])
            if outcome == "failed" and fail_fast:
                break
    finally:
        results.close()
    return report
