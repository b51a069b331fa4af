"""Fixed cruise: the relay orbits a fixed circle at cruise speed, whatever the CSI says.

Guidance is a Lyapunov vector field (Lawrence, Frew & Pisano 2003): the desired direction at
offset ``p`` from the centre, distance ``r``, orbit radius ``R`` is

    v = -(r^2 - R^2) p  +/-  2 r R J p,    J p = (-p_y, p_x)

(+ anticlockwise, - clockwise), which spirals onto the circle from anywhere and is tangent on it.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from relaysim._jit import kernel
from relaysim.strategy import Decision, Observation, StrategyContext


@kernel
def orbit_direction(
    relay_xy: np.ndarray, heading: np.ndarray, cx: float, cy: float, radius: float, sign: float
) -> tuple[float, float, float]:
    """(dx, dy, radial error) onto a circle of ``radius`` about ``(cx, cy)``; ``sign`` +1 is
    anticlockwise, -1 clockwise. At the exact centre the current heading is kept."""
    px, py = relay_xy[0] - cx, relay_xy[1] - cy
    r = math.sqrt(px * px + py * py)
    if r == 0.0:
        return heading[0], heading[1], -radius
    radial = -(r * r - radius * radius)
    tangential = sign * 2.0 * r * radius
    return radial * px - tangential * py, radial * py + tangential * px, r - radius


class FixedCruise:
    """Orbit a fixed circle (default: centred on the relay's start, 5 km radius)."""

    name: ClassVar[str] = "fixed"

    def __init__(
        self,
        radius_m: float = 5_000.0,
        center_xy_m: tuple[float, float] | None = None,
        clockwise: bool = False,
    ) -> None:
        if not (radius_m > 0 and math.isfinite(radius_m)):
            raise ValueError(f"radius_m must be a positive number, got {radius_m}")
        self.radius_m = float(radius_m)
        self.center_xy_m = None if center_xy_m is None else tuple(map(float, center_xy_m))
        self._sign = -1.0 if clockwise else 1.0
        self._cx = self._cy = 0.0

    def reset(self, ctx: StrategyContext) -> None:
        center = ctx.relay_start_xy_m if self.center_xy_m is None else self.center_xy_m
        self._cx, self._cy = float(center[0]), float(center[1])

    def decide(self, obs: Observation) -> Decision:
        dx, dy, err = orbit_direction(
            obs.relay_xy, obs.heading, self._cx, self._cy, self.radius_m, self._sign
        )
        return Decision((dx, dy), {"radial_error_m": err})
