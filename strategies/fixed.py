"""Fixed cruise: the relay orbits a fixed circle at cruise speed, whatever the CSI says.

Guidance is a circular-orbit vector field (Nelson et al., "Vector field path following for
miniature air vehicles", IEEE T-RO 2007): at distance ``r`` from the centre of an orbit of radius
``R`` the desired course is the orbit tangent turned towards the circle by
``phi = atan(k (r - R) / R)``: tangent on the circle, nearly radial far from it, so the relay
joins the orbit from anywhere (including its centre) and stays on it.
"""

import math
from enum import auto
from typing import ClassVar

import numpy as np

from relaysim.compiled import kernel
from relaysim.layout import Layout
from relaysim.strategy import KernelStrategy, StrategyContext


class Param(Layout):
    """Slots of the kernel's ``params``: the orbit's centre, radius, sense (+1 anticlockwise, -1
    clockwise) and convergence gain."""

    CX = auto()
    CY = auto()
    RADIUS = auto()
    SIGN = auto()
    GAIN = auto()


class Info(Layout):
    """Slots of the kernel's ``info`` (the info keys, in order)."""

    radial_error_m = auto()


@kernel
def orbit_direction(
    relay_xy: np.ndarray,
    heading: np.ndarray,
    cx: float,
    cy: float,
    radius: float,
    sign: float,
    gain: float,
) -> tuple[float, float, float]:
    """(dx, dy, radial error) onto a circle of ``radius`` about ``(cx, cy)``; ``sign`` +1 is
    anticlockwise, -1 clockwise. At the exact centre the current heading is kept."""
    px, py = relay_xy[0] - cx, relay_xy[1] - cy
    r = math.sqrt(px * px + py * py)
    if r == 0.0:
        return heading[0], heading[1], -radius
    ux, uy = px / r, py / r  # outward radial unit vector
    tx, ty = -sign * uy, sign * ux  # tangent in the direction of travel
    phi = math.atan(gain * (r - radius) / radius)
    c, s = math.cos(phi), math.sin(phi)
    return c * tx - s * ux, c * ty - s * uy, r - radius


@kernel
def fixed_fused(
    t_s: float,
    relay_xy: np.ndarray,
    heading: np.ndarray,
    node_xy: np.ndarray,
    links: np.ndarray,
    own: np.ndarray,
    params: np.ndarray,
    info: np.ndarray,
    command: np.ndarray,
) -> tuple[float, float]:
    """The decision kernel (relaysim.contract's packed contract): params in :class:`Param` order."""
    p = params
    dx, dy, info[Info.radial_error_m] = orbit_direction(
        relay_xy, heading, p[Param.CX], p[Param.CY], p[Param.RADIUS], p[Param.SIGN], p[Param.GAIN]
    )
    return dx, dy


class FixedCruise(KernelStrategy):
    """Orbit a fixed circle (default: centred on the relay's start, 5 km radius)."""

    name: ClassVar[str] = "fixed"
    kernel = fixed_fused
    info_keys = Info.names()

    def __init__(
        self,
        radius_m: float = 5_000.0,
        center_xy_m: tuple[float, float] | None = None,
        clockwise: bool = False,
        convergence_gain: float = 4.0,
    ) -> None:
        if not (radius_m > 0 and math.isfinite(radius_m)):
            raise ValueError(f"radius_m must be a positive number, got {radius_m}")
        self.radius_m = float(radius_m)
        self.center_xy_m = None if center_xy_m is None else tuple(map(float, center_xy_m))
        if not (convergence_gain > 0 and math.isfinite(convergence_gain)):
            raise ValueError(f"convergence_gain must be a positive number, got {convergence_gain}")
        self.convergence_gain = float(convergence_gain)
        self._sign = -1.0 if clockwise else 1.0

    def setup(self, ctx: StrategyContext) -> np.ndarray:
        center = ctx.relay_start_xy_m if self.center_xy_m is None else self.center_xy_m
        p = np.empty(len(Param))
        p[Param.CX], p[Param.CY] = float(center[0]), float(center[1])
        p[Param.RADIUS], p[Param.SIGN], p[Param.GAIN] = self.radius_m, self._sign, self.convergence_gain
        return p
