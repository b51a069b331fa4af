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
