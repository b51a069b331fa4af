"""relaysim report: every figure is a real PNG and the HTML page embeds them with the tables."""

import re
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from relaysim.cli import cli
from relaysim.engine import simulate
from relaysim.errors import RelaysimError
from relaysim.report import build_report, dominant_cycle_s

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    from relaysim.scenario import scenario_from_dict

    from .conftest import TINY

    out = tmp_path_factory.mktemp("rep")
    s = scenario_from_dict(TINY)
    for strategy in ("fixed", "capf"):
        for seed in (1, 2):
            simulate(s, strategy=strategy, seed=seed, out_dir=out)
    return out


def test_report_writes_every_figure_and_an_html_page(results, tmp_path):
    r = CliRunner().invoke(cli, ["report", str(results), "--out", str(tmp_path / "rep")])
    assert r.exit_code == 0, r.output
    page = (tmp_path / "rep" / "index.html").read_text()
    images = re.findall(r'<img src="([^"]+)"', page)
    assert set(images) == {
        "trajectories.png",
        "throughput.png",
        "mean_throughput.png",
        "advantage_ratio.png",
        "sum_csi_fft.png",
        "scenarios.png",
    }
    for name in images:
        data = (tmp_path / "rep" / name).read_bytes()
        assert data.startswith(PNG) and len(data) > 5000
    assert "<table" in page and "gain over fixed" in page and "capf" in page


def test_dominant_cycle_of_a_known_signal():
    t = np.arange(0, 20_000, 1.0)
    x = np.sin(2 * np.pi * t / 2545.18) + 0.3 * np.sin(2 * np.pi * t / 300)
    assert dominant_cycle_s(t, x) == pytest.approx(2545.18, rel=0.15)  # FFT bin resolution


def test_missing_matplotlib_is_one_clear_error(results, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(RelaysimError, match=r"needs matplotlib: pip install -e '\.\[report\]'"):
        build_report(results, tmp_path / "x")


def test_report_baseline_is_chosen_and_checked(results, tmp_path):
    r = CliRunner().invoke(cli, ["report", str(results), "--out", str(tmp_path / "a"), "--baseline", "capf"])
    assert r.exit_code == 0, r.output
    page = (tmp_path / "a" / "index.html").read_text()
    assert "over capf" in page and "over fixed" not in page
    bad = CliRunner().invoke(
        cli, ["report", str(results), "--out", str(tmp_path / "b"), "--baseline", "nope"]
    )
    assert bad.exit_code == 1 and "--baseline 'nope' did not run" in bad.output


def test_report_on_an_end_to_end_metric(results, tmp_path):
    r = CliRunner().invoke(cli, ["report", str(results), "--out", str(tmp_path / "f"), "--metric", "flow"])
    assert r.exit_code == 0, r.output
    page = (tmp_path / "f" / "index.html").read_text()
    assert "<td>flow</td>" in page and "<td>psi</td>" not in page


def test_report_draws_the_day_when_the_energy_model_is_on(tmp_path):
    from relaysim.scenario import scenario_from_dict

    from .conftest import TINY

    # From 18:00 UTC at 40 N in June, 0.5 s periods: the sun sets during the run.
    doc = {
        **TINY,
        "control_period_s": 0.5,
        "duration": {"control_periods": 12_000},
        "site": {"latitude_deg": 40.0, "longitude_deg": 0.0},
        "start_utc": "2026-06-21T18:00:00Z",
        "energy": {"battery": {"initial_soc": 0.97}},
    }
    s = scenario_from_dict(doc)
    for strategy in ("capf", "capf-solar"):
        simulate(s, strategy=strategy, out_dir=tmp_path / "res")
    page = build_report(tmp_path / "res", tmp_path / "rep").read_text()
    assert '<img src="energy_day.png"' in page
    assert (tmp_path / "rep" / "energy_day.png").read_bytes().startswith(PNG)
    assert "capf-solar: least state of charge" in page and "energy-neutral" in page


# What the figures and the table draw, against pandas on the whole trace (issue 16: the report
# reads a run, a batch and a few columns at a time, and draws at most MAX_POINTS per line).


@pytest.fixture(scope="module")
def every_period(tmp_path_factory):
    """fixed and capf on seeds 1 and 2, every period recorded (2000 rows a run), in small files."""
    from relaysim.scenario import scenario_from_dict

    from .conftest import TINY

    out = tmp_path_factory.mktemp("every")
    s = scenario_from_dict({**TINY, "record": {"every_periods": 1, "chunk_rows": 300}})
    for strategy in ("fixed", "capf"):
        for seed in (1, 2):
            simulate(s, strategy=strategy, seed=seed, out_dir=out)
    return out


def _drawn(results, out, monkeypatch, max_points: int) -> dict:
    """Build the report with at most ``max_points`` per line; the lines of every figure."""
    import matplotlib.figure

    from relaysim import report

    lines: dict[str, list] = {}
    save = matplotlib.figure.Figure.savefig

    def recording(fig, fname, *args, **kwargs):
        lines[Path(fname).name] = [
            {line.get_label(): line.get_xydata().copy() for line in ax.get_lines()} for ax in fig.axes
        ]
        return save(fig, fname, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", recording)
    monkeypatch.setattr(report, "MAX_POINTS", max_points)
    lines["index.html"] = build_report(results, out).read_text()
    return lines


def _full(results) -> pd.DataFrame:
    columns = ["strategy", "seed", "tick", "time_s", "relay_x_m", "relay_y_m", "throughput_bps", "sum_csi"]
    trace = pd.read_parquet(results / "trace", columns=columns)
    trace["strategy"] = trace.strategy.astype(str)
    trace["seed"] = trace.seed.astype(int)
    return trace.sort_values(["strategy", "seed", "tick"]).reset_index(drop=True)


def test_the_sampled_figures_are_the_whole_trace_s_values(every_period, tmp_path, monkeypatch):
    lines = _drawn(every_period, tmp_path / "rep", monkeypatch, max_points=50)
    trace = _full(every_period)
    run = {
        st: trace[(trace.strategy == st) & (trace.seed == 1)].reset_index(drop=True)
        for st in ("fixed", "capf")
    }
    assert len(run["capf"]) == 2000  # every period of the lowest seed, drawn in 50 points

    # Trajectories: rows of the run, the first and the last among them.
    xy = lines["trajectories.png"][0]["relay: capf"]
    full = run["capf"][["relay_x_m", "relay_y_m"]].to_numpy() / 1e3
    assert 40 <= len(xy) <= 50
    assert (xy[0] == full[0]).all() and (xy[-1] == full[-1]).all()
    assert all((full == p).all(axis=1).any() for p in xy)

    # Throughput: pandas' rolling mean over len / 200 = 10 rows, at the rows drawn.
    drawn = lines["throughput.png"][0]["capf"]
    assert len(drawn) <= 50
    g = run["capf"]
    rows = np.searchsorted(g.time_s.to_numpy(), drawn[:, 0])
    assert (g.time_s.to_numpy()[rows] == drawn[:, 0]).all()
    expected = g.throughput_bps.rolling(10, min_periods=1).mean().to_numpy()[rows]
    assert drawn[:, 1] == pytest.approx(expected, rel=1e-12)

    # Advantage over time: the cumulative share of common ticks capf beats fixed at; the last
    # point is the seed's ratio.
    both = run["capf"].merge(run["fixed"], on="tick", suffixes=("", "_fixed"))
    share = (both.throughput_bps > both.throughput_bps_fixed).expanding().mean().to_numpy()
    curve = lines["advantage_ratio.png"][0]["capf over fixed"]
    assert len(curve) <= 51
    at = np.searchsorted(both.time_s.to_numpy(), curve[:, 0])
    assert curve[:, 1] == pytest.approx(share[at], abs=1e-12)
    assert curve[-1, 1] == pytest.approx(share[-1], abs=1e-12) and curve[-1, 0] == both.time_s.iloc[-1]

    # Sum of CSI: values of the run; the dominant cycle in the caption from the whole series
    # after the first tenth.
    csi = lines["sum_csi_fft.png"][0]["capf"]
    assert len(csi) <= 50 and np.isin(csi[:, 1], g.sum_csi.to_numpy()).all()
    steady = g[g.time_s >= g.time_s.min() + 0.1 * (g.time_s.max() - g.time_s.min())]
    cycle = dominant_cycle_s(steady.time_s.to_numpy(), steady.sum_csi.to_numpy())
    assert f"capf: dominant cycle {cycle:,.1f} s" in lines["index.html"]
    spectrum_line = lines["sum_csi_fft.png"][1]["capf"]
    assert len(spectrum_line) <= 50


def _table_rows(page: str) -> list[list[str]]:
    body = page.split("<tbody>", 1)[1].split("</tbody>", 1)[0]
    return [re.findall(r"<td>(.*?)</td>", row, re.S) for row in re.findall(r"<tr>(.*?)</tr>", body, re.S)]


def test_the_comparison_table_is_pandas_on_the_whole_data(every_period, tmp_path, monkeypatch):
    from scipy import stats

    page = _drawn(every_period, tmp_path / "rep", monkeypatch, max_points=50)["index.html"]
    rows = {r[1]: r for r in _table_rows(page)}  # by strategy
    summary = pd.read_parquet(every_period / "summary")
    summary["strategy"] = summary.strategy.astype(str)
    trace = _full(every_period)
    for st in ("fixed", "capf"):
        means = summary[summary.strategy == st].sort_values("seed").mean_throughput_bps.to_numpy()
        half = stats.t.ppf(0.975, 1) * means.std(ddof=1) / np.sqrt(2)
        both = trace[trace.strategy == st].merge(
            trace[trace.strategy == "fixed"], on=["seed", "tick"], suffixes=("", "_base")
        )
        wins = (both.throughput_bps > both.throughput_bps_base).mean()
        row = rows[st]
        assert row[5] == f"{means.mean():.4f}"
        assert row[6] == f"[{means.mean() - half:.4f}, {means.mean() + half:.4f}]"
        assert row[8] == f"{wins:.3f}" and row[9] == str(len(both)) == "4000"
