"""The bundled scenarios in wind (paper-s2-wind, solar-24h-winter-wind) and the wind sweep of
docs/reproduction.md (scenarios/reproduce/wind.yaml and its analysis script wind.py), issue 17
item 5."""

import importlib.util
import json

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from relaysim.cli import cli
from relaysim.experiment import plan_sweep
from relaysim.loading import find_scenario, load_scenario

from .conftest import ROOT

# The mid-latitude winter median at 19-22 km, as issue 17 gives it (the top of the 3-19 m/s range
# of medians), blowing towards the east; Loon's gusts: sigma 3.6 m/s, time scale 9.6 h.
WINTER_MEDIAN = [19.0, 0.0]
LOON = {"sigma_mps": 3.6, "time_scale_s": 9.6 * 3600, "step_s": 1.0}


def _doc(name: str) -> dict:
    return json.loads(load_scenario(find_scenario(name)).to_json())


@pytest.mark.parametrize(
    ("name", "parent"), [("paper-s2-wind", "paper-s2"), ("solar-24h-winter-wind", "solar-24h-winter")]
)
def test_the_wind_scenarios_are_their_parents_in_the_winter_median_wind_with_gusts(name, parent):
    doc, base = _doc(name), _doc(parent)
    assert doc["name"] == name
    # Nothing but the wind (and the name and description) differs from the scenario it extends.
    assert {k for k in doc if doc[k] != base[k]} == {"name", "description", "wind"}
    assert base["wind"] is None
    s = load_scenario(find_scenario(name))
    e, n = s.wind.field().at(0.0, 20_000.0)
    assert [e, n] == WINTER_MEDIAN
    assert s.wind.gusts.model_dump() == pytest.approx(LOON)
    assert s.wind.estimate_error is None
    # From the ground station (origin) towards the mission UAVs (x = 330-380 km): +x.
    uavs = np.array([u["path"]["center_xy_m"] for u in doc["mission_uavs"]])
    assert (uavs[:, 0] > doc["ground_station"]["xy_m"][0]).all()


@pytest.mark.parametrize("name", ["paper-s2-wind", "solar-24h-winter-wind"])
def test_the_wind_scenarios_validate_and_run(name, tmp_path):
    runner = CliRunner()
    v = runner.invoke(cli, ["validate", name])
    assert v.exit_code == 0, v.output
    assert "speed_mps: 19.0" in v.output and "toward_deg: 90.0" in v.output
    r = runner.invoke(
        cli, ["run", name, "-q", "--set", "duration.control_periods=2000", "--out", str(tmp_path)]
    )
    assert r.exit_code == 0, r.output
    summary = pd.read_parquet(tmp_path / "summary")
    assert summary.periods.iloc[0] == 2000
    assert "mean_ground_speed_mps" in summary.columns and "wind_over_airspeed_s" in summary.columns


def test_run_help_names_the_wind_scenarios():
    out = CliRunner().invoke(cli, ["run", "--help"]).output
    assert "paper-s2-wind" in out and "solar-24h-winter-wind" in out


def test_the_wind_sweep_plans_what_the_page_says():
    # docs/reproduction.md, "Wind": 4 strategies x 3 paired seeds x (still air + 6 speeds x 2
    # directions along x) = 156 runs of paper-s2 at its full length (6e6 control periods of
    # 10 ms, 60,000 s), the mean wind only, the trace kept one period in 1000.
    runs = plan_sweep(ROOT / "scenarios/reproduce/wind.yaml")
    assert len(runs) == 4 * 3 * 13 == 156
    assert {r.strategy for r in runs} == {"fixed", "capf", "capf-game", "static-best"}
    assert {r.seed for r in runs} == {1, 2, 3}
    winds = {tuple(r.point["wind.mean_mps"]) for r in runs}
    assert winds == {(0, 0)} | {(s * v, 0) for v in (5, 10, 15, 20, 25, 30) for s in (1, -1)}
    base = _doc("paper-s2")
    for r in runs:
        planned = json.loads(r.scenario_json)
        differ = {k for k in planned if planned[k] != base[k]} - {"name", "description"}
        assert differ == {"wind", "record"}
        assert planned["duration"]["control_periods"] * planned["control_period_s"] == 60_000
        assert planned["record"]["every_periods"] == 1000
        assert planned["wind"]["mean_mps"] == list(map(float, r.point["wind.mean_mps"]))
        assert planned["wind"]["gusts"] is None and planned["wind"]["estimate_error"] is None


def _script():
    spec = importlib.util.spec_from_file_location("wind_script", ROOT / "scenarios/reproduce/wind.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_analysis_script_pairs_seeds_and_splits_directions():
    w = _script()
    assert w.directions(0.0, 0.0) == [w.TOWARD_UAVS, w.TOWARD_GS]  # still air: both panels
    assert w.directions(15.0, 0.0) == [w.TOWARD_UAVS]
    assert w.directions(-15.0, 0.0) == [w.TOWARD_GS]
    # Two seeds, by hand: capf is exactly 10 % and 30 % above fixed, so its paired gain is
    # +20 % with a t-interval of 20 +- t(0.975, 1) * s / sqrt(2), s = 10 sqrt(2) (the sample
    # standard deviation of 10 and 30), t(0.975, 1) = 12.706: 20 +- 127.1; static-best is
    # +50 % at both seeds (an interval of zero width) while its mean psi varies.
    rows = []
    for east in (0.0, -10.0):
        for seed, fixed in ((1, 10.0), (2, 20.0)):
            for st, factor in (("fixed", 1.0), ("capf", 1.1 if seed == 1 else 1.3), ("static-best", 1.5)):
                rows.append(
                    {
                        "strategy": st,
                        "seed": seed,
                        "east": east,
                        "north": 0.0,
                        "mean_throughput_bps": fixed * factor,
                        "mean_flow_bps": 1.0,
                        "wind_over_airspeed_s": 0.0,
                        "mean_ground_speed_mps": 25.0,
                        "station_error_m": 500.0 if st == "fixed" else np.nan,
                        "station_late_m": 100.0 if st == "fixed" else np.nan,
                    }
                )
    ranking, detail, points = w.tables(pd.DataFrame(rows))
    assert list(ranking.wind) == ["still air", w.TOWARD_GS]
    assert ranking["ranking by psi (bit/s)"].iloc[0] == "static-best 22.500, capf 18.500, fixed 15.000"
    capf = detail[(detail.strategy == "capf") & (detail.wind == "still air")].iloc[0]
    assert capf["psi vs fixed %"] == "+20.0 [-107.1, +147.1]"
    sb = detail[(detail.strategy == "static-best") & (detail.wind == "still air")].iloc[0]
    assert sb["psi vs fixed %"] == "+50.0 [+50.0, +50.0]"
    assert sb["station error (km)"] == "-"
    fixed = detail[(detail.strategy == "fixed") & (detail.wind == w.TOWARD_GS)].iloc[0]
    assert (fixed["station error (km)"], fixed["last quarter (km)"]) == ("0.50", "0.10")
    # Still air is a point of both panels; -10 m/s only of the GS one, at speed 10.
    still = points[points.speed == 0]
    assert set(still.direction) == {w.TOWARD_UAVS, w.TOWARD_GS} and len(still) == 2 * 3
    assert set(points[points.speed == 10].direction) == {w.TOWARD_GS}
