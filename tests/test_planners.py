"""The model-based planners: the contract, known optima, determinism, and a real comparison."""

import math

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from relaysim import registry
from relaysim.cli import cli
from relaysim.engine.run import make_context
from relaysim.engine.world import World
from relaysim.scenario import find_scenario, load_scenario, scenario_from_dict
from relaysim.strategy import Observation
from relaysim.testing import check_strategy

PLANNERS = ["pso", "tabu", "rusa", "ia"]


@pytest.mark.parametrize("name", PLANNERS)
def test_planners_honour_the_contract(name):
    check_strategy(registry.load(name))


def two_node_setup(name, seed=0, **params):
    """GS at the origin, one UAV hovering at (200 km, 0); the relay starts off the segment."""
    s = scenario_from_dict(
        {
            "name": "two",
            "seed": seed,
            "duration": {"control_periods": 10},
            "rates": "table1",
            "relay": {"start_xy_m": [80_000.0, 40_000.0]},
            "mission_uavs": [
                {
                    "id": "m1",
                    "altitude_m": 5000,
                    "path": {
                        "kind": "circle",
                        "center_xy_m": [200_000.0, 0.0],
                        "radius_m": 1.0,
                        "speed_mps": 1.0,
                    },
                }
            ],
        }
    )
    strat = registry.create(name, params)
    strat.reset(make_context(s, World(s)))
    xy = np.array([[0.0, 0.0], [200_000.0, 0.0]])
    relay = np.array([80_000.0, 40_000.0])
    csi = World(s).channel.mean_csi(relay, xy)
    obs = Observation(0, 0.0, relay, np.array([0.0, 1.0]), xy, csi, np.zeros(2), np.ones(2), 2.0, math.nan)
    return strat, obs


@pytest.mark.parametrize("name", ["pso", "tabu", "rusa"])
def test_two_nodes_the_best_point_lies_on_the_segment_between_them(name):
    # Both links reach the top mode (SNR >= 7.2, within ~104 km 3-D) only in a lens around the
    # midpoint; there the tie-breaker sum(log2(1 + h)) is largest on the segment itself (y = 0).
    strat, obs = two_node_setup(name)
    target, evals, value = strat.plan(obs)
    assert evals > 0
    assert abs(target[1]) < 1500.0, target
    assert 60_000 < target[0] < 140_000, target
    assert value > 8.0  # both links at 4 bit/s, plus the small tie-breaker


def test_ia_trajectory_ends_on_the_segment_between_two_nodes():
    # IA flies towards its first waypoint; its plan's end is the optimum of the smooth rate
    # surrogate sum(log2(1 + h)), which for two nodes lies on the segment between them (at the
    # UAV end: log2(1 + h) grows without bound as the relay closes in).
    strat, obs = two_node_setup("ia", waypoints=4, waypoint_dt_s=3000.0)
    first, evals, _ = strat.plan(obs)
    end = strat.trajectory[-1]
    assert evals > 0 and abs(end[1]) < 1500.0 and 0 <= end[0] <= 200_000, end
    assert np.hypot(*(first - obs.relay_xy)) <= 25 * 3000.0 + 1e-6  # one step at cruise speed


@pytest.mark.parametrize("name", ["pso", "tabu"])
def test_search_is_deterministic_per_seed(name):
    a, obs = two_node_setup(name, seed=5)
    b, _ = two_node_setup(name, seed=5)
    np.testing.assert_array_equal(a.plan(obs)[0], b.plan(obs)[0])


def test_pso_depends_on_its_seed():
    a, obs = two_node_setup("pso", seed=1, iterations=3)
    b, _ = two_node_setup("pso", seed=2, iterations=3)
    assert not np.array_equal(a.plan(obs)[0], b.plan(obs)[0])


def test_bad_planner_parameters_are_one_clear_error():
    from relaysim.errors import StrategyLoadError

    with pytest.raises(StrategyLoadError, match="particles must be"):
        registry.create("pso", {"particles": 1})
    with pytest.raises(StrategyLoadError, match="step_m > min_step_m"):
        registry.create("tabu", {"step_m": 10.0, "min_step_m": 20.0})


def test_planners_beat_fixed_on_paper_s2_shortened(tmp_path):
    from relaysim.engine import simulate

    s = load_scenario(
        find_scenario("paper-s2"), ["duration.control_periods=150000", "record.every_periods=1000"]
    )
    params = {p: {"replan_every_periods": 500} for p in PLANNERS}
    s = s.model_copy(update={"strategy_params": {**s.strategy_params, **params}})
    fixed = simulate(s, strategy="fixed", out_dir=tmp_path).mean_throughput_bps
    for name in PLANNERS:
        r = simulate(s, strategy=name, out_dir=tmp_path)
        assert r.mean_throughput_bps > 1.03 * fixed, (name, r.mean_throughput_bps, fixed)
    trace = pd.read_parquet(tmp_path / "trace" / "scenario=paper-s2" / "strategy=pso")
    assert (trace.info_evals > 0).all() and (trace.info_decision_s > 0).all()


def test_complexity_benchmark_small(tmp_path):
    result = CliRunner().invoke(
        cli, ["bench", "--complexity", "--ns", "1,2,4", "--decisions", "2", "--out", str(tmp_path)]
    )
    assert result.exit_code == 0, result.output
    df = pd.read_parquet(tmp_path / "complexity" / "complexity.parquet")
    assert set(PLANNERS) | {"capf", "fixed"} <= set(df.strategy)
    assert sorted(df.n_mission_uavs.unique()) == [1, 2, 4]
    pso = df[df.strategy == "pso"]
    assert (pso.evals == 30 * 61).all() and (pso.decision_s > 0).all()
    assert "slope" in result.output


@pytest.mark.parametrize("require_range", [False, True])
def test_tabu_range_constraint_keeps_every_node_within_d(require_range):
    # Nodes 560 km apart, relay at 200 km: the best point overall is near the GS (its link at the
    # top rate, the far UAV out of range: psi = 4); within D = 300 km of both (x in ~261-299 km)
    # psi is only 2. The constraint must trade the rate for keeping both links.
    strat, obs = two_node_setup("tabu", require_range=require_range)
    xy = np.array([[0.0, 0.0], [560_000.0, 0.0]])
    obs = obs._replace(node_xy=xy, relay_xy=np.array([200_000.0, 0.0]))
    target, _, value = strat.plan(obs)
    in_range = strat.ctx.channel.distances(target, xy) <= strat.ctx.channel.range_m
    if require_range:
        assert in_range.all() and 2.0 < value < 3.0, (target, value)
    else:
        assert not in_range.all() and value > 4.0, (target, value)


@pytest.mark.parametrize("name", ["pso", "tabu", "rusa", "ia"])
def test_planners_take_an_end_to_end_objective(name):
    from relaysim import registry
    from relaysim.bench import complexity_scenario
    from relaysim.engine.run import make_context
    from relaysim.testing import observations_for
    from relaysim_strategies.planning import Objective

    s = complexity_scenario(2)
    obs = observations_for(s, 2, seed=1)[1]
    ctx = make_context(s)
    flow = Objective(ctx, obs.node_xy, ctx.weights, 0.0, "flow")
    psi = Objective(ctx, obs.node_xy, ctx.weights, 0.0, "psi")
    q = np.array([[100_000.0, 0.0], [300_000.0, 10_000.0]])
    d = ctx.channel.distances(q, obs.node_xy)
    rates = ctx.rate_table.rate(ctx.channel.snr_mean(d)) * (d <= ctx.channel.range_m)
    np.testing.assert_array_equal(flow(q), np.minimum(rates[:, 0], rates[:, 1:].sum(1)))
    np.testing.assert_array_equal(psi(q), rates.sum(1))  # weights are 1 here
    strat = registry.create(name, {"objective": "flow", "replan_every_periods": 1})
    strat.reset(ctx)
    assert strat.decide(obs).info["objective"] >= 0
    with pytest.raises(Exception, match="objective must be one of psi, flow, fair"):
        registry.create(name, {"objective": "speed"})


def test_the_planners_rate_prediction_maps_nan_to_mode_0_like_the_engine():
    # The engine's mode_of counts the thresholds <= h: none for NaN, so mode 0. RateTable.rate
    # (the planners' prediction) used to sort NaN after every threshold: the top mode.
    from relaysim.rates import RateTable, mode_of

    table = RateTable.named("table2")  # thresholds 1.8, 3.6, 7.2; rates 1, 2, 4, 6
    h = np.array([math.nan, -1.0, 0.0, 1.8, 3.59, 3.6, 7.2, 1e9, math.inf])
    np.testing.assert_array_equal(table.mode(h), [0, 0, 0, 1, 1, 2, 3, 3, 3])
    np.testing.assert_array_equal(table.rate(h), [1.0, 1.0, 1.0, 2.0, 2.0, 4.0, 6.0, 6.0, 6.0])
    assert table.rate(math.nan) == 1.0
    assert [mode_of(x, table.table) for x in h] == list(table.mode(h))


def altitude_setup(name, energy: bool, **params):
    """two_node_setup's geometry (snr_ref 7.84, D 300 km, GS at 0 m, the UAV at 5 km) with or
    without the energy model; the observation says the relay is at 15 km."""
    s = scenario_from_dict(
        {
            "name": "two-energy",
            "duration": {"control_periods": 10},
            "rates": "table1",
            "relay": {"start_xy_m": [80_000.0, 40_000.0], "altitude_m": 20_000.0},
            **(
                {
                    "energy": {},
                    "site": {"latitude_deg": 40.0, "longitude_deg": 0.0},
                    "start_utc": "2026-06-21T12:00:00Z",
                }
                if energy
                else {}
            ),
            "mission_uavs": [
                {
                    "id": "m1",
                    "altitude_m": 5000,
                    "path": {
                        "kind": "circle",
                        "center_xy_m": [200_000.0, 0.0],
                        "radius_m": 1.0,
                        "speed_mps": 1.0,
                    },
                }
            ],
        }
    )
    ctx = make_context(s, World(s))
    assert (ctx.energy is not None) == energy
    strat = registry.create(name, params)
    strat.reset(ctx)
    xy = np.array([[0.0, 0.0], [200_000.0, 0.0]])
    relay = np.array([80_000.0, 40_000.0])
    own = np.array([15_000.0, 25.0, 0.5, 0.0, 0.0, 0.0])  # ENERGY_FIELDS: altitude first
    obs = Observation(
        0, 0.0, relay, np.array([0.0, 1.0]), xy, np.ones(2), np.zeros(2), np.ones(2), 2.0, math.nan, own
    )
    return strat, obs


# The relay at (80, 40) km: the GS (0, 0) at 0 m is 80^2 + 40^2 = 8000 km^2 away horizontally,
# the UAV (200, 0) km at 5 km is 120^2 + 40^2 = 16000 km^2 away. h = 7.84 * 100^2 / d^2 (km):
#   relay at 15 km: GS d^2 = 8000 + 225 = 8225 -> 9.531915; UAV 16000 + 100 = 16100 -> 4.869565
#   relay at 20 km: GS d^2 = 8000 + 400 = 8400 -> 9.333333; UAV 16000 + 225 = 16225 -> 4.832049
#   relay at 23 km: GS d^2 = 8000 + 529 = 8529 -> 9.192168; UAV 16000 + 324 = 16324 -> 4.802744
AT_15_KM = [9.531915, 4.869565]
AT_20_KM = [9.333333, 4.832049]
AT_23_KM = [9.192168, 4.802744]


@pytest.mark.parametrize("name", PLANNERS)
def test_with_energy_planners_predict_at_the_relays_current_altitude(name):
    strat, obs = altitude_setup(name, energy=True)
    for altitude, expected in ((15_000.0, AT_15_KM), (23_000.0, AT_23_KM)):
        own = obs.energy.copy()
        own[0] = altitude
        objective = strat.objective_for(obs._replace(energy=own))
        h, _ = objective.predict(obs.relay_xy)
        np.testing.assert_allclose(h[0], expected, rtol=1e-6)
    # Without the energy model the relay's altitude is the scenario's: what the observation
    # carries is not used (so energy-off runs predict exactly as before).
    strat, obs = altitude_setup(name, energy=False)
    np.testing.assert_allclose(strat.objective_for(obs).predict(obs.relay_xy)[0][0], AT_20_KM, rtol=1e-6)


def test_ia_surrogate_at_the_current_altitude_and_its_gradient():
    strat, obs = altitude_setup("ia", energy=True)
    objective = strat.objective_for(obs)  # the relay at 15 km, weights 1
    q = np.array([[80_000.0, 40_000.0], [120_000.0, 10_000.0]])
    nodes = np.repeat(obs.node_xy[None], 2, axis=0)
    value, grad = strat._surrogate(q, nodes, objective)
    # The first waypoint by hand (AT_15_KM); the second: GS d^2 = 120^2 + 10^2 + 15^2 = 14725,
    # h = 5.324278; UAV 80^2 + 10^2 + 10^2 = 6600, h = 11.878788.
    expected = sum(math.log2(1 + h) for h in AT_15_KM + [5.324278, 11.878788])
    assert value == pytest.approx(expected, rel=1e-6)
    for axis in (0, 1):
        e = np.zeros(2)
        e[axis] = 1.0
        up = strat._surrogate(q + e, nodes, objective)[0]
        down = strat._surrogate(q - e, nodes, objective)[0]
        # J sums both waypoints, and waypoint k moves only its own terms: d J / d q_k,axis.
        fd = [
            (
                strat._surrogate(q + e * (np.arange(2) == k)[:, None], nodes, objective)[0]
                - strat._surrogate(q - e * (np.arange(2) == k)[:, None], nodes, objective)[0]
            )
            / 2.0
            for k in range(2)
        ]
        np.testing.assert_allclose(grad[:, axis], fd, rtol=1e-5)
        assert (up - down) / 2.0 == pytest.approx(grad[:, axis].sum(), rel=1e-5)


def test_a_node_beyond_the_range_limit_is_predicted_to_carry_nothing():
    # Relay at (80, 40) km at 20 km, table1 (rates 1, 2, 3, 4), D = 300 km. A UAV at (380, 40) km
    # at 5 km is 300.37 km away (3-D) with h = 7.84 / 3.0037^2 = 0.869 < 1.8: mode 0 within
    # range would carry 1 bit/s, beyond it carries 0. The GS (8400 km^2, h = 9.33) is in the top mode.
    from relaysim_strategies.planning import Objective

    strat, obs = altitude_setup("rusa", energy=False)
    far = np.array([[0.0, 0.0], [380_000.0, 40_000.0]])
    objective = Objective(strat.ctx, far, np.ones(2), 0.0)
    h, d = objective.predict(obs.relay_xy)
    np.testing.assert_allclose(d[0, 1], math.sqrt(300_000.0**2 + 15_000.0**2), rtol=1e-12)
    np.testing.assert_allclose(h[0, 1], 7.84 * 1e10 / (9e10 + 2.25e8), rtol=1e-12)
    assert objective(obs.relay_xy)[0] == 4.0  # the GS's 4 bit/s, nothing from the UAV
