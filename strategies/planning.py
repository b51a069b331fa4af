"""Shared pieces of the model-based planners (PSO, Tabu, RUSA, IA): the objective and the flight.

Every planner, each ``replan_every_periods`` control periods, searches candidate relay positions
``q`` for the objective

    psi(q) = sum_i w_i C(h_i(q)) + eps * sum_i log2(1 + h_i(q))

with ``h_i(q)`` the channel model's predicted CSI (``ctx.channel.predict``, no fading) for the
latest reported node positions and the relay at its current altitude (``obs.altitude_m`` with the
energy model on; the scenario's, constant, otherwise), ``C`` the rate table (0 beyond range D)
and a small continuous tie-breaker, because psi itself is piecewise constant. ``objective: flow``
or ``fair`` replaces the weighted sum by the end-to-end metric of the predicted rates
(docs/model.md; unweighted; IA's smooth surrogate stays psi-like, its plans are scored on the
objective). The search region is the disk the relay can reach within ``horizon_s`` at cruise
speed. Between plans the relay flies towards the chosen target (a compiled kernel, so fused mode
runs the flight in the compiled loop and calls Python only for the plans); the engine applies
the same turn-rate limit as for CAPF. Each decision records the number of objective evaluations and its
wall time.
"""

from __future__ import annotations

import math
import time
from typing import ClassVar

import numpy as np

from relaysim.compiled import kernel
from relaysim.strategy import KernelStrategy, Observation, StrategyContext

INFO_KEYS = ("target_x_m", "target_y_m", "evals", "decision_s", "objective")

#: What a planner may maximise (docs/model.md): psi (eq. 10, weighted), or the end-to-end flow
#: or max-min fair total.
OBJECTIVES = ("psi", "flow", "fair")

#: Bounds on what one decision may cost, so that a file cannot ask a planner for more memory or
#: time than a machine has (docs/planners.md, "Bounds"): candidate positions evaluated in one
#: decision, and in one batch (an array of batch x (n+1) distances, n at most 1000).
MAX_EVALUATIONS = 10**7
MAX_BATCH = 10_000
#: Longest search horizon (and IA waypoint spacing): 11.6 days of flight.
MAX_HORIZON_S = 1e6
#: At most the scenario's longest run (relaysim.scenario.MAX_CONTROL_PERIODS).
MAX_PERIODS = 10**12


def whole(value, name: str, low: int, high: int) -> int:
    """``value`` as a whole number in ``[low, high]`` (not a bool), or ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or not low <= value <= high:
        raise ValueError(f"{name} must be a whole number from {low} to {high:,}, got {value!r:.60}")
    return int(value)


def real(value, name: str, low: float, high: float, *, open_low: bool = True) -> float:
    """``value`` as a finite number in ``(low, high]`` (``[low, high]`` unless ``open_low``; not
    a bool), or ValueError naming ``name``."""
    ok = not isinstance(value, bool) and isinstance(value, int | float | np.integer | np.floating)
    x = float(value) if ok and abs(value) <= 1e308 else math.nan
    if not ((x > low if open_low else x >= low) and x <= high):
        interval = f"{'(' if open_low else '['}{low:g}, {high:g}]"
        raise ValueError(f"{name} must be a number in {interval}, got {value!r:.60}")
    return x


def evaluations(name: str, count: int, what: str) -> None:
    """ValueError unless one decision's ``count`` evaluations are at most MAX_EVALUATIONS."""
    if count > MAX_EVALUATIONS:
        raise ValueError(
            f"{name}: {what} = {count:,} candidate positions a decision, more than {MAX_EVALUATIONS:,}"
        )


def metric(rates: np.ndarray, objective: str) -> np.ndarray:
    """psi, flow or fair of rates ``(..., n+1)`` (link 0 the ground station), unweighted."""
    if objective == "psi":
        return rates.sum(axis=-1)
    c0, uavs = rates[..., 0], rates[..., 1:]
    if objective == "flow":
        return np.minimum(c0, uavs.sum(axis=-1))
    n = uavs.shape[-1]
    return n * np.minimum(c0 / n, uavs.min(axis=-1))


def prediction_altitude(ctx: StrategyContext, obs: Observation) -> float:
    """The relay altitude a planner predicts the channel at: the relay's current one
    (``obs.altitude_m``) when the energy model is on and the observation carries it; the
    scenario's otherwise (the relay's constant altitude when the energy model is off)."""
    if ctx.energy is not None:
        z = obs.altitude_m
        if math.isfinite(z):
            return z
    return ctx.channel.relay_altitude_m


class Objective:
    """The objective at a batch of candidate positions, counting evaluations: weighted psi (the
    default), or the unweighted end-to-end ``flow`` or ``fair``, plus the tie-breaker. The
    channel is predicted for a relay at ``altitude_m`` (default: the scenario's altitude)."""

    def __init__(
        self,
        ctx: StrategyContext,
        node_xy: np.ndarray,
        weights: np.ndarray,
        eps: float,
        objective: str = "psi",
        altitude_m: float | None = None,
    ) -> None:
        self.channel = ctx.channel
        self.table = ctx.rate_table
        self.node_xy = np.array(node_xy, dtype=np.float64)
        self.weights = np.asarray(weights, dtype=np.float64)
        self.eps = eps
        self.objective = objective
        self.altitude_m = ctx.channel.relay_altitude_m if altitude_m is None else float(altitude_m)
        self.evals = 0

    def predict(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(mean CSI, 3-D distance) of every link, shape (m, n+1), for relay positions ``q``
        (m, 2) at the objective's altitude (not counted as evaluations)."""
        return self.channel.predict(np.atleast_2d(q), self.node_xy, self.altitude_m)

    def __call__(self, q: np.ndarray) -> np.ndarray:
        q = np.atleast_2d(q)
        h, d = self.predict(q)  # (m, n+1)
        rates = self.table.rate(h) * (d <= self.channel.range_m)
        self.evals += len(q)
        value = (
            (rates * self.weights).sum(axis=1) if self.objective == "psi" else metric(rates, self.objective)
        )
        return value + self.eps * np.log2(1.0 + h).sum(axis=1)


def clip_to_disk(q: np.ndarray, center: np.ndarray, radius: float) -> np.ndarray:
    """Project points onto the disk of ``radius`` about ``center``."""
    rel = q - center
    r = np.hypot(rel[..., 0], rel[..., 1])
    scale = np.where(r > radius, radius / np.maximum(r, 1e-300), 1.0)
    return center + rel * scale[..., None]


@kernel
def fly_to_target(t_s, relay_xy, heading, node_xy, links, own, params, info, command):
    """The flight between plans (packed contract): towards the target ``params[0:2]``; the
    current heading once it is (almost) there, within 1 m."""
    dx = params[0] - relay_xy[0]
    dy = params[1] - relay_xy[1]
    if dx * dx + dy * dy < 1.0:
        return heading[0], heading[1]
    return dx, dy


class ModelBasedPlanner(KernelStrategy):
    """Base of the built-in model-based planners: they think slowly and fly fast. The search
    runs in Python as the strategy's replan step (``relaysim.strategy.KernelStrategy.replan``) at
    the first decision and then every ``replan_every_periods`` periods; between plans the
    compiled kernel :func:`fly_to_target` flies towards the target, in both modes (fused mode
    runs it in the compiled loop and stops only for the plans).

    Subclasses implement ``search(objective, center, radius, obs) -> target`` (and may use
    ``self.ctx``, ``self.rng`` and ``self._target``, the previous plan); the objective counts its
    own evaluations.
    """

    name: ClassVar[str] = "planner"
    kernel = fly_to_target
    info_keys = INFO_KEYS
    wall_clock_info: ClassVar[tuple[str, ...]] = ("decision_s",)  # timing: not repeatable (testing.py)

    def __init__(
        self,
        replan_every_periods: int = 100,
        horizon_s: float = 6000.0,
        eps: float = 1e-3,
        objective: str = "psi",
    ) -> None:
        if objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
        self.objective = objective
        self.replan_every_periods = whole(replan_every_periods, "replan_every_periods", 1, MAX_PERIODS)
        self.horizon_s = real(horizon_s, "horizon_s", 0.0, MAX_HORIZON_S)
        if not (eps >= 0 and math.isfinite(eps)):
            raise ValueError(f"eps must be a non-negative number, got {eps}")
        self.eps = float(eps)

    def reset(self, ctx: StrategyContext) -> None:
        self.ctx = ctx
        self.rng = ctx.rng
        self.radius_m = ctx.relay_speed_mps * self.horizon_s
        self._target: np.ndarray | None = None
        super().reset(ctx)

    def setup(self, ctx: StrategyContext) -> np.ndarray:
        return np.full(2, np.nan)  # the target: set by the first plan, before the first decision

    def objective_for(self, obs: Observation) -> Objective:
        """The objective a decision on ``obs`` searches: the latest reported node positions, the
        relay at :func:`prediction_altitude`."""
        altitude = prediction_altitude(self.ctx, obs)
        return Objective(self.ctx, obs.node_xy, self.ctx.weights, self.eps, self.objective, altitude)

    def plan(self, obs: Observation) -> tuple[np.ndarray, int, float]:
        """(target, objective evaluations, objective at target) for this observation."""
        objective = self.objective_for(obs)
        center = np.array(obs.relay_xy, dtype=np.float64)
        target = np.asarray(self.search(objective, center, self.radius_m, obs), dtype=np.float64)
        evals = objective.evals
        value = float(objective(target)[0])
        return target, evals, value

    def search(self, objective: Objective, center: np.ndarray, radius: float, obs: Observation):
        raise NotImplementedError

    def replan(self, obs: Observation) -> None:
        started = time.perf_counter()
        self._target, evals, value = self.plan(obs)
        info = self.info.array
        info[2], info[3], info[4] = evals, time.perf_counter() - started, value
        info[0], info[1] = self._target
        self.params[0], self.params[1] = self._target
