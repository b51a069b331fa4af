"""The solar-powered relay: propulsion, turns, battery, limits, commands and the whole-run
behaviour, against values worked out by hand from the equations in docs/model.md ("Energy")."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from relaysim import energy as E
from relaysim.engine import simulate
from relaysim.engine.run import energy_model
from relaysim.errors import ScenarioError, StrategyLoadError, StrategyRuntimeError
from relaysim.results import load_results
from relaysim.scenario import find_scenario, load_scenario
from relaysim.strategy import Decision

G = 9.80665
RHO_20KM = 0.088910  # US Standard Atmosphere 1976 table, 20 km geometric
RHO_15KM = 0.19476
# The Zephyr-class defaults (relaysim.scenario.Airframe), typed here by hand.
MASS, S, AR, CD0, OSWALD, CL_MAX = 75.0, 25.0, 25.0, 0.015, 0.9, 1.5
ETA = 0.85 * 0.95 * 0.97
LOADS = 20.0 + 50.0
CAPACITY_J = 8000.0 * 3600.0

NIGHT = ["site.latitude_deg=40", "site.longitude_deg=0", "start_utc=2026-12-21T00:00:00Z"]
DAY = ["site.latitude_deg=40", "site.longitude_deg=0", "start_utc=2026-06-21T10:00:00Z"]


def level_power(v: float, rho: float, n: float = 1.0, climb: float = 0.0) -> float:
    """Electrical power by hand: P_aero = 1/2 rho S CD0 v^3 + 2 W^2 n^2 / (pi e AR rho S v) + W v_z."""
    w = MASS * G
    aero = 0.5 * rho * S * CD0 * v**3 + 2 * w**2 * n**2 / (math.pi * OSWALD * AR * rho * S * v) + w * climb
    return max(0.0, aero) / ETA + LOADS


def scenario(*overrides, periods=2000, base="paper-s2"):
    s = load_scenario(
        find_scenario(base),
        [f"duration.control_periods={periods}", "record.every_periods=1", "energy={}", *overrides],
    )
    return s


class Straight:
    """Event-mode strategy: keep the heading, optionally command speed/climb/target."""

    name = "straight"

    def __init__(self, speed=None, climb=None, target=None):
        self.commands = (speed, climb, target)

    def reset(self, ctx):
        self.ctx = ctx

    def decide(self, obs):
        return Decision((float(obs.heading[0]), float(obs.heading[1])), {}, *self.commands)


class TurnLeft(Straight):
    """Always asks for a direction 90 degrees to the left: a turn at the limit rate."""

    name = "turn-left"

    def decide(self, obs):
        hx, hy = obs.heading
        return Decision((-float(hy), float(hx)), {}, *self.commands)


def run(tmp_path, s, strategy):
    from relaysim.engine.run import simulate_with

    r = simulate_with(strategy, s, out_dir=tmp_path)
    return r, load_results(tmp_path).trace


def test_level_flight_power_at_20_km_by_hand():
    s = scenario(*NIGHT)
    m = energy_model(s)
    assert m.density(20_000) == pytest.approx(RHO_20KM, rel=2e-4)
    assert m.electrical_power(25.0, 20_000) == pytest.approx(level_power(25.0, RHO_20KM), rel=3e-4)
    # At 15 km the air is 2.2 times denser: the same speed costs less (induced power falls more).
    assert m.electrical_power(25.0, 15_000) == pytest.approx(level_power(25.0, RHO_15KM), rel=3e-4)
    # Stall speed sqrt(2 W / (rho S CL_max)) and the least-power speed (b / 3a)^(1/4), stall-limited.
    stall = math.sqrt(2 * MASS * G / (RHO_20KM * S * CL_MAX))
    assert m.stall_speed(20_000) == pytest.approx(stall, rel=2e-4)
    a = 0.5 * RHO_20KM * S * CD0
    b = 2 * (MASS * G) ** 2 / (math.pi * OSWALD * AR * RHO_20KM * S)
    assert (b / (3 * a)) ** 0.25 < stall
    assert m.min_power_speed(20_000) == pytest.approx(stall, rel=2e-4)


def test_straight_night_flight_draws_the_hand_computed_power_and_drains_linearly(tmp_path):
    # Midwinter midnight at 40 N: no sun for hours. Level, straight, 25 m/s at 20 km.
    s = scenario(*NIGHT, "control_period_s=0.1", periods=36_000, base="paper-s2")
    r, trace = run(tmp_path, s, Straight())
    p = level_power(25.0, RHO_20KM)
    assert trace.solar_w.max() == 0.0
    assert trace.bank_deg.abs().max() == 0.0
    np.testing.assert_allclose(trace.electrical_w, p, rtol=3e-4)
    # Zero sun: the state of charge falls by P / (eta_d E_max) per second, a straight line.
    drain = p / (0.95 * CAPACITY_J)
    t_end = trace.time_s + 0.1  # soc is recorded after its period
    np.testing.assert_allclose(trace.soc, 1.0 - drain * t_end, rtol=0, atol=2e-6)
    assert r.summary["soc_final"] == pytest.approx(1.0 - p * 3600 / (0.95 * CAPACITY_J), abs=2e-6)
    assert r.summary["energy_used_wh"] == pytest.approx(p, rel=3e-4)  # one hour at p watts
    assert r.summary["energy_harvested_wh"] == 0.0
    assert not r.summary["energy_neutral"]


def test_a_turn_at_the_limit_banks_by_the_coordinated_turn_formula(tmp_path):
    # The default limit is the turn rate of a 5 degree bank at the scenario's 25 m/s, so turning
    # at the limit banks 5 degrees (left: negative) and the load factor is 1 / cos 5 degrees.
    s = scenario(*NIGHT, periods=500)
    _, trace = run(tmp_path, s, TurnLeft())
    turning = trace.iloc[5:]
    np.testing.assert_allclose(turning.bank_deg, -5.0, rtol=1e-9)
    n = 1 / math.cos(math.radians(5.0))
    np.testing.assert_allclose(turning.electrical_w, level_power(25.0, RHO_20KM, n), rtol=3e-4)
    # Faster at the same turn rate: tan(bank) = omega v / g.
    s = scenario(*NIGHT, periods=500)
    _, fast = run(tmp_path / "fast", s, TurnLeft(speed=35.0))
    omega = G * math.tan(math.radians(5.0)) / 25.0
    np.testing.assert_allclose(fast.bank_deg.iloc[5:], -math.degrees(math.atan(omega * 35.0 / G)), rtol=1e-9)


def test_commands_are_kept_within_the_airframes_limits(tmp_path):
    stall = math.sqrt(2 * MASS * G / (RHO_20KM * S * CL_MAX))
    _, slow = run(tmp_path / "slow", scenario(*NIGHT, periods=50), Straight(speed=5.0))
    assert slow.speed_cmd_mps.iloc[-1] == 5.0
    assert slow.speed_mps.iloc[-1] == pytest.approx(stall, rel=2e-4)
    _, fast = run(tmp_path / "fast", scenario(*NIGHT, periods=50), Straight(speed=99.0))
    assert fast.speed_mps.iloc[-1] == 40.0  # airframe.max_speed_mps
    # Climb limited by the motors' power: (eta P_max - P_drag) / W.
    _, climb = run(tmp_path / "climb", scenario(*NIGHT, periods=50), Straight(climb=100.0))
    w = MASS * G
    drag = 0.5 * RHO_20KM * S * CD0 * 25**3 + 2 * w**2 / (math.pi * OSWALD * AR * RHO_20KM * S * 25)
    assert climb.climb_cmd_mps.iloc[5] == 100.0
    assert climb.climb_mps.iloc[5] == pytest.approx((ETA * 1500.0 - drag) / w, rel=1e-3)
    assert climb.electrical_w.iloc[5] == pytest.approx(1500.0 + LOADS, rel=1e-9)
    # The steepest descent is the glide with the motors off: sink rate P_drag / W.
    _, glide = run(tmp_path / "glide", scenario(*NIGHT, periods=50), Straight(climb=-math.inf))
    assert glide.climb_mps.iloc[5] == pytest.approx(-drag / w, rel=1e-3)
    assert glide.electrical_w.iloc[5] == LOADS
    # A target altitude above the ceiling stops at the ceiling.
    s = scenario(*NIGHT, "relay.altitude_m=22999.9", periods=200)
    _, up = run(tmp_path / "up", s, Straight(target=30_000.0))
    assert up.altitude_m.max() == 23_000.0
    assert up.climb_mps.iloc[-1] == 0.0


def test_an_empty_battery_glides_and_the_run_ends_below_the_floor_with_results_kept(tmp_path):
    s = scenario(*NIGHT, "energy.battery.capacity_wh=1", "energy.battery.initial_soc=1",
                 "relay.altitude_m=15010", "control_period_s=0.1", periods=20_000)  # fmt: skip
    r, trace = run(tmp_path, s, Straight())
    p = level_power(25.0, 0.19376)  # about the density near 15 km
    empty_s = 3600.0 * 0.95 / p
    assert r.summary["battery_empty_s"] == pytest.approx(empty_s, rel=0.01)
    assert r.summary["relay_lost"]
    lost = r.summary["relay_lost_s"]
    # From empty it sinks 10 m at about P_drag / W (0.5 m/s near 15 km): lost ~20 s later.
    assert empty_s + 10 < lost < empty_s + 40
    assert r.summary["periods"] == round(lost / 0.1) < 20_000
    assert trace.time_s.iloc[-1] == pytest.approx(lost - 0.1)
    assert trace.altitude_m.iloc[-1] < 15_000 + 1
    # A lost relay carries nothing afterwards: means are over the scenario's whole duration.
    assert r.summary["mean_throughput_bps"] == pytest.approx(
        trace.throughput_bps.sum() / 20_000, rel=1e-12
    )  # every period was recorded
    assert not r.summary["energy_neutral"]


def test_battery_step_by_hand():
    emax = 1000.0
    # Discharge at 100 W for 1 s with eta_d = 0.8: the cells give 125 J.
    assert E.battery_step(500.0, emax, -100.0, 1.0, 0.9, 0.8, 0.9, math.log(0.02) / 0.1) == (375.0, 0.0, 0.0)
    # Charge below the taper: 100 W offered, 90 J stored.
    e, curtailed, unserved = E.battery_step(500.0, emax, 100.0, 1.0, 0.9, 0.8, 0.9, math.log(0.02) / 0.1)
    assert (e, curtailed, unserved) == (590.0, 0.0, 0.0)
    # In the taper at soc 0.95 it takes exp(ln(0.02) * 0.5) = sqrt(0.02) of what is offered.
    e, curtailed, _ = E.battery_step(950.0, emax, 10.0, 1.0, 1.0, 1.0, 0.9, math.log(0.02) / 0.1)
    assert e == pytest.approx(950.0 + 10.0 * math.sqrt(0.02))
    assert curtailed == pytest.approx(10.0 * (1 - math.sqrt(0.02)))
    # Never above full, never below empty (what the empty battery could not give is unserved).
    assert E.battery_step(999.99, emax, 1e6, 1.0, 1.0, 1.0, 0.999, -1.0)[0] == emax
    e, _, unserved = E.battery_step(10.0, emax, -100.0, 1.0, 1.0, 1.0, 0.9, -1.0)
    assert (e, unserved) == (0.0, 90.0)


def test_panel_cosine_by_geometry():
    # Level wings, sun overhead: 1. Sun 30 degrees up in the east, heading north, level: sin 30.
    assert E.panel_cosine(0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 1.0) == 1.0
    e30 = (math.cos(math.radians(30)), 0.0, math.sin(math.radians(30)))
    assert E.panel_cosine(0.0, 1.0, 0.0, 1.0, 0.0, 1.0, *e30) == pytest.approx(0.5)
    # Banked 20 degrees right (right wing down) heading north: the panels face east by 20 degrees.
    b = math.radians(20)
    assert E.panel_cosine(0.0, 1.0, math.sin(b), math.cos(b), 0.0, 1.0, *e30) == pytest.approx(
        math.cos(math.radians(90 - 30 - 20))
    )
    # Pitched up 10 degrees heading east: the panels tilt to the west.
    p = math.radians(10)
    assert E.panel_cosine(1.0, 0.0, 0.0, 1.0, math.sin(p), math.cos(p), *e30) == pytest.approx(
        math.cos(math.radians(90 - 30 + 10))
    )


def test_sunlit_panel_power_by_hand(tmp_path):
    # Straight and level at 20 km: P = A eta_cell eta_mppt camber G_beam cos(zenith), with the
    # beam from the solar constant, the day of the year and the air mass above 20 km.
    from datetime import UTC, datetime

    from relaysim.sun import sun_vector, year_seconds  # the direction is checked against pvlib

    s = scenario(*DAY, periods=300)
    _, trace = run(tmp_path, s, Straight())
    s0 = year_seconds(datetime(2026, 6, 21, 10, tzinfo=UTC))[1]
    assert s0 == (171 * 24 + 10) * 3600.0  # 21 June is day 172
    row = trace.iloc[150]  # t = 1.5 s: the sun of second 1, where the relay was then
    # 150 km east of the site, flying north (heading 90 degrees): 100 periods of 0.25 m north by
    # then, on a sphere of 6371 km.
    lon = math.degrees(150_000 / (6_371_000 * math.cos(math.radians(40))))
    lat = math.radians(40 + math.degrees(100 * 0.25 / 6_371_000))
    _, _, up = sun_vector(s0 + 1.0, math.sin(lat), math.cos(lat), lon)
    n = 1 + (s0 + 1.0) / 86400
    g_on = 1367 * (1 + 0.033 * math.cos(2 * math.pi * n / 365))
    z = math.degrees(math.acos(up))
    air_mass = 1 / (up + 0.50572 * (96.07995 - z) ** -1.6364) * 5529.3 / 101325  # p(20 km) = 5529.3 Pa
    g = g_on * 0.7 ** (air_mass**0.678)
    assert row.solar_w == pytest.approx(20.0 * 0.223 * 0.96 * 0.95 * g * up, rel=2e-5)
    assert row.sun_elevation_deg == pytest.approx(90 - z, rel=1e-9)


def test_energy_on_but_never_binding_leaves_the_paper_throughput_unchanged(tmp_path):
    for strategy in ("fixed", "capf", "capf-game"):
        off = load_scenario(
            find_scenario("paper-s2"), ["duration.control_periods=20000", "record.every_periods=10"]
        )
        on = load_scenario(
            find_scenario("paper-s2"),
            ["duration.control_periods=20000", "record.every_periods=10", "energy={}", *DAY],
        )
        a = simulate(off, strategy=strategy, out_dir=tmp_path / f"off-{strategy}")
        b = simulate(on, strategy=strategy, out_dir=tmp_path / f"on-{strategy}")
        assert a.mean_throughput_bps == b.mean_throughput_bps
        assert a.link_mean_rate_bps == b.link_mean_rate_bps
        ta, tb = (
            load_results(tmp_path / f"off-{strategy}").trace,
            load_results(tmp_path / f"on-{strategy}").trace,
        )
        pd.testing.assert_frame_equal(ta, tb[ta.columns], check_exact=True)
        assert b.summary["soc_min"] > 0.99  # it never binds


@pytest.mark.parametrize("strategy", ["capf", "capf-solar"])
def test_event_and_fused_modes_are_identical_with_energy_on(tmp_path, strategy):
    # Summer afternoon into the evening with a battery just below its taper onset (0.9):
    # capf-solar holds, climbs once the battery reaches the onset, then glides as the sun sinks;
    # 0.5 s control periods to cover hours in few periods.
    over = ["site.latitude_deg=40", "site.longitude_deg=0", "start_utc=2026-06-21T16:30:00Z",
            "control_period_s=0.5", "energy.battery.initial_soc=0.89", "relay.altitude_m=22000",
            "record.every_periods=3", "csi.latency_s=1.0"]  # fmt: skip
    s = scenario(*over, periods=20_000)
    out = {}
    for mode in ("event", "fused"):
        r = simulate(s, strategy=strategy, mode=mode, out_dir=tmp_path / mode)
        out[mode] = (r, load_results(tmp_path / mode))
    (re, e), (rf, f) = out["event"], out["fused"]
    for table in ("trace", "links", "link_summary"):
        pd.testing.assert_frame_equal(getattr(e, table), getattr(f, table), check_exact=True)
    for key in ("soc_min", "soc_final", "energy_used_wh", "energy_harvested_wh", "final_altitude_m"):
        assert re.summary[key] == rf.summary[key]
    if strategy == "capf-solar":
        policy = e.trace.info_policy
        assert {0, 1, 2} <= set(policy.dropna().astype(int))  # it held, climbed and glided
        assert e.trace.altitude_m.max() > 22_000 and e.trace.altitude_m.min() < 22_000


def test_capf_solar_flies_at_its_margin_above_stall(tmp_path):
    _, trace = run(tmp_path, scenario(*NIGHT, periods=300), _capf_solar())
    stall = math.sqrt(2 * MASS * G / (RHO_20KM * S * CL_MAX))
    assert trace.speed_cmd_mps.iloc[-1] == pytest.approx(1.1 * stall, rel=2e-4)
    assert trace.info_policy.iloc[-1] == 2  # night: glide down


def _capf_solar():
    from relaysim_strategies.capf_solar import CapfSolar

    return CapfSolar()


def test_capf_solar_without_energy_says_what_to_do(tmp_path):
    s = load_scenario(find_scenario("paper-s2"), ["duration.control_periods=100"])
    with pytest.raises(StrategyLoadError, match="capf-solar' cannot run this scenario: .*energy model"):
        simulate(s, strategy="capf-solar", out_dir=tmp_path)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["energy={}"], "energy needs site"),
        (["energy={}", *NIGHT, "relay.max_turn_rate_deg_s=null"], "turn-rate limit"),
        (["energy={}", *NIGHT, "relay.altitude_m=30000"], "outside the airframe's altitude band"),
        (["energy={}", *NIGHT, "relay.speed_mps=50"], "above airframe.max_speed_mps"),
        (["site.latitude_deg=40", "site.longitude_deg=0", "start_utc=2026-06-21T00:00"], "needs a time zone"),
        (["start_utc=yesterday"], "not an ISO 8601 time"),
        (["energy={}", *NIGHT, "energy.airframe.min_altitude_m=24000"], "must be below max_altitude_m"),
    ],
)
def test_bad_energy_scenarios_are_one_line_errors(overrides, message):
    with pytest.raises(ScenarioError, match=message) as info:
        load_scenario(find_scenario("paper-s2"), overrides)
    assert "\n" not in str(info.value)


def test_bad_commands_fail_the_run_in_one_line(tmp_path):
    s = scenario(*NIGHT, periods=50)
    with pytest.raises(StrategyRuntimeError, match="speed_mps = 'fast' is not a number") as info:
        run(tmp_path, s, Straight(speed="fast"))
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["start_utc=0001-01-01T00:00:00+01:00"], "out of range in UTC"),
        (["start_utc=9999-12-31T23:00:00-05:00"], "out of range in UTC"),
        (["energy={}", *NIGHT, "energy.airframe.max_altitude_m=30000"], "cannot fly at its max_altitude_m"),
        (["energy={}", *NIGHT, "energy.airframe.cl_max=0.5"], "stall speed there"),  # 46 m/s at 23 km
    ],
)
def test_more_bad_energy_scenarios_are_one_line_errors(overrides, message):
    with pytest.raises(ScenarioError, match=message) as info:
        load_scenario(find_scenario("paper-s2"), overrides)
    assert "\n" not in str(info.value)


def test_exponent_floats_without_a_dot_are_numbers():
    s = scenario(*NIGHT, "energy.airframe.avionics_w=2e1", "csi.error_db=1e-9")
    assert s.energy.airframe.avionics_w == 20.0 and s.csi.error_db == 1e-9


from relaysim import kernel  # noqa: E402
from relaysim.strategy import KernelStrategy  # noqa: E402


@kernel
def flat_out(t_s, relay_xy, heading, node_xy, csi, csi_time, rates, psi, prev, params, info, energy, command):
    """A controls kernel asking for infinite speed and altitude: the engine's limits decide."""
    command[0] = np.inf
    command[2] = np.inf
    return heading[0], heading[1]


class FlatOut(KernelStrategy):
    name = "flat-out"
    kernel = flat_out


def test_infinite_commands_mean_as_far_as_allowed_in_both_modes(tmp_path):
    from relaysim.engine.run import simulate_with

    s = scenario(*NIGHT, "relay.altitude_m=22999.5", periods=400)
    traces = []
    for mode in ("event", "fused"):
        r = simulate_with(FlatOut(), s.model_copy(update={"mode": mode}), out_dir=tmp_path / mode)
        assert r.summary["mode"] == mode
        traces.append(load_results(tmp_path / mode).trace)
    pd.testing.assert_frame_equal(traces[0], traces[1], check_exact=True)
    assert traces[0].speed_mps.iloc[-1] == 40.0  # max_speed_mps
    assert traces[0].altitude_m.max() == 23_000.0  # the ceiling


def test_the_run_summary_shows_the_energy_figures(tmp_path):
    from click.testing import CliRunner

    from relaysim.cli import cli

    sets = ["energy={}", *NIGHT, "energy.battery.capacity_wh=200", "relay.altitude_m=15100",
            "control_period_s=0.1", "duration.control_periods=20000"]  # fmt: skip
    args = ["run", "paper-s2", *(x for s in sets for x in ("--set", s)), "--out", str(tmp_path)]
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 0, r.output
    for text in ("battery state of charge", "start 1.00, least 0.00", "energy-neutral", "battery first empty",
                 "relay lost (below its floor)", "periods flown"):  # fmt: skip
        assert text in r.output, r.output
