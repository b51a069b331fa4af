"""Streaming Parquet: crash safety, failed runs, provenance, and readers that need no relaysim."""

import json
import textwrap

import duckdb
import pandas as pd
import pyarrow.parquet as pq
import pytest

from relaysim.engine import simulate
from relaysim.errors import ResultsError, StrategyRuntimeError
from relaysim.results import load_results

PLUGINS = textwrap.dedent("""
    import math
    from relaysim.strategy import Decision

    class _Base:
        name = "base"
        def reset(self, ctx):
            pass

    class RaisesAt700(_Base):
        name = "raises"
        def decide(self, obs):
            if obs.tick == 700:
                raise ZeroDivisionError("boom")
            return Decision((1.0, 0.0), {"x": 1.0})

    class NanAt300(_Base):
        name = "nan"
        def decide(self, obs):
            return Decision((math.nan if obs.tick == 300 else 1.0, 0.0))

    class ZeroAt5(_Base):
        name = "zero"
        def decide(self, obs):
            return Decision((0.0, 0.0) if obs.tick == 5 else (0.0, 1.0))

    class WrongType(_Base):
        name = "wrong"
        def decide(self, obs):
            return (1.0, 0.0)

    class WrongShape(_Base):
        name = "shape"
        def decide(self, obs):
            import numpy as np
            return Decision(np.ones(3))
""")


@pytest.fixture
def plugins(tmp_path, monkeypatch):
    folder = tmp_path / "plugins"
    folder.mkdir()
    (folder / "bad_plugins.py").write_text(PLUGINS)
    monkeypatch.syspath_prepend(str(folder))
    return "bad_plugins"


def test_complete_run_layout_and_provenance(tiny, tmp_path):
    simulate(tiny, out_dir=tmp_path)
    part = "scenario=tiny/strategy=capf/seed=3"
    for table in ("trace", "links", "summary", "link_summary"):
        files = sorted((tmp_path / table / part).iterdir())
        assert files and all(f.name.startswith("part-") and f.suffix == ".parquet" for f in files)
    assert not list(tmp_path.rglob(".*.tmp"))
    manifest = json.loads((tmp_path / "runs" / part / "manifest.json").read_text())
    assert manifest["status"] == "complete" and manifest["parts"]["trace"] == 4  # 200 rows / 64
    meta = json.loads(pq.read_schema(tmp_path / "trace" / part / "part-00000.parquet").metadata[b"relaysim"])
    assert meta["strategy"] == "capf" and meta["strategy_distribution"] == "relaysim"
    assert meta["seed"] == 3 and meta["scenario_hash"] == tiny.document_hash
    assert meta["config_hash"] == tiny.config_hash and meta["model_hash"] == tiny.model_hash
    assert meta["scenario"]["relay"]["speed_mps"] == 25.0 and meta["schema_version"] == 1
    stored = json.loads((tmp_path / "runs" / part / "scenario.json").read_text())
    assert stored["derived"]["config_hash"] == tiny.config_hash


def test_pandas_and_duckdb_read_without_relaysim(tiny, tmp_path):
    simulate(tiny, out_dir=tmp_path)
    simulate(tiny, strategy="fixed", out_dir=tmp_path)
    trace = pd.read_parquet(tmp_path / "trace")
    assert set(trace.strategy.unique()) == {"capf", "fixed"} and len(trace) == 400
    assert set(trace.seed.unique()) == {3}
    got = duckdb.sql(
        f"select strategy, count(*) as n, avg(rate_bps) as r from read_parquet("
        f"'{tmp_path}/links/**/*.parquet', hive_partitioning = true) group by strategy order by 1"
    ).fetchall()
    assert [(g[0], g[1]) for g in got] == [("capf", 600), ("fixed", 600)]
    summary = pd.read_parquet(tmp_path / "summary")
    assert len(summary) == 2 and (summary.periods == 2000).all()


def test_rerun_replaces_the_partition(tiny, tmp_path):
    simulate(tiny, out_dir=tmp_path)
    simulate(tiny, out_dir=tmp_path)
    assert len(pd.read_parquet(tmp_path / "trace")) == 200


@pytest.mark.parametrize(
    ("cls", "tick", "cause"),
    [
        ("RaisesAt700", 700, "ZeroDivisionError: boom"),
        ("NanAt300", 300, "invalid heading"),
        ("ZeroAt5", 5, "invalid heading"),
        ("WrongType", 0, "must return a relaysim Decision"),
        ("WrongShape", 0, "shape"),
    ],
)
def test_a_failing_plugin_marks_the_run_failed_and_keeps_its_chunks(
    tiny, tmp_path, plugins, cls, tick, cause
):
    name = f"{plugins}:{cls}"
    with pytest.raises(StrategyRuntimeError) as info:
        simulate(tiny, strategy=name, out_dir=tmp_path)
    msg = str(info.value)
    assert f"strategy '{name}'" in msg and f"control period {tick}" in msg and cause in msg
    part = f"scenario=tiny/strategy={plugins}.{cls}/seed=3"
    manifest = json.loads((tmp_path / "runs" / part / "manifest.json").read_text())
    assert manifest["status"] == "failed" and f"control period {tick}" in manifest["error"]
    trace = pd.read_parquet(tmp_path / "trace" / part) if tick else None
    if tick:
        assert trace.tick.max() == (tick - 1) // 10 * 10  # every period before the failure
    assert not list(tmp_path.rglob(".*.tmp"))


def test_unwritable_output_folder(tiny, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(ResultsError, match="cannot write results to"):
        simulate(tiny, out_dir=blocker / "results")
    assert blocker.read_text() == "not a folder"


def test_load_results_on_a_non_results_folder(tmp_path):
    with pytest.raises(ResultsError, match="not a relaysim results folder"):
        load_results(tmp_path)


def test_load_results_tidy_links(tiny, tmp_path):
    simulate(tiny, out_dir=tmp_path)
    r = load_results(tmp_path)
    assert list(r.links.groupby("link").node.first()) == ["gs", "m1", "m2"]
    assert r.runs.status.tolist() == ["complete"]


def test_a_run_can_be_rerun_exactly_from_its_stored_scenario(tiny, tmp_path):
    from relaysim.scenario import load_scenario

    simulate(tiny, strategy="capf", seed=8, out_dir=tmp_path / "a")
    stored = tmp_path / "a" / "runs" / "scenario=tiny" / "strategy=capf" / "seed=8" / "scenario.json"
    again = load_scenario(stored)
    assert again.config_hash == json.loads(stored.read_text())["derived"]["config_hash"]
    simulate(again, out_dir=tmp_path / "b")
    part = "trace/scenario=tiny/strategy=capf/seed=8"
    files = sorted((tmp_path / "a" / part).iterdir())
    assert [f.read_bytes() for f in files] == [(tmp_path / "b" / part / f.name).read_bytes() for f in files]
