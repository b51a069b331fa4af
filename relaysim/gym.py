"""A Gymnasium environment of the relay: reinforcement-learning agents as relay strategies.

``import relaysim.gym`` registers ``relaysim/Relay-v0`` and the benchmark suite's environments
(:data:`SUITE`: ``relaysim/PaperS2-v0`` and others, with defaults for learning; ``relaysim envs``
lists them) (Gymnasium 1.x style; needs the ``[rl]`` extra)::

    import gymnasium as gym
    import relaysim.gym  # noqa: F401 - registers relaysim/Relay-v0

    env = gym.make("relaysim/Relay-v0", scenario="paper-s2", decision_every_periods=100, reward="psi")

The same engine as every run, not a second simulator: one :meth:`RelayEnv.step` runs
``decision_every_periods`` control periods of the normal engine (compiled, fused mode) with the
action held, so CSI latency, loss and error, the turn limit and the energy model apply as in any
run. ``reset(seed=s)`` gives the same fading, CSI errors and losses as ``relaysim run --seed s``
(common random numbers), so an agent's evaluation is paired with every other strategy's. The
observation and action are :mod:`relaysim.agent`'s (documented there and in docs/rl.md); the
reward is the mean over the step of ``psi``, ``flow`` or ``fair`` (docs/model.md), minus
``energy_penalty`` times the mean electrical power in kW. ``terminated``: the relay was lost
(below its floor altitude, energy on); ``truncated``: the scenario's duration is over (and
``max_episode_steps`` when given to ``gymnasium.make``). Nothing is written to disk.

``render_mode``: None (the default: nothing drawn) or ``"ansi"`` (``render()`` returns a line of
text: the time, the relay's position and heading, and its energy state). An environment can be
pickled or deep-copied (to send it to another process, say): the copy has the configuration and
the random generator of the original, not its episode, so ``reset()`` it first; after
``reset(seed=s)`` it gives exactly the original's observations.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import simpy
from gymnasium import spaces

from relaysim.agent import Interface, action_size, observation_names, real_number, whole_number
from relaysim.compiled import bind
from relaysim.engine import processes as P
from relaysim.engine.decision import bind_decision
from relaysim.engine.period import run_stretch
from relaysim.engine.run import make_context, with_run_settings
from relaysim.engine.state import totals
from relaysim.engine.world import World
from relaysim.errors import ScenarioError
from relaysim.layout import LinkField, RelaySlot, Sum, VehSlot
from relaysim.loading import (
    check_strategy_names,
    find_scenario,
    load_scenario,
    scenario_from_dict,
    set_values,
)
from relaysim.scenario import Scenario
from relaysim.strategy import ENERGY_FIELDS

ENV_ID = "relaysim/Relay-v0"
REWARDS = ("psi", "flow", "fair")


class _NoRecord:
    """The environment records nothing: training runs millions of steps."""

    def start_columns(self, keys) -> None:
        pass

    def append(self, trace, links, keys) -> None:
        pass


def _scenario(scenario: str | Path | Scenario, overrides: Mapping[str, Any]) -> Scenario:
    """The scenario (a bundled name, a file or a model) with ``overrides`` (``--set`` keys with
    Python values)."""
    if not isinstance(scenario, Scenario):
        return load_scenario(find_scenario(str(scenario)), values=overrides)
    doc = scenario.model_dump()
    set_values(doc, overrides)
    check_strategy_names(doc, "overrides")
    return scenario_from_dict(doc)


class RelayEnv(gymnasium.Env):
    """The relay as a Gymnasium environment (module docstring)."""

    #: "ansi" frames are text and have no timing; render_fps is there for Gymnasium's checker.
    metadata = {"render_modes": ["ansi"], "render_fps": 1}

    def __init__(
        self,
        scenario: str | Path | Scenario = "paper-s2",
        decision_every_periods: int = 100,
        reward: str = "psi",
        overrides: dict[str, Any] | None = None,
        energy_penalty: float = 0.0,
        climb_scale_mps: float = 2.0,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or 'ansi' (text; the environment draws no pictures), "
                f"got {render_mode!r:.60}"
            )
        if reward not in REWARDS:
            raise ValueError(f"reward must be one of {', '.join(REWARDS)}, got {reward!r}")
        every = whole_number(decision_every_periods, "decision_every_periods")
        penalty = real_number(energy_penalty, "energy_penalty", low=0.0)
        climb_scale = real_number(climb_scale_mps, "climb_scale_mps", low=0.0, strict=True)
        if overrides is not None and not isinstance(overrides, Mapping):
            raise ValueError(
                f"overrides must be a mapping of --set keys to values, got {type(overrides).__name__}"
            )
        try:
            base = _scenario(scenario, {"record.every_periods": 10**12, **(overrides or {})})
        except ScenarioError as exc:
            raise ValueError(str(exc)) from None
        self.scenario = base
        self.render_mode = render_mode
        self.every = every
        self.climb_scale_mps = climb_scale
        self.reward_kind = reward
        self._total = {"psi": Sum.achieved, "flow": Sum.flow, "fair": Sum.fair}[reward]  # in totals()
        self.energy_penalty = penalty
        self.interface = Interface(make_context(base), climb_scale)
        energy_on = self.interface.energy_on
        size = self.interface.size
        low, high = self.interface.low, self.interface.high
        self.observation_space = spaces.Box(low, high, shape=(size,), dtype=np.float32)
        n_act = action_size(energy_on)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(n_act,), dtype=np.float32)
        self.observation_names = observation_names(base.node_ids, energy_on)
        self._decide = bind_decision(_act_kernel(), "relaysim-gym")
        self._sim: simpy.Environment | None = None
        self._seed: int | None = None
        self._k = 0  # the tick the environment waits at
        self._done = False

    # Gymnasium API ---------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is None:
            seed = int(self.np_random.integers(0, 2**63 - 1))
        self._seed = seed
        s = with_run_settings(self.scenario, None, seed)
        self._periods = s.duration.control_periods
        self.interface.set_action(np.zeros(self.action_space.shape or (1,)))  # no action yet: straight on
        params = self.interface.params
        world = World(s, decide=self._decide, params=params, info_size=0)
        self.world = world
        sim = simpy.Environment()
        self._sim = sim
        self._pause = P.Pause(sim, self.every)
        runner = bind(run_stretch, world.state, 0, 0, False, False)
        sim.process(P.motion(sim, world, self._periods, None, None))
        self._ctrl = sim.process(P.control(sim, world, runner, self._periods, _NoRecord(), (), "relaysim-gym",
                                           self._pause))  # fmt: skip
        self._done = False
        self._advance()
        return self._observation(), self._info()

    def step(self, action):
        if self._sim is None:
            raise RuntimeError("call reset() before step()")
        if self._done:
            raise RuntimeError("the episode is over (terminated or truncated): call reset()")
        self.interface.set_action(action)
        before = totals(self.world.state)
        used = self.world.veh[VehSlot.USED]
        k0 = self._k
        self._pause.resume()
        self._advance()
        periods = max(1, self._k - k0)
        after = totals(self.world.state)
        i = self._total
        reward = (after[i] - before[i]) / periods
        if self.energy_penalty and self.interface.energy_on:
            watts = (self.world.veh[VehSlot.USED] - used) / (periods * self.scenario.control_period_s)
            reward -= self.energy_penalty * watts / 1000.0
        terminated = self.world.lost_after is not None
        truncated = not terminated and self._k >= self._periods
        self._done = terminated or truncated
        return self._observation(), float(reward), terminated, truncated, self._info()

    def render(self) -> str | None:
        """With ``render_mode="ansi"``, the state after the latest step as a line of text."""
        if self.render_mode is None:
            return None
        if self._sim is None:
            return "relaysim/Relay-v0: not reset yet"
        w = self.world
        relay = w.relay
        t_s = self._k * w.dt_us / 1e6
        # As relay.start_heading_deg.
        heading = math.degrees(math.atan2(relay[RelaySlot.HY], relay[RelaySlot.HX])) % 360.0
        line = (
            f"t {t_s:.2f} s (period {self._k}): relay at ({relay[RelaySlot.X] / 1000:.3f}, "
            f"{relay[RelaySlot.Y] / 1000:.3f}) km, "
            f"heading {heading:.1f} deg"
        )
        if self.interface.energy_on:
            e = dict(zip(ENERGY_FIELDS, w.eobs[: len(ENERGY_FIELDS)].tolist(), strict=True))
            line += (
                f", altitude {e['altitude_m']:.1f} m, speed {e['speed_mps']:.2f} m/s, state of charge "
                f"{e['soc']:.4f}, solar {e['solar_w']:.1f} W, electrical {e['electrical_w']:.1f} W"
            )
        return line

    # Copies ----------------------------------------------------------------------------------

    def __getstate__(self) -> dict[str, Any]:
        # NOTE: the compiled parts (the bound decision kernel, the engine's state) and the SimPy
        # processes cannot be pickled: keep what builds them and the generator, not the episode.
        args = {
            "scenario": self.scenario,
            "decision_every_periods": self.every,
            "reward": self.reward_kind,
            "energy_penalty": self.energy_penalty,
            "climb_scale_mps": self.climb_scale_mps,
            "render_mode": self.render_mode,
        }
        kept = {k: v for k, v in self.__dict__.items() if k in ("spec", "_np_random", "_np_random_seed")}
        return {"args": args, "kept": kept}

    def __setstate__(self, state: dict[str, Any]) -> None:
        RelayEnv.__init__(self, **state["args"])
        self.__dict__.update(state["kept"])

    # The engine ------------------------------------------------------------------------------

    def _advance(self) -> None:
        """Run the engine until the control process waits for the next action, or ends."""
        sim = self._sim
        assert sim is not None
        reached = self._pause.reached  # also succeeds when the run ends (the relay lost, or time)
        step = sim.step
        while not reached.triggered:  # NOTE: cheaper than sim.run(until=...) for a few events
            step()
        self._k = int(reached.value)  # type: ignore[arg-type]

    def _observation(self) -> np.ndarray:
        w = self.world
        relay, links = w.relay, w.links
        t_s = self._k * w.dt_us / 1e6
        return self.interface.observe(
            t_s, relay[RelaySlot.X : RelaySlot.Y + 1], relay[RelaySlot.HX : RelaySlot.HY + 1], w.node_rep,
            links[LinkField.csi], links[LinkField.csi_time_s], links[LinkField.rates_bps], w.eobs,
        )  # fmt: skip

    def _info(self) -> dict[str, Any]:
        return {"tick": self._k, "seed": self._seed}


def _act_kernel():
    from relaysim.agent import act

    return act


@dataclass(frozen=True, slots=True)
class SuiteEntry:
    """One environment of the benchmark suite: a bundled scenario with defaults for learning
    (docs/rl.md, "The benchmark suite")."""

    id: str
    scenario: str
    #: 10-second steps: the relay needs hours to reach its best orbit, and PPO's credit
    #: assignment reaches about 1 / (1 - gamma) steps (1,000 at gamma 0.999).
    decision_every_periods: int = 1000
    #: Periods per episode (2,000 steps of 10 s); None: the scenario's whole duration.
    episode_periods: int | None = 2_000_000
    reward: str = "psi"

    @property
    def kwargs(self) -> dict[str, Any]:
        """``gymnasium.make``'s keyword arguments for this entry."""
        overrides = {} if self.episode_periods is None else {"duration.control_periods": self.episode_periods}
        return {"scenario": self.scenario, "decision_every_periods": self.decision_every_periods,
                "reward": self.reward, "overrides": overrides}  # fmt: skip


#: The benchmark suite: one environment per paper scenario, the solar day, wind and P.528.
SUITE = (
    SuiteEntry("relaysim/PaperS1-v0", "paper-s1", episode_periods=None),  # 1,600,000 periods
    SuiteEntry("relaysim/PaperS2-v0", "paper-s2"),
    SuiteEntry("relaysim/PaperS3-v0", "paper-s3"),
    SuiteEntry("relaysim/PaperS2Wind-v0", "paper-s2-wind"),
    SuiteEntry("relaysim/PaperS2P528-v0", "paper-s2-p528"),
    SuiteEntry("relaysim/Solar24hSummer-v0", "solar-24h-summer", episode_periods=None),  # one day
)


def register() -> None:
    """Register ``relaysim/Relay-v0`` and the suite's environments (idempotent; done when this
    module is imported). The environments end their episodes themselves (``truncated`` at the
    scenario's duration), so no time limit is registered."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="relaysim.gym:RelayEnv")
    for entry in SUITE:
        if entry.id not in gymnasium.registry:
            gymnasium.register(id=entry.id, entry_point="relaysim.gym:RelayEnv", kwargs=entry.kwargs)


register()
