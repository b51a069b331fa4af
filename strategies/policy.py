"""policy: a trained policy (an RL agent) as a relay strategy in ordinary runs, compare and sweep.

Every ``decision_every_periods`` control periods the policy is given the observation vector of
the Gymnasium environment (:mod:`relaysim.agent`: exactly what it saw in training) and its
action is held until the next decision, moving the relay through the same compiled action
kernel as in the environment. So a policy run with ``relaysim run --strategy policy`` and the
same policy stepped through ``relaysim/Relay-v0`` with the same seed fly the same path.

Loading a policy function runs code (importing a module), so, as for every strategy, a
scenario or sweep file cannot ask for one: only the command line can (docs/security.md)::

    relaysim run paper-s2 --strategy policy --policy my_package.agents:turn_left
    relaysim compare paper-s2 --strategies fixed,capf,policy --policy-model ppo_relay.zip

``--policy package.module:function`` names a function from the observation (a float32 array)
to an action (array-like in [-1, 1]); ``--policy-model PATH`` a stable-baselines3 model
(PPO, A2C, SAC, TD3 or DDPG with MlpPolicy), used deterministically. A model file is read as
data, never unpickled (:mod:`.sb3_safe`; needs torch); a file that cannot be read so is refused
unless the command line also gives ``--trust-policy-model``, which loads it with
stable-baselines3's own ``load`` (an unpickling, which can run any code).

Whatever the policy function raises, short of a real Ctrl-C (``KeyboardInterrupt`` itself),
ends the run as failed in one line, ``BaseException`` and ``SystemExit`` included.
"""

from __future__ import annotations

import importlib
import io
from collections.abc import Callable
from typing import ClassVar

import numpy as np

from relaysim.agent import Interface, act, action_size, real_number, whole_number
from relaysim.strategy import KernelStrategy, Observation, StrategyContext

from .sb3_safe import Model, load_safely, read_model_file

#: stable-baselines3 algorithms tried, in order, for a --policy-model file.
SB3_ALGORITHMS = ("PPO", "A2C", "SAC", "TD3", "DDPG")


def failure_of_policy_code(exc: BaseException) -> bool:
    """Whether ``exc``, raised by policy code, is that code's failure: anything but a real
    Ctrl-C (which raises ``KeyboardInterrupt`` itself; a subclass of it is the code's own)."""
    return type(exc) is not KeyboardInterrupt


class PolicyFailed(RuntimeError):
    """Policy code raised what is not an ``Exception`` (a ``BaseException``, ``SystemExit``)."""


def load_function(spec: str) -> Callable:
    """``package.module:function`` imported (ValueError saying what is wrong)."""
    module, sep, attr = spec.partition(":")
    if not sep or not module or not attr:
        raise ValueError(f"--policy {spec!r}: expected package.module:function")
    try:
        fn = getattr(importlib.import_module(module), attr)
    except BaseException as exc:  # any import failure is the same fix; a real Ctrl-C stops
        if not failure_of_policy_code(exc):
            raise
        raise ValueError(f"--policy {spec!r} cannot be loaded: {type(exc).__name__}: {exc}") from None
    if not callable(fn):
        raise ValueError(f"--policy {spec!r} is a {type(fn).__name__}, not a function")
    return fn


def load_model(path: str, trust: bool = False) -> Model:
    """A stable-baselines3 model file as a deterministic observation -> action function.

    Read without unpickling (:func:`.sb3_safe.load_safely`; a file it cannot read is refused in a
    line naming --trust-policy-model), or, with ``trust``, by stable-baselines3's own ``load``."""
    raw = read_model_file(path)  # a folder, a FIFO, a device: refused before anything is read
    if not trust:
        return load_safely(path, raw)
    try:
        import stable_baselines3 as sb3
    except ImportError:
        raise ValueError(
            "--trust-policy-model needs stable-baselines3 (pip install stable-baselines3; docs/rl.md)"
        ) from None
    problems = []
    for name in SB3_ALGORITHMS:
        try:
            model = getattr(sb3, name).load(io.BytesIO(raw), device="cpu")
        except BaseException as exc:  # try the next algorithm; a real Ctrl-C stops
            if not failure_of_policy_code(exc):
                raise
            problems.append(f"{name}: {type(exc).__name__}")
            continue
        return _deterministic(model)
    raise ValueError(f"--policy-model {path}: not a stable-baselines3 model ({'; '.join(problems)})")


def _deterministic(model) -> Model:
    """A loaded stable-baselines3 model's deterministic action, and its spaces' sizes (0 when
    a space is not a flat vector: not checked then)."""
    sizes = []
    for space in (model.observation_space, model.action_space):
        shape = getattr(space, "shape", None) or ()
        sizes.append(int(shape[0]) if len(shape) == 1 else 0)
    return Model(lambda vector: model.predict(vector, deterministic=True)[0], *sizes)


class Policy(KernelStrategy):
    """A trained policy, every decision_every_periods periods (--policy / --policy-model)."""

    name: ClassVar[str] = "policy"
    kernel = act
    #: Parameters only the command line may give (they load code): see docs/security.md.
    command_line_only: ClassVar[tuple[str, ...]] = ("policy", "policy_model", "trust_policy_model")
    #: The policy is Python, asked every few periods: event mode (no compiled kernel of its own).
    fused = None  # type: ignore[assignment]

    def __init__(
        self,
        policy: str | None = None,
        policy_model: str | None = None,
        decision_every_periods: int = 100,
        climb_scale_mps: float = 2.0,
        trust_policy_model: bool = False,
    ) -> None:
        if (policy is None) == (policy_model is None):
            raise ValueError(
                "give the policy on the command line: --policy package.module:function or --policy-model PATH"
            )
        if type(trust_policy_model) is not bool or (trust_policy_model and policy_model is None):
            raise ValueError("--trust-policy-model is a flag for --policy-model")
        self.every = whole_number(decision_every_periods, "decision_every_periods")
        self.climb_scale_mps = real_number(climb_scale_mps, "climb_scale_mps", low=0.0, strict=True)
        self.source = policy if policy is not None else f"model:{policy_model}"
        self._model = None if policy_model is None else load_model(str(policy_model), trust_policy_model)
        self._fn = load_function(str(policy)) if self._model is None else self._model.act

    def setup(self, ctx: StrategyContext) -> np.ndarray:
        self.interface = Interface(ctx, self.climb_scale_mps)
        self._next = 0
        m, i = self._model, self.interface
        sizes = (i.size, action_size(i.energy_on))
        if m is not None and m.observation_size and (m.observation_size, m.action_size) != sizes:
            raise ValueError(
                f"--policy-model {self.source.removeprefix('model:')} was trained on "
                f"{m.observation_size} observation values and {m.action_size} action values; "
                f"this scenario has {sizes[0]} and {sizes[1]} "
                f"({i.n_links} links, energy model {'on' if i.energy_on else 'off'}; docs/rl.md)"
            )
        return self.interface.params

    def reset(self, ctx: StrategyContext) -> None:
        super().reset(ctx)
        self.interface.params = self._params  # the kernel reads the action from these

    def decide(self, obs: Observation):
        if obs.tick >= self._next:
            self._next = (obs.tick // self.every + 1) * self.every
            vector = self.interface.observe(
                obs.time_s, obs.relay_xy, obs.heading, obs.node_xy, obs.csi, obs.csi_time_s, obs.rates_bps,
                obs.energy,
            )  # fmt: skip
            try:
                self.interface.set_action(self._fn(vector))
            except Exception:
                raise
            except BaseException as exc:  # not an Exception: the run fails all the same, in one line
                if not failure_of_policy_code(exc):
                    raise
                raise PolicyFailed(f"the policy raised {type(exc).__name__}: {exc}") from None
        return super().decide(obs)

    def summary(self) -> dict[str, float]:
        return {"decision_every_periods": float(self.every)}
