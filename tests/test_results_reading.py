"""Reading a results folder without holding its trace (issue 16): load_results(tables=), a table
read a run and a batch at a time (TableRuns), and the advantage ratio paired a batch at a time."""

import warnings

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.dataset as pads
import pyarrow.parquet as pq
import pytest

from relaysim.engine import simulate
from relaysim.errors import ResultsError
from relaysim.experiment import paired_table, paired_ticks
from relaysim.results import ResultsWarning, TableRuns, load_results


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    from relaysim.scenario import scenario_from_dict

    from .conftest import TINY

    out = tmp_path_factory.mktemp("reading")
    s = scenario_from_dict(TINY)
    for strategy in ("fixed", "capf"):
        simulate(s, strategy=strategy, seed=1, out_dir=out)
    return out


def test_load_results_reads_only_the_tables_asked_for(results, tmp_path):
    import shutil

    folder = shutil.copytree(results, tmp_path / "r")
    # A file the trace cannot use: reading the trace says so; not reading it, nothing is said.
    foreign = folder / "trace/scenario=tiny/strategy=capf/seed=1/part-x.parquet"
    pq.write_table(pa.table({"tick": ["not a number"]}), foreign)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        small = load_results(folder, tables=("summary", "runs"))
    assert small.trace.empty and small.links.empty and small.link_summary.empty
    assert sorted(small.summary.strategy) == ["capf", "fixed"] and len(small.runs) == 2
    with pytest.warns(ResultsWarning, match="part-x.parquet: its column 'tick' is string"):
        everything = load_results(folder)
    assert len(everything.trace) == 2 * 200 and len(everything.summary) == 2
    # The links carry their node names without the link summary being returned.
    links = load_results(folder, tables="links")
    assert links.link_summary.empty and set(links.links.node) == {"gs", "m1", "m2"}


@pytest.mark.parametrize(
    ("tables", "message"),
    [(("summary", "traces"), "unknown table 'traces'"), ((), "no table asked for")],
)
def test_load_results_refuses_unknown_tables_in_one_line(results, tables, message):
    with pytest.raises(ResultsError, match=message):
        load_results(results, tables=tables)


def _write(folder, strategy: str, seed: int, parts: list[dict]) -> None:
    run = folder / "trace" / "scenario=s" / f"strategy={strategy}" / f"seed={seed}"
    run.mkdir(parents=True)
    for i, columns in enumerate(parts):
        pq.write_table(pa.table(columns), run / f"part-{i:05d}.parquet")


def test_a_run_is_read_in_tick_order_a_batch_at_a_time(tmp_path):
    _write(tmp_path, "a", 1, [{"tick": [0, 10], "x": [1.0, 2.0]}, {"tick": [20, 30], "x": [3.0, 4.0]}])
    # Files out of tick order (put there by hand): read whole and sorted.
    _write(tmp_path, "b", 1, [{"tick": [20, 30], "x": [3.0, 4.0]}, {"tick": [0, 10], "x": [1.0, 2.0]}])
    trace = TableRuns(tmp_path, "trace")
    assert trace.runs() == [("s", "a", 1), ("s", "b", 1)]
    for run in trace.runs():
        batches = list(trace.batches(run, ["tick", "x"]))
        assert pd.concat(batches).tick.tolist() == [0, 10, 20, 30]
        assert trace.read(run, ["x", "tick"]).x.tolist() == [1.0, 2.0, 3.0, 4.0]
        assert trace.count(run) == 4
    assert len(list(trace.batches(("s", "a", 1), ["tick"]))) == 2  # one per file, never the whole
    assert trace.in_order(("s", "a", 1)) and not trace.in_order(("s", "b", 1))
    later = trace.narrowed((pads.field("strategy") == "a") & (pads.field("tick") >= 20))
    assert later.runs() == [("s", "a", 1)] and later.read(("s", "a", 1), ["x"]).x.tolist() == [3.0, 4.0]
    with pytest.raises(ResultsError, match="no column 'nope' in trace"):
        trace.read(("s", "a", 1), ["tick", "nope"])


def test_pairs_of_ticks_in_batches_are_pandas_merge(tmp_path):
    rng = np.random.default_rng(16)
    for _ in range(200):

        def run():
            n = int(rng.integers(0, 30))
            ticks = np.sort(rng.integers(0, 40, n))  # repeated ticks too
            x = rng.normal(size=n)
            x[rng.random(n) < 0.2] = np.nan
            return pd.DataFrame({"tick": ticks, "x": x, "t": ticks / 2})

        def batches(df):
            cuts = np.sort(rng.integers(0, len(df) + 1, int(rng.integers(0, 5))))
            return [df.iloc[i:j] for i, j in zip([0, *cuts], [*cuts, len(df)], strict=True)]

        side, base = run(), run()
        expected = side.dropna(subset=["x"]).merge(
            base[["tick", "x"]].dropna(subset=["x"]), on="tick", suffixes=("", "_base")
        )
        got = list(paired_ticks(batches(side), batches(base), "x"))
        got = pd.concat(got, ignore_index=True) if got else expected.iloc[:0]
        pd.testing.assert_frame_equal(got.reset_index(drop=True), expected.reset_index(drop=True))


def test_the_advantage_from_runs_read_a_batch_at_a_time(tmp_path):
    # Seed 1: fixed was lost after tick 40 (ticks 0..40); capf beats it at 10 and 30 of those
    # 5 common ticks. Seed 2: both record 0..30; capf beats fixed at 0 only, and at tick 30
    # fixed's value is missing (NaN): 3 common ticks. Over both seeds: 3 of 8.
    ticks, v = list(range(0, 100, 10)), "throughput_bps"
    _write(tmp_path, "fixed", 1, [{"tick": ticks[:3], v: [5.0] * 3}, {"tick": ticks[3:5], v: [5.0] * 2}])
    _write(
        tmp_path, "capf", 1, [{"tick": ticks[:4], v: [4.0, 6, 5, 6]}, {"tick": ticks[4:], v: [4.0] + [9] * 5}]
    )
    _write(tmp_path, "fixed", 2, [{"tick": ticks[:4], v: [1.0, 2, 2, np.nan]}])
    _write(tmp_path, "capf", 2, [{"tick": ticks[:2], v: [2.0, 1]}, {"tick": ticks[2:4], v: [1.0, 3]}])
    summary = pd.DataFrame(
        {"strategy": ["fixed", "capf"] * 2, "seed": [1, 1, 2, 2], "mean_throughput_bps": [1.0, 2, 1, 2]}
    )
    trace = TableRuns(tmp_path, "trace").narrowed(pads.field("scenario") == "s")
    table = paired_table(summary, trace, ["fixed", "capf"]).set_index("strategy")
    assert table.loc["capf", "advantage_ratio"] == pytest.approx(3 / 8)
    assert table.loc["capf", "advantage_ticks"] == 8 and table.loc["fixed", "advantage_ticks"] == 8
    assert table.loc["fixed", "advantage_ratio"] == 0.0
