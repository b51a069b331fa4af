"""learn-static and learn-track (strategies/learn_static.py): the law fitted from the reports, the
centre against static-best's own search, a bounded history, no oracle and no channel model, the
tracker's prediction, both modes identical, and the strategy contract."""

import copy
import dataclasses
import math

import numpy as np
import pandas as pd
import pytest

from relaysim.engine.run import make_context, simulate_with
from relaysim.loading import load_scenario
from relaysim.results import load_results
from relaysim.scenario import apply_override, scenario_from_dict
from relaysim.testing import check_strategy
from relaysim_strategies.fixed import Param
from relaysim_strategies.learn_static import LearnStatic, LearnTrack
from relaysim_strategies.static_best import StaticBest
from relaysim_strategies.static_search import PowerLawAverage, scipy_refine, time_average

#: Fading off: a Rician K-factor of 60 dB leaves |g|^2 within 0.01 dB of 1.
NO_FADING = {"k_factor_gs_db": 60.0, "k_factor_air_db": 60.0}

#: Two UAVs on circles whose laps (600 s and 300 s) divide the run, the GS at the origin.
LAPS = {
    "name": "laps",
    "seed": 4,
    "control_period_s": 0.05,
    "duration": {"control_periods": 24000},  # 1200 s: two laps of m1, four of m2
    "relay": {"start_xy_m": [150000.0, 0.0]},
    "rates": "table2",
    "channel": dict(NO_FADING),
    "record": {"every_periods": 200},
    "mission_uavs": [
        {
            "id": "m1",
            "altitude_m": 5000,
            "path": {
                "kind": "circle",
                "center_xy_m": [330000, 30000],
                "radius_m": 30000,
                "speed_mps": 2 * math.pi * 30000 / 600,
            },
        },
        {
            "id": "m2",
            "altitude_m": 8000,
            "path": {
                "kind": "circle",
                "center_xy_m": [300000, -40000],
                "radius_m": 15000,
                "speed_mps": 2 * math.pi * 15000 / 300,
            },
        },
    ],
}


def scenario(doc=LAPS, *sets):
    d = copy.deepcopy(doc)
    for item in sets:
        apply_override(d, item)
    return scenario_from_dict(d)


def run(strategy, s, tmp_path, mode="fused", name="out"):
    simulate_with(strategy, s.model_copy(update={"mode": mode}), out_dir=tmp_path / name)
    return load_results(tmp_path / name)


def test_the_fitted_law_is_the_scenarios_without_fading(tmp_path):
    # A law that is not the default one: alpha 2.5, SNR 20 at 50 km. h = G d^-alpha with
    # G = 20 * 50000^2.5 (d in metres).
    s = scenario(LAPS, "channel.path_loss_exponent=2.5", "channel.snr_ref=20", "channel.d_ref_m=50000",
                 "channel.range_m=1000000", "duration.control_periods=4000")  # fmt: skip
    strategy = LearnStatic(replan_every_s=50.0, sample_every_s=1.0)
    run(strategy, s, tmp_path)
    fit = strategy.fit
    assert fit.count == 151 * 3  # replans at 0, 50, 100, 150 s: the samples of 0..150 s, 3 links
    assert fit.exponent == pytest.approx(2.5, rel=0.02)
    gain = 10.0 ** (fit.gain_db / 10.0)
    assert gain == pytest.approx(20.0 * 50000.0**2.5, rel=0.02)
    model = fit.model(make_context(s))  # the fitted law at the reference distance
    assert model.snr_mean(np.array([50000.0]))[0] == pytest.approx(20.0, rel=0.02)


def test_the_fit_is_refreshed_as_reports_arrive():
    """The running fit equals the least squares of every point given, in batches or at once."""
    rng = np.random.default_rng(0)
    x = rng.uniform(40, 55, 300)
    y = 110.0 - 2.2 * x + rng.normal(0, 1, 300)
    from relaysim_strategies.learn_static import LawFit

    fit = LawFit()
    for part in np.array_split(np.arange(300), 7):
        fit.add(x[part], y[part])
    slope, intercept = np.polyfit(x, y, 1)
    assert fit.exponent == pytest.approx(-slope, rel=1e-12)
    assert fit.gain_db == pytest.approx(intercept, rel=1e-12)


def test_the_compiled_objective_is_static_bests():
    """PowerLawAverage (learn-static's J, by each mode's reach) against static_search.time_average
    (static-best's, on the channel model's SNR) for every objective, at random centres."""
    s = scenario()
    ctx = make_context(s, oracle=True)
    xy = ctx.oracle.positions(np.linspace(0, 1200, 121))
    q = np.random.default_rng(1).uniform([100000, -100000], [400000, 100000], (500, 2))
    for objective in ("psi", "flow", "fair"):
        slow = time_average(ctx.channel, ctx.rate_table, objective, q, xy, ctx.relay_altitude_m)
        fast = PowerLawAverage(ctx.channel, ctx.rate_table, objective, ctx.relay_altitude_m)(q, xy)
        np.testing.assert_allclose(fast, slow, rtol=1e-12, atol=0)


def test_the_compiled_local_search_is_scipys_nelder_mead():
    """PowerLawAverage.refine (Nelder-Mead compiled) against scipy's minimize on the same loss
    (static_search.scipy_refine): the same minimiser and loss to the last bit, from grid-like
    and random starts, for every objective."""
    s = scenario()
    ctx = make_context(s, oracle=True)
    xy = ctx.oracle.positions(np.linspace(0, 1200, 121))
    mid, spread = xy.reshape(-1, 2).mean(axis=0), 350_000.0
    starts = np.random.default_rng(2).uniform([100000, -100000], [400000, 100000], (12, 2))
    starts[0] = (0.0, 0.0)  # scipy's zero-coordinate simplex step
    for objective in ("psi", "flow", "fair"):
        average = PowerLawAverage(ctx.channel, ctx.rate_table, objective, ctx.relay_altitude_m)
        for start in starts:
            x, fun = average.refine(start, xy, mid, spread)
            x_ref, fun_ref = scipy_refine(average, start, xy, mid, spread)
            assert fun == fun_ref and np.array_equal(x, x_ref), (objective, start)
            at_start = -average(start[None, :], xy)[0] + 1e-6 * np.hypot(*(start - mid)) / spread
            assert fun <= at_start  # never worse than where it began


def learned_over_whole_laps(tmp_path, objective):
    """learn-static's search after exactly the run (1200 s, whole laps): the history is then the
    samples at 0, 10, ..., 1200 s, static-best's own sampling; the law is fitted, not given."""
    s = scenario(LAPS, "duration.control_periods=24001")
    strategy = LearnStatic(objective=objective, replan_every_s=1200.0, history=200, starts=3)
    run(strategy, s, tmp_path)
    assert strategy.kept.filled == 121
    return np.array(strategy.searched[0])


def test_the_psi_centre_is_static_bests_over_whole_laps(tmp_path):
    learned = learned_over_whole_laps(tmp_path, "psi")
    ctx = make_context(scenario(), oracle=True)  # the 1200 s run: static-best's own search
    best, _ = StaticBest(objective="psi").best_center(ctx)
    assert np.hypot(*(learned - np.array(best))) < 1000.0


def test_the_flow_centre_is_on_static_bests_edge_over_whole_laps(tmp_path):
    # flow = min(C_0, C_1 + C_2) is limited by the GS hop: its mode 3 (rate 4, SNR >= 3.6) holds
    # within 100 km * sqrt(7.84 / 3.6) = 147.57 km 3-D, 146.21 km on the ground 20 km below, so
    # the best centre is on the edge of that disk, on the side of the UAVs. Along the edge J is a
    # staircase of steps of one sample in 121 (0.0165 bit/s) that a fitted law moving the edge by
    # tens of metres reorders: the centre is compared by its distance from the GS and its J.
    learned = learned_over_whole_laps(tmp_path, "flow")
    ctx = make_context(scenario(), oracle=True)
    oracle = StaticBest(objective="flow")
    best, value = oracle.best_center(ctx)
    xy = ctx.oracle.positions(np.linspace(0, 1200, 121))
    edge = math.sqrt((1e5 * math.sqrt(7.84 / 3.6)) ** 2 - 20000.0**2)
    assert np.hypot(*learned) == pytest.approx(edge, abs=100.0)
    assert np.hypot(*best) == pytest.approx(edge, abs=100.0)
    assert oracle.average(ctx, learned[None, :], xy)[0] >= 0.99 * value


def test_the_history_is_bounded(tmp_path):
    """A run ten times longer keeps the same number of samples (and the same arrays)."""
    kept = {}
    for periods in (4000, 40000):
        s = scenario(LAPS, f"duration.control_periods={periods}", "record.every_periods=1000")
        for cls in (LearnStatic, LearnTrack):
            params = {"window_s": 30.0} if cls is LearnTrack else {"history": 30}
            strategy = cls(replan_every_s=20.0, sample_every_s=1.0, **params)
            run(strategy, s, tmp_path, name=f"{cls.name}-{periods}")
            kept[cls.name, periods] = (strategy.kept.filled, strategy.kept.xy.shape, strategy.params.shape,
                                       strategy.kept.seen)  # fmt: skip
    for name in ("learn-static", "learn-track"):
        short, long = kept[name, 4000], kept[name, 40000]
        assert short[:3] == long[:3] and short[0] == 30
        assert long[3] >= 9 * short[3]  # it saw ten times the samples


class Unreachable:
    """Raises on any use: a context whose channel and oracle are this cannot be read."""

    def __getattribute__(self, name):
        raise AssertionError(f"read the forbidden {name!r}")

    def __call__(self, *args, **kwargs):
        raise AssertionError("called the forbidden object")


def poisoned(cls):
    class Poisoned(cls):
        def reset(self, ctx):
            super().reset(dataclasses.replace(ctx, channel=Unreachable(), oracle=Unreachable()))

    return Poisoned


@pytest.mark.parametrize("cls", [LearnStatic, LearnTrack])
@pytest.mark.parametrize("mode", ["event", "fused"])
def test_neither_the_oracle_nor_the_channel_is_read(tmp_path, cls, mode):
    s = scenario(LAPS, "duration.control_periods=2000")
    strategy = poisoned(cls)(replan_every_s=20.0, sample_every_s=2.0)
    run(strategy, s, tmp_path, mode)
    assert strategy.fit.valid and strategy.moves >= 1  # it fitted and planned
    with pytest.raises(AssertionError, match="forbidden"):  # the poison works
        poisoned(StaticBest)().reset(make_context(s, oracle=True))


def test_both_modes_are_identical_with_stale_noisy_reports(tmp_path):
    sets = ["duration.control_periods=40000", "csi.latency_s=1", "csi.loss_probability=0.2",
            "csi.error_db=3", "record.every_periods=50"]  # fmt: skip
    s = load_scenario("scenarios/paper-s2.yaml", sets)
    for cls in (LearnStatic, LearnTrack):
        traces = {
            mode: run(cls(replan_every_s=50.0, window_s=200.0) if cls is LearnTrack
                      else cls(replan_every_s=50.0), s, tmp_path, mode, f"{cls.name}-{mode}")
            .trace.sort_values("tick").reset_index(drop=True)
            for mode in ("event", "fused")
        }  # fmt: skip
        assert traces["event"].info_moves.iloc[-1] >= 1
        pd.testing.assert_frame_equal(traces["event"], traces["fused"], check_exact=True)


#: One UAV on a small circle (2 km, a lap of 100 s) whose centre drifts north at 20 m/s, and a
#: rate table whose top mode needs an SNR of 200 (within 12.9 km horizontally of the UAV, 15 km
#: below the relay), so that where the relay is matters.
DRIFT = {
    **copy.deepcopy(LAPS),
    "name": "drift",
    "duration": {"control_periods": 30000},  # 1500 s
    "relay": {"start_xy_m": [300000.0, 0.0]},
    "rates": {"thresholds": [20, 60, 200], "rates_bps": [1, 2, 4, 6]},
    "mission_uavs": [
        {
            "id": "m1",
            "altitude_m": 5000,
            "path": {
                "kind": "circle",
                "center_xy_m": [300000, 0],
                "radius_m": 2000,
                "speed_mps": 2 * math.pi * 2000 / 100,
                "drift_mps": [0.0, 20.0],
            },
        },
    ],
}


def test_the_tracker_predicts_where_a_drifting_mission_will_be(tmp_path):
    # The window (1200 s) holds the samples at 310, 320, ..., 1500 s when it replans at 1500 s;
    # horizon 300 s: the circle's centre will be at (300, 20 * 1800 m) km then.
    strategy = LearnTrack(window_s=1200.0, horizon_s=300.0, replan_every_s=1500.0)
    s = scenario(DRIFT, "duration.control_periods=30001")
    run(strategy, s, tmp_path)
    times, xy = strategy.kept.ordered()
    np.testing.assert_allclose(times, np.arange(310.0, 1500.1, 10.0))
    v = strategy.velocities(times, xy)
    assert v[0] == pytest.approx([0.0, 0.0], abs=1e-9)  # the GS
    # The UAV's positions, by hand: the circle (anticlockwise from angle 0) plus the drift.
    w = 2 * math.pi / 100
    truth = np.stack([300000 + 2000 * np.cos(w * times), 2000 * np.sin(w * times) + 20.0 * times], 1)
    slope = np.polyfit(times, truth, 1)[0]
    np.testing.assert_allclose(v[1], slope, rtol=1e-6, atol=1e-6)
    # and the slope of a lap of radius R and angular rate w over a window W is the drift within
    # 12 R / (w W^2) (0.27 m/s here)
    bound = 12 * 2000 / (w * 1200.0**2)
    assert np.abs(v[1] - [0.0, 20.0]).max() < bound
    assert strategy.info["drift_north_mps"] == pytest.approx(v[1][1])
    obs = type("Obs", (), {"time_s": 1500.0})()
    predicted = strategy.planning_positions(obs)[:, 1].mean(axis=0)
    lead = 1500.0 + 300.0 - times.mean()
    assert np.abs(predicted - [300000.0, 20.0 * 1800.0]).max() < bound * lead + 50.0


def test_the_tracker_follows_a_drifting_mission_and_the_static_learner_lags(tmp_path):
    s = scenario(DRIFT, "duration.control_periods=60000")  # 3000 s: the mission moves 60 km
    psi, y = {}, {}
    for cls in (LearnStatic, LearnTrack):
        params = {"window_s": 600.0, "horizon_s": 60.0} if cls is LearnTrack else {}
        r = run(cls(replan_every_s=60.0, **params), s, tmp_path, name=cls.name)
        psi[cls.name] = float(r.summary.mean_throughput_bps.iloc[0])
        y[cls.name] = float(r.summary.strategy_center_y_m.iloc[0])
    # At the end the circle is centred 60 km north: the tracker's centre is near it; the static
    # learner's is somewhere along the 60 km the mission covered, well behind.
    assert abs(y["learn-track"] - 61200.0) < 5000.0
    assert y["learn-static"] < 45000.0
    assert psi["learn-track"] > 1.1 * psi["learn-static"]


def test_the_tracker_beats_the_static_learner_on_the_migrating_mission(tmp_path):
    # paper-s2-migrating's first 20,000 s: the rectangles drift north at 3.333333 m/s.
    s = load_scenario("scenarios/paper-s2-migrating.yaml",
                      ["duration.control_periods=2000000", "record.every_periods=1000"])  # fmt: skip
    psi = {}
    for cls in (LearnStatic, LearnTrack):
        strategy = cls()
        r = run(strategy, s, tmp_path, name=cls.name)
        psi[cls.name] = float(r.summary.mean_throughput_bps.iloc[0])
    assert psi["learn-track"] > psi["learn-static"]
    # Its last velocities are the least-squares slopes of the UAVs' true positions (the oracle's:
    # no latency, so the reports carry them) at the window's times, computed here by numpy.
    times, _ = strategy.kept.ordered()
    truth = make_context(s, oracle=True).oracle.positions(times)  # (T, n+1, 2)
    slopes = np.polyfit(times, truth.reshape(len(times), -1), 1)[0].reshape(-1, 2)
    np.testing.assert_allclose(strategy.velocities(times, strategy.kept.ordered()[1]), slopes, atol=1e-6)
    # Each slope is the drift plus an error that oscillates with the laps: over the run (the
    # window full from 7200 s) the estimates average to the drift.
    full = r.trace[r.trace.time_s >= 7500.0]
    assert full.info_drift_east_mps.mean() == pytest.approx(0.0, abs=0.2)
    assert full.info_drift_north_mps.mean() == pytest.approx(3.333333, abs=0.2)


@pytest.mark.parametrize("cls", [LearnStatic, LearnTrack])
def test_the_contract(cls):
    check_strategy(cls)
    # replans inside the kit's 200 observations and its 3000-period runs
    check_strategy(cls, {"replan_every_s": 0.5, "sample_every_s": 0.1, "grid": 11})


def test_bad_parameters_are_refused_in_one_line():
    for params, message in [
        ({"objective": "sum"}, "objective must be one of psi, flow, fair"),
        ({"replan_every_s": 0}, "replan_every_s must be a number in"),
        ({"sample_every_s": 1e-4}, "sample_every_s must be a number in"),
        ({"history": 1}, "history must be a whole number from 2"),
        ({"hysteresis": -0.1}, "hysteresis must be a number in"),
        ({"starts": 0}, "starts must be a whole number from 1"),
    ]:
        with pytest.raises(ValueError, match=message):
            LearnStatic(**params)
    with pytest.raises(ValueError, match="window_s / sample_every_s"):
        LearnTrack(window_s=1e6, sample_every_s=1e-3)


def test_the_centre_held_starts_at_the_relays_start():
    s = scenario()
    strategy = LearnStatic()
    strategy.reset(make_context(s))
    assert (strategy.params[Param.CX], strategy.params[Param.CY]) == (150000.0, 0.0)
    assert strategy.replan_every_periods == 6000  # 300 s of 0.05 s periods


def test_a_configuration_the_scenario_cannot_take_is_one_line_naming_the_fix(tmp_path):
    from relaysim.errors import StrategyLoadError

    strategy = LearnStatic(replan_every_s=900_000.0, sample_every_s=0.01)  # 9e7 staged samples
    with pytest.raises(StrategyLoadError) as err:
        run(strategy, scenario(), tmp_path)
    text = str(err.value)
    assert text.startswith("strategy 'learn-static' cannot run this scenario: ")
    assert "sample less often" in text and "control period" not in text
