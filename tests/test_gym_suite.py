"""The Gymnasium benchmark suite (relaysim.gym.SUITE): registered environments with defaults for
learning, listed by ``relaysim envs``; and the scripted policies an agent should beat
(relaysim_strategies.policies)."""

import math

import numpy as np
import pytest
from click.testing import CliRunner

gym = pytest.importorskip("gymnasium")

import relaysim.gym as rgym  # noqa: E402
from relaysim.agent import observation_size  # noqa: E402
from relaysim.cli import cli  # noqa: E402
from relaysim.loading import find_scenario, load_scenario  # noqa: E402
from relaysim.results import load_results  # noqa: E402
from relaysim_strategies.policies import random_turn, toward_centroid  # noqa: E402


def test_every_suite_environment_is_registered_with_its_defaults():
    ids = [e.id for e in rgym.SUITE]
    assert len(set(ids)) == len(ids) == 6
    scenarios = {e.scenario for e in rgym.SUITE}
    bundled = {"paper-s1", "paper-s2", "paper-s3", "paper-s2-wind", "paper-s2-p528", "solar-24h-summer"}
    assert scenarios == bundled
    for e in rgym.SUITE:
        spec = gym.spec(e.id)
        assert spec.entry_point == "relaysim.gym:RelayEnv"
        assert spec.kwargs["scenario"] == e.scenario and spec.kwargs["decision_every_periods"] == 1000
        assert spec.max_episode_steps is None  # the environment truncates at the scenario's end
        load_scenario(find_scenario(e.scenario))  # every bundled scenario named exists


def test_the_suites_paper_s2_steps_ten_seconds_over_episodes_of_two_thousand_steps():
    env = gym.make("relaysim/PaperS2-v0")
    bare = env.unwrapped
    assert bare.every == 1000 and bare.scenario.name == "paper-s2"
    assert bare.scenario.duration.control_periods == 2_000_000
    assert env.observation_space.shape == (observation_size(4, False),)
    obs, info = env.reset(seed=1)
    t0 = info["tick"]
    obs, reward, terminated, truncated, info = env.step(np.zeros(1, dtype=np.float32))
    assert info["tick"] - t0 == 1000 and reward > 0 and not (terminated or truncated)
    # relaysim/Relay-v0 keeps its own defaults
    assert gym.make("relaysim/Relay-v0", scenario="default").unwrapped.every == 100


def test_relaysim_envs_lists_the_suite():
    result = CliRunner().invoke(cli, ["envs"], terminal_width=200)
    assert result.exit_code == 0, result.output
    for e in rgym.SUITE:
        assert e.id in result.output
    assert "8,640" in result.output  # the solar day: 86,400 s in 10 s steps


def obs_for(nodes_rel, heading_rad, n_links=4):
    """An observation (energy off) with the nodes at ``nodes_rel`` (relative, / D) and a heading."""
    v = np.zeros(observation_size(n_links, False), dtype=np.float32)
    v[n_links : 3 * n_links] = np.asarray(nodes_rel, dtype=np.float32).reshape(-1)
    v[5 * n_links :] = math.cos(heading_rad), math.sin(heading_rad)
    return v


def test_toward_centroid_turns_towards_the_nodes_and_circles_when_there():
    east = [(0.9, 0.0)] * 4
    north, south = math.pi / 2, -math.pi / 2
    assert toward_centroid(obs_for(east, north))[0] < 0  # heading north, nodes east: turn clockwise
    assert toward_centroid(obs_for(east, south))[0] > 0
    assert toward_centroid(obs_for(east, 0.0))[0] == pytest.approx(0.0, abs=1e-6)  # already on course
    near = [(0.005, 0.0), (-0.005, 0.0), (0.0, 0.005), (0.0, -0.005)]
    assert toward_centroid(obs_for(near, 0.3))[0] == 1.0  # at the centroid: circle


def test_random_turn_is_random_yet_the_same_for_the_same_observation():
    a = obs_for([(0.1, 0.2)] * 4, 0.5)
    b = obs_for([(0.1, 0.2)] * 4, 0.6)
    assert np.array_equal(random_turn(a), random_turn(a))
    assert not np.array_equal(random_turn(a), random_turn(b))
    draws = np.array([random_turn(obs_for([(0.1, k / 100)] * 4, 0.0))[0] for k in range(400)])
    assert draws.min() >= -1.0 and draws.max() <= 1.0
    assert abs(draws.mean()) < 0.15 and draws.std() == pytest.approx(1 / math.sqrt(3), abs=0.06)
    energy = np.zeros(observation_size(4, True), dtype=np.float32)
    assert random_turn(energy).shape == (3,) and toward_centroid(energy).shape == (3,)


def test_toward_centroid_as_a_strategy_flies_to_the_nodes_centroid(tmp_path):
    r = CliRunner().invoke(
        cli,
        ["run", "paper-s2", "--strategy", "policy",
         "--policy", "relaysim_strategies.policies:toward_centroid",
         "--set", "strategy_params.policy.decision_every_periods=1000",
         "--set", "duration.control_periods=800000", "--set", "record.every_periods=10000",
         "--out", str(tmp_path), "-q"],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    trace = load_results(tmp_path, tables=("trace",)).trace
    s = load_scenario(find_scenario("paper-s2"))
    start = np.array(s.relay.start_xy_m)
    # the centroid of the ground station and the UAVs' rectangles' centres, by hand from paper-s2.yaml
    centres = [np.array(u.path.center_xy_m) for u in s.mission_uavs]
    centroid = (np.array(s.ground_station.xy_m) + sum(centres)) / (len(centres) + 1)
    end = trace[["relay_x_m", "relay_y_m"]].to_numpy()[-20:]  # the last 2,000 s
    assert np.linalg.norm(start - centroid) > 100_000
    assert np.linalg.norm(end - centroid, axis=1).max() < 25_000


@pytest.mark.parametrize("asynchronous", [False, True])
def test_bench_times_gymnasiums_vector_environments(asynchronous):
    from relaysim.bench import time_gym_vector

    rates = time_gym_vector("default", 10, 20, 2, 2, asynchronous)
    assert len(rates) == 2 and all(r > 0 and math.isfinite(r) for r in rates)
