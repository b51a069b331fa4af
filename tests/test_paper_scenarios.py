"""End-to-end: every bundled paper scenario, shortened with --set, through the console script."""

import pandas as pd
import pytest

from .conftest import run_cli

CASES = [
    ("paper-s1", "capf", 6),
    ("paper-s2", "fixed", 4),
    ("paper-s2-weighted", "capf", 4),
    ("paper-s3", "capf-game", 4),
]


@pytest.mark.parametrize(("scenario", "strategy", "links"), CASES)
def test_paper_scenario_runs_end_to_end(tmp_path, scenario, strategy, links):
    result = run_cli(
        "run",
        scenario,
        "--strategy",
        strategy,
        "--set",
        "duration.control_periods=20000",
        "--out",
        str(tmp_path),
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    # A shortened run is another configuration: stored under the scenario's name and a hash.
    assert f"relaysim run: {scenario}." in result.stdout and f" / {strategy} / seed" in result.stdout
    assert f"stored as scenario '{scenario}." in result.stderr
    summary = pd.read_parquet(tmp_path / "summary")
    assert summary.periods.tolist() == [20000]
    ls = pd.read_parquet(tmp_path / "link_summary")
    assert len(ls) == links and (ls.mean_rate_bps >= 0).all()
    trace = pd.read_parquet(tmp_path / "trace")
    assert len(trace) == 200 and trace.throughput_bps.between(0, 6 * links).all()


def test_capf_beats_fixed_on_paper_s2_shortened(tmp_path):
    # Over the first 2000 s CAPF moves the relay ~50 km towards the UAVs (measured +9%); the
    # fixed orbit stays put. The full-length gain is larger (docs/model.md).
    for strategy in ("fixed", "capf"):
        r = run_cli(
            "run",
            "paper-s2",
            "-q",
            "-s",
            strategy,
            "--set",
            "duration.control_periods=200000",
            "--out",
            str(tmp_path),
        )
        assert r.returncode == 0, r.stderr
    s = pd.read_parquet(tmp_path / "summary").set_index("strategy").mean_throughput_bps
    assert s["capf"] > 1.05 * s["fixed"]
