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


def _run_one(args) -> None:
    from relaysim.engine import simulate

    scenario_json, strategy, seed, out_dir = args
    simulate(Scenario.model_validate_json(scenario_json), strategy=strategy, seed=seed, out_dir=out_dir)


def run_comparison(
    scenario: Scenario,
    strategies: list[str],
    seeds: list[int],
    out_dir: str | Path,
    jobs: int = 1,
    progress=None,
) -> None:
    """Run every strategy on every seed into one results folder."""
    work = [(scenario.model_dump_json(), st, seed, str(out_dir)) for seed in seeds for st in strategies]
    if jobs <= 1:
        for item in work:
            _run_one(item)
            if progress is not None:
                progress()
        return
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        for _ in pool.map(_run_one, work):
            if progress is not None:
                progress()


def compare_table(
    out_dir: str | Path, scenario_name: str, strategies: list[str], seeds: list[int]
) -> pd.DataFrame:
    """The comparison table (one row per strategy) from a results folder."""
    summary = read_table(out_dir, "summary")
    summary = summary[(summary.scenario == scenario_name) & summary.seed.isin(seeds)]
    trace = read_table(out_dir, "trace", columns=["scenario", "strategy", "seed", "tick", "throughput_bps"])
    trace = trace[(trace.scenario == scenario_name) & trace.seed.isin(seeds)]
    per_seed = summary.pivot_table(index="seed", columns="strategy", values="mean_throughput_bps")
    base = strategies[0]
    wide = trace.pivot_table(index=["seed", "tick"], columns="strategy", values="throughput_bps")
    rows = []
    for st in strategies:
        mean = t_interval(per_seed[st])
        gain = t_interval(100.0 * (per_seed[st] - per_seed[base]) / per_seed[base])
        advantage = float((wide[st] > wide[base]).mean())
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
                "advantage_ratio": advantage,
            }
        )
    return pd.DataFrame(rows)
