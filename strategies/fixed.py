"""Fixed cruise: the relay orbits a fixed circle at cruise speed, whatever the CSI says.

Guidance is a circular-orbit vector field (Nelson et al., "Vector field path following for
miniature air vehicles", IEEE T-RO 2007): at distance ``r`` from the centre of an orbit of radius
``R`` the desired course is the orbit tangent turned towards the circle by
``phi = atan(k (r - R) / R)``: tangent on the circle, nearly radial far from it, so the relay
joins the orbit from anywhere (including its centre) and stays on it.

In wind (docs/planners.md, "In wind") that course is the desired *ground* track: the kernel
turns it into the air-relative heading that flies it (``relaysim.kinematics.air_heading``, the
wind triangle) with the relay's wind estimate (``OwnField.wind_east_mps``, ``wind_north_mps``),
so the orbit is held over the ground. In still air (an estimate of exactly 0.0) the course is
returned as it is, untouched. Every period records ``station_error_m``, the relay's distance
from the orbit circle, ``|r - R|``; the run's mean goes into the summary
(``strategy_station_error_m``).
"""

import math
from enum import auto
from typing import ClassVar

import numpy as np

from relaysim.compiled import kernel
from relaysim.kinematics import air_heading
from relaysim.layout import Layout, OwnField
from relaysim.strategy import KernelStrategy, StrategyContext


class Param(Layout):
    """Slots of the kernel's ``params``: the orbit's centre, radius, sense (+1 anticlockwise, -1
    clockwise) and convergence gain; then the run's sums the kernel keeps (the sum of
    ``station_error_m`` and the number of decisions, for :meth:`FixedCruise.summary`; ``params``
    is the same array in both modes, so the sums are too)."""

    CX = auto()
    CY = auto()
    RADIUS = auto()
    SIGN = auto()
    GAIN = auto()
    STATION_SUM = auto()
    DECISIONS = auto()


class Info(Layout):
    """Slots of the kernel's ``info`` (the info keys, in order): ``r - R`` (signed, negative
    inside the circle) and ``|r - R|``, the distance from the orbit circle."""

    radial_error_m = auto()
    station_error_m = auto()


@kernel
def ground_track(dx: float, dy: float, we: float, wn: float, v: float) -> tuple[float, float]:
    """The air-relative heading that makes the ground track follow ``(dx, dy)`` in the wind
    estimate ``(we, wn)`` at airspeed ``v`` (``air_heading``; when the track cannot be flown, the
    heading it gives: into the crosswind). In still air (``we == wn == 0.0``) ``(dx, dy)``
    exactly as given: no arithmetic on that path, so still-air results are what they were; also
    when the estimate or the airspeed is not known (nan: an observation built by hand)."""
    if we == 0.0 and wn == 0.0:
        return dx, dy
    if not (math.isfinite(we) and math.isfinite(wn) and v > 0.0 and math.isfinite(v)):
        return dx, dy
    ax, ay, _ = air_heading(dx, dy, we, wn, v)
    return ax, ay


@kernel
def ground_course(hx: float, hy: float, we: float, wn: float, v: float) -> tuple[float, float]:
    """The direction the relay moves over the ground, ``v h + w``, flying the air-relative
    heading ``(hx, hy)`` at airspeed ``v`` in the wind estimate ``(we, wn)``; ``(hx, hy)`` itself
    in still air (exactly), when the estimate or the airspeed is not known (nan) and when the
    wind cancels the airspeed (no ground direction)."""
    if we == 0.0 and wn == 0.0:
        return hx, hy
    if not (math.isfinite(we) and math.isfinite(wn) and v > 0.0 and math.isfinite(v)):
        return hx, hy
    gx, gy = v * hx + we, v * hy + wn
    if gx == 0.0 and gy == 0.0:
        return hx, hy
    return gx, gy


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
    """The decision kernel (relaysim.contract's packed contract): params in :class:`Param` order.
    The orbit's course is the ground track wanted; the heading returned flies it in the wind."""
    p = params
    dx, dy, radial = orbit_direction(
        relay_xy, heading, p[Param.CX], p[Param.CY], p[Param.RADIUS], p[Param.SIGN], p[Param.GAIN]
    )
    station = abs(radial)
    info[Info.radial_error_m] = radial
    info[Info.station_error_m] = station
    p[Param.STATION_SUM] += station
    p[Param.DECISIONS] += 1.0
    we, wn = own[OwnField.wind_east_mps], own[OwnField.wind_north_mps]
    return ground_track(dx, dy, we, wn, own[OwnField.speed_mps])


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
        for key, value in (("radius_m", radius_m), ("convergence_gain", convergence_gain)):
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"{key} must be a positive number, got {value!r:.60}")
        if not isinstance(clockwise, bool):
            raise ValueError(f"clockwise must be true or false, got {clockwise!r:.60}")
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
        p[Param.STATION_SUM] = p[Param.DECISIONS] = 0.0
        return p

    def view_target(self) -> tuple[float, float] | None:
        """The orbit's centre, which the live view draws (docs/plugins.md); None before a run."""
        p = getattr(self, "_params", None)
        return None if p is None else (float(p[Param.CX]), float(p[Param.CY]))

    def summary(self) -> dict[str, float]:
        """``station_error_m``: the mean over the run's decisions of the distance from the orbit
        circle (the transit to the orbit included; nan before a run)."""
        p = getattr(self, "_params", None)
        n = 0.0 if p is None else float(p[Param.DECISIONS])
        return {"station_error_m": float(p[Param.STATION_SUM]) / n if n > 0 else math.nan}
