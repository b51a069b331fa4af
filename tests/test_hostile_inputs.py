"""Hostile inputs (issue 16): energy parameters each valid alone but absurd together, YAML 1.1
surprises (base-60 numbers, merge keys), strategy parameters that would exhaust memory, and the
Gymnasium environment pickled or made with a render mode. Thresholds are worked out by hand
from the equations of docs/model.md ("Energy") and the US Standard Atmosphere 1976 table."""

from __future__ import annotations

import math

import numpy as np
import pytest
from click.testing import CliRunner

from relaysim.cli import cli
from relaysim.engine.run import simulate_with
from relaysim.errors import ScenarioError
from relaysim.loading import parse_yaml, read_yaml
from relaysim.scenario import find_scenario, load_scenario
from relaysim.strategy import Decision

G = 9.80665
RHO_15KM, RHO_23KM = 0.19476, 0.055006  # US76 table, geometric altitude (kg/m^3)
# The Zephyr-class defaults (relaysim.scenario.Airframe), typed here by hand.
MASS, S, AR, CD0, OSWALD, CL_MAX, V_MAX = 75.0, 25.0, 25.0, 0.015, 0.9, 1.5, 40.0
ETA = 0.85 * 0.95 * 0.97
W = MASS * G
KA = 0.5 * S * CD0  # a = KA rho
KB = 2 * W**2 / (math.pi * OSWALD * AR * S)  # b = KB / rho
NIGHT = ["energy={}", "site.latitude_deg=40", "site.longitude_deg=0", "start_utc=2026-12-21T00:00:00Z"]
# The turn-rate limit of paper-s2: a 5 degree bank at 25 m/s.
OMEGA = G * math.tan(math.radians(5.0)) / 25.0


def energy_scenario(*overrides: str):
    return load_scenario(find_scenario("paper-s2"), ["duration.control_periods=100", *NIGHT, *overrides])


def refused(*overrides: str) -> str:
    with pytest.raises(ScenarioError) as info:
        energy_scenario(*overrides)
    message = str(info.value)
    assert "\n" not in message
    return message


def stall(rho: float) -> float:
    return math.sqrt(2 * W / (rho * S * CL_MAX))


# 1. Energy parameters: each valid alone, absurd together -------------------------------------


@pytest.mark.parametrize(
    ("overrides", "key"),
    [
        # 6e286 W drawn with exit code 0; with the motor too, a numba ZeroDivisionError; -2e297 m.
        (["energy.airframe.propeller_efficiency=1e-300"], "energy.airframe.propeller_efficiency"),
        (["energy.airframe.motor_efficiency=1e-300"], "energy.airframe.motor_efficiency"),
        (["energy.airframe.oswald_e=1e-300"], "energy.airframe.oswald_e"),
        (["energy.airframe.oswald_e=0.29"], "energy.airframe.oswald_e"),
        (["energy.airframe.controller_efficiency=0.049"], "energy.airframe.controller_efficiency"),
        (["energy.airframe.cd0=0.2"], "energy.airframe.cd0"),
        (["energy.airframe.mass_kg=1e-300"], "energy.airframe.mass_kg"),
        (["energy.battery.discharge_efficiency=1e-300"], "energy.battery.discharge_efficiency"),
        (["energy.panel.cell_efficiency=0.9"], "energy.panel.cell_efficiency"),
        (["energy.airframe.max_speed_mps=400"], "energy.airframe.max_speed_mps"),
    ],
)
def test_absurd_energy_values_are_refused_naming_the_key(overrides, key):
    assert f": {key}: Input should be" in refused(*overrides)


def test_the_run_command_refuses_an_absurd_efficiency_in_one_line():
    result = CliRunner().invoke(
        cli, ["run", "solar-24h-winter", "--set", "energy.airframe.propeller_efficiency=1e-300"]
    )
    assert result.exit_code != 0
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "propeller_efficiency" in lines[0]


def test_aspect_ratio_outside_2_to_60_is_refused():
    energy_scenario("energy.airframe.wingspan_m=38.5")  # 38.5^2 / 25 = 59.3
    assert "aspect ratio (span^2 / area) of 60.8" in refused("energy.airframe.wingspan_m=39")
    assert "aspect ratio (span^2 / area) of 1.96" in refused("energy.airframe.wingspan_m=7")


def test_motors_must_hold_level_flight_at_the_ceiling():
    # At 23 km the least-power speed is the stall speed (b / 3a below it): 26.70 m/s, where level
    # flight takes a v^3 + b / v = 613.2 W of shaft power, i.e. 782.9 W drawn.
    v = stall(RHO_23KM)
    assert v > ((KB / RHO_23KM) / (3 * KA * RHO_23KM)) ** 0.25
    need = KA * RHO_23KM * v**3 + KB / (RHO_23KM * v)
    assert need == pytest.approx(613.2, abs=0.1)
    limit = need / ETA
    energy_scenario(f"energy.airframe.motor_max_w={limit * 1.01}")
    message = refused(f"energy.airframe.motor_max_w={limit * 0.99}")
    assert "cannot fly level at its max_altitude_m = 23000.0" in message and "raise motor_max_w" in message


def test_motors_cannot_climb_the_relay_faster_than_it_flies():
    # Full power over the weight is a climb rate; it must stay below the stall speed at the
    # floor (15 km, 14.19 m/s): at most 14.19 * 735.5 / 0.7833 = 13.33 kW.
    limit = stall(RHO_15KM) * W / ETA
    assert limit == pytest.approx(13_325, rel=1e-3)
    energy_scenario(f"energy.airframe.motor_max_w={limit * 0.99}")
    assert "could climb the relay at up to 14.3 m/s" in refused(f"energy.airframe.motor_max_w={limit * 1.01}")


def glide_ratio_limit_speed() -> float:
    """The speed at the floor (15 km) where the glide in a turn at the limit, motors off, is 1 in
    1: sink / v = a v^2 / W + b n^2 / (v^2 W) = 1, with n^2 = 1 + (omega v / g)^2 (bisection)."""

    def steepness(v: float) -> float:
        n2 = 1 + (OMEGA * v / G) ** 2
        return (KA * RHO_15KM * v**3 + KB * n2 / (RHO_15KM * v)) / W / v

    lo, hi = 50.0, 250.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if steepness(mid) < 1 else (lo, mid)
    return lo


def test_the_glide_is_never_steeper_than_one_in_one():
    v = glide_ratio_limit_speed()
    assert v == pytest.approx(141.9, abs=0.2)  # sqrt(W / (a at 15 km)), the induced part is small
    energy_scenario(f"energy.airframe.max_speed_mps={v * 0.99}")
    message = refused(f"energy.airframe.max_speed_mps={v * 1.01}")
    assert "would glide steeper than 1 in 1" in message and "15000.0 m" in message


def test_the_turn_at_the_limit_banks_at_most_60_degrees():
    # from_bank: the rate is g tan(bank) / 25 m/s; at 40 m/s it banks atan(tan(bank) 40 / 25),
    # 60 degrees for bank = atan(tan(60) 25 / 40) = 47.27 degrees.
    bank = math.degrees(math.atan(math.tan(math.radians(60)) * 25 / 40))
    assert bank == pytest.approx(47.27, abs=0.01)
    energy_scenario(f"relay.bank_angle_deg={bank - 0.2}")
    assert "banks the relay 60.1 deg" in refused(f"relay.bank_angle_deg={bank + 0.1}")
    # A limit in degrees per second: 7 deg/s banks atan(0.1222 * 40 / g) = 26.5 deg: accepted;
    # 30 deg/s banks 64.9 deg.
    energy_scenario("relay.max_turn_rate_deg_s=7")
    assert "banks the relay 64.9 deg" in refused("relay.max_turn_rate_deg_s=30")


class Wild:
    """Climbs as hard as it can, then flies as fast as it can holding nothing: the hardest
    commands there are, turning at the limit all along."""

    name = "wild"

    def reset(self, ctx):
        pass

    def decide(self, obs):
        turn = (-obs.heading[1], obs.heading[0])
        if obs.tick < 100:
            return Decision(turn, {}, None, math.inf, None)
        return Decision(turn, {}, math.inf, None, -math.inf)


def test_an_airframe_at_the_edges_stays_in_its_band(tmp_path):
    # Accepted, but each at the edge of a check: the strongest motors (a 14 m/s climb), the
    # fastest glide (steeper than 1 in 3) and the steepest turn (60 degrees at max speed).
    motor = stall(RHO_15KM) * W / ETA * 0.99
    v_max = glide_ratio_limit_speed() * 0.99
    bank = math.degrees(math.atan(math.tan(math.radians(60)) * 25 / v_max)) - 0.1
    s = load_scenario(
        find_scenario("paper-s2"),
        [
            "duration.control_periods=400", "record.every_periods=1", "control_period_s=1", *NIGHT,
            f"energy.airframe.motor_max_w={motor}", f"energy.airframe.max_speed_mps={v_max}",
            f"relay.bank_angle_deg={bank}", "relay.altitude_m=22000",
        ],
    )  # fmt: skip
    result = simulate_with(Wild(), s, out_dir=tmp_path)
    from relaysim.results import load_results

    trace = load_results(tmp_path).trace.sort_values("tick")
    a = s.energy.airframe
    assert trace.altitude_m.max() == pytest.approx(a.max_altitude_m)  # it climbed to the ceiling
    assert trace.altitude_m.between(a.floor_m, a.max_altitude_m).all()
    assert (trace.climb_mps.abs() < trace.speed_mps).all()
    assert (trace.electrical_w <= a.motor_max_w + a.avionics_w + a.payload_w + 1e-6).all()
    # Then it dove: lost below the floor, by less than one period at its fastest sink.
    summary = result.summary
    assert summary["relay_lost"]
    assert a.floor_m - v_max * 1.0 <= summary["final_altitude_m"] < a.floor_m
    for column in ("altitude_m", "speed_mps", "climb_mps", "electrical_w", "solar_w", "soc"):
        assert np.isfinite(trace[column]).all()


# 2. YAML: numbers as YAML 1.2, merge keys ----------------------------------------------------


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("30:00", "30:00"),  # YAML 1.1: 1800
        ("1:30:00", "1:30:00"),  # YAML 1.1: 5400
        ("1:30.5", "1:30.5"),  # YAML 1.1: 90.5
        ("12:30", "12:30"),
        ("017", 17),  # YAML 1.1: octal 15
        ("0o17", 15),  # YAML 1.1: a string
        ("0x1f", 31),
        ("0b101", "0b101"),  # YAML 1.1: 5
        ("1.5e5", 150000.0),  # YAML 1.1: a string (its exponent needs a sign)
        ("1e-9", 1e-9),
        (".5", 0.5),
        ("-7", -7),
        ("1_000", 1000),
        ("0x_", "0x_"),
        ("2026-06-21T00:00:00Z", "2026-06-21T00:00:00Z"),  # times stay text
        ("=", "="),
    ],
)
def test_numbers_are_read_as_yaml_1_2(text, value):
    got = parse_yaml(text, "--set x")
    assert got == value and type(got) is type(value)


def test_a_base_60_speed_is_refused_as_not_a_number():
    with pytest.raises(ScenarioError) as info:
        load_scenario(find_scenario("paper-s2"), ["relay.speed_mps=30:00"])
    assert str(info.value).endswith("relay.speed_mps: Input should be a valid number (got '30:00')")


MERGED = """\
name: merged
duration: {control_periods: 100}
relay: {start_xy_m: [150000.0, 0.0]}
mission_uavs:
  - id: m1
    altitude_m: 5000
    path: &circle {kind: circle, center_xy_m: [340000, -50000], radius_m: 15000, speed_mps: 90}
  - id: m2
    altitude_m: 7000
    path:
      <<: *circle
      speed_mps: 60
  - id: m3
    altitude_m: 6000
    path: {<<: [{radius_m: 9000}, *circle], clockwise: true}
"""


def test_merge_keys_are_accepted_in_a_scenario(tmp_path):
    path = tmp_path / "merged.yaml"
    path.write_text(MERGED)
    s = load_scenario(path)
    m1, m2, m3 = (u.path for u in s.mission_uavs)
    assert (m2.kind, m2.center_xy_m, m2.radius_m, m2.speed_mps) == (
        "circle",
        (340000.0, -50000.0),
        15000.0,
        60.0,
    )
    # Of a list of merged mappings the first wins; keys written beside the merge win over both.
    assert (m3.radius_m, m3.speed_mps, m3.clockwise) == (9000.0, 90.0, True)
    assert m1.speed_mps == 90.0 and not m1.clockwise


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("a: 1\na: 2\n", "duplicate key 'a' (first at line 1)"),
        ("m: {<<: {x: 1}, y: 1, y: 2}\n", "duplicate key 'y'"),
        ("m: {<<: {x: 1, x: 2}}\n", "duplicate key 'x'"),
        ("b: &b {a: 1}\nm: {<<: *b, <<: *b}\n", "duplicate key '<<'"),
        ("m: {<<: 5}\n", "<< needs a mapping or a list of mappings, not a scalar"),
        ("m: {<<: [{a: 1}, [2]]}\n", "<< needs a mapping or a list of mappings, not a sequence"),
    ],
)
def test_duplicate_keys_and_bad_merges_are_still_refused(tmp_path, text, problem):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match="YAML syntax error") as info:
        read_yaml(path)
    assert problem in str(info.value) and "\n" not in str(info.value)


def test_merges_of_merges_stay_small(tmp_path):
    # 40 levels, each merging the one below ten times: one entry per key at every level.
    lines = ["x0: &x0 {k0: 0}"]
    lines += [f"x{i}: &x{i} {{<<: [{', '.join([f'*x{i - 1}'] * 10)}], k{i}: {i}}}" for i in range(1, 40)]
    path = tmp_path / "merges.yaml"
    path.write_text("\n".join(lines) + "\n")
    data = read_yaml(path)
    assert data["x39"] == {f"k{i}": i for i in range(40)}


def test_a_sweep_file_may_use_merge_keys(tmp_path):
    path = tmp_path / "sweep.yaml"
    path.write_text("base: paper-s2\ngrid: &g {relay.speed_mps: [20.0, 25.0]}\nzipped: {<<: *g}\n")
    assert read_yaml(path, "sweep")["zipped"] == {"relay.speed_mps": [20.0, 25.0]}


# 3. Strategy parameters that would exhaust memory or time ------------------------------------


def refused_params(name: str, params: dict) -> str:
    from relaysim import registry
    from relaysim.errors import StrategyLoadError

    with pytest.raises(StrategyLoadError) as info:
        registry.create(name, params)
    assert "\n" not in str(info.value)
    return str(info.value)


def test_static_best_sampling_finer_than_a_millisecond_is_refused_when_read():
    # From a file: 1e-6 s over paper-s2's 60000 s is 6e10 samples (a MemoryError after 80 s).
    from relaysim.engine.run import check_strategy_params
    from relaysim.errors import StrategyLoadError

    s = load_scenario(find_scenario("paper-s2"), ["strategy_params.static-best.sample_every_s=1e-6"])
    with pytest.raises(StrategyLoadError, match="sample_every_s must be a number >= 0.001 s, got 1e-06"):
        check_strategy_params(s)


def test_static_best_refuses_more_samples_than_memory_allows_before_sampling(tmp_path):
    # paper-s2 runs 6e6 x 0.01 = 60000 s; 1 ms sampling is 6e7 + 1 samples of 4 nodes, above
    # 5e6 positions; the least interval that fits is 60000 * 4 / (5e6 - 4) = 0.048000038 s,
    # rounded up to 0.0481.
    from relaysim.engine import simulate
    from relaysim.errors import StrategyLoadError

    s = load_scenario(find_scenario("paper-s2"), ["strategy_params.static-best.sample_every_s=0.001"])
    with pytest.raises(StrategyLoadError) as info:  # a configuration the scenario cannot take
        simulate(s, strategy="static-best", out_dir=tmp_path)
    message = str(info.value)
    assert message.startswith("strategy 'static-best' cannot run this scenario: ")
    assert "would sample 4 nodes 60,000,001 times over the run's 60000 s" in message
    assert message.endswith("use sample_every_s >= 0.0481") and "\n" not in message


@pytest.mark.parametrize(
    ("name", "params", "problem"),
    [
        ("pso", {"particles": 10**9}, "particles must be a whole number from 2 to 10,000"),
        ("pso", {"iterations": 10**12}, "iterations must be a whole number from 1 to 10,000,000"),
        ("pso", {"particles": 1000, "iterations": 10_000}, "particles x (iterations + 1) = 10,001,000"),
        ("rusa", {"grid": 101}, "grid must be a whole number from 2 to 100"),
        ("rusa", {"grid": 100, "rounds": 1001}, "grid^2 x rounds = 10,010,000"),
        ("ia", {"waypoints": 10**6}, "waypoints must be a whole number from 1 to 1,000"),
        (
            "ia",
            {"waypoints": 1000, "max_iterations": 10_000},
            "waypoints x (max_iterations + 1) = 10,001,000",
        ),
        ("ia", {"waypoint_dt_s": 1e300}, "waypoint_dt_s must be a number in (0, 1e+06]"),
        ("tabu", {"tabu_size": 10**9}, "tabu_size must be a whole number from 1 to 1,000"),
        ("tabu", {"iterations": 10**12}, "iterations must be a whole number from 1 to 100,000"),
        ("tabu", {"step_m": math.inf}, "step_m must be a number in (0, 2e+07]"),
        ("tabu", {"patience": True}, "patience must be a whole number"),
        ("pso", {"horizon_s": 1e308}, "horizon_s must be a number in (0, 1e+06]"),
        ("rusa", {"replan_every_periods": 10**13}, "replan_every_periods must be a whole number from 1 to"),
        ("static-best", {"grid": 402}, "grid must be an integer from 3 to 401"),
    ],
)
def test_planner_parameters_are_bounded(name, params, problem):
    assert problem in refused_params(name, params)


@pytest.mark.parametrize(
    ("name", "params"),
    [
        ("pso", {"particles": 1000, "iterations": 9999}),  # 10^7 evaluations exactly
        ("pso", {"particles": 10_000, "iterations": 999}),
        ("rusa", {"grid": 100, "rounds": 1000}),
        ("ia", {"waypoints": 1000, "max_iterations": 9999}),
        ("tabu", {"tabu_size": 1000, "iterations": 100_000, "patience": 100_000}),
    ],
)
def test_planner_parameters_at_their_bounds_are_accepted(name, params):
    from relaysim import registry

    registry.create(name, params)
