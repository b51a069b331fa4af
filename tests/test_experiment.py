"""Paired comparisons: interval maths on known data, same seeds for every strategy, jobs."""

import math

import pandas as pd
import pytest
from click.testing import CliRunner

from relaysim.cli import cli
from relaysim.experiment import t_interval


def test_t_interval_by_hand():
    # mean 3, sample sd sqrt(2.5) = 1.5811, t(0.975, 4) = 2.7764: half-width 1.9632
    ci = t_interval([1, 2, 3, 4, 5])
    assert ci.mean == 3.0
    assert ci.low == pytest.approx(3 - 1.963243, abs=1e-6) and ci.high == pytest.approx(
        3 + 1.963243, abs=1e-6
    )
    wide = t_interval([1, 2, 3, 4, 5], confidence=0.99)  # t(0.995, 4) = 4.6041
    assert wide.high - wide.mean == pytest.approx(4.604095 * math.sqrt(2.5) / math.sqrt(5), rel=1e-6)


def test_t_interval_needs_two_values():
    ci = t_interval([4.0])
    assert ci.mean == 4.0 and math.isnan(ci.low) and math.isnan(ci.high)


def compare(tmp_path, jobs, tiny_file):
    out = tmp_path / f"jobs{jobs}"
    result = CliRunner().invoke(
        cli,
        [
            "compare",
            str(tiny_file),
            "--strategies",
            "fixed,capf",
            "-r",
            "3",
            "--jobs",
            str(jobs),
            "--out",
            str(out),
            "-q",
        ],
    )
    assert result.exit_code == 0, result.output
    return out, pd.read_parquet(out / "compare" / "tiny.parquet")


def test_compare_pairs_seeds_and_is_the_same_with_one_or_two_jobs(tmp_path, tiny_file):
    out1, t1 = compare(tmp_path, 1, tiny_file)
    out2, t2 = compare(tmp_path, 2, tiny_file)
    pd.testing.assert_frame_equal(t1, t2)
    summary = pd.read_parquet(out1 / "summary")
    seeds = summary.groupby("strategy").seed.apply(sorted)
    assert seeds["fixed"] == seeds["capf"] == [3, 4, 5]
    # Recompute the table's numbers independently from the runs.
    per = summary.pivot_table(index="seed", columns="strategy", values="mean_throughput_bps")
    gains = 100 * (per.capf - per.fixed) / per.fixed
    row = t1.set_index("strategy").loc["capf"]
    assert row.gain_pct == pytest.approx(gains.mean()) and row.replications == 3
    assert row.mean_throughput_bps == pytest.approx(per.capf.mean())
    trace = pd.read_parquet(out1 / "trace").pivot_table(
        index=["seed", "tick"], columns="strategy", values="throughput_bps"
    )
    assert row.advantage_ratio == pytest.approx((trace.capf > trace.fixed).mean())
    assert t1.set_index("strategy").loc["fixed"].gain_pct == 0.0


def test_compare_needs_two_known_strategies(tmp_path, tiny_file):
    r = CliRunner().invoke(cli, ["compare", str(tiny_file), "--strategies", "capf", "--out", str(tmp_path)])
    assert r.exit_code != 0 and "at least two strategies" in r.output
    r = CliRunner().invoke(
        cli, ["compare", str(tiny_file), "--strategies", "capf,nope", "--out", str(tmp_path)]
    )
    assert r.exit_code == 1 and "unknown strategy 'nope'" in r.output


def test_compare_on_a_dask_local_cluster_matches(tmp_path, tiny_file):
    pytest.importorskip("distributed")
    _, local = compare(tmp_path, 1, tiny_file)
    out = tmp_path / "dask"
    r = CliRunner().invoke(
        cli,
        [
            "compare",
            str(tiny_file),
            "--strategies",
            "fixed,capf",
            "-r",
            "3",
            "--executor",
            "dask",
            "--jobs",
            "2",
            "--out",
            str(out),
            "-q",
        ],
    )
    assert r.exit_code == 0, r.output
    pd.testing.assert_frame_equal(local, pd.read_parquet(out / "compare" / "tiny.parquet"))
    bad = CliRunner().invoke(cli, ["compare", str(tiny_file), "--executor", "local", "--scheduler", "x:1"])
    assert bad.exit_code == 2 and "does not go with --executor local" in bad.output
