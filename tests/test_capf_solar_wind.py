"""capf-solar's altitude by the forecast wind (``wind_altitude``; issue 17; docs/planners.md,
"capf-solar"): the weakest-wind altitude of the band, worked out by hand on linear profiles
(at a level, at the band's end, inside a segment, at a kink of a time-interpolated table), the
hysteresis, which periods use it, ``ctx.wind_forecast`` (the mean only), both modes identical,
the option off or in still air changing nothing, and a relay that flies to the altitude."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from relaysim.engine.run import make_context, simulate_with
from relaysim.layout import N_OWN, OwnField
from relaysim.loading import find_scenario, load_scenario
from relaysim.results import load_results
from relaysim.strategy import Observation
from relaysim.testing import check_strategy
from relaysim_strategies.capf_solar import POLICY_CLIMB, POLICY_GLIDE, POLICY_HOLD, CapfSolar, weakest_wind

from .test_fused import assert_identical, both_modes

Z_MIN, Z_MAX = 15_000.0, 23_000.0  # the default airframe's band


def profile(*levels, gusts=""):
    """A ``wind:`` override: ``levels`` are (altitude_m, east, north)."""
    rows = ", ".join(f"{{altitude_m: {z}, mean_mps: [{e}, {n}]}}" for z, e, n in levels)
    return f"wind={{profile: [{rows}]{gusts}}}"


#: 30 m/s at 15 km, 5 m/s at 25 km, linear between (towards the east): in the band [15, 23] km
#: the weakest is at the top, 30 - 25 * 8/10 = 10 m/s; at 20 km it is 17.5, at 22.5 km 11.25.
FALLING = profile((15_000, 30.0, 0.0), (25_000, 5.0, 0.0))


#: paper-s2 at summer noon at 40 N with the energy model on, the battery half full (below its
#: taper onset, so a sunny period is a hold).
NOON = ["energy={}", "site.latitude_deg=40", "site.longitude_deg=0", "start_utc=2026-06-21T12:00:00Z",
        "energy.battery.initial_soc=0.5"]  # fmt: skip


def noon(*overrides):
    """:data:`NOON`, 100 periods, every one recorded."""
    sets = ["duration.control_periods=100", "record.every_periods=1", *NOON]
    return load_scenario(find_scenario("paper-s2"), [*sets, *overrides])


def levels(*rows):
    return np.array([[list(r) for r in rows]], dtype=np.float64)


# The weakest-wind altitude, by hand -------------------------------------------------------------


def test_two_levels_the_weakest_is_at_the_bands_top():
    z, s = weakest_wind(np.zeros(1), levels((15_000, 30.0, 0.0), (25_000, 5.0, 0.0)), 0.0, Z_MIN, Z_MAX)
    assert z == Z_MAX and s == pytest.approx(10.0, abs=1e-12)
    # Reversed (5 m/s low, 30 high): the bottom of the band, 5 m/s.
    z, s = weakest_wind(np.zeros(1), levels((15_000, 5.0, 0.0), (25_000, 30.0, 0.0)), 0.0, Z_MIN, Z_MAX)
    assert (z, s) == (Z_MIN, 5.0)
    # A band below the first level: the profile is constant there, every altitude ties at 30
    # m/s, and the lowest is taken.
    z, s = weakest_wind(np.zeros(1), levels((15_000, 30.0, 0.0), (25_000, 5.0, 0.0)), 0.0, 10_000, 14_000)
    assert (z, s) == (10_000, 30.0)


def test_an_interior_minimum_inside_a_segment():
    # (12, -4) at 16 km to (-8, 6) at 21 km: w = w0 + u d with d = (-20, 10); |w|^2 is least at
    # u = -w0.d / d.d = 280 / 500 = 0.56, z = 16 + 0.56 * 5 = 18.8 km, w = (0.8, 1.6),
    # |w| = sqrt(3.2) = 1.7889 m/s, below both levels (12.6 and 10.0 m/s) and both ends.
    lv = levels((16_000, 12.0, -4.0), (21_000, -8.0, 6.0))
    z, s = weakest_wind(np.zeros(1), lv, 0.0, Z_MIN, Z_MAX)
    assert z == pytest.approx(18_800.0, abs=1e-8) and s == pytest.approx(math.sqrt(3.2), abs=1e-12)
    # The wind turning through zero: 10 m/s east at 15 km to -10 at 25 km, a steady 3 north:
    # least at 20 km, 3 m/s.
    z, s = weakest_wind(np.zeros(1), levels((15_000, 10.0, 3.0), (25_000, -10.0, 3.0)), 0.0, Z_MIN, Z_MAX)
    assert z == pytest.approx(20_000.0, abs=1e-8) and s == pytest.approx(3.0, abs=1e-12)


def test_a_level_inside_the_band_and_a_tie_with_the_top_takes_the_lowest():
    # 20 at 15 km, 8 at 18 km, 14 at 21 km, 2 at 25 km: at 23 km 14 - 12 * 2/4 = 8, as at 18 km.
    lv = levels((15_000, 20.0, 0.0), (18_000, 8.0, 0.0), (21_000, 14.0, 0.0), (25_000, 2.0, 0.0))
    assert weakest_wind(np.zeros(1), lv, 0.0, Z_MIN, Z_MAX) == (18_000.0, 8.0)
    # With the top at 24 km the top wins: 14 - 12 * 3/4 = 5.
    assert weakest_wind(np.zeros(1), lv, 0.0, Z_MIN, 24_000.0) == (24_000.0, 5.0)


def test_a_table_in_time_is_searched_at_the_kinks_of_both_times():
    # Time 0: 10 east at 15 km to -10 at 25 km (10 - 2 per km). Time 1000 s, on other levels:
    # 0 at 17 km and below, 20 at 19 km and above. At t = 500 the wind is their mean:
    # 5 - (z - 15) up to 17 km, then slope +4 to 11 at 19 km, then 9 - (z - 15) + ... = 7 at 23 km:
    # least 3 m/s at 17 km, a level of the second time only (time 0's levels alone would give
    # the band's ends, 5 and 7).
    times = np.array([0.0, 1000.0])
    lv = np.array(
        [
            [[15_000, 10.0, 0.0], [25_000, -10.0, 0.0]],
            [[17_000, 0.0, 0.0], [19_000, 20.0, 0.0]],
        ]
    )
    z, s = weakest_wind(times, lv, 500.0, Z_MIN, Z_MAX)
    assert z == 17_000.0 and s == pytest.approx(3.0, abs=1e-12)
    # After the last time, its row alone: 0 m/s up to 17 km, the lowest taken.
    assert weakest_wind(times, lv, 2000.0, Z_MIN, Z_MAX) == (Z_MIN, 0.0)
    # Before the first, time 0's row: 10 - 2 * 8 = -6 at the top, |w| = 6; zero at 20 km.
    z, s = weakest_wind(times, lv, -5.0, Z_MIN, Z_MAX)
    assert z == pytest.approx(20_000.0, abs=1e-8) and s == pytest.approx(0.0, abs=1e-12)


# What the strategy may know ---------------------------------------------------------------------


def test_the_context_gives_the_forecast_mean_without_gusts_or_estimate_error():
    noise = ", gusts: {sigma_mps: 5.0}, estimate_error: {sigma_mps: 2.0, time_scale_s: 10.0}"
    gusty = profile((15_000, 30.0, 0.0), (25_000, 5.0, 2.0), gusts=noise)
    f = make_context(noon(gusty)).wind_forecast
    assert f.times.tolist() == [0.0]
    assert f.levels.tolist() == [[[15_000.0, 30.0, 0.0], [25_000.0, 5.0, 2.0]]]
    assert not f.levels.flags.writeable and not f.times.flags.writeable
    assert make_context(noon()).wind_forecast is None  # still air
    assert make_context(noon("wind={mean_mps: [3.0, -4.0]}")).wind_forecast.at(0.0, 19_000.0) == (3.0, -4.0)


# The rule, decision by decision -----------------------------------------------------------------


def observation(z, t=0.0, soc=0.5, solar_w=3_000.0):
    """The relay at ``z`` at time ``t``: by default in a hold the sun pays for (3 kW of sun
    against about 0.7 kW of level flight, the battery half full)."""
    own = np.full(N_OWN, math.nan)
    own[OwnField.altitude_m], own[OwnField.speed_mps], own[OwnField.soc] = z, 25.0, soc
    own[OwnField.solar_w], own[OwnField.electrical_w], own[OwnField.sun_elevation_deg] = solar_w, 700.0, 60.0
    own[OwnField.wind_east_mps] = own[OwnField.wind_north_mps] = 0.0
    own[OwnField.throughput_bps], own[OwnField.prev_throughput_bps] = 1.0, math.nan
    nodes = np.array([[1e5, 0.0]] * 4)
    return Observation(0, t, np.array([150_000.0, 0.0]), np.array([1.0, 0.0]), nodes, np.ones(4),
                       np.zeros(4), np.ones(4), 1.0, math.nan, own)  # fmt: skip


def ready(*sets, **params):
    strategy = CapfSolar(wind_altitude=True, **params)
    strategy.reset(make_context(noon(*sets)))
    return strategy


def test_a_hold_the_sun_pays_for_targets_the_weakest_wind_altitude():
    s = ready(FALLING)
    d = s.decide(observation(20_000.0))
    assert d.info["policy"] == POLICY_HOLD
    assert d.target_altitude_m == Z_MAX and d.climb_mps is None  # 17.5 -> 10 m/s: a gain of 7.5
    assert d.info["wind_target_m"] == Z_MAX and d.info["wind_best_m"] == Z_MAX
    assert d.info["wind_best_mps"] == pytest.approx(10.0, abs=1e-12)


def test_the_hysteresis_moves_only_for_the_gain_asked():
    # At 22.5 km the forecast is 11.25 m/s, 1.25 more than at the top.
    assert ready(FALLING, wind_min_gain_mps=1.0).decide(observation(22_500.0)).target_altitude_m == Z_MAX
    d = ready(FALLING, wind_min_gain_mps=2.0).decide(observation(22_500.0))
    assert d.target_altitude_m is None and d.climb_mps == 0.0  # holds where it is, as without the option
    assert math.isnan(d.info["wind_target_m"]) and d.info["wind_best_m"] == Z_MAX


def test_a_held_target_is_kept_until_another_altitude_is_better_by_the_gain(tmp_path):
    # A table in time (a file): at t = 0 the weakest is 18 km (4 m/s; 15 km 10, 23 km 12); at
    # t = 1000 s, 21 km is 3.5 m/s against 18 km's 4: better by 0.5 < 1, so 18 km is kept; at
    # t = 2000 s, 21 km is 1 m/s: better by 3, it moves there.
    rows = []
    for t, w21 in ((0.0, 8.0), (1000.0, 3.5), (2000.0, 1.0)):
        for z, e in ((15_000, 10.0), (18_000, 4.0), (21_000, w21), (23_000, 12.0)):
            rows.append((t, z, e, 0.0))
    path = tmp_path / "wind.csv"
    pd.DataFrame(rows, columns=["time_s", "altitude_m", "east_mps", "north_mps"]).to_csv(path, index=False)
    s = ready(f"wind={{file: {path}}}")
    assert s.decide(observation(20_000.0, t=0.0)).target_altitude_m == 18_000.0
    d = s.decide(observation(19_000.0, t=1000.0))
    assert d.info["wind_best_m"] == 21_000.0 and d.info["wind_best_mps"] == 3.5
    assert d.target_altitude_m == 18_000.0
    assert s.decide(observation(18_500.0, t=2000.0)).target_altitude_m == 21_000.0


def test_the_energy_rules_decide_outside_a_sunny_hold():
    s = ready(FALLING)
    # Night, above the floor: the glide, as without the option.
    d = s.decide(observation(20_000.0, solar_w=0.0))
    assert d.info["policy"] == POLICY_GLIDE and d.climb_mps == -math.inf and d.target_altitude_m is None
    assert math.isnan(d.info["wind_best_m"])  # it did not look
    # Night on the floor: a hold the battery pays for, so it holds the floor (no climb to 23 km).
    d = s.decide(observation(Z_MIN, solar_w=0.0))
    assert d.info["policy"] == POLICY_HOLD and d.climb_mps == 0.0 and d.target_altitude_m is None
    # The battery past its taper onset in the sun: it stores the surplus as height.
    d = s.decide(observation(20_000.0, soc=0.95))
    assert d.info["policy"] == POLICY_CLIMB and d.climb_mps > 0.0 and d.target_altitude_m is None


def test_off_or_in_still_air_nothing_changes():
    obs = observation(20_000.0)
    for strategy, sets in ((CapfSolar(), [FALLING]), (CapfSolar(wind_altitude=True), [])):
        strategy.reset(make_context(noon(*sets)))
        d = strategy.decide(obs)
        assert set(d.info) == {"rule", "delta_rad", "policy"}  # no wind columns
        assert d.info["policy"] == POLICY_HOLD and d.climb_mps == 0.0 and d.target_altitude_m is None


def test_bad_parameters_are_refused_in_one_line():
    with pytest.raises(ValueError, match=r"wind_min_gain_mps must be in \(0, 50\]"):
        CapfSolar(wind_min_gain_mps=0.0)
    with pytest.raises(ValueError, match="wind_altitude must be true or false"):
        CapfSolar(wind_altitude="yes")


# Whole runs --------------------------------------------------------------------------------------

ON = "strategy_params={capf-solar: {wind_altitude: true}}"


def test_event_and_fused_modes_are_identical_with_the_option_on(tmp_path):
    gusty = profile((15_000, 30.0, 0.0), (25_000, 5.0, 3.0),
                    gusts=", gusts: {sigma_mps: 2.0, time_scale_s: 30.0}, "
                    "estimate_error: {sigma_mps: 0.5, time_scale_s: 10.0}")  # fmt: skip
    base = ("duration.control_periods=3000", "record.every_periods=7", "record.chunk_rows=256")
    out = both_modes(tmp_path, "paper-s2", "capf-solar", [*NOON, gusty, ON], base)
    assert_identical(out)
    trace = out["fused"][1].trace
    assert (trace.info_wind_target_m.dropna() == Z_MAX).all() and trace.info_wind_target_m.notna().any()


def test_the_option_off_gives_the_results_of_the_option_absent(tmp_path):
    base = ("duration.control_periods=2000", "record.every_periods=7", "record.chunk_rows=256")
    off = "strategy_params={capf-solar: {wind_altitude: false}}"
    a = both_modes(tmp_path / "absent", "paper-s2", "capf-solar", [*NOON, FALLING], base)
    b = both_modes(tmp_path / "off", "paper-s2", "capf-solar", [*NOON, FALLING, off], base)
    for mode in ("event", "fused"):
        pd.testing.assert_frame_equal(a[mode][1].trace, b[mode][1].trace, check_exact=True)
        assert not [c for c in b[mode][1].trace.columns if c.startswith("info_wind")]
    # And the option on in still air is the option off there.
    c = both_modes(tmp_path / "still-off", "paper-s2", "capf-solar", NOON, base)
    d = both_modes(tmp_path / "still-on", "paper-s2", "capf-solar", [*NOON, ON], base)
    pd.testing.assert_frame_equal(c["fused"][1].trace, d["fused"][1].trace, check_exact=True)


@pytest.mark.parametrize(("wind", "start", "goal"), [(FALLING, 22_500.0, Z_MAX),
                         (profile((15_000, 5.0, 0.0), (25_000, 30.0, 0.0)), 15_600.0, Z_MIN)])  # fmt: skip
def test_the_relay_flies_to_the_weakest_wind_and_holds_it(tmp_path, wind, start, goal):
    # Up from 22.5 km (11.25 m/s against the top's 10): 500 m at what the motors give over
    # level flight (about 0.75 m/s at noon), ~11 minutes; down from 15.6 km (6.5 m/s against
    # the bottom's 5): 600 m gliding at P_drag / W (about 0.49 m/s), ~21 minutes. The first
    # period is the glide of a relay that has no sun yet (no period flown). 1500 s at 0.5 s.
    s = load_scenario(find_scenario("paper-s2"), [
        "duration.control_periods=3000", "record.every_periods=10", "control_period_s=0.5", *NOON, wind,
        f"relay.altitude_m={start}"])  # fmt: skip
    simulate_with(CapfSolar(wind_altitude=True), s, out_dir=tmp_path)
    tr = load_results(tmp_path).trace
    z = tr.altitude_m.to_numpy()
    moving = z[1:] - z[:-1]
    assert (np.sign(goal - start) * moving >= 0).all()  # always towards the goal
    assert tr.info_wind_target_m.iloc[-1] == goal and (tr.info_policy.iloc[1:] == POLICY_HOLD).all()
    assert z[-1] == pytest.approx(goal, abs=1e-6)  # there, and held


def test_check_strategy_passes_with_the_option_on():
    # decide() against the kernel bit for bit on varied observations, and both modes on a short
    # run, in a scenario with a forecast.
    check_strategy(CapfSolar, {"wind_altitude": True}, scenario=noon(FALLING), observations=50)


@pytest.mark.parametrize("key", ["stall_margin", "hold_margin_mps", "wind_min_gain_mps", "soc_full"])
@pytest.mark.parametrize("value", ["abc", True, [1.0]])
def test_a_parameter_that_is_not_a_number_is_named_in_one_line(key, value):
    from relaysim_strategies.capf_solar import CapfSolar

    with pytest.raises(ValueError, match=f"{key} must be a number"):
        CapfSolar(**{key: value})
