"""Hostile results folders and filters: foreign or corrupt files, broken manifests, folders that
are not partitions, --where and --metrics mistakes and bad report folders. Whatever cannot be read
is skipped with a warning that names it; every mistake is one line (``error: ...``, exit 1)."""

import io
import json
import os
import shutil
import warnings

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from relaysim.cli import cli
from relaysim.engine import simulate
from relaysim.errors import ResultsError
from relaysim.report import build_report
from relaysim.results import ResultsWarning, load_results, parse_where, query

from .conftest import run_cli

CAPF1 = "scenario=tiny/strategy=capf/seed=1"
PART = "trace/scenario=tiny/strategy=capf/seed=1/part-00000.parquet"


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    from relaysim.scenario import scenario_from_dict

    from .conftest import TINY

    out = tmp_path_factory.mktemp("hostile")
    s = scenario_from_dict(TINY)
    for strategy in ("fixed", "capf"):
        simulate(s, strategy=strategy, seed=1, out_dir=out)
    simulate(s, strategy="capf", seed=2, out_dir=out)
    return out


@pytest.fixture
def results(pristine, tmp_path):
    """A copy of the module's results folder, to spoil."""
    return shutil.copytree(pristine, tmp_path / "results")


def invoke(*args):
    """``relaysim ARGS`` in-process; the warnings it gives are recorded (tests turn warnings into
    errors otherwise)."""
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        r = CliRunner().invoke(cli, [str(a) for a in args])
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    assert "Traceback" not in r.output
    warned = [str(w.message) for w in record if issubclass(w.category, ResultsWarning)]
    assert len(warned) == len(record), [str(w.message) for w in record]
    return r, warned


def one_error(r) -> str:
    """The single line a failing command printed."""
    assert r.exit_code == 1, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    return lines[0]


def warned_about(warned: list[str], *fragments: str) -> bool:
    return any(all(f in w for f in fragments) for w in warned)


def write_foreign(path, table: pa.Table) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, path)


# 1. Foreign Parquet files -----------------------------------------------------------------------


def test_a_foreign_file_with_conflicting_types_is_skipped_by_name(results):
    foreign = results / "trace/scenario=a/strategy=b/seed=1/part-x.parquet"
    write_foreign(foreign, pa.table({"tick": ["x", "y"], "time_s": ["a", "b"]}))
    r, warned = invoke("query", results, "--table", "trace", "--format", "csv")
    assert r.exit_code == 0, r.output
    assert warned_about(warned, str(foreign), "its column 'tick' is string where the other files have int64")
    rows = pd.read_csv(io.StringIO(r.stdout))
    assert set(rows.scenario) == {"tiny"} and len(rows) == 3 * 200  # every run's rows, no foreign one
    with pytest.warns(ResultsWarning, match="part-x.parquet: its column 'tick' is string"):
        r2 = load_results(results)
    assert r2.trace.tick.dtype == "int64" and set(r2.trace.scenario) == {"tiny"}


def test_a_conflicting_file_in_a_run_cannot_decide_the_types_and_the_run_is_named_partial(results):
    # Sorted first, it would have set the columns' types; relaysim's own files come first.
    foreign = results / "summary" / CAPF1 / "part-0.parquet"
    write_foreign(foreign, pa.table({"periods": ["many"]}))
    r, warned = invoke("query", results, "--format", "csv")
    assert r.exit_code == 0, r.output
    assert warned_about(
        warned, str(foreign), "its column 'periods' is string where the other files have int64"
    )
    assert warned_about(warned, "1 run is not complete", f"{CAPF1} (its files differ from its manifest)")
    assert pd.read_csv(io.StringIO(r.stdout)).periods.tolist() == [2000] * 3


def test_corrupt_and_non_parquet_files_are_skipped_by_name(results):
    corrupt = results / "summary" / CAPF1 / "part-00001.parquet"
    corrupt.write_bytes(b"PAR1 this is not parquet")
    notes = results / "summary" / CAPF1 / "notes.txt"
    notes.write_text("hello")
    with pytest.warns(ResultsWarning) as record:
        df = query(results, "summary")
    warned = [str(w.message) for w in record]
    assert warned_about(warned, str(corrupt), "not a readable Parquet file")
    assert warned_about(warned, str(notes), "not a Parquet file")
    assert len(df) == 3


def test_a_compatible_foreign_file_is_read_and_named_as_a_run_without_manifest(results):
    extra = results / "summary/scenario=other/strategy=fixed/seed=4/part-00000.parquet"
    write_foreign(extra, pa.table({"periods": [7], "mean_throughput_bps": [1.5], "note": ["mine"]}))
    r, warned = invoke("query", results, "--where", "seed == 4", "--format", "json")
    assert r.exit_code == 0, r.output
    (row,) = json.loads(r.stdout)
    assert row["scenario"] == "other" and row["note"] == "mine" and row["periods"] == 7
    assert warned == [
        f"1 run is not complete in {results} (their rows may be missing or partial): "
        "scenario=other/strategy=fixed/seed=4 (no readable manifest)"
    ]


def test_a_file_with_its_own_partition_column_is_skipped(results):
    own = results / "summary/scenario=tiny/strategy=fixed/seed=1/part-9.parquet"
    write_foreign(own, pa.table({"seed": ["one"], "periods": [1]}))
    with pytest.warns(ResultsWarning) as record:
        df = query(results, "summary")
    assert warned_about([str(w.message) for w in record], str(own), "its own 'seed' column")
    assert df.seed.dtype == "int64" and sorted(df.seed) == [1, 1, 2]


def test_the_cli_prints_the_warning_and_no_traceback(results):
    write_foreign(results / "trace/scenario=a/strategy=b/seed=1/part-x.parquet", pa.table({"tick": ["x"]}))
    done = run_cli("query", str(results), "--table", "trace", "--format", "csv")
    assert done.returncode == 0, done.stderr
    assert done.stderr.startswith("warning: skipped") and "part-x.parquet" in done.stderr
    assert done.stderr.strip().count("\n") == 0  # one line per warning
    assert "Traceback" not in done.stderr and len(done.stdout.splitlines()) == 1 + 3 * 200


# 2. Corrupt run manifests -----------------------------------------------------------------------


def spoil_manifest(results, kind: str):
    manifest = results / "runs" / CAPF1 / "manifest.json"
    if kind == "directory":
        manifest.unlink()
        manifest.mkdir()
    else:
        manifest.write_text(
            {
                "bad-json": '{"status": "complete",',
                "missing-keys": json.dumps({"partition": CAPF1}),
                "list": "[1, 2, 3]",
                "bad-status": json.dumps({"status": {"nested": True}}),
            }[kind]
        )
    return manifest


@pytest.mark.parametrize(
    ("kind", "reason"),
    [
        ("bad-json", "not valid JSON (Expecting"),
        ("missing-keys", "it has no 'status'"),
        ("list", "not a JSON object but list"),
        ("directory", "it is a folder, not a file"),
        ("bad-status", "its status {'nested': True} is not one of running, complete, failed"),
    ],
)
def test_a_corrupt_manifest_is_skipped_and_query_names_the_run(results, kind, reason):
    manifest = spoil_manifest(results, kind)
    with pytest.warns(ResultsWarning) as record:
        r = load_results(results)
    (warned,) = [str(w.message) for w in record]
    assert warned.startswith(f"skipped run manifest {manifest}: {reason}")
    assert sorted(zip(r.runs.strategy, r.runs.seed, r.runs.status, strict=True)) == [
        ("capf", 2, "complete"),
        ("fixed", 1, "complete"),
    ]
    assert len(r.summary) == 3  # the run's data is still there
    q, warned = invoke("query", results, "--where", "strategy == 'capf'")
    assert q.exit_code == 0, q.output
    assert warned == [
        f"1 run is not complete in {results} (their rows may be missing or partial): "
        f"{CAPF1} (no readable manifest)"
    ]


def test_query_names_failed_and_running_runs_even_without_rows(results):
    for part, status in ((CAPF1, "failed"), ("scenario=tiny/strategy=capf/seed=2", "running")):
        path = results / "runs" / part / "manifest.json"
        doc = json.loads(path.read_text())
        path.write_text(json.dumps({**doc, "status": status}))
    shutil.rmtree(results / "summary" / CAPF1)  # a failed run writes no summary
    r, warned = invoke("query", results, "--format", "csv")
    assert r.exit_code == 0 and len(r.stdout.splitlines()) == 1 + 2
    assert warned == [
        f"2 runs are not complete in {results} (their rows may be missing or partial): "
        f"{CAPF1} (failed), scenario=tiny/strategy=capf/seed=2 (running or killed)"
    ]
    # A filter on the partitions narrows the runs it speaks of, too.
    r, warned = invoke("query", results, "--where", "seed == 2 and mean_throughput_bps > 0")
    assert r.exit_code == 0 and warned_about(warned, "1 run is not complete", "seed=2 (running or killed)")
    r, warned = invoke("query", results, "--where", "strategy == 'fixed'")
    assert r.exit_code == 0 and warned == []


# 3. Folders that are not partitions -------------------------------------------------------------


def test_non_hive_folders_and_stray_files_are_skipped_by_name(results):
    junk = results / "trace" / "junk"
    junk.mkdir()
    shutil.copy(results / PART, junk)
    stray = results / "trace" / "scenario=tiny" / "stray.parquet"
    shutil.copy(results / PART, stray)
    wrong_key = results / "trace" / "scenario=tiny" / "seed=1"
    wrong_key.mkdir()
    bad_name = results / "trace" / "scenario=tiny" / "strategy=a b"
    bad_name.mkdir()
    r, warned = invoke("query", results, "--table", "trace", "--format", "csv")
    assert r.exit_code == 0, r.output
    assert warned_about(warned, f"skipped {junk}: not a scenario=... folder")
    assert warned_about(warned, f"skipped {stray}: a file where a strategy=... folder belongs")
    assert warned_about(warned, f"skipped {wrong_key}: not a strategy=... folder")
    assert warned_about(warned, f"skipped {bad_name}: 'a b' is not a strategy name")
    rows = pd.read_csv(io.StringIO(r.stdout))
    assert len(rows) == 3 * 200 and rows.scenario.notna().all() and rows.strategy.notna().all()


@pytest.mark.parametrize(
    ("seed", "reason"),
    [("abc", "seed 'abc' is not a whole number"), ("9" * 30, f"seed {'9' * 30} does not fit in 64 bits")],
)
def test_a_seed_that_is_not_an_integer_is_skipped_and_seeds_stay_integers(results, seed, reason):
    bad = results / "summary/scenario=tiny/strategy=capf" / f"seed={seed}"
    shutil.copytree(results / "summary" / CAPF1, bad)
    bad_run = results / "runs/scenario=tiny/strategy=capf" / f"seed={seed}"
    shutil.copytree(results / "runs" / CAPF1, bad_run)
    r, warned = invoke("query", results, "--where", "seed == 1", "--format", "csv")
    assert r.exit_code == 0, r.output
    assert warned_about(warned, f"skipped {bad}: {reason}")
    assert warned_about(warned, f"skipped {bad_run}: {reason}")
    assert len(r.stdout.splitlines()) == 1 + 2  # seed == 1 still compares integers
    with pytest.warns(ResultsWarning):
        loaded = load_results(results)
    assert loaded.summary.seed.dtype == "int64" and sorted(loaded.runs.seed) == [1, 1, 2]


# 4. --where and --metrics -----------------------------------------------------------------------

TOO_DEEP = "not " * 5000 + "seed == 1"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["--where", "seed == '1'"],
            "--where: column 'seed' holds integers; compare it with a number, not '1'",
        ),
        (
            ["--where", "strategy > 5"],
            "--where: column 'strategy' holds text; compare it with a string in quotes, not 5",
        ),
        (["--where", "seed in 5"], "--where: 'in' needs a list in brackets, e.g. seed in [1, 2], not 5"),
        (
            ["--where", "seed in 'ab'"],
            "--where: 'in' needs a list in brackets, e.g. seed in [1, 2], not 'ab'",
        ),
        (
            ["--where", "seed in [1, 'a']"],
            "--where: column 'seed' holds integers; compare it with a number, not 'a'",
        ),
        (
            ["--where", "seed == 123456789012345678901234567890"],
            "--where: the integer 12345678...(30 digits) is too large",
        ),
        (["--where", TOO_DEEP], "is nested too deeply; simplify it"),
        (["--where", "seed == " + "-" * 3000 + "1"], "is nested too deeply; simplify it"),
        (["--where", " and ".join(["seed >= 0"] * 5000)], "--where: 5,000 comparisons is too many"),
        (["--where", "nope == 1"], "--where: no column 'nope' in summary; columns: periods, "),
        (["--where", "strategy == capf"], "--where: capf is not a value; put text in quotes"),
        (
            ["--where", "seed == None"],
            "--where: compare 'seed' with a number or a string in quotes, not None",
        ),
        (
            ["--where", "seed == True"],
            "--where: column 'seed' holds integers; compare it with a number, not True",
        ),
        (
            ["--metrics", "mean(strategy)"],
            "--metrics: column 'strategy' holds text, not numbers; mean needs a numeric column",
        ),
        (["--group-by", "strategy", "--metrics", "median(mode)"], "--metrics: column 'mode' holds text"),
    ],
)
def test_bad_where_and_metrics_are_one_line(pristine, args, message):
    r = CliRunner().invoke(cli, ["query", str(pristine), *args])
    line = one_error(r)
    assert message in line and len(line) < 400


def test_unknown_column_message_is_one_line_not_a_schema_dump(pristine):
    r = CliRunner().invoke(cli, ["query", str(pristine), "--table", "trace", "--where", "nope == 1"])
    assert one_error(r).startswith("error: --where: no column 'nope' in trace; columns: tick, time_s,")


@pytest.mark.parametrize(
    ("where", "strategies"),
    [
        ("seed in []", []),
        ("seed not in []", ["capf", "capf", "fixed"]),
        ("not " * 501 + "strategy == 'capf'", ["fixed"]),  # collapsed, not recursed into
        ("not not strategy == 'capf'", ["capf", "capf"]),
        ("seed == 1.0 and strategy >= 'c'", ["capf", "fixed"]),
        (" or ".join(f"seed == {n}" for n in range(2, 1000)), ["capf"]),
    ],
)
def test_edge_filters_that_are_fine_work(pristine, where, strategies):
    assert sorted(query(pristine, "summary", where).strategy) == strategies


def test_parse_where_without_a_schema_still_checks_values():
    with pytest.raises(ResultsError, match="'in' needs a list"):
        parse_where("seed in 5")
    with pytest.raises(ResultsError, match="is too large"):
        parse_where("seed == -99999999999999999999")
    with pytest.raises(ResultsError, match="not a valid expression"):
        parse_where("seed == '\x00'")


# 5. Report folders ------------------------------------------------------------------------------


def test_report_out_is_an_existing_file(pristine, tmp_path):
    target = tmp_path / "report.html"
    target.write_text("keep me")
    r = CliRunner().invoke(cli, ["report", str(pristine), "--out", str(target)])
    assert one_error(r) == f"error: --out {target} is a file, not a folder; give a folder for the report"
    assert target.read_text() == "keep me"


def test_report_out_below_a_file(pristine, tmp_path):
    (tmp_path / "file").write_text("")
    out = tmp_path / "file" / "report"
    r = CliRunner().invoke(cli, ["report", str(pristine), "--out", str(out)])
    assert one_error(r) == f"error: cannot write the report to {out}: Not a directory"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_report_out_is_read_only(pristine, tmp_path):
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o555)
    try:
        r = CliRunner().invoke(cli, ["report", str(pristine), "--out", str(out)])
    finally:
        out.chmod(0o755)
    assert one_error(r) == f"error: cannot write the report to {out}: Permission denied"
    assert not list(out.iterdir())


def test_report_out_empty_is_an_error_and_writes_nothing(pristine, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = CliRunner().invoke(cli, ["report", str(pristine), "--out", ""])
    # The command line may refuse it itself (a usage error, exit 2); either way, one clear line.
    assert r.exit_code in (1, 2) and "empty" in r.stderr.strip().splitlines()[-1]
    assert r.exception is None or isinstance(r.exception, SystemExit)
    assert not list(tmp_path.iterdir())
    for empty in ("", "  "):
        with pytest.raises(ResultsError, match=r"the report folder is empty \(--out ''\)"):
            build_report(pristine, empty)
    assert not list(tmp_path.iterdir())


def test_report_out_inside_a_table_is_refused(results):
    r = CliRunner().invoke(cli, ["report", str(results), "--out", str(results / "trace" / "figures")])
    assert "inside trace/ of the results folder" in one_error(r)
    assert not (results / "trace" / "figures").exists()


def test_report_on_a_hostile_folder_skips_what_it_cannot_read(results, tmp_path):
    write_foreign(results / "trace/scenario=a/strategy=b/seed=1/part-x.parquet", pa.table({"tick": ["x"]}))
    shutil.copytree(results / "summary" / CAPF1, results / "summary/scenario=tiny/strategy=capf/seed=abc")
    spoil_manifest(results, "bad-json")
    scenario = results / "runs" / CAPF1 / "scenario.json"
    scenario.write_text("[]")
    # A summary of a scenario without a trace cannot be drawn; it must not stop the report.
    write_foreign(
        results / "summary/scenario=aaa/strategy=fixed/seed=1/part-0.parquet",
        pa.table({"periods": [1], "mean_throughput_bps": [1.0]}),
    )
    r, warned = invoke("report", results, "--out", tmp_path / "rep")
    assert r.exit_code == 0, r.output
    # The report reads the summary and the trace (not the manifests): it names the run whose
    # manifest cannot be read as not complete.
    capf1 = f"{CAPF1} (no readable manifest)"
    for fragment in ("part-x.parquet: its column", "seed 'abc'", capf1, "scenario.json"):
        assert warned_about(warned, fragment), (fragment, warned)
    page = (tmp_path / "rep" / "index.html").read_text()
    assert page.count("<img") == 6 and "<td>tiny</td>" in page and "<td>aaa</td>" not in page


def test_an_unknown_column_names_the_nearest_and_stays_short(pristine):
    r = CliRunner().invoke(cli, ["query", str(pristine), "--where", "mean_throughput_bp > 1"])
    line = one_error(r)
    assert "(did you mean 'mean_throughput_bps'" in line and "in all)" in line and len(line) < 400
