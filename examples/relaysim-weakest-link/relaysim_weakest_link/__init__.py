"""An example third-party relaysim strategy (see docs/plugins.md in relaysim)."""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from relaysim.strategy import Decision, Observation, StrategyContext


class WeakestLink:
    """Fly towards the node whose reported CSI is weakest, unless it is within `deadband_m`."""

    name: ClassVar[str] = "weakest-link"

    def __init__(self, deadband_m: float = 1000.0) -> None:
        if not deadband_m >= 0:
            raise ValueError(f"deadband_m must be >= 0, got {deadband_m}")
        self.deadband_m = float(deadband_m)

    def reset(self, ctx: StrategyContext) -> None:
        self._node_ids = ctx.node_ids

    def decide(self, obs: Observation) -> Decision:
        i = int(np.argmin(obs.csi))
        dx = obs.node_xy[i, 0] - obs.relay_xy[0]
        dy = obs.node_xy[i, 1] - obs.relay_xy[1]
        if math.hypot(dx, dy) <= self.deadband_m:
            dx, dy = obs.heading[0], obs.heading[1]
        return Decision((float(dx), float(dy)), {"target": float(i)})
