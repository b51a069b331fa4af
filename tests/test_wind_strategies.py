"""The built-in strategies use the relay's wind estimate (issue 17, item 3; docs/planners.md,
"In wind"): ``fixed`` and ``static-best`` hold their orbit over the ground, CAPF and CAPF+game
steer their ground track along their direction, ``capf-solar`` flies fast enough to hold
against the wind. Values are worked out by hand (the wind triangle, circle geometry); still air
leaves every decision exactly as it was (tests/test_fused.py and /tmp/bitid-style comparisons
of the bundled scenarios check that on whole runs)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from relaysim.compiled import kernel
from relaysim.engine.run import make_context, simulate_with
from relaysim.layout import N_OWN, OwnField
from relaysim.loading import find_scenario, load_scenario
from relaysim.results import load_results
from relaysim.strategy import Observation
from relaysim_strategies.capf import RULE_ANGLE_KEEP, RULE_ANGLE_TURN, RULE_THROUGHPUT_FELL, Capf
from relaysim_strategies.capf_game import CapfGame
from relaysim_strategies.capf_solar import CapfSolar
from relaysim_strategies.fixed import FixedCruise, Param, orbit_direction
from relaysim_strategies.static_best import StaticBest

from .test_fused import WIND_CASES, assert_identical, both_modes

V = 25.0  # paper-s2's airspeed
START = (150_000.0, 0.0)  # and the relay's start: fixed's default orbit centre
R = 5_000.0  # fixed's radius in paper-s2


def scenario(*sets, name="paper-s2"):
    return load_scenario(find_scenario(name), list(sets))


def observation(
    xy, heading=(1.0, 0.0), wind=(0.0, 0.0), speed=V, nodes=((1e5, 0.0),) * 4, psi=1.0, prev=math.nan
):
    """A hand-built observation: the relay at ``xy`` flying ``heading`` at ``speed`` and told
    ``wind``; every node at a given point, CSI 1 (so CAPF's force points at the nodes' mean)."""
    own = np.full(N_OWN, math.nan)
    own[OwnField.altitude_m], own[OwnField.speed_mps] = 20_000.0, speed
    own[OwnField.wind_east_mps], own[OwnField.wind_north_mps] = wind
    own[OwnField.throughput_bps], own[OwnField.prev_throughput_bps] = psi, prev
    n = len(nodes)
    return Observation(0, 0.0, np.array(xy, dtype=float), np.array(heading, dtype=float),
                       np.array(nodes, dtype=float), np.ones(n), np.zeros(n), np.ones(n), psi, prev,
                       own)  # fmt: skip


def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.hypot(*v)


def ready(strategy, *sets):
    strategy.reset(make_context(scenario(*sets)))
    return strategy


# fixed: the orbit over the ground -------------------------------------------------------------


def test_fixed_on_its_circle_crabs_into_a_crosswind_by_hand():
    # On the circle at (R, 0) from the centre, anticlockwise: the ground track wanted is the
    # tangent (0, 1). A wind of 10 m/s towards the east is all crosswind: the relay cancels it
    # with -10 m/s east and flies the rest, sqrt(25^2 - 10^2) = sqrt(525), north.
    f = ready(FixedCruise(radius_m=R, center_xy_m=(0.0, 0.0)))
    d = f.decide(observation((R, 0.0), heading=(0.0, 1.0), wind=(10.0, 0.0)))
    np.testing.assert_allclose(unit(d.heading), np.array([-10.0, math.sqrt(525.0)]) / V, rtol=0, atol=1e-12)
    assert d.info["radial_error_m"] == 0.0 and d.info["station_error_m"] == 0.0
    # A wind along the track needs no crab: the heading is the tangent itself.
    d = f.decide(observation((R, 0.0), heading=(0.0, 1.0), wind=(0.0, -10.0)))
    np.testing.assert_allclose(unit(d.heading), [0.0, 1.0], rtol=0, atol=1e-12)


def test_fixed_in_still_air_returns_the_orbit_course_itself():
    f = ready(FixedCruise(radius_m=R, center_xy_m=(0.0, 0.0)))
    for xy in ((R, 0.0), (8_000.0, 6_000.0), (600.0, 800.0)):
        dx, dy, _ = orbit_direction(np.array(xy), np.array([1.0, 0.0]), 0.0, 0.0, R, 1.0, 4.0)
        assert tuple(f.decide(observation(xy)).heading) == (dx, dy)  # bit for bit
        # an estimate not known (nan, as in an observation built without the own block): the same
        assert tuple(f.decide(observation(xy, wind=(math.nan, math.nan))).heading) == (dx, dy)


@pytest.mark.parametrize(
    ("xy", "radial", "station"),
    [((8_000.0, 6_000.0), 5_000.0, 5_000.0),  # r = 10 km: 5 km outside the 5 km circle
     ((600.0, 800.0), -4_000.0, 4_000.0),  # r = 1 km: 4 km inside
     ((0.0, 0.0), -5_000.0, 5_000.0),  # at the centre: the radius
     ((-3_000.0, 4_000.0), 0.0, 0.0)],  # r = 5 km: on it
)  # fmt: skip
def test_station_error_is_the_distance_from_the_orbit_circle_by_hand(xy, radial, station):
    f = ready(FixedCruise(radius_m=R, center_xy_m=(0.0, 0.0)))
    info = f.decide(observation(xy, wind=(3.0, -4.0))).info
    assert info["radial_error_m"] == pytest.approx(radial, abs=1e-9)
    assert info["station_error_m"] == pytest.approx(station, abs=1e-9)


@kernel
def old_fixed(t_s, relay_xy, heading, node_xy, links, own, params, info, command):
    """fixed's kernel before the wind: the orbit's course flown as the air-relative heading."""
    p = params
    dx, dy, radial = orbit_direction(
        relay_xy, heading, p[Param.CX], p[Param.CY], p[Param.RADIUS], p[Param.SIGN], p[Param.GAIN]
    )
    info[0], info[1] = radial, abs(radial)
    return dx, dy


class OldFixed(FixedCruise):
    name = "old-fixed"
    kernel = old_fixed


def test_fixed_holds_its_orbit_over_the_ground_in_a_crosswind(tmp_path):
    # 15 m/s towards the north (0.6 of the airspeed). The relay starts at the orbit's centre and
    # reaches the circle within R / (25 - 15) = 500 s at worst; after 800 s its ground track
    # stays within 200 m of the circle (the check).
    for strategy, out in (
        (FixedCruise(radius_m=R), tmp_path / "new"),
        (OldFixed(radius_m=R), tmp_path / "old"),
    ):
        s = scenario(
            "duration.control_periods=150000", "record.every_periods=100", "wind={mean_mps: [0.0, 15.0]}"
        )
        simulate_with(strategy, s, out_dir=out)
    errors = {}
    for which in ("new", "old"):
        tr = load_results(tmp_path / which).trace
        late = tr[tr.time_s > 800.0]
        errors[which] = np.abs(np.hypot(late.relay_x_m - START[0], late.relay_y_m - START[1]) - R)
    assert errors["new"].max() < 200.0
    # Flying the orbit's course as the air heading, the relay is blown off the circle until the
    # field's radial pull cancels the wind: sin(phi) = 15 / 25 with phi = atan(4 (r - R) / R)
    # gives |r - R| = R tan(asin(0.6)) / 4 = 0.1875 R, about 940 m where the wind is radial.
    assert errors["old"].max() > 500.0 and errors["old"].max() > 10 * errors["new"].max()


def test_the_summary_gives_the_mean_station_error_of_the_run(tmp_path):
    # Recorded every period, each row the position the period's decision saw: the summary's
    # mean distance from the circle is the mean over the rows of |hypot(x - cx, y - cy) - R|.
    s = scenario("duration.control_periods=20000", "record.every_periods=1", "wind={mean_mps: [6.0, -8.0]}")
    r = simulate_with(FixedCruise(radius_m=R), s, out_dir=tmp_path)
    tr = load_results(tmp_path).trace
    by_hand = np.abs(np.hypot(tr.relay_x_m - START[0], tr.relay_y_m - START[1]) - R)
    assert len(tr) == 20000
    np.testing.assert_allclose(tr.info_station_error_m, by_hand, rtol=0, atol=1e-6)
    assert r.summary["strategy_station_error_m"] == pytest.approx(by_hand.mean(), rel=1e-9)
    # The first 200 s are the transit out from the centre (R at the start): a mean of some km.
    assert 2_000.0 < r.summary["strategy_station_error_m"] < R


# CAPF and CAPF+game: the ground track along the direction ----------------------------------


def test_capf_turning_flies_its_direction_over_the_ground_by_hand():
    # Every node at (100 km, 0) from a relay at the origin: the force points east. The throughput
    # fell, so CAPF turns to it (line 6). In 10 m/s towards the north the relay heads
    # (sqrt(525), -10): its ground velocity (sqrt(525), 0) points east, along the force.
    c = ready(Capf())
    d = c.decide(observation((0.0, 0.0), heading=(0.0, 1.0), wind=(0.0, 10.0), psi=1.0, prev=2.0))
    assert d.info["rule"] == RULE_THROUGHPUT_FELL
    np.testing.assert_allclose(unit(d.heading), np.array([math.sqrt(525.0), -10.0]) / V, rtol=0, atol=1e-12)


def test_capf_keeping_its_course_keeps_its_ground_course_by_hand():
    # Heading east at 25 m/s in 10 m/s towards the north: the ground course is (25, 10). The
    # nodes lie along it (delta_k = 0 < delta_min): CAPF keeps that course, i.e. the same air
    # heading, east (keeping the air heading as a *ground* track would crab it north-east to
    # south of east, and again every period).
    c = ready(Capf())
    d = c.decide(observation((0.0, 0.0), wind=(0.0, 10.0), nodes=((25e3, 10e3),) * 4))
    assert d.info["rule"] == RULE_ANGLE_KEEP and d.info["delta_rad"] == pytest.approx(0.0, abs=1e-7)
    np.testing.assert_allclose(unit(d.heading), [1.0, 0.0], rtol=0, atol=1e-12)
    # Told still air, the same geometry compares the air heading with the force: 21.8 deg, a turn.
    d = c.decide(observation((0.0, 0.0), nodes=((25e3, 10e3),) * 4))
    assert d.info["rule"] == RULE_ANGLE_TURN
    np.testing.assert_allclose(unit(d.heading), unit([25.0, 10.0]), rtol=0, atol=1e-12)


def test_capf_game_flies_its_direction_over_the_ground_by_hand():
    # The same geometry as for CAPF: one place for every node, so eq. 14 weights them alike
    # and the force points east whatever the weights.
    g = ready(CapfGame())
    d = g.decide(observation((0.0, 0.0), heading=(0.0, 1.0), wind=(0.0, 10.0), psi=1.0, prev=2.0))
    np.testing.assert_allclose(unit(d.heading), np.array([math.sqrt(525.0), -10.0]) / V, rtol=0, atol=1e-12)


class Recording:
    """Wraps a strategy (event mode) and keeps what each decision saw and gave."""

    def __init__(self, inner) -> None:
        self.inner, self.name, self.seen = inner, inner.name, []

    def reset(self, ctx) -> None:
        self.inner.reset(ctx)

    def decide(self, obs):
        d = self.inner.decide(obs)
        self.seen.append((obs.tick, obs.relay_xy.copy(), obs.node_xy.copy(), obs.csi.copy(), dict(d.info)))
        return d


@pytest.mark.parametrize("cls", [Capf, CapfGame])
def test_the_ground_track_follows_the_capf_direction_in_a_crosswind(tmp_path, cls):
    # paper-s2, the relay turning at once (so the heading flown is the one decided) in 15 m/s
    # towards the north with gusts: where CAPF follows the force (rules 0 and 1), the relay's
    # ground displacement over the period, from the recorded positions, points along the
    # synthetic force worked out here from what it saw (eq. 8: sum_i w_i / h_i towards node i).
    # Tolerance: positions ~4e5 m carry ~6e-11 m of rounding, over a displacement of at least
    # (25 - 15 - 3 sigma of gusts) * 0.01 s = 0.04 m: ~3e-9 rad; 1e-7 rad leaves room.
    wind = "wind={mean_mps: [0.0, 15.0], gusts: {sigma_mps: 1.0, time_scale_s: 5.0}}"
    s = scenario("duration.control_periods=3000", "record.every_periods=1", "relay.max_turn_rate_deg_s=null",
                 "mode=event", wind)  # fmt: skip
    strategy = Recording(cls())
    simulate_with(strategy, s, out_dir=tmp_path)
    tr = load_results(tmp_path).trace.sort_values("tick")
    xy = tr[["relay_x_m", "relay_y_m"]].to_numpy()
    moved = np.diff(xy, axis=0)
    checked = 0
    for tick, relay, nodes, csi, info in strategy.seen[:-1]:
        if info["rule"] not in (RULE_THROUGHPUT_FELL, RULE_ANGLE_TURN):
            continue
        n = len(csi)
        w = np.array([info[f"w_{i}"] for i in range(n)]) if cls is CapfGame else np.ones(n)
        toward = nodes - relay
        force = ((w / csi)[:, None] * toward / np.hypot(toward[:, 0], toward[:, 1])[:, None]).sum(axis=0)
        g = moved[tick]
        angle = math.atan2(g[0] * force[1] - g[1] * force[0], g @ force)
        assert abs(angle) < 1e-7, (tick, angle)
        checked += 1
    assert checked > 100


# capf-solar: fast enough to hold against the wind ---------------------------------------------


def solar(tmp_path, wind, periods=100_000):
    sets = [f"duration.control_periods={periods}", "record.every_periods=100"]
    s = scenario(*sets, *([] if wind is None else [f"wind={{mean_mps: {wind}}}"]), name="solar-24h-winter")
    r = simulate_with(CapfSolar(), s, out_dir=tmp_path)
    return r, load_results(tmp_path).trace


def test_capf_solar_holds_against_a_wind_stronger_than_its_least_power_speed(tmp_path):
    _, still = solar(tmp_path / "still", None)
    # Still air: its least-power speed at 19-20 km is below 25 m/s (the premise of the test).
    assert still.speed_cmd_mps.max() < 25.0
    # 25 m/s towards the west, against CAPF's way east to the UAVs: it asks for 25 + 3 (the
    # default hold_margin_mps) = 28 m/s, within the airframe's 40, and gains ground east at
    # 28 - 25 = 3 m/s at best (less while it turns): over 1000 s, more than 1 km.
    r, tr = solar(tmp_path / "wind", "[-25.0, 0.0]")
    assert (tr.speed_cmd_mps == 28.0).all() and (tr.speed_mps == 28.0).all()
    assert r.summary["wind_over_airspeed_s"] == 0.0 and r.summary["relay_blown_away"] is False
    assert tr.relay_x_m.iloc[-1] > START[0] + 1_000.0
    # (At its least-power speed, below 25 m/s, it would have been carried west.)


def test_capf_solar_asks_at_most_the_airframes_maximum_speed(tmp_path):
    # 45 m/s: 45 + 3 is beyond the airframe's 40 m/s, so it asks for 40; the wind still carries
    # it away, and the summary says so.
    r, tr = solar(tmp_path, "[-45.0, 0.0]", periods=5_000)
    assert (tr.speed_cmd_mps == 40.0).all()
    assert r.summary["relay_blown_away"] is True


def test_capf_solar_keeps_its_least_power_speed_in_a_weak_wind(tmp_path):
    # 2 m/s: 2 + 3 is far below its least-power speed, which it keeps (the same as in still air
    # at the same altitude: the first period's, at the start altitude, is compared).
    _, still = solar(tmp_path / "still", None, periods=1_000)
    _, tr = solar(tmp_path / "wind", "[2.0, 0.0]", periods=1_000)
    assert tr.speed_cmd_mps.iloc[0] == still.speed_cmd_mps.iloc[0] < 25.0


# event and fused modes in wind -----------------------------------------------------------------


def test_static_best_is_identical_in_both_modes_in_wind(tmp_path):
    # tests/test_fused.py runs fixed, capf, capf-game and capf-solar in its wind cases.
    base = ("duration.control_periods=6000", "record.every_periods=7", "record.chunk_rows=256")
    out = both_modes(tmp_path, "paper-s2", "static-best", WIND_CASES["wind, latency, loss, error"], base)
    assert_identical(out)
    assert math.isfinite(out["event"][0].summary["strategy_station_error_m"])


def test_static_best_holds_its_orbit_over_the_ground_in_wind(tmp_path):
    # static-best flies fixed's kernel about its own centre: in a 15 m/s crosswind, once on the
    # circle it stays within 200 m of it, as fixed does. Its centre is ~170 km away, so the
    # orbit is given one here (a run short enough for a test): the relay's start.
    s = scenario(
        "duration.control_periods=150000", "record.every_periods=100", "wind={mean_mps: [0.0, -15.0]}"
    )
    strategy = StaticBest(sample_every_s=100.0, grid=5)
    strategy.best_center = lambda ctx: (START, 0.0)  # the oracle's search is not what is tested
    simulate_with(strategy, s, out_dir=tmp_path)
    tr = load_results(tmp_path).trace
    late = tr[tr.time_s > 800.0]
    assert (np.abs(np.hypot(late.relay_x_m - START[0], late.relay_y_m - START[1]) - R) < 200.0).all()
    assert (late.info_station_error_m < 200.0).all()
