"""Paired comparisons over replications: every strategy runs on the same seeds.

Because fading and CSI noise depend only on the seed (common random numbers), the runs of two
strategies with the same seed see the same channel, so per-seed differences are fair pairs. For
each strategy the table reports the mean throughput with a 95 % t-interval across replications,
the paired gain over the first strategy (per-seed percentage gains, with their own t-interval),
and the advantage ratio: the share of recorded periods in which the strategy's throughput is
strictly higher than the first strategy's at the same tick and seed.
"""

from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from relaysim.results import read_table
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


def map_unordered(fn, items: list, jobs: int = 1, scheduler: str | None = None):
    """Yield ``fn(item)`` for every item as runs finish: in this process (``jobs`` 1), on a
    local process pool, or on a Dask distributed cluster (``scheduler`` an address, or "local"
    for a ``LocalCluster`` of ``jobs`` workers). Results do not depend on which."""
    if scheduler is not None:
        try:
            from distributed import Client, LocalCluster, as_completed
        except ImportError:
            from relaysim.errors import RelaysimError

            raise RelaysimError("a Dask scheduler needs the dask extra: pip install -e '.[dask]'") from None
        local = scheduler == "local"
        cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True) if local else None
        with Client(cluster if cluster is not None else scheduler) as client:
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
    from concurrent.futures import as_completed as done

    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = [pool.submit(fn, item) for item in items]
        try:
            for future in done(futures):
                yield future.result()
        finally:
            for f in futures:
                f.cancel()


def _run_one(args) -> None:
    from relaysim.engine import simulate

    scenario_json, strategy, seed, out_dir = args
    simulate(Scenario.model_validate_json(scenario_json), strategy=strategy, seed=seed, out_dir=out_dir)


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
) -> None:
    """Run every strategy on every seed into one results folder."""
    check_strategies(strategies)
    work = [(scenario.model_dump_json(), st, seed, str(out_dir)) for seed in seeds for st in strategies]
    for _ in map_unordered(_run_one, work, jobs, scheduler):
        if progress is not None:
            progress()


def paired_table(summary: pd.DataFrame, trace: pd.DataFrame, strategies: list[str]) -> pd.DataFrame:
    """The comparison table (one row per strategy, gains against ``strategies[0]``) from the
    summary and trace rows of one scenario."""
    per_seed = summary.pivot_table(index="seed", columns="strategy", values="mean_throughput_bps")
    base = strategies[0]
    wide = trace.pivot_table(index=["seed", "tick"], columns="strategy", values="throughput_bps")
    rows = []
    for st in strategies:
        mean = t_interval(per_seed[st].dropna())
        gain = t_interval((100.0 * (per_seed[st] - per_seed[base]) / per_seed[base]).dropna())
        rows.append(
            {
                "strategy": st,
                "replications": int(per_seed[st].count()),
                "mean_throughput_bps": mean.mean,
                "ci_low": mean.low,
                "ci_high": mean.high,
                "gain_pct": gain.mean,
                "gain_ci_low": gain.low,
                "gain_ci_high": gain.high,
                "advantage_ratio": float((wide[st] > wide[base]).mean()),
            }
        )
    return pd.DataFrame(rows)


def compare_table(
    out_dir: str | Path, scenario_name: str, strategies: list[str], seeds: list[int]
) -> pd.DataFrame:
    """:func:`paired_table` for one scenario and these seeds, read from a results folder."""
    summary = read_table(out_dir, "summary")
    summary = summary[(summary.scenario == scenario_name) & summary.seed.isin(seeds)]
    trace = read_table(out_dir, "trace", columns=["scenario", "strategy", "seed", "tick", "throughput_bps"])
    trace = trace[(trace.scenario == scenario_name) & trace.seed.isin(seeds)]
    from relaysim.recorder import partition_value

    stored = [partition_value(st) for st in strategies]  # names as the partitions hold them
    table = paired_table(summary, trace, stored)
    table["strategy"] = table["strategy"].map(dict(zip(stored, strategies, strict=True)))
    return table


# Sweeps ----------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class PlannedRun:
    """One run of a sweep, fixed before anything runs."""

    run_id: str
    point: dict  # the swept values, key path -> value
    strategy: str
    seed: int
    scenario_json: str


def load_sweep(path: str | Path) -> tuple[dict, Path]:
    """The raw sweep document and its folder (``base`` is relative to it)."""
    import difflib

    from relaysim.errors import ScenarioError
    from relaysim.scenario import read_yaml

    path = Path(path)
    if not path.exists():
        raise ScenarioError(f"{path}: no such sweep file")
    doc = read_yaml(path)
    allowed = {"base", "strategies", "replications", "seed", "set", "grid", "zip", "name"}
    unknown = sorted(set(doc) - allowed)
    if unknown:
        near = difflib.get_close_matches(unknown[0], allowed, n=1)
        hint = f"did you mean '{near[0]}'?" if near else f"valid keys: {', '.join(sorted(allowed))}"
        raise ScenarioError(f"{path}: unknown sweep key '{unknown[0]}'; {hint}")
    for key in ("base", "strategies"):
        if key not in doc:
            raise ScenarioError(f"{path}: a sweep needs '{key}'")
    return doc, path.parent


def plan_sweep(path: str | Path) -> list[PlannedRun]:
    """Expand a sweep file into its run matrix (grid x zipped rows x strategies x seeds)."""
    import copy
    import hashlib
    import itertools
    import json

    from relaysim.errors import ScenarioError
    from relaysim.scenario import (
        apply_override,
        check_strategy_names,
        read_yaml,
        resolve_extends,
        scenario_from_dict,
    )

    doc, folder = load_sweep(path)
    base_path = folder / doc["base"]
    grid = doc.get("grid") or {}
    zipped = doc.get("zip") or {}
    lengths = {len(v) for v in zipped.values()}
    if len(lengths) > 1:
        raise ScenarioError(f"{path}: every list under 'zip' needs the same length, got {sorted(lengths)}")
    zip_rows = [dict(zip(zipped, row, strict=True)) for row in zip(*zipped.values(), strict=True)] or [{}]
    grid_rows = [dict(zip(grid, combo, strict=True)) for combo in itertools.product(*grid.values())] or [{}]
    strategies = doc["strategies"]
    if isinstance(strategies, str):
        strategies = [s.strip() for s in strategies.split(",")]
    for strategy in strategies:
        check_strategy_names({"strategy": strategy}, f"{path}: strategies")
    replications = int(doc.get("replications", 1))
    runs = []
    base = resolve_extends(read_yaml(base_path), base_path)
    for g in grid_rows:
        for z in zip_rows:
            point = {**g, **z}
            raw = copy.deepcopy(base)
            for item in doc.get("set", []):
                apply_override(raw, item)
            for key, value in point.items():
                apply_override(raw, f"{key}={json.dumps(value)}")
            # The point's id hashes the whole resolved scenario (not only the swept values), so
            # two sweeps with the same name and grid but different `set:` never share a run.
            content = {k: v for k, v in raw.items() if k != "name"}
            point_id = hashlib.sha256(json.dumps(content, sort_keys=True, default=str).encode()).hexdigest()[
                :8
            ]
            base_name = doc.get("name", raw.get("name", "sweep"))
            raw["name"] = f"{base_name}.{point_id}" if point else base_name
            check_strategy_names(raw, f"{path} at {point}")
            s = scenario_from_dict(raw, source=f"{path} at {point}")
            seed0 = int(doc.get("seed", s.seed))
            for strategy in strategies:
                for seed in range(seed0, seed0 + replications):
                    key = json.dumps([s.to_json(), strategy, s.params_for(strategy), seed], sort_keys=True)
                    runs.append(
                        PlannedRun(
                            hashlib.sha256(key.encode()).hexdigest()[:16], point, strategy, seed, s.to_json()
                        )
                    )
    return runs


def run_status(out_dir: str | Path, run: PlannedRun) -> str:
    """``complete`` if the folder holds this exact run (its run id), finished, with exactly
    the files its manifest lists; else ``missing`` or ``partial``."""
    import json

    from relaysim.recorder import partition, run_status_at
    from relaysim.scenario import Scenario as _Scenario

    name = _Scenario.model_validate_json(run.scenario_json).name
    part = partition(name, run.strategy, run.seed)
    status = run_status_at(Path(out_dir), part)
    if status == "missing":
        return "missing"
    if status != "complete":
        return "partial"
    doc = json.loads((Path(out_dir) / "runs" / part / "manifest.json").read_text())
    return "complete" if doc.get("run_id") == run.run_id else "partial"


def _sweep_one(args) -> tuple[str, str | None]:
    from relaysim.engine import simulate
    from relaysim.errors import RelaysimError

    run_id, scenario_json, strategy, seed, out_dir = args
    try:
        simulate(
            Scenario.model_validate_json(scenario_json),
            strategy=strategy,
            seed=seed,
            out_dir=out_dir,
            run_id=run_id,
        )
    except RelaysimError as exc:
        return run_id, str(exc)
    except Exception as exc:  # noqa: BLE001 - a sweep records any failure of a run and goes on
        return run_id, f"internal error: {type(exc).__name__}: {exc}"
    return run_id, None


def run_sweep(
    runs: list[PlannedRun],
    out_dir: str | Path,
    jobs: int = 1,
    fail_fast: bool = False,
    progress=None,
    scheduler: str | None = None,
) -> dict[str, list]:
    """Run what is not complete yet; returns ids ``{"done": [...], "skipped": [...],
    "failed": [(id, error), ...]}``. ``progress(report, periods)`` is called after each run."""
    todo = [r for r in runs if run_status(out_dir, r) != "complete"]
    report: dict[str, list] = {"done": [], "skipped": [r.run_id for r in runs if r not in todo], "failed": []}
    periods = {r.run_id: Scenario.model_validate_json(r.scenario_json).duration.control_periods for r in todo}
    work = [(r.run_id, r.scenario_json, r.strategy, r.seed, str(out_dir)) for r in todo]
    results = map_unordered(_sweep_one, work, jobs, scheduler)
    try:
        for run_id, error in results:
            (report["failed"] if error else report["done"]).append((run_id, error) if error else run_id)
            if progress is not None:
                progress(report, periods[run_id])
            if error and fail_fast:
                break
    finally:
        results.close()
    return report
