"""Malformed sweep files end in one ``error: ...`` line naming the file, the key and the fix;
and the sweep table is written even when a swept key takes values of different types."""

from __future__ import annotations

import inspect
import itertools
import json
import time

import pandas as pd
import pytest
import yaml
from click.testing import CliRunner

from relaysim import cli as cli_module
from relaysim.cli import cli
from relaysim.errors import ResultsError, ScenarioError
from relaysim.experiment import (
    MAX_REPLICATIONS,
    MAX_SWEEP_RUNS,
    PlannedRun,
    plan_sweep,
    sweep_table,
    write_sweep_table,
)

from .conftest import ROOT, TINY


@pytest.fixture
def folder(tmp_path):
    """A folder with a small base scenario, ``base.yaml``."""
    (tmp_path / "base.yaml").write_text(yaml.safe_dump(TINY))
    return tmp_path


def sweep_doc(**keys) -> dict:
    """A valid sweep document with ``keys`` replaced (a value of ``...`` drops the key)."""
    doc = {"base": "base.yaml", "strategies": ["fixed"], "set": ["duration.control_periods=500"], **keys}
    return {k: v for k, v in doc.items() if v is not ...}


def dry_run(sweep, out):
    return CliRunner().invoke(cli, ["sweep", str(sweep), "--dry-run", "--out", str(out)])


def one_error_line(result) -> str:
    """The single ``error:`` line of a failed command (no traceback, nothing else)."""
    assert result.exit_code == 1, result.output
    assert isinstance(result.exception, SystemExit), result.exception  # not an escaped traceback
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    return lines[0]


def fails(folder, doc_or_text, *expected: str) -> str:
    """Write the sweep (a dict as YAML, or raw text), dry-run it and check the one error line
    names the sweep file and every ``expected`` fragment."""
    sweep = folder / "sweep.yaml"
    sweep.write_text(doc_or_text if isinstance(doc_or_text, str) else yaml.safe_dump(doc_or_text))
    line = one_error_line(dry_run(sweep, folder / "out"))
    assert str(sweep) in line, line
    for part in expected:
        assert part in line, line
    assert not (folder / "out" / "sweeps").exists()
    return line


# grid and zip --------------------------------------------------------------------------------


@pytest.mark.parametrize("axis", ["grid", "zip"])
@pytest.mark.parametrize("value", [5, [1, 2], "relay.speed_mps=20", True])
def test_an_axis_that_is_not_a_mapping(folder, axis, value):
    fails(folder, sweep_doc(**{axis: value}), f"'{axis}' must be a mapping of KEY.PATH -> list of values")


@pytest.mark.parametrize("axis", ["grid", "zip"])
@pytest.mark.parametrize("value", [20, "20, 30", {"a": 1}, None])
def test_an_axis_value_that_is_not_a_list(folder, axis, value):
    fails(folder, sweep_doc(**{axis: {"relay.speed_mps": value}}), f"{axis}: relay.speed_mps:", "a list")


@pytest.mark.parametrize("axis", ["grid", "zip"])
def test_an_empty_axis_is_an_error_not_ignored(folder, axis):
    fails(folder, sweep_doc(**{axis: {"relay.speed_mps": []}}), f"{axis}: relay.speed_mps:", "is empty")


@pytest.mark.parametrize("key", ["", "relay.speed_mps=20", 5, None])
def test_an_axis_key_must_be_a_key_path(folder, key):
    text = yaml.safe_dump(sweep_doc()) + f"grid: {{{json.dumps(key)}: [1, 2]}}\n"
    fails(folder, text, "grid:", "KEY.PATH")


def test_a_key_on_both_axes(folder):
    doc = sweep_doc(grid={"relay.speed_mps": [20, 30]}, zip={"relay.speed_mps": [20]})
    fails(folder, doc, "'relay.speed_mps' is under both 'grid' and 'zip'")


def test_zip_lists_need_the_same_length(folder):
    fails(folder, sweep_doc(zip={"relay.speed_mps": [20, 30], "seed": [1]}), "same length")


@pytest.mark.parametrize(
    ("values", "shown"),
    [
        ([20, 30, 20], "20"),  # the same run twice would fail one copy (both write one partition)
        ([20, 20.0], "20.0"),  # equal numbers are one point
        ([[150000, 0], [100000, 0], [150000.0, 0.0]], "[150000.0, 0.0]"),  # in a list too
    ],
)
def test_a_grid_value_listed_twice(folder, values, shown):
    key = "relay.start_xy_m" if isinstance(values[0], list) else "relay.speed_mps"
    fails(folder, sweep_doc(grid={key: values}), f"grid: {key}: {shown} is listed twice")


def test_a_zip_row_repeated_whole(folder):
    zipped = {"csi.latency_s": [0, 0.02, 0], "csi.error_db": [1, 1, 1.0]}
    fails(folder, sweep_doc(zip=zipped), "zip: row 3 (csi.error_db=1.0, csi.latency_s=0) repeats row 1")


def test_values_that_only_look_alike_are_different_points(folder):
    doc = sweep_doc(grid={"relay.max_turn_rate_deg_s": [1, 1.5, None, "from_bank"]})
    (folder / "sweep.yaml").write_text(yaml.safe_dump(doc))
    assert len(plan_sweep(folder / "sweep.yaml")) == 4


def test_a_zip_column_may_repeat_a_value(folder):
    doc = sweep_doc(zip={"csi.latency_s": [0, 0], "csi.error_db": [0, 1]}, replications=2)
    (folder / "sweep.yaml").write_text(yaml.safe_dump(doc))
    runs = plan_sweep(folder / "sweep.yaml")
    assert len(runs) == 2 * 2 and len({r.run_id for r in runs}) == 4


def test_two_points_that_give_the_same_scenario(folder):
    # The zipped `relay` mapping replaces the whole section, the grid's speed with it: both grid
    # points become one scenario, so their runs would be the same runs twice.
    doc = sweep_doc(grid={"relay.speed_mps": [20, 30]}, zip={"relay": [{"start_xy_m": [150000.0, 0.0]}]})
    fails(folder, doc, "the points", "give the same scenario")


def test_an_axis_value_that_is_not_plain_data(folder):
    text = yaml.safe_dump(sweep_doc()) + "grid: {name: [!!binary aGk=]}\n"  # YAML reads bytes
    fails(folder, text, "grid: name:", "hi")


def test_a_grid_point_that_does_not_fit_the_scenario(folder):
    fails(folder, sweep_doc(grid={"seed.x": [1]}), "grid: seed.x:", "not a section")


# replications and seed -----------------------------------------------------------------------


@pytest.mark.parametrize(
    "value", ["abc", [1], 2.7, True, 0, -3, MAX_REPLICATIONS + 1, 100_000_000, "2", None]
)
def test_bad_replications(folder, value):
    fails(folder, sweep_doc(replications=value), "replications:", f"1 to {MAX_REPLICATIONS:,}")


def test_huge_replications_fail_at_once(folder):
    started = time.perf_counter()
    fails(folder, sweep_doc(replications=10**12), "replications:")
    assert time.perf_counter() - started < 10


def test_too_many_runs_in_total(folder):
    # 10,000 replications are allowed; 10,000 x 2 strategies x 6 points are not.
    doc = sweep_doc(replications=MAX_REPLICATIONS, strategies=["fixed", "capf"], grid={"seed": [1, 2, 3]})
    doc["zip"] = {"relay.speed_mps": [20, 30]}
    line = fails(folder, doc, f"{6 * 2 * MAX_REPLICATIONS:,} runs", f"at most {MAX_SWEEP_RUNS:,}")
    assert "split" in line


def test_a_grid_too_large_to_list_fails_at_once(folder):
    started = time.perf_counter()
    doc = sweep_doc(grid={f"k{i}": list(range(100)) for i in range(10)})  # 10**20 points
    fails(folder, doc, "runs", f"at most {MAX_SWEEP_RUNS:,}")
    assert time.perf_counter() - started < 10


@pytest.mark.parametrize("value", ["abc", -5, True, False, 1.5, [1], None])
def test_bad_seed(folder, value):
    fails(folder, sweep_doc(seed=value), "seed:", "a whole number >= 0")


def test_a_seed_beyond_what_a_table_holds(folder):
    fails(folder, sweep_doc(seed=2**63 - 1, replications=2), "seed:", "2**63 - 1")


# set ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("value", [[5], [None], [["a=1"]], ["duration.control_periods"], ["=5"]])
def test_a_set_item_that_is_not_key_value(folder, value):
    fails(folder, sweep_doc(set=value), "set:", "KEY.PATH=VALUE")


@pytest.mark.parametrize("value", ["duration.control_periods=500", {"duration.control_periods": 500}, 5])
def test_set_that_is_not_a_list(folder, value):
    fails(folder, sweep_doc(set=value), "'set' must be a list of KEY.PATH=VALUE strings")


def test_a_set_item_that_does_not_fit_the_scenario(folder):
    fails(folder, sweep_doc(set=["seed.x=1"]), "set: seed.x:", "not a section")


# strategies, name, base -------------------------------------------------------------------------


@pytest.mark.parametrize("value", [5, [["fixed"]], [], "", [""], ["fixed", 5], {"fixed": 1}, None])
def test_bad_strategies(folder, value):
    fails(folder, sweep_doc(strategies=value), "strategies:", "registered strategy names")


def test_a_strategy_listed_twice(folder):
    fails(folder, sweep_doc(strategies="fixed, fixed"), "strategies:", "'fixed' is listed twice")


def test_comma_separated_strategies_still_work(folder):
    (folder / "sweep.yaml").write_text(yaml.safe_dump(sweep_doc(strategies="fixed, capf")))
    assert [r.strategy for r in plan_sweep(folder / "sweep.yaml")] == ["fixed", "capf"]


def test_missing_keys(folder):
    fails(folder, sweep_doc(base=...), "a sweep needs 'base'")
    fails(folder, sweep_doc(strategies=...), "a sweep needs 'strategies'")


@pytest.mark.parametrize("value", [5, "", ["base.yaml"], None])
def test_bad_base(folder, value):
    fails(folder, sweep_doc(base=value), "base:", "scenario file")


def test_a_missing_base_file(folder):
    fails(folder, sweep_doc(base="nope.yaml"), "base:", "nope.yaml", "no such scenario file")


@pytest.mark.parametrize("special", ["/dev/zero", "."])
def test_a_base_that_is_not_a_regular_file(folder, special):
    fails(folder, sweep_doc(base=special), "base:", "not a regular file")


def test_a_sweep_file_that_is_not_a_regular_file(folder):
    for special in ("/dev/zero", str(folder)):
        line = one_error_line(dry_run(special, folder / "out"))
        assert special in line and "not a regular file" in line, line


def test_a_base_file_that_is_broken(folder):
    (folder / "broken.yaml").write_text("relay: [\n")
    fails(folder, sweep_doc(base="broken.yaml"), "broken.yaml", "YAML syntax error")


def test_the_bundled_scenario_as_an_absolute_base(folder):
    (folder / "sweep.yaml").write_text(
        yaml.safe_dump(sweep_doc(base=str(ROOT / "scenarios" / "paper-s2.yaml")))
    )
    assert len(plan_sweep(folder / "sweep.yaml")) == 1


@pytest.mark.parametrize("value", [5, ["a"], "", None])
def test_a_bad_name(folder, value):
    fails(folder, sweep_doc(name=value), "name:", "a scenario name")


def test_a_sweep_file_that_is_not_a_mapping(folder):
    fails(folder, "- base.yaml\n", "mapping")


def test_unknown_keys_that_are_not_strings(folder):
    fails(folder, yaml.safe_dump(sweep_doc()) + "5: x\ngird: {}\n", "unknown sweep key '5'")


def test_errors_come_from_plan_sweep_as_scenario_errors(folder):
    (folder / "sweep.yaml").write_text(yaml.safe_dump(sweep_doc(replications="abc")))
    with pytest.raises(ScenarioError, match=r"sweep\.yaml: replications: "):
        plan_sweep(folder / "sweep.yaml")


# the sweep table --------------------------------------------------------------------------------

MIXED = {"relay.max_turn_rate_deg_s": [1.0, None, "from_bank"]}


def test_a_grid_over_values_of_different_types_plans(folder):
    (folder / "sweep.yaml").write_text(yaml.safe_dump(sweep_doc(grid=MIXED)))
    runs = plan_sweep(folder / "sweep.yaml")
    assert [r.point["relay.max_turn_rate_deg_s"] for r in runs] == [1.0, None, "from_bank"]


def test_the_sweep_table_is_written_and_readable_with_mixed_types(folder):
    doc = sweep_doc(
        grid={**MIXED, "relay.speed_mps": [20, 30]},
        zip={"csi.error_db": [0, 1.5], "strategy": ["capf", "fixed"]},
        replications=2,
    )
    (folder / "sweep.yaml").write_text(yaml.safe_dump(doc))
    runs = plan_sweep(folder / "sweep.yaml")
    path = write_sweep_table(runs, folder / "out", "sweep")
    assert path == folder / "out" / "sweeps" / "sweep.parquet"
    table = pd.read_parquet(path)
    assert len(table) == len(runs) == 3 * 2 * 2 * 2
    assert list(table.columns[:3]) == ["run_id", "strategy", "seed"]
    assert table.run_id.tolist() == [r.run_id for r in runs]
    # The mixed column holds JSON text; the others keep their own types.
    mixed = table["param.relay.max_turn_rate_deg_s"]
    assert [json.loads(v) for v in mixed] == [r.point["relay.max_turn_rate_deg_s"] for r in runs]
    assert table["param.relay.speed_mps"].dtype.kind == "i"
    assert table["param.csi.error_db"].dtype.kind == "f"
    assert set(table["param.strategy"]) == {"capf", "fixed"}
    assert table.seed.dtype.kind == "i"


def test_the_sweep_table_types(folder):
    grid = {
        "a": [True, None],  # one type and nulls: kept
        "b": [True, 1],  # a boolean and a number: JSON
        "c": [[1, 2], [3]],  # lists: JSON
        "d": [{"x": 1}],  # mappings: JSON
        "e": [1, 2.5],  # numbers: one float column
        "f": [2**70, 1],  # beyond 64 bits: JSON
    }
    points = [dict(zip(grid, combo, strict=True)) for combo in itertools.product(*grid.values())]
    runs = [PlannedRun(str(i), p, "fixed", i, "{}") for i, p in enumerate(points)]
    path = write_sweep_table(runs, folder / "out", "types")
    for table in (sweep_table(runs), pd.read_parquet(path)):
        assert len(table) == len(points)
        assert [None if pd.isna(v) else v for v in table["param.a"]] == [p["a"] for p in points]
        for key in "bcdf":
            assert [json.loads(v) for v in table[f"param.{key}"]] == [p[key] for p in points]
        assert table["param.e"].tolist() == [float(p["e"]) for p in points]


def test_a_sweep_table_that_cannot_be_written(folder):
    (folder / "out").write_text("a file, not a folder")
    (folder / "sweep.yaml").write_text(yaml.safe_dump(sweep_doc()))
    with pytest.raises(ResultsError, match="cannot write the sweep table"):
        write_sweep_table(plan_sweep(folder / "sweep.yaml"), folder / "out", "sweep")


def test_the_cli_writes_a_mixed_type_sweep_table(folder):
    """End to end (runs the sweep): needs the sweep command to write the table with
    :func:`relaysim.experiment.write_sweep_table`."""
    if "write_sweep_table" not in inspect.getsource(cli_module.sweep.callback):
        pytest.xfail("relaysim/cli.py's sweep command does not call write_sweep_table yet")
    (folder / "sweep.yaml").write_text(yaml.safe_dump(sweep_doc(grid=MIXED)))
    r = CliRunner().invoke(
        cli, ["sweep", str(folder / "sweep.yaml"), "--out", str(folder / "o"), "-q", "-j", "1"]
    )
    assert r.exit_code == 0, r.output
    table = pd.read_parquet(folder / "o" / "sweeps" / "sweep.parquet")
    assert [json.loads(v) for v in table["param.relay.max_turn_rate_deg_s"]] == [1.0, None, "from_bank"]
