"""A --policy-model file read without unpickling (strategies/sb3_safe.py) acts as its model
does: the actions of hand-built policies worked out by hand, and, with stable-baselines3
installed, the actions of its own ``model.predict(obs, deterministic=True)`` on many
observations of relaysim's environment, for PPO, A2C, SAC, TD3 and DDPG. Needs torch (skipped
without it; CI does not install it); the refusals that need no torch are in test_security.py."""

from __future__ import annotations

import io
import math
import pickle
from collections import OrderedDict

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from relaysim.engine import simulate  # noqa: E402
from relaysim.errors import StrategyLoadError  # noqa: E402
from relaysim.results import load_results  # noqa: E402
from relaysim_strategies import sb3_safe  # noqa: E402
from relaysim_strategies.policy import load_model  # noqa: E402

from .model_files import Opener, data_json, model_zip, reference, torch_file  # noqa: E402

N_OBS = 12  # the hand-built policies' observation: 5 (n + 1) + 2 values, one mission UAV


def saved(state: dict) -> bytes:
    buf = io.BytesIO()
    torch.save(OrderedDict(state), buf)
    return buf.getvalue()


def obs(*first: float) -> np.ndarray:
    x = np.zeros(N_OBS, dtype=np.float32)
    x[: len(first)] = first
    return x


# --------------------------------------------------------------------------- by hand


def test_a_linear_policy_acts_as_worked_out_by_hand(tmp_path):
    # No hidden layer (net_arch=[]): the mean action is W x + b, clipped to the Box [-1, 1].
    w = torch.zeros(1, N_OBS)
    w[0, 0], w[0, 1] = 0.5, -0.25
    state = {"action_net.weight": w, "action_net.bias": torch.tensor([0.1]), "log_std": torch.zeros(1)}
    m = load_model(model_zip(tmp_path / "m.zip", data_json(), saved(state)))
    assert (m.observation_size, m.action_size) == (N_OBS, 1)
    assert m.act(obs(1.0, 2.0))[0] == pytest.approx(0.5 - 0.5 + 0.1, abs=1e-7)
    assert m.act(obs(1.0))[0] == pytest.approx(0.6, abs=1e-7)
    assert m.act(obs(4.0))[0] == 1.0  # 2.1, clipped
    assert m.act(obs(-4.0))[0] == -1.0  # -1.9, clipped


@pytest.mark.parametrize(
    ("activation", "x", "want"),
    [(None, 0.5, 2 * math.tanh(0.5)), ("ReLU", -0.5, 0.0), ("ReLU", 0.25, 0.5),
     ("Sigmoid", 0.0, 1.0)],
)  # fmt: skip
def test_a_hidden_layer_uses_the_activation_the_file_names(tmp_path, activation, x, want):
    # One hidden unit h = act(x0); the action 2 h. Tanh is PPO's default.
    w1 = torch.zeros(1, N_OBS)
    w1[0, 0] = 1.0
    state = {
        "mlp_extractor.policy_net.0.weight": w1,
        "mlp_extractor.policy_net.0.bias": torch.zeros(1),
        "action_net.weight": torch.tensor([[2.0]]),
        "action_net.bias": torch.zeros(1),
    }
    kwargs = {"activation_fn": f"<class 'torch.nn.modules.activation.{activation}'>"} if activation else {}
    m = load_model(model_zip(tmp_path / "m.zip", data_json(policy_kwargs=kwargs), saved(state)))
    assert m.act(obs(x))[0] == pytest.approx(want, abs=1e-6)


def test_a_td3_actor_is_squashed_and_rescaled_to_its_action_space(tmp_path):
    # TD3Policy's actor: Linear then tanh; predict rescales [-1, 1] to the Box [-2, 2]: 2 tanh(x0).
    w = torch.zeros(1, N_OBS)
    w[0, 0] = 1.0
    state = {
        "actor.mu.0.weight": w,
        "actor.mu.0.bias": torch.zeros(1),
        "actor_target.mu.0.bias": torch.zeros(1),
    }
    data = data_json(
        policy_class=reference("stable_baselines3.td3.policies", "TD3Policy"), low="[-2.]", high="[2.]"
    )
    m = load_model(model_zip(tmp_path / "m.zip", data, saved(state)))
    assert m.act(obs(0.3))[0] == pytest.approx(2 * math.tanh(0.3), abs=1e-6)
    assert m.act(obs(30.0))[0] == pytest.approx(2.0, abs=1e-6)


def test_weights_of_another_architecture_are_refused(tmp_path):
    state = {"action_net.weight": torch.zeros(1, N_OBS), "action_net.bias": torch.zeros(1),
             "lstm_actor.weight_ih_l0": torch.zeros(4, N_OBS)}  # fmt: skip
    with pytest.raises(ValueError, match=r"weights include lstm_actor\.weight_ih_l0.*--trust-policy-model"):
        load_model(model_zip(tmp_path / "m.zip", data_json(), saved(state)))
    short = {"action_net.weight": torch.zeros(1, 5), "action_net.bias": torch.zeros(1)}
    with pytest.raises(ValueError, match="do not chain from 12 observations"):
        load_model(model_zip(tmp_path / "s.zip", data_json(), saved(short)))


def test_torch_weights_only_is_a_second_wall(tmp_path, monkeypatch):
    # With the opcode scan bypassed, torch's own weights-only unpickler still refuses the file,
    # and the code in it never runs.
    marker = tmp_path / "PWNED"
    path = model_zip(tmp_path / "evil.zip", policy_pth=torch_file(pickle.dumps(Opener(marker), protocol=2)))
    monkeypatch.setattr(sb3_safe, "_check_state_dict_pickle", lambda pth, where: None)
    with pytest.raises(
        ValueError, match=r"torch cannot load its policy\.pth as weights only.*--trust-policy"
    ):
        load_model(path)
    assert not marker.exists()


# --------------------------------------------------------------------------- against SB3


@pytest.fixture(scope="module")
def sb3():
    return pytest.importorskip("stable_baselines3")


def relay_env(energy: bool = False):
    gym = pytest.importorskip("gymnasium")
    import relaysim.gym  # noqa: F401 - registers relaysim/Relay-v0

    overrides = {"duration.control_periods": 3000}
    if energy:
        overrides.update({"energy": {}, "site": {"latitude_deg": 40.0, "longitude_deg": 0.0},
                          "start_utc": "2026-06-21T12:00:00Z"})  # fmt: skip
    return gym.make("relaysim/Relay-v0", scenario="default", decision_every_periods=50, overrides=overrides)


def observations(env, n_random: int = 300) -> np.ndarray:
    """Observations the environment gives (an episode of random actions) and random points of
    its observation Box (most far from anything seen in flight, so many actions saturate)."""
    seen = []
    o, _ = env.reset(seed=5)
    env.action_space.seed(5)
    for _ in range(40):
        seen.append(o)
        o, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            o, _ = env.reset()
    env.observation_space.seed(7)
    return np.array(seen + [env.observation_space.sample() for _ in range(n_random)], dtype=np.float32)


def randomised(model, seed: int):
    """The model with every policy weight drawn anew (normal, sd 0.5), so the outputs span the
    action space and beyond (an untrained policy's actions are all near 0)."""
    torch.manual_seed(seed)
    with torch.no_grad():
        for p in model.policy.parameters():
            p.copy_(torch.randn_like(p) * 0.5)
    return model


ARCH = {"net_arch": {"pi": [32, 16], "vf": [8]}}
SQUASHED = {"squash_output": True, "activation_fn": "GELU"}
CASES = {  # algorithm, its arguments (activation_fn by name), the seed of the weights (None: trained)
    "ppo-trained": ("PPO", {"n_steps": 64, "batch_size": 64}, None),
    "ppo-relu": ("PPO", {"policy_kwargs": {**ARCH, "activation_fn": "ReLU"}}, 1),
    "ppo-gsde-squashed-gelu": ("PPO", {"use_sde": True, "policy_kwargs": SQUASHED}, 2),
    "ppo-leakyrelu": ("PPO", {"policy_kwargs": {"activation_fn": "LeakyReLU"}}, 3),
    "ppo-elu": ("PPO", {"policy_kwargs": {"activation_fn": "ELU"}}, 4),
    "ppo-silu": ("PPO", {"policy_kwargs": {"activation_fn": "SiLU"}}, 5),
    "a2c": ("A2C", {}, 6),
    "a2c-sigmoid": ("A2C", {"policy_kwargs": {"activation_fn": "Sigmoid", "net_arch": [16]}}, 7),
    "sac": ("SAC", {"buffer_size": 100}, 8),
    "sac-gsde": ("SAC", {"buffer_size": 100, "use_sde": True, "policy_kwargs": {"net_arch": [8]}}, 9),
    "td3": ("TD3", {"buffer_size": 100, "policy_kwargs": {"net_arch": [64, 32]}}, 10),
    "ddpg": ("DDPG", {"buffer_size": 100, "policy_kwargs": {"net_arch": [64]}}, 11),
}  # fmt: skip


@pytest.mark.parametrize("case", list(CASES))
def test_the_safe_reader_acts_as_stable_baselines3_predicts(tmp_path, sb3, case):
    algo, kwargs, seed = CASES[case]
    kwargs = {**kwargs}
    if "activation_fn" in kwargs.get("policy_kwargs", {}):
        kwargs["policy_kwargs"] = {**kwargs["policy_kwargs"]}
        kwargs["policy_kwargs"]["activation_fn"] = getattr(torch.nn, kwargs["policy_kwargs"]["activation_fn"])
    env = relay_env()
    model = getattr(sb3, algo)("MlpPolicy", env, seed=0, device="cpu", **kwargs)
    if seed is None:
        model.learn(total_timesteps=128)  # a few updates of PPO on relaysim's environment
    else:
        randomised(model, seed)
    model.save(tmp_path / "m.zip")
    safe = load_model(str(tmp_path / "m.zip"))
    assert (safe.observation_size, safe.action_size) == (22, 1)  # default: 3 mission UAVs, 4 links
    xs = observations(env)
    got = np.array([safe.act(x) for x in xs])
    want = np.array([model.predict(x, deterministic=True)[0] for x in xs])
    assert got.shape == want.shape == (len(xs), 1)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-6)
    if seed is not None:  # the comparison covers both saturated and unsaturated actions
        top = math.tanh(2.0) if case == "sac-gsde" else 1.0  # SAC with gSDE clips the mean to +-2
        assert (np.abs(want) > top - 1e-3).any() and (np.abs(want) < top - 0.01).any()


def test_an_energy_model_policy_with_three_actions(tmp_path, sb3):
    env = relay_env(energy=True)
    model = randomised(sb3.PPO("MlpPolicy", env, seed=0, device="cpu", policy_kwargs={"net_arch": [24]}), 12)
    model.save(tmp_path / "m.zip")
    safe = load_model(str(tmp_path / "m.zip"))
    assert (safe.observation_size, safe.action_size) == (22 + 6, 3)
    xs = observations(env, 100)
    got = np.array([safe.act(x) for x in xs])
    want = np.array([model.predict(x, deterministic=True)[0] for x in xs])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-6)


def test_a_run_flies_the_same_path_read_safely_or_trusted(tmp_path, sb3):
    from relaysim.loading import find_scenario, load_scenario

    model = randomised(sb3.PPO("MlpPolicy", relay_env(), seed=0, device="cpu"), 13)
    path = str(tmp_path / "m.zip")
    model.save(path)
    sets = ["duration.control_periods=3000", "strategy_params.policy.decision_every_periods=50"]
    s = load_scenario(find_scenario("default"), sets)
    paths = []
    for name, options in (
        ("safe", {"policy_model": path}),
        ("trusted", {"policy_model": path, "trust_policy_model": True}),
    ):
        simulate(s, strategy="policy", out_dir=tmp_path / name, options=options)
        paths.append(load_results(tmp_path / name).trace[["tick", "relay_x_m", "relay_y_m", "heading_deg"]])
    assert len(paths[0]) > 10
    assert paths[0].equals(paths[1])
    assert paths[0].heading_deg.nunique() > 5  # the policy turned (the relay starts heading north)


def test_a_model_trained_on_other_observations_is_refused_in_one_line(tmp_path, sb3):
    gym = pytest.importorskip("gymnasium")
    from relaysim.loading import find_scenario, load_scenario

    sb3.PPO("MlpPolicy", gym.make("Pendulum-v1"), seed=0, device="cpu").save(tmp_path / "p.zip")
    s = load_scenario(find_scenario("default"), ["duration.control_periods=100"])
    for trust in (False, True):
        options = {"policy_model": str(tmp_path / "p.zip"), **({"trust_policy_model": True} if trust else {})}
        want = r"trained on 3 observation values and 1 action values; this scenario has 22 and 1 \(4 links"
        with pytest.raises(StrategyLoadError, match=want):  # the scenario cannot take this model
            simulate(s, strategy="policy", out_dir=tmp_path / str(trust), options=options)
