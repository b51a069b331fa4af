"""The wind model (relaysim/wind.py) and the wind triangle (kinematics.air_heading), against
values worked out by hand; the scenario section, its one-line errors, and that an absent wind
leaves every model hash as it was."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from relaysim import identity
from relaysim import scenario as scenario_module
from relaysim.cli import cli
from relaysim.errors import ScenarioError
from relaysim.kinematics import air_heading
from relaysim.loading import bundled_scenarios, find_scenario, load_scenario, read_yaml, scenario_from_dict
from relaysim.wind import (
    LOON_SIGMA_MPS,
    LOON_TIME_SCALE_S,
    PRESETS,
    GustStream,
    Wind,
    mean_wind,
    read_table,
    table_wind,
)

DOCS = os.path.join(os.path.dirname(__file__), "..", "docs", "model.md")


def one_line(exc: pytest.ExceptionInfo) -> str:
    text = str(exc.value)
    assert "\n" not in text and text
    return text


# The mean: profile and table --------------------------------------------------------------------


def test_profile_is_linear_in_altitude_and_constant_beyond_the_ends():
    levels = np.array([[18_000.0, 0.0, 10.0], [22_000.0, 20.0, -10.0]])
    assert mean_wind(levels, 20_000.0) == (10.0, 0.0)  # halfway
    assert mean_wind(levels, 19_000.0) == (5.0, 5.0)  # a quarter of the way
    assert mean_wind(levels, 10_000.0) == (0.0, 10.0)
    assert mean_wind(levels, 30_000.0) == (20.0, -10.0)
    three = np.array([[0.0, 0.0, 0.0], [1000.0, 10.0, 0.0], [3000.0, 10.0, 20.0]])
    assert mean_wind(three, 2500.0) == (10.0, 15.0)  # 3/4 of the second layer
    assert mean_wind(three, 1000.0) == (10.0, 0.0)
    assert mean_wind(three, 250.0) == (2.5, 0.0)


def test_profile_section_resolves_at_the_relay_altitude():
    w = Wind.model_validate(
        {
            "profile": [
                {"altitude_m": 18_000.0, "mean_mps": (0.0, 10.0)},
                {"altitude_m": 22_000.0, "mean_mps": (20.0, -10.0)},
            ]
        }
    )
    d = w.describe(19_000.0)
    assert (d["east_mps"], d["north_mps"]) == (5.0, 5.0)
    assert d["speed_mps"] == pytest.approx(math.sqrt(50.0))
    assert d["toward_deg"] == pytest.approx(45.0) and d["from_deg"] == pytest.approx(225.0)


def test_table_wind_is_linear_in_time_and_altitude():
    times = np.array([0.0, 100.0])
    levels = np.array(
        [[[18_000.0, 0.0, 0.0], [22_000.0, 10.0, 0.0]], [[18_000.0, 20.0, 4.0], [22_000.0, 30.0, 8.0]]]
    )
    # t = 50, z = 20 000: at t=0 (5, 0), at t=100 (25, 6): the mean (15, 3).
    assert table_wind(times, levels, 50.0, 20_000.0) == (15.0, 3.0)
    assert table_wind(times, levels, -5.0, 22_000.0) == (10.0, 0.0)  # before the first time
    assert table_wind(times, levels, 500.0, 18_000.0) == (20.0, 4.0)  # after the last
    assert table_wind(times, levels, 25.0, 18_000.0) == (5.0, 1.0)


def test_presets_resolve_to_the_documented_numbers():
    expected = {
        "calm": (0.0, 0.0),
        "midlat-summer": (-7.0, 0.0),
        "midlat-winter-median": (19.0, 0.0),
        "midlat-winter-p95": (38.0, 0.0),
        "midlat-winter-p99": (46.0, 0.0),
        "tropical-qbo": (-35.0, 0.0),
    }
    assert set(PRESETS) == set(expected)
    docs = Path(DOCS).read_text()
    for name, (e, n) in expected.items():
        d = Wind(preset=name).describe(20_000.0)
        assert (d["east_mps"], d["north_mps"]) == (e, n)
        assert f"`{name}`" in docs
    winter = Wind(preset="midlat-winter-median").describe(20_000.0)
    assert winter["toward_deg"] == 90.0 and winter["from_deg"] == 270.0  # a westerly
    summer = Wind(preset="midlat-summer").describe(20_000.0)
    assert summer["toward_deg"] == 270.0 and summer["from_deg"] == 90.0  # an easterly


# Gauss-Markov ------------------------------------------------------------------------------------


def test_gusts_have_the_set_sigma_and_time_scale():
    sigma, tau = 3.6, 1000.0
    h = tau / 100
    x = GustStream(np.random.default_rng(7), sigma, tau, h).next_block(1_000_000)
    assert x.shape == (1_000_000, 2)
    for c in range(2):
        s = x[:, c]
        assert abs(s.std() / sigma - 1) < 0.05
        d = s - s.mean()
        rho1 = float(np.dot(d[:-1], d[1:]) / np.dot(d, d))
        tau_hat = -h / math.log(rho1)  # lag-1 autocorrelation of an AR(1): exp(-h / tau)
        assert abs(tau_hat / tau - 1) < 0.05
        # the 1/e crossing of the autocorrelation, at lag tau / h = 100 samples
        acf = [float(np.dot(d[:-k], d[k:]) / np.dot(d, d)) for k in (90, 110)]
        assert acf[0] > math.exp(-1) > acf[1]


def test_gusts_start_stationary():
    first = np.array(
        [GustStream(np.random.default_rng(seed), 2.0, 50.0, 1.0).next_block(1)[0] for seed in range(4000)]
    )
    assert abs(first.std() / 2.0 - 1) < 0.05


def test_gust_sequence_does_not_depend_on_block_size():
    whole = GustStream(np.random.default_rng(123), LOON_SIGMA_MPS, LOON_TIME_SCALE_S, 1.0).next_block(1000)
    stream = GustStream(np.random.default_rng(123), LOON_SIGMA_MPS, LOON_TIME_SCALE_S, 1.0)
    parts = np.concatenate([stream.next_block(n) for n in (1, 7, 500, 492)])
    assert np.array_equal(whole, parts)
    other = GustStream(np.random.default_rng(124), LOON_SIGMA_MPS, LOON_TIME_SCALE_S, 1.0).next_block(1000)
    assert not np.array_equal(whole, other)


def test_gust_innovation_is_exact_for_short_steps():
    g = GustStream(np.random.default_rng(0), 3.0, 1e6, 1e-3)
    rho = math.exp(-1e-9)
    assert g.rho == rho
    assert g.innovation_sigma == pytest.approx(3.0 * math.sqrt(2e-9), rel=1e-8)


def test_gusts_default_to_loon():
    w = Wind.model_validate({"preset": "calm", "gusts": {}})
    assert (w.gusts.sigma_mps, w.gusts.time_scale_s) == (3.6, 9.6 * 3600)


# The wind triangle -------------------------------------------------------------------------------


def test_air_heading_cancels_a_crosswind():
    ax, ay, ok = air_heading(1.0, 0.0, 0.0, 10.0, 25.0)
    assert ok and math.hypot(ax, ay) == pytest.approx(25.0)
    gx, gy = ax + 0.0, ay + 10.0
    assert gy == 0.0 and gx == pytest.approx(math.sqrt(25**2 - 10**2))
    # a track at 45 degrees, the wind from the north-west at 10 m/s, perpendicular to it
    d = (1.0, 1.0)
    we, wn = 10 / math.sqrt(2), -10 / math.sqrt(2)  # towards the south-east... i.e. across (1, 1)
    ax, ay, ok = air_heading(*d, we, wn, 25.0)
    gx, gy = ax + we, ay + wn
    assert ok and gx == pytest.approx(gy, abs=1e-12) and math.hypot(gx, gy) == pytest.approx(math.sqrt(525))


def test_air_heading_headwind_and_tailwind():
    ax, ay, ok = air_heading(1.0, 0.0, -20.0, 0.0, 25.0)  # headwind of airspeed - 5
    assert ok and (ax, ay) == (25.0, 0.0) and ax - 20.0 == 5.0
    ax, ay, ok = air_heading(0.0, -2.0, 0.0, -10.0, 25.0)  # tailwind: ground speed 35
    assert ok and (ax, ay + -10.0) == (0.0, -35.0)


def test_air_heading_wind_above_airspeed_is_not_ok():
    ax, ay, ok = air_heading(1.0, 0.0, 0.0, 30.0, 25.0)  # crosswind 30 > 25: fight it
    assert not ok and (ax, ay) == (0.0, -25.0)
    _, _, ok = air_heading(1.0, 0.0, -30.0, 0.0, 25.0)  # headwind 30 > 25: drifts backwards
    assert not ok
    _, _, ok = air_heading(1.0, 0.0, -25.0, 0.0, 25.0)  # exactly the airspeed: no progress
    assert not ok
    _, _, ok = air_heading(1.0, 0.0, 0.0, 25.0, 25.0)
    assert not ok


# A user's table file -----------------------------------------------------------------------------

ROWS = {
    "time_s": [0.0, 0.0, 100.0, 100.0],
    "altitude_m": [18_000.0, 22_000.0, 18_000.0, 22_000.0],
    "east_mps": [0.0, 10.0, 20.0, 30.0],
    "north_mps": [0.0, 0.0, 4.0, 8.0],
}


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_table_file_is_interpolated(tmp_path, suffix):
    path = tmp_path / f"wind{suffix}"
    df = pd.DataFrame(ROWS)
    df.to_csv(path, index=False) if suffix == ".csv" else df.to_parquet(path)
    f = read_table(str(path))
    assert f.at(50.0, 20_000.0) == (15.0, 3.0)
    assert f.at(100.0, 19_000.0) == (22.5, 5.0)
    w = Wind(file=str(path))
    assert w.describe(20_000.0)["east_mps"] == 5.0  # at t = 0


def _write(tmp_path, rows, name="w.csv"):
    path = tmp_path / name
    pd.DataFrame(rows).to_csv(path, index=False)
    return str(path)


@pytest.mark.parametrize(
    "change, words",
    [
        (lambda r: r.pop("north_mps"), "missing column(s) north_mps"),
        (lambda r: r.__setitem__("time_s", [0.0, 0.0, 100.0, 50.0]), "time_s must not decrease"),
        (lambda r: r.__setitem__("east_mps", [0.0, float("nan"), 1.0, 2.0]), "column east_mps has a missing"),
        (
            lambda r: r.__setitem__("altitude_m", [18_000.0, 18_000.0, 18_000.0, 22_000.0]),
            "strictly ascending",
        ),
        (lambda r: r.__setitem__("time_s", [0.0, 100.0, 100.0, 100.0]), "every time needs the same number"),
        (lambda r: r.__setitem__("east_mps", [0.0, 500.0, 1.0, 2.0]), "beyond"),
        (lambda r: r.__setitem__("east_mps", ["a", "b", "c", "d"]), "not numeric"),
    ],
)
def test_bad_tables_are_one_line(tmp_path, change, words):
    rows = {k: list(v) for k, v in ROWS.items()}
    change(rows)
    with pytest.raises(ScenarioError) as exc:
        read_table(_write(tmp_path, rows))
    assert words in one_line(exc)


def test_bad_table_files_are_one_line(tmp_path, monkeypatch):
    with pytest.raises(ScenarioError) as exc:
        read_table(str(tmp_path / "nope.csv"))
    assert "no such file" in one_line(exc)
    with pytest.raises(ScenarioError) as exc:
        read_table(str(tmp_path))
    assert "not a regular file" in one_line(exc)
    fifo = tmp_path / "fifo.csv"
    os.mkfifo(fifo)
    with pytest.raises(ScenarioError) as exc:
        read_table(str(fifo))  # refused before it is opened: no hang
    assert "not a regular file" in one_line(exc)
    (tmp_path / "w.txt").write_text("time_s\n0\n")
    with pytest.raises(ScenarioError) as exc:
        read_table(str(tmp_path / "w.txt"))
    assert "expected a .csv or .parquet" in one_line(exc)
    (tmp_path / "bad.parquet").write_bytes(b"not parquet at all")
    with pytest.raises(ScenarioError) as exc:
        read_table(str(tmp_path / "bad.parquet"))
    assert "cannot read as parquet" in one_line(exc)
    (tmp_path / "empty.csv").write_text("")
    with pytest.raises(ScenarioError) as exc:
        read_table(str(tmp_path / "empty.csv"))
    assert "cannot read as csv" in one_line(exc)
    path = _write(tmp_path, ROWS)
    monkeypatch.setattr("relaysim.wind.MAX_TABLE_BYTES", 10)
    with pytest.raises(ScenarioError) as exc:
        read_table(path)
    assert "too large" in one_line(exc)


# ERA5 --------------------------------------------------------------------------------------------


def _era5(tmp_path, with_z: bool, lats=(35.0,)):
    xr = pytest.importorskip("xarray")
    g0, r0 = 9.80665, 6_356_766.0
    z_geom = np.array([22_000.0, 20_000.0, 18_000.0])  # pressure levels top down, as ERA5
    phi = g0 * r0 * z_geom / (r0 + z_geom)  # geopotential of those geometric altitudes
    times = np.array(["2026-01-01T00:00", "2026-01-01T06:00"], dtype="datetime64[ns]")
    shape = (2, 3, len(lats), 1)
    u = np.zeros(shape)
    v = np.zeros(shape)
    u[0, :, :, 0] = np.array([30.0, 20.0, 10.0])[:, None]
    u[1, :, :, 0] = np.array([40.0, 30.0, 20.0])[:, None]
    v[1, :, :, 0] = 6.0
    data = {"u": (("valid_time", "pressure_level", "latitude", "longitude"), u),
            "v": (("valid_time", "pressure_level", "latitude", "longitude"), v)}  # fmt: skip
    if with_z:
        data["z"] = (
            ("valid_time", "pressure_level", "latitude", "longitude"),
            np.broadcast_to(phi[None, :, None, None], shape).copy(),
        )
    ds = xr.Dataset(
        data,
        coords={
            "valid_time": times,
            "pressure_level": [40.0, 50.0, 70.0],
            "latitude": list(lats),
            "longitude": [0.0],
        },
    )
    ds["pressure_level"].attrs["units"] = "hPa"
    path = tmp_path / "era5.nc"
    try:
        ds.to_netcdf(path, engine="h5netcdf")
    except (ImportError, ValueError):
        ds.to_netcdf(path, engine="scipy")  # netCDF3
    return str(path)


def test_era5_with_geopotential(tmp_path):
    from datetime import UTC, datetime

    path = _era5(tmp_path, with_z=True)
    w = Wind.model_validate({"era5": {"path": path}})
    f = w.field(datetime(2026, 1, 1, 3, tzinfo=UTC))  # t = 0 halfway between the two times
    assert f.times.tolist() == [-10_800.0, 10_800.0]
    assert np.allclose(f.levels[0, :, 0], [18_000.0, 20_000.0, 22_000.0], atol=1e-6)  # sorted upwards
    e, n = f.at(0.0, 20_000.0)
    assert e == pytest.approx(25.0) and n == pytest.approx(3.0)
    e, n = f.at(10_800.0, 19_000.0)
    assert e == pytest.approx(25.0) and n == pytest.approx(6.0)
    # without start_utc, t = 0 is the file's first time
    assert w.field().times.tolist() == [0.0, 21_600.0]


def test_era5_altitudes_from_us76(tmp_path):
    path = _era5(tmp_path, with_z=False)
    f = Wind.model_validate({"era5": {"path": path}}).field()
    # 50 hPa in US76's +1 K/km layer (base H 20 km, 216.65 K, 5474.89 Pa):
    # T = 216.65 (5474.89 / 5000) ** (L R* / (g0 M0)), H = 20 000 + (T - 216.65) / L, z = r0 H / (r0 - H)
    gmr = 9.80665 * 0.0289644 / 8.31432
    t = 216.65 * (5474.89 / 5000.0) ** (1e-3 / gmr)
    h = 20_000.0 + (t - 216.65) / 1e-3
    z = 6_356_766.0 * h / (6_356_766.0 - h)
    assert f.levels[0, 1, 0] == pytest.approx(z, abs=0.5)
    assert 20_600 < z < 20_700


def test_era5_bad_files_are_one_line(tmp_path):
    path = _era5(tmp_path, with_z=False, lats=(30.0, 35.0))
    with pytest.raises(ScenarioError) as exc:
        Wind.model_validate({"era5": {"path": path}}).field()
    assert "give wind.era5.latitude_deg" in one_line(exc)
    f = Wind.model_validate({"era5": {"path": path, "latitude_deg": 34.0}}).field()
    assert f.levels.shape == (2, 3, 3)
    (tmp_path / "junk.nc").write_bytes(b"junk")
    with pytest.raises(ScenarioError) as exc:
        Wind.model_validate({"era5": {"path": str(tmp_path / "junk.nc")}}).field()
    assert "cannot read as netCDF" in one_line(exc)


# The scenario section ----------------------------------------------------------------------------


def _scenario(wind, **top):
    raw = read_yaml(find_scenario("paper-s2"))
    raw.update(top)
    raw["wind"] = wind
    return scenario_from_dict(raw, source="s.yaml")


def test_the_section_uses_the_scenario_models_configuration():
    assert Wind.model_config == scenario_module._Model.model_config


@pytest.mark.parametrize(
    "wind, words",
    [
        ({}, "give exactly one of mean_mps, profile, preset, file, era5 (got none)"),
        ({"preset": "calm", "mean_mps": [1, 2]}, "got mean_mps and preset"),
        ({"preset": "windy"}, "wind.preset"),
        ({"mean_mps": [300, 0]}, "wind.mean_mps[0]"),
        ({"mean_mps": [1, 2, 3]}, "wind.mean_mps"),
        (
            {"profile": [{"altitude_m": 2, "mean_mps": [0, 0]}, {"altitude_m": 1, "mean_mps": [0, 0]}]},
            "strictly ascending",
        ),
        ({"preset": "calm", "gusts": {"sigma_mps": -1}}, "wind.gusts.sigma_mps"),
        ({"preset": "calm", "gusts": {"step_s": 0.015}}, "wind.gusts.step_s = 0.015 is not a whole multiple"),
        ({"preset": "calm", "estimate_error": {"sigma_mps": 1}}, "wind.estimate_error.time_scale_s"),
        ({"preset": "calm", "gust": {}}, "unknown key 'gust'"),
    ],
)
def test_bad_sections_are_one_line(wind, words):
    with pytest.raises(ScenarioError) as exc:
        _scenario(wind)
    assert words in one_line(exc)


def test_an_absent_wind_keeps_every_model_hash():
    for name in bundled_scenarios():
        s = load_scenario(find_scenario(name))
        doc = s.model_dump(mode="json")
        if name.endswith("-wind"):  # the bundled scenarios in wind (paper-s2-wind, ...)
            assert doc["wind"] is not None, name
            continue
        assert doc["wind"] is None, name
        before = {k: v for k, v in doc.items() if k != "wind"}  # the document before wind existed
        assert identity.model_hash(doc) == identity.model_hash(before), name
        assert identity.config_hash(doc, s.strategy) == identity.config_hash(before, s.strategy), name
    s2 = load_scenario(find_scenario("paper-s2"))
    assert _scenario({"preset": "calm"}).model_hash != s2.model_hash


def test_a_wind_file_is_hashed_by_its_content(tmp_path):
    path = _write(tmp_path, ROWS)
    first = _scenario({"file": path}).model_hash
    rows = {k: list(v) for k, v in ROWS.items()}
    rows["east_mps"][0] = 1.0
    _write(tmp_path, rows)
    assert _scenario({"file": path}).model_hash != first


def test_validate_prints_the_wind_at_the_relay_altitude():
    result = CliRunner().invoke(
        cli, ["validate", "paper-s2", "--set", "wind.preset=midlat-winter-p95", "--json"]
    )
    assert result.exit_code == 0, result.output
    import json

    wind = json.loads(result.output)["derived"]["wind"]
    assert wind["at_altitude_m"] == 20_000.0 and wind["speed_mps"] == 38.0 and wind["from_deg"] == 270.0
    bad = CliRunner().invoke(cli, ["validate", "paper-s2", "--set", "wind.file=/nonexistent/w.csv"])
    assert bad.exit_code != 0 and bad.output.strip().count("\n") == 0 and "no such file" in bad.output
