"""The relay flies in moving air (issue 17, phase D): ground velocity = airspeed along the
heading + wind, the wind of each period from the run's own seeded streams, what the relay
believes of it in its observation, the wind's figures in the summary and the trace. The
values expected are worked out by hand (or, for the gusts, from the stream's definition drawn
here directly); tests/test_wind.py checks the wind model's parts on their own."""

from __future__ import annotations

import math

import numpy as np
import pytest

from relaysim.engine import simulate
from relaysim.engine.run import simulate_with
from relaysim.engine.world import STREAM_WIND, STREAM_WIND_ESTIMATE, stream
from relaysim.layout import OwnField, TraceWind
from relaysim.loading import find_scenario, load_scenario
from relaysim.results import load_results
from relaysim.strategy import Decision
from relaysim.wind import GustStream

DT = 0.01  # paper-s2's control period
V = 25.0  # and its airspeed


class Constant:
    """Flies one heading and records, as its info, the wind it is told."""

    name = "constant"

    def __init__(self, heading=(1.0, 0.0)) -> None:
        self.heading = heading

    def reset(self, ctx) -> None:
        pass

    def decide(self, obs) -> Decision:
        e = obs.energy
        return Decision(
            self.heading, {"seen_e": e[OwnField.wind_east_mps], "seen_n": e[OwnField.wind_north_mps]}
        )


def scenario(*sets, periods=2000):
    return load_scenario(
        find_scenario("paper-s2"),
        [
            f"duration.control_periods={periods}",
            "relay.max_turn_rate_deg_s=null",
            "record.every_periods=1",
            *sets,
        ],  # fmt: skip
    )


def run(tmp_path, strat, *sets, periods=2000):
    r = simulate_with(strat, scenario(*sets, periods=periods), out_dir=tmp_path)
    return r, load_results(tmp_path).trace


def test_a_headwind_of_airspeed_less_5_leaves_a_ground_speed_of_5(tmp_path):
    # Heading east at 25 m/s into a 20 m/s wind from the east: 5 m/s over the ground, 0.05 m a period.
    r, tr = run(tmp_path, Constant(), "wind={mean_mps: [-20.0, 0.0]}")
    x = tr.relay_x_m.to_numpy()
    assert np.allclose(np.diff(x), 5.0 * DT, rtol=0, atol=1e-9)
    assert np.allclose(tr.relay_y_m, 0.0, atol=1e-9)
    assert np.allclose(tr.ground_speed_mps, 5.0, atol=1e-6)
    assert (tr.heading_deg == 0.0).all()  # the heading is the air-relative one
    assert r.summary["mean_ground_speed_mps"] == pytest.approx(5.0, abs=1e-6)
    assert r.summary["wind_over_airspeed_s"] == 0.0 and r.summary["relay_blown_away"] is False
    assert (tr.wind_east_mps == -20.0).all() and (tr.wind_north_mps == 0.0).all()
    # No estimation error: the relay believes the true wind, and is told it before deciding.
    assert (tr.wind_est_east_mps == -20.0).all() and (tr.info_seen_e == -20.0).all()


def test_a_crosswind_adds_to_the_ground_velocity(tmp_path):
    # Heading east at 25 m/s, wind 10 m/s towards the north: ground velocity (25, 10).
    r, tr = run(tmp_path, Constant(), "wind={mean_mps: [0.0, 10.0]}", periods=500)
    assert np.allclose(np.diff(tr.relay_x_m), V * DT, atol=1e-9)
    assert np.allclose(np.diff(tr.relay_y_m), 10.0 * DT, atol=1e-9)
    assert r.summary["mean_ground_speed_mps"] == pytest.approx(math.hypot(25.0, 10.0), abs=1e-6)


def test_a_wind_above_the_airspeed_blows_the_relay_away_and_the_summary_says_so(tmp_path):
    # Heading east at 25 m/s into 30 m/s from the east: it goes west at |w| - v = 5 m/s.
    periods = 1000
    r, tr = run(tmp_path, Constant(), "wind={mean_mps: [-30.0, 0.0]}", periods=periods)
    assert np.allclose(np.diff(tr.relay_x_m), -5.0 * DT, atol=1e-9)
    assert r.summary["relay_blown_away"] is True
    assert r.summary["wind_over_airspeed_s"] == pytest.approx(periods * DT, rel=1e-12)
    assert r.summary["mean_ground_speed_mps"] == pytest.approx(5.0, abs=1e-6)


def test_still_air_adds_nothing_and_tells_the_strategy_zero(tmp_path):
    r, tr = run(tmp_path, Constant(), periods=300)
    assert not [c for c in tr.columns if c in TraceWind.names()]
    assert not [k for k in r.summary if "wind" in k or "ground_speed" in k or "blown" in k]
    assert np.allclose(np.diff(tr.relay_x_m), V * DT, atol=1e-9)
    assert (tr.info_seen_e == 0.0).all() and (tr.info_seen_n == 0.0).all()


GUSTS = "wind={mean_mps: [3.0, -2.0], gusts: {sigma_mps: 2.0, time_scale_s: 2.0, step_s: 0.05}, " \
        "estimate_error: {sigma_mps: 1.5, time_scale_s: 4.0, step_s: 0.1}}"  # fmt: skip


def test_gusts_and_estimate_error_are_the_seeded_streams_sampled_on_the_absolute_grid(tmp_path):
    # 40000 periods: three blocks of 16384 periods, so samples carried across blocks are checked too.
    periods, seed = 40_000, 1
    r, tr = run(tmp_path, Constant(), GUSTS, periods=periods)
    t = tr.time_s.to_numpy()
    gust = GustStream(stream(seed, STREAM_WIND), 2.0, 2.0, 0.05)
    g = np.vstack([gust.state(), gust.next_block(int(t[-1] / 0.05) + 1)])
    err = GustStream(stream(seed, STREAM_WIND_ESTIMATE), 1.5, 4.0, 0.1)
    e = np.vstack([err.state(), err.next_block(int(t[-1] / 0.1) + 1)])
    tick = tr.tick.to_numpy()
    i, j = tick // 5, tick // 10  # the sample each period falls in (sample and hold)
    assert np.array_equal(tr.wind_east_mps, 3.0 + g[i, 0])
    assert np.array_equal(tr.wind_north_mps, -2.0 + g[i, 1])
    assert np.array_equal(tr.wind_est_east_mps, tr.wind_east_mps + e[j, 0])
    assert np.array_equal(tr.wind_est_north_mps, tr.wind_north_mps + e[j, 1])
    assert np.array_equal(tr.info_seen_e, tr.wind_est_east_mps)  # what the strategy was told
    # The drift is the true wind's, not the estimate's.
    dx = np.diff(tr.relay_x_m.to_numpy())
    assert np.allclose(dx, (V + tr.wind_east_mps.to_numpy()[:-1]) * DT, atol=1e-8)


def test_the_gusts_of_a_long_engine_run_have_the_set_sigma_and_time_scale(tmp_path):
    # sigma 2 m/s, time scale 1 s, samples every 0.05 s: 1500 s are 1500 time scales, so the
    # standard deviation is known to about 1/sqrt(1500) ~ 2.6 % (both components: ~1.8 %).
    sets = ["wind={mean_mps: [0.0, 0.0], gusts: {sigma_mps: 2.0, time_scale_s: 1.0, step_s: 0.05}}",
            "record.every_periods=5"]  # fmt: skip
    s = load_scenario(find_scenario("paper-s2"), ["duration.control_periods=150000", *sets])
    simulate(s, strategy="fixed", out_dir=tmp_path)
    tr = load_results(tmp_path).trace
    w = np.concatenate([tr.wind_east_mps.to_numpy(), tr.wind_north_mps.to_numpy()])
    assert w.std() == pytest.approx(2.0, rel=0.06)
    # One sample apart (0.05 s), the correlation is exp(-0.05 / 1) = 0.951.
    x = tr.wind_east_mps.to_numpy()
    assert np.corrcoef(x[:-1], x[1:])[0, 1] == pytest.approx(math.exp(-0.05), abs=0.01)


def test_the_same_seed_gives_every_strategy_the_same_wind(tmp_path):
    sets = ["duration.control_periods=20000", "record.every_periods=10", GUSTS]
    s = load_scenario(find_scenario("paper-s2"), sets)
    a = simulate(s, strategy="fixed", out_dir=tmp_path / "a")
    b = simulate(s, strategy="capf", out_dir=tmp_path / "b")
    ta, tb = load_results(tmp_path / "a").trace, load_results(tmp_path / "b").trace
    assert not np.array_equal(ta.relay_x_m, tb.relay_x_m)  # they flew differently
    for c in TraceWind.names()[:4]:
        assert np.array_equal(ta[c], tb[c]), c
    assert a.summary["mean_ground_speed_mps"] != b.summary["mean_ground_speed_mps"]


def test_with_energy_on_the_wind_is_the_profiles_at_the_periods_altitude(tmp_path):
    # A profile 0 m/s at 15 km, 20 m/s from the east at 25 km: at altitude z, -20 (z - 15000) / 10000;
    # capf-solar climbs and descends, so the wind follows its altitude.
    sets = ["duration.control_periods=20000", "record.every_periods=50", "energy={}",
            "site.latitude_deg=40", "site.longitude_deg=0", "start_utc=2026-06-21T12:00:00Z",
            "wind={profile: [{altitude_m: 15000, mean_mps: [0.0, 0.0]}, "
            "{altitude_m: 25000, mean_mps: [-20.0, 0.0]}]}"]  # fmt: skip
    s = load_scenario(find_scenario("paper-s2"), sets)
    simulate(s, strategy="capf-solar", out_dir=tmp_path)
    tr = load_results(tmp_path).trace
    z = tr.altitude_m.to_numpy()
    assert np.ptp(z) > 1.0  # it did change altitude
    assert np.allclose(tr.wind_east_mps, -20.0 * (z - 15000.0) / 10000.0, rtol=0, atol=1e-9)
    assert (tr.wind_north_mps == 0.0).all()
    # Ground speed from the airspeed flown and the wind (no turn limit issue: the values are the
    # speed flown along the heading plus the wind, whose norm is the ground speed).
    h = np.radians(tr.heading_deg.to_numpy())
    v = tr.speed_mps.to_numpy()
    ground = np.hypot(v * np.cos(h) + tr.wind_east_mps, v * np.sin(h))
    assert np.allclose(tr.ground_speed_mps, ground, atol=1e-6)


def test_the_gym_environment_flies_in_wind_too():
    gym = pytest.importorskip("gymnasium")
    import relaysim.gym  # noqa: F401 - registers relaysim/Relay-v0

    ends = {}
    for wind in (None, {"mean_mps": [0.0, 10.0]}):
        over = {"duration.control_periods": 3000, **({"wind": wind} if wind else {})}
        env = gym.make("relaysim/Relay-v0", scenario="default", overrides=over)
        env.reset(seed=5)
        steps = 0
        done = False
        while not done:
            _, _, term, trunc, _ = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
            steps += 1
            done = term or trunc
        w = env.unwrapped.world
        ends[wind is None] = (w.relay.copy(), w.periods_done * w.dt_s)
    (still, t), (windy, t2) = ends[True], ends[False]
    assert t == t2 > 0
    # The same headings (a zero action keeps turning as it did): the wind moved it 10 m/s north.
    assert windy[1] - still[1] == pytest.approx(10.0 * t, abs=1e-6)
    assert windy[0] == pytest.approx(still[0], abs=1e-6)


def test_relaysim_runs_table_says_the_relay_was_blown_away(tmp_path):
    from click.testing import CliRunner

    from relaysim.cli import cli

    args = ["run", "paper-s2", "--out", str(tmp_path), "--set", "duration.control_periods=500",
            "--set", "relay.max_turn_rate_deg_s=null"]  # fmt: skip
    windy = CliRunner().invoke(cli, [*args, "--set", "wind.preset=midlat-winter-p95"])
    assert windy.exit_code == 0, windy.output
    # 38 m/s above the 25 m/s airspeed for all 500 periods (5 s).
    assert "blown away" in windy.output and "5.0 s: the relay could not hold its ground" in windy.output
    assert "mean ground speed" in windy.output
    calm = CliRunner().invoke(cli, [*args, "--set", "wind.preset=midlat-summer"])  # 7 m/s
    assert calm.exit_code == 0, calm.output
    assert "blown away" not in calm.output and "mean ground speed" in calm.output
