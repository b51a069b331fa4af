"""relaysim query and the --where parser: filters, grouping, formats, and clear errors."""

import json

import pandas as pd
import pytest
from click.testing import CliRunner

from relaysim.cli import cli
from relaysim.engine import simulate
from relaysim.errors import ResultsError
from relaysim.results import parse_where, query


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    from relaysim.scenario import scenario_from_dict

    from .conftest import TINY

    out = tmp_path_factory.mktemp("q")
    s = scenario_from_dict(TINY)
    for strategy in ("fixed", "capf"):
        for seed in (1, 2, 3):
            simulate(s, strategy=strategy, seed=seed, out_dir=out)
    return out


def test_where_filters_partitions_and_columns(results):
    df = query(results, "summary", "strategy == 'capf' and seed in [1, 3]")
    assert sorted(zip(df.strategy, df.seed, strict=True)) == [("capf", 1), ("capf", 3)]
    trace = query(results, "trace", "not (strategy == 'fixed') and time_s >= 19.5")
    assert set(trace.strategy) == {"capf"} and (trace.time_s >= 19.5).all() and len(trace) == 3 * 5


def test_group_by_and_metrics_match_pandas(results):
    df = query(results, "summary", None, ["strategy"], ["mean_throughput_bps", "count(seed)", "max(seed)"])
    raw = pd.read_parquet(results / "summary")
    expected = raw.groupby("strategy").mean_throughput_bps.mean()
    for row in df.itertuples():
        assert row.mean_mean_throughput_bps == pytest.approx(expected[row.strategy])
        assert row.count_seed == 3 and row.max_seed == 3


def test_cli_formats(results):
    r = CliRunner().invoke(
        cli,
        [
            "query",
            str(results),
            "--where",
            "seed == 2",
            "--group-by",
            "strategy",
            "--metrics",
            "mean_throughput_bps",
            "--format",
            "json",
        ],
    )
    assert r.exit_code == 0, r.output
    rows = json.loads(r.output)
    assert {row["strategy"] for row in rows} == {"capf", "fixed"}
    r = CliRunner().invoke(cli, ["query", str(results), "--format", "csv"])
    assert r.output.splitlines()[0].startswith("periods,") and len(r.output.splitlines()) == 7


@pytest.mark.parametrize(
    ("where", "message"),
    [("seed >> 2", "cannot read"), ("seed ==", "not a valid expression"), ("2 == seed", "column name")],
)
def test_bad_where(where, message):
    with pytest.raises(ResultsError, match=message):
        parse_where(where)


def test_bad_query_arguments_are_one_line(results, tmp_path):
    for args, message in (
        (["--metrics", "avg(wall_s)"], "unknown aggregate 'avg'"),
        (["--group-by", "nope"], "no column 'nope'"),
        (["--where", "seed >> 2"], "--where: cannot read"),
    ):
        r = CliRunner().invoke(cli, ["query", str(results), *args])
        assert r.exit_code == 1 and message in r.output and "Traceback" not in r.output
    r = CliRunner().invoke(cli, ["query", str(tmp_path)])
    assert r.exit_code == 1 and "no 'summary' table" in r.output
