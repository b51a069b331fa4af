"""static-best: an oracle reference for static placements, not a deployable planner.

It knows the mission UAVs' paths for the whole run in advance (``ctx.oracle``, which only a
strategy that sets ``wants_oracle`` receives), picks the orbit centre ``q`` that maximises the
time average, over the run, of the objective evaluated on the mean channel (no fading)

    J(q) = mean_t  M(C(h_0(q, t)), ..., C(h_n(q, t))),   M = psi | flow | fair (docs/model.md)

with ``h_i`` the channel model's predicted CSI (the relay at the scenario's start altitude: with
the energy model on the relay's altitude is not known in advance) and ``C`` the rate table (0
beyond range D), and
then flies there from the scenario's start under the same kinematics as every strategy and
orbits it like ``fixed`` (in wind, over the ground: ``fixed``'s wind-corrected heading; J is the
channel's, which the wind does not change). The search: a coarse grid over the box that holds
every node's path (and the start), then Nelder-Mead (scipy) from the best few grid points on J plus a small
continuous tie-breaker (J is piecewise constant): strategies/static_search.py, shared with
``learn-static``. The transit to the centre is not in J; the
predicted J and the centre go into the run summary (``strategy_center_x_m``, ``strategy_center_y_m``,
``strategy_predicted_bps``), with ``fixed``'s mean distance from the orbit circle
(``strategy_station_error_m``, the transit included).

It answers "how good is the best orbit you could have parked, had you known the future?": an
upper reference for static placements, against which a planner's gain means tracking, not
relocation.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from relaysim.strategy import StrategyContext

from .fixed import FixedCruise
from .planning import OBJECTIVES
from .static_search import search_center, time_average

#: Sampling finer than a millisecond changes nothing (the nodes move millimetres in it), and
#: the positions sampled are held in memory: at most MAX_POSITIONS node positions (80 MB); the
#: candidate centres are evaluated in chunks (static_search.MAX_CHUNK).
MIN_SAMPLE_EVERY_S = 1e-3
MAX_POSITIONS = 5_000_000


class StaticBest(FixedCruise):
    """Oracle: orbit the best static centre for the run, known in advance (a reference, not a planner)."""

    name: ClassVar[str] = "static-best"
    wants_oracle: ClassVar[bool] = True

    def __init__(
        self,
        objective: str = "psi",
        radius_m: float = 5_000.0,
        sample_every_s: float = 10.0,
        grid: int = 41,
        convergence_gain: float = 4.0,
    ) -> None:
        if objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
        if not (sample_every_s >= MIN_SAMPLE_EVERY_S and math.isfinite(sample_every_s)):
            raise ValueError(
                f"sample_every_s must be a number >= {MIN_SAMPLE_EVERY_S} s, got {sample_every_s}"
            )
        if not (isinstance(grid, int) and 3 <= grid <= 401):
            raise ValueError(f"grid must be an integer from 3 to 401, got {grid!r}")
        super().__init__(radius_m=radius_m, convergence_gain=convergence_gain)
        self.objective = objective
        self.sample_every_s = float(sample_every_s)
        self.grid = grid
        self.center = (math.nan, math.nan)
        self.predicted = math.nan

    def setup(self, ctx: StrategyContext) -> np.ndarray:
        if ctx.oracle is None:
            raise ValueError("static-best needs the oracle (ctx.oracle), which the engine gives it")
        self.center, self.predicted = self.best_center(ctx)
        self.center_xy_m = self.center
        return super().setup(ctx)

    def average(self, ctx: StrategyContext, q: np.ndarray, node_xy: np.ndarray) -> np.ndarray:
        """J at candidate centres ``q`` (m, 2) over node positions ``node_xy`` (T, n+1, 2), the
        relay at the scenario's (start) altitude: an oracle of a static orbit does not plan its
        altitude."""
        altitude = ctx.channel.relay_altitude_m
        return time_average(ctx.channel, ctx.rate_table, self.objective, q, node_xy, altitude)

    def best_center(self, ctx: StrategyContext) -> tuple[tuple[float, float], float]:
        """(centre, predicted J there)."""
        assert ctx.oracle is not None
        duration, nodes = ctx.oracle.duration_s, len(ctx.node_ids)
        count = max(2, int(duration / self.sample_every_s) + 1)
        if count * nodes > MAX_POSITIONS:
            least = duration * nodes / (MAX_POSITIONS - nodes)
            unit = 10.0 ** (math.floor(math.log10(least)) - 2)  # rounded up to 3 significant digits
            raise ValueError(
                f"sample_every_s = {self.sample_every_s} would sample {nodes} nodes {count:,} times over the "
                f"run's {duration:g} s, more than {MAX_POSITIONS:,} positions: use sample_every_s >= "
                f"{math.ceil(least / unit) * unit:.3g}"
            )
        times = np.linspace(0.0, duration, count)
        node_xy = ctx.oracle.positions(times)  # (T, n+1, 2)
        return search_center(lambda q, xy: self.average(ctx, q, xy), node_xy, ctx.relay_start_xy_m, self.grid)

    def summary(self) -> dict[str, float]:
        return {
            "center_x_m": self.center[0],
            "center_y_m": self.center[1],
            "predicted_bps": self.predicted,
            **super().summary(),
        }
