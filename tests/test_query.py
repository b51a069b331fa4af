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


# Issue 16: group-by and metric columns given twice, empty or absent are one line, not a
# traceback; a table printed into a file or a pipe keeps each row on one line.


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--group-by", "seed,seed"], "error: --group-by: 'seed' is given twice"),
        (["--group-by", "strategy, seed ,seed"], "error: --group-by: 'seed' is given twice"),
        (["--group-by", ""], "error: --group-by: no column given"),
        (["--group-by", " , "], "error: --group-by: no column given"),
        (["--group-by", "seed,"], "error: --group-by: an empty column name in 'seed,'"),
        (["--group-by", "seed,,strategy"], "error: --group-by: an empty column name in 'seed,,strategy'"),
        (["--metrics", ""], "error: --metrics: no column given"),
        (["--metrics", "wall_s,wall_s"], "error: --metrics: 'wall_s' is given twice"),
        (
            ["--metrics", "wall_s,mean( wall_s )"],
            "error: --metrics: 'mean( wall_s )' is mean(wall_s), given twice",
        ),
        (["--metrics", "max(nope)"], "error: --metrics: no column 'nope' in summary"),
        (["--table", "trace", "--group-by", "nope"], "error: --group-by: no column 'nope' in trace"),
    ],
)
def test_bad_group_by_and_metrics_columns_are_one_line(results, args, message):
    r = CliRunner().invoke(cli, ["query", str(results), *args])
    assert r.exit_code == 1 and isinstance(r.exception, SystemExit), repr(r.exception)
    (line,) = r.output.strip().splitlines()
    assert line.startswith(message), line


def test_a_metric_named_as_a_group_by_column_is_one_line(tmp_path):
    part = tmp_path / "summary" / "scenario=s" / "strategy=a" / "seed=1"
    part.mkdir(parents=True)
    pd.DataFrame({"x": [1.0, 2.0], "mean_x": [1.0, 1.0]}).to_parquet(part / "part-0.parquet")
    with pytest.warns(UserWarning, match="not complete"):  # no manifest: a foreign run
        with pytest.raises(
            ResultsError, match=r"--metrics: 'x' would be named 'mean_x', a --group-by column"
        ):
            query(tmp_path, "summary", None, ["mean_x"], ["x"])
        assert query(tmp_path, "summary", None, ["mean_x"], ["max(x)"]).max_x.tolist() == [2.0]


def test_only_the_columns_grouped_and_aggregated_are_read(results, monkeypatch):
    from relaysim import results as module

    read, asked = module._to_pandas, []

    def reading(dataset, where, filter=None, columns=None):
        asked.append(columns)
        return read(dataset, where, filter, columns)

    monkeypatch.setattr(module, "_to_pandas", reading)
    df = query(results, "trace", "strategy == 'capf'", ["seed"], ["max(time_s)", "count(tick)"])
    assert asked == [["seed", "time_s", "tick"]]
    assert list(df.columns) == ["seed", "max_time_s", "count_tick"]
    assert df.max_time_s.tolist() == [19.9] * 3 and df.count_tick.tolist() == [200] * 3
    sizes = query(results, "summary", None, ["strategy"])
    assert list(sizes.columns) == ["strategy", "size"] and sizes["size"].tolist() == [3, 3]


def test_a_table_into_a_file_keeps_every_row_on_one_line(results, tmp_path):
    import os

    from .conftest import relaysim_command

    env = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "LINES")}
    with open(tmp_path / "out.txt", "w") as f:  # not a terminal: rich used to fold to 80 columns
        import subprocess

        done = subprocess.run([*relaysim_command(), "query", str(results)], stdout=f, env=env, timeout=120)
    assert done.returncode == 0
    lines = (tmp_path / "out.txt").read_text().splitlines()
    summary = pd.read_parquet(results / "summary")
    header = [line for line in lines if line.startswith("┃")]
    rows = [line for line in lines if line.startswith("│")]
    assert len(header) == 1 and len(rows) == len(summary) == 6
    assert all(f" {column} " in header[0] for column in summary.columns)
    cells = [[c.strip() for c in row.strip("│").split("│")] for row in rows]
    names = [c.strip() for c in header[0].strip("┃").split("┃")]
    got = pd.DataFrame(cells, columns=names)
    expected = sorted(
        zip(summary.strategy.astype(str), summary.seed.astype(str), summary.config_hash, strict=True)
    )
    assert sorted(zip(got.strategy, got.seed, got.config_hash, strict=True)) == expected
    assert set(got.mode_reason) == set(summary.mode_reason)  # long text, whole
