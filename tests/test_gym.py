"""The Gymnasium environment: the API contract, common random numbers with ordinary runs, the
policy strategy seeing exactly what the environment gives, vector environments."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

gym = pytest.importorskip("gymnasium")

import relaysim.gym  # noqa: E402, F401 - registers relaysim/Relay-v0
from relaysim.cli import cli  # noqa: E402
from relaysim.engine import simulate  # noqa: E402
from relaysim.errors import StrategyLoadError  # noqa: E402
from relaysim.layout import OwnField  # noqa: E402
from relaysim.loading import find_scenario, load_scenario  # noqa: E402
from relaysim.results import load_results  # noqa: E402
from tests import rl_policies  # noqa: E402

SHORT = {"duration.control_periods": 3000}
ENERGY = {
    "duration.control_periods": 3000,
    "energy": {},
    "site": {"latitude_deg": 40.0, "longitude_deg": 0.0},
    "start_utc": "2026-06-21T12:00:00Z",
}


def make(**kw):
    kw.setdefault("overrides", SHORT)
    return gym.make("relaysim/Relay-v0", scenario="default", **kw)


def episode(env, policy, seed):
    obs, _ = env.reset(seed=seed)
    rewards, done = [], False
    while not done:
        obs, r, term, trunc, info = env.step(policy(obs))
        rewards.append(r)
        done = term or trunc
    return np.array(rewards), info


def policy_run(tmp_path, fn, seed, overrides=SHORT, every=100):
    sets = [f"{k}={json.dumps(v)}" for k, v in overrides.items()]  # JSON is YAML
    sets.append(f"strategy_params.policy.decision_every_periods={every}")
    s = load_scenario(find_scenario("default"), sets)
    return simulate(
        s, strategy="policy", seed=seed, out_dir=tmp_path, options={"policy": f"tests.rl_policies:{fn}"}
    )


def test_it_passes_gymnasiums_environment_checker():
    from gymnasium.utils.env_checker import check_env

    env = make()
    check_env(env.unwrapped, skip_render_check=True)
    assert env.spec.id == "relaysim/Relay-v0"
    assert env.observation_space.shape == (5 * 4 + 2,)  # 3 mission UAVs + GS
    assert env.action_space.shape == (1,)
    assert make(overrides=ENERGY).action_space.shape == (3,)


def test_the_same_seed_gives_the_same_episode_and_another_seed_another():
    env = make()
    a, _ = episode(env, rl_policies.weakest, 5)
    b, _ = episode(env, rl_policies.weakest, 5)
    c, _ = episode(env, rl_policies.weakest, 6)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


@pytest.mark.parametrize("fn", ["straight", "left_half", "weakest"])
def test_a_policy_through_the_environment_and_through_a_run_gives_identical_throughput(tmp_path, fn):
    # Common random numbers: reset(seed=s) is `relaysim run --seed s`; the policy strategy sees
    # the environment's observation and moves the relay with the same action kernel.
    rewards, info = episode(make(), getattr(rl_policies, fn), 11)
    r = policy_run(tmp_path, fn, 11)
    assert len(rewards) == 30 and info["tick"] == 3000
    assert rewards.mean() == pytest.approx(r.mean_throughput_bps, rel=1e-15, abs=0)


def test_flow_and_fair_rewards_are_the_runs_end_to_end_metrics(tmp_path):
    r = policy_run(tmp_path, "weakest", 2)
    for reward, key in (("flow", "mean_flow_bps"), ("fair", "mean_fair_bps")):
        rewards, _ = episode(make(reward=reward), rl_policies.weakest, 2)
        assert rewards.mean() == pytest.approx(r.summary[key], rel=1e-12)


def test_with_energy_on_speed_and_climb_are_actions_too(tmp_path):
    env = make(overrides=ENERGY)
    rewards, _ = episode(env, rl_policies.climb_slow, 4)
    world = env.unwrapped.world
    r = policy_run(tmp_path, "climb_slow", 4, overrides=ENERGY)
    assert rewards.mean() == pytest.approx(r.mean_throughput_bps, rel=1e-15, abs=0)
    trace = load_results(tmp_path).trace
    # Speed -1 is the stall speed at the band's bottom, which the engine raises to the stall
    # speed here; climb +1 asks 2 m/s, which the motors' 1500 W cannot give at 20 km: by hand,
    # v = sqrt(2W / (rho S CL_max)), vz = (eta P_max - P_drag(v)) / W.
    rho, w = 0.088910, 75 * 9.80665
    v = math.sqrt(2 * w / (rho * 25 * 1.5))
    drag = 0.5 * rho * 25 * 0.015 * v**3 + 2 * w**2 / (math.pi * 0.9 * 25 * rho * 25 * v)
    first = trace.iloc[1]  # near 20 km still
    assert first.climb_cmd_mps == 2.0
    assert first.speed_mps == pytest.approx(v, rel=1e-3)
    assert first.climb_mps == pytest.approx((0.85 * 0.95 * 0.97 * 1500 - drag) / w, rel=1e-3)
    assert world.veh[OwnField.altitude_m] == pytest.approx(r.summary["final_altitude_m"], rel=1e-15)
    obs = env.unwrapped._observation()
    assert obs.shape == (5 * 4 + 2 + 6,)
    assert 0 < obs[-4] <= 1  # state of charge


def test_energy_penalty_lowers_the_reward_by_the_mean_power():
    def level(obs):
        return np.zeros(3, dtype=np.float32)  # straight, mid speed, no climb

    plain, _ = episode(make(overrides=ENERGY), level, 1)
    costly, _ = episode(make(overrides=ENERGY, energy_penalty=1.0), level, 1)
    # Speed 0 is halfway between the stall speed at 15 km and the maximum 40 m/s; level flight
    # there draws (by hand, docs/model.md) P_drag / eta + 70 W; the penalty is 1 per kW.
    w = 75 * 9.80665
    v = (math.sqrt(2 * w / (0.19476 * 25 * 1.5)) + 40.0) / 2
    rho = 0.088910
    drag = 0.5 * rho * 25 * 0.015 * v**3 + 2 * w**2 / (math.pi * 0.9 * 25 * rho * 25 * v)
    watts = drag / (0.85 * 0.95 * 0.97) + 70.0
    np.testing.assert_allclose(plain - costly, watts / 1000, rtol=1e-3)


def test_a_lost_relay_terminates_the_episode():
    lost = {
        **ENERGY,
        "start_utc": "2026-12-21T00:00:00Z",
        "relay.altitude_m": 15_005,
        "energy.battery.capacity_wh": 0.5,
        "control_period_s": 0.1,
        "duration.control_periods": 20_000,
    }
    env = make(overrides=lost, decision_every_periods=50)
    _, info = env.reset(seed=0)
    term = trunc = False
    steps = 0
    while not (term or trunc):
        _, _, term, trunc, info = env.step(np.zeros(3, dtype=np.float32))
        steps += 1
    assert term and not trunc
    assert info["tick"] < 20_000
    with pytest.raises(RuntimeError, match="episode is over"):
        env.step(np.zeros(3, dtype=np.float32))


def test_truncated_at_the_scenarios_end_and_at_max_episode_steps():
    env = make()
    rewards, _ = episode(env, rl_policies.straight, 0)
    assert len(rewards) == 30
    limited = make(max_episode_steps=7)
    limited.reset(seed=0)
    for _ in range(7):
        *_, term, trunc, _ = limited.step(np.zeros(1, dtype=np.float32))
    assert trunc and not term


def test_actions_are_clipped_and_bad_ones_refused():
    env = make()
    env.reset(seed=0)
    a, _ = episode(env, lambda o: np.array([5.0], dtype=np.float32), 3)
    b, _ = episode(env, lambda o: np.array([1.0], dtype=np.float32), 3)
    assert np.array_equal(a, b)
    env.reset(seed=0)
    for bad in (np.zeros(2), np.array([math.nan]), None, ["x"], np.array(["0.5"]), (np.zeros(1), None)):
        with pytest.raises(ValueError, match=r"the action must be 1 finite number\(s\) in \[-1, 1\]"):
            env.step(bad)
    env.step([0.5])  # a list of numbers is an action too


def test_bad_environment_arguments_say_what_to_fix():
    with pytest.raises(Exception, match="reward must be one of psi, flow, fair"):
        make(reward="money")
    for bad in (0, True, 2.5, "10"):
        with pytest.raises(ValueError, match="decision_every_periods must be a whole number"):
            make(decision_every_periods=bad)
    make(decision_every_periods=np.int64(10))
    for name, bad in (("energy_penalty", -1), ("energy_penalty", "1"), ("energy_penalty", True),
                      ("energy_penalty", 10**400), ("climb_scale_mps", math.nan), ("climb_scale_mps", -1),
                      ("climb_scale_mps", 0)):  # fmt: skip
        with pytest.raises(ValueError, match=f"{name} must be a finite number"):
            make(**{name: bad})
    with pytest.raises(ValueError, match="overrides must be a mapping"):
        make(overrides=["duration.control_periods=10"])
    # Python values are set as they are (no YAML in between): 1e-06, numpy integers.
    env = make(overrides={"duration.control_periods": np.int64(2000), "csi.error_db": 1e-06})
    assert env.unwrapped.scenario.csi.error_db == 1e-06
    assert env.unwrapped.scenario.duration.control_periods == 2000
    with pytest.raises(Exception, match="no such scenario"):
        gym.make("relaysim/Relay-v0", scenario="nowhere")


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_vector_environments(mode):
    envs = gym.make_vec("relaysim/Relay-v0", num_envs=2, vectorization_mode=mode,
                        scenario="default", overrides=SHORT)  # fmt: skip
    try:
        obs, _ = envs.reset(seed=[1, 2])
        assert obs.shape == (2, 22)
        obs, rewards, term, trunc, _ = envs.step(np.zeros((2, 1), dtype=np.float32))
        assert rewards.shape == (2,) and not term.any() and not trunc.any()
        assert rewards[0] != rewards[1] or not np.array_equal(obs[0], obs[1])  # different seeds
    finally:
        envs.close()


def test_a_file_cannot_ask_for_a_policy(tmp_path):
    s = load_scenario(find_scenario("default"), ["strategy_params.policy.policy=tests.rl_policies:straight"])
    with pytest.raises(StrategyLoadError, match="'policy' loads code, so a file cannot give it.*--policy"):
        simulate(s, strategy="capf", out_dir=tmp_path)


def test_the_cli_runs_compares_and_checks_policies(tmp_path):
    short = ["--set", "duration.control_periods=2000"]
    weakest = ["--policy", "tests.rl_policies:weakest"]
    run = CliRunner().invoke(
        cli, ["run", "default", "--strategy", "policy", *weakest, *short, "--out", str(tmp_path), "-q"]
    )
    assert run.exit_code == 0, run.output
    compare = CliRunner().invoke(
        cli,
        ["compare", "default", "--strategies", "fixed,policy", "-r", "2", "-j", "1", *weakest, *short,
         "--out", str(tmp_path / "c")],
    )  # fmt: skip
    assert compare.exit_code == 0, compare.output
    assert "policy" in compare.output
    for args, message in (
        (["--strategy", "policy"], "needs --policy"),
        (["--strategy", "capf", "--policy", "a:b"], "are for the policy strategy"),
        (["--strategy", "policy", "--policy", "nowhere:fn"], "cannot be loaded"),
    ):
        r = CliRunner().invoke(cli, ["run", "default", "--out", str(tmp_path / "x"), *args])
        assert r.exit_code != 0 and message in r.output, r.output


def test_a_sweep_runs_a_policy_given_on_the_command_line(tmp_path):
    import yaml

    base = tmp_path / "base.yaml"
    base.write_text(f"extends: {find_scenario('default')}\nname: base\n")
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(yaml.safe_dump({
        "base": "base.yaml", "strategies": ["fixed", "policy"], "set": ["duration.control_periods=1000"],
        "grid": {"strategy_params.policy.decision_every_periods": [10, 50]},
    }))  # fmt: skip
    out = tmp_path / "out"
    r = CliRunner().invoke(cli, ["sweep", str(sweep), "--out", str(out), "-q", "-j", "1",
                                 "--policy", "tests.rl_policies:weakest"])  # fmt: skip
    assert r.exit_code == 0, r.output
    summary = load_results(out).summary
    assert (summary.strategy == "policy").sum() == 2
    assert set(summary[summary.strategy == "policy"].strategy_decision_every_periods) == {10.0, 50.0}
    # Without --policy, the sweep says what is missing.
    r = CliRunner().invoke(cli, ["sweep", str(sweep), "--out", str(tmp_path / "o2"), "-q", "-j", "1"])
    assert r.exit_code != 0 and "needs --policy" in r.output


def test_no_panels_is_a_valid_energy_scenario_for_the_environment():
    env = make(overrides={**ENERGY, "energy": {"panel": {"area_m2": 0}}})
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step(np.zeros(3, dtype=np.float32))
    assert np.all(np.isfinite(obs))


def test_a_strategy_failing_in_a_worker_process_is_one_line(tmp_path):
    import pickle

    from relaysim.errors import StrategyRuntimeError

    e = pickle.loads(pickle.dumps(StrategyRuntimeError("s", 3, "boom")))
    assert (e.strategy, e.tick, e.cause, str(e)) == (
        "s",
        3,
        "boom",
        "strategy 's' failed at control period 3: boom",
    )
    args = ["compare", "default", "--strategies", "fixed,capf-solar", "-r", "2", "-j", "2"]
    r = CliRunner().invoke(
        cli, [*args, "--set", "duration.control_periods=1000", "--out", str(tmp_path), "-q"]
    )
    assert r.exit_code == 1
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and "needs the energy model" in lines[0], r.output


# Copies and render modes (issue 16) ----------------------------------------------------------


def steps(env, seed, actions):
    """The observation after reset(seed) and the (observation, reward) of each action."""
    obs, _ = env.reset(seed=seed)
    out = [(obs, None)]
    for a in actions:
        obs, reward, *_ = env.step(a)
        out.append((obs, reward))
    return out


@pytest.mark.parametrize("overrides", [SHORT, ENERGY])
def test_a_pickled_or_copied_environment_gives_the_originals_observations(overrides):
    # Before, reset() of an unpickled environment failed in numba (the bound decision kernel).
    import copy
    import pickle

    env = make(overrides=overrides)
    n = env.action_space.shape[0]
    actions = [np.full(n, x, dtype=np.float32) for x in (0.5, -1.0, 0.25)]
    original = steps(env, 9, actions)
    for twin in (pickle.loads(pickle.dumps(env)), copy.deepcopy(env)):
        again = steps(twin, 9, actions)
        for (a, ra), (b, rb) in zip(original, again, strict=True):
            assert np.array_equal(a, b) and ra == rb


def test_a_copy_keeps_the_generator_not_the_episode():
    import pickle

    env = make()
    env.reset(seed=4)
    env.step(np.zeros(1, dtype=np.float32))
    twin = pickle.loads(pickle.dumps(env))
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        twin.step(np.zeros(1, dtype=np.float32))
    # reset() without a seed draws the next episode's seed from the same generator in both.
    assert np.array_equal(env.reset()[0], twin.reset()[0])
    assert env.unwrapped._seed == twin.unwrapped._seed


def test_render_mode_none_and_ansi():
    env = make(render_mode=None)  # what the ecosystem passes; before: a TypeError
    env.reset(seed=1)
    assert env.render() is None
    # paper-s2's geometry (default.yaml): the relay starts at (150, 0) km heading 90 deg (north).
    text = make(render_mode="ansi")
    text.reset(seed=1)
    assert text.render() == "t 0.00 s (period 0): relay at (150.000, 0.000) km, heading 90.0 deg"
    text.step(np.zeros(1, dtype=np.float32))  # straight on for 100 periods: 1 s at 25 m/s
    assert text.render() == "t 1.00 s (period 100): relay at (150.000, 0.025) km, heading 90.0 deg"
    solar = make(render_mode="ansi", overrides=ENERGY)
    solar.reset(seed=1)
    assert solar.render().endswith(
        "heading 90.0 deg, altitude 20000.0 m, speed 25.00 m/s, state of charge 1.0000, solar 0.0 W, "
        "electrical 0.0 W"  # nothing flown yet
    )


def test_it_passes_the_checker_with_its_renderer():
    from gymnasium.utils.env_checker import check_env

    check_env(make(render_mode="ansi").unwrapped)


def test_an_undeclared_render_mode_is_one_line():
    with pytest.raises(ValueError, match="render_mode must be None or 'ansi'") as info:
        relaysim.gym.RelayEnv(scenario="default", overrides=SHORT, render_mode="human")
    assert "\n" not in str(info.value)
