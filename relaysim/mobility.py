"""Mission-UAV paths: closed loops flown at constant speed, exact by arc length.

Every path answers ``positions(t)`` for an array of times (seconds) with an ``(len(t), 2)`` array
of horizontal positions in metres, and ``loop_period_s``, the time of one lap. The arc length
flown by time ``t`` is ``s = (phase * L + speed * t) mod L``; positions are found on the exact
geometry (a circle by angle, a polyline by its cumulative segment lengths), so no error
accumulates however long the run.

A mission area may migrate: :class:`Drifting` translates a path's whole shape at a constant ground
velocity, ``positions(t) = base.positions(t) + drift * t`` (the scenario's ``drift_mps``). Paths
without it are the bare shapes, computed exactly as before the option existed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from relaysim.compiled import kernel


@kernel
def circle_positions(
    t_s: np.ndarray,
    cx: float,
    cy: float,
    radius: float,
    period_s: float,
    phase: float,
    sign: float,
    out: np.ndarray,
) -> None:
    """Positions on a circle at times ``t_s`` into ``out`` (len(t), 2); ``sign`` -1 is clockwise."""
    for k in range(t_s.shape[0]):
        turns = (phase + t_s[k] / period_s) % 1.0
        angle = 2.0 * math.pi * turns * sign
        out[k, 0] = cx + radius * math.cos(angle)
        out[k, 1] = cy + radius * math.sin(angle)


@kernel
def polyline_positions(
    t_s: np.ndarray, vertices: np.ndarray, cum: np.ndarray, speed: float, phase: float, out: np.ndarray
) -> None:
    """Positions on a closed polyline (cumulative lengths ``cum``) at times ``t_s`` into ``out``."""
    n = vertices.shape[0]
    length = cum[n]
    seg = 0
    for k in range(t_s.shape[0]):
        s = (phase * length + speed * t_s[k]) % length
        if not (cum[seg] <= s < cum[seg + 1]):  # times are usually ascending: rarely searched
            seg = min(max(np.searchsorted(cum, s, side="right") - 1, 0), n - 1)
        nxt = (seg + 1) % n
        frac = (s - cum[seg]) / (cum[seg + 1] - cum[seg])
        out[k, 0] = vertices[seg, 0] + (vertices[nxt, 0] - vertices[seg, 0]) * frac
        out[k, 1] = vertices[seg, 1] + (vertices[nxt, 1] - vertices[seg, 1]) * frac


@dataclass(frozen=True, slots=True)
class Circle:
    """A circle flown at constant speed; phase 0 is the easternmost point (angle 0)."""

    center_xy_m: tuple[float, float]
    radius_m: float
    speed_mps: float
    clockwise: bool = False
    start_phase: float = 0.0  # fraction of a lap, in [0, 1)

    @property
    def length_m(self) -> float:
        return 2.0 * math.pi * self.radius_m

    @property
    def loop_period_s(self) -> float:
        return self.length_m / self.speed_mps

    def positions(self, t_s: np.ndarray) -> np.ndarray:
        t = np.ascontiguousarray(t_s, dtype=np.float64)
        out = np.empty((t.size, 2))
        circle_positions(
            t.reshape(-1),
            float(self.center_xy_m[0]),
            float(self.center_xy_m[1]),
            float(self.radius_m),
            self.loop_period_s,
            float(self.start_phase),
            -1.0 if self.clockwise else 1.0,
            out,
        )
        return out.reshape(t.shape + (2,))


@dataclass(frozen=True, slots=True)
class Polyline:
    """A closed polyline through ``vertices_m`` (the last joins the first), at constant speed.

    Phase 0 is the first vertex; the loop is flown in the order the vertices are given.
    """

    vertices_m: tuple[tuple[float, float], ...]
    speed_mps: float
    start_phase: float = 0.0
    _v: np.ndarray = field(init=False, repr=False, compare=False)
    _cum: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices_m, dtype=np.float64)
        seg = np.roll(v, -1, axis=0) - v
        object.__setattr__(self, "_v", v)
        object.__setattr__(self, "_cum", np.concatenate(([0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1])))))

    def _geometry(self) -> tuple[np.ndarray, np.ndarray]:
        return self._v, self._cum

    @property
    def length_m(self) -> float:
        return float(self._geometry()[1][-1])

    @property
    def loop_period_s(self) -> float:
        return self.length_m / self.speed_mps

    def positions(self, t_s: np.ndarray) -> np.ndarray:
        t = np.ascontiguousarray(t_s, dtype=np.float64)
        v, cum = self._geometry()
        out = np.empty((t.size, 2))
        polyline_positions(t.reshape(-1), v, cum, float(self.speed_mps), float(self.start_phase), out)
        return out.reshape(t.shape + (2,))


def rectangle(
    center_xy_m: tuple[float, float],
    size_m: tuple[float, float],
    speed_mps: float,
    clockwise: bool = False,
    start_phase: float = 0.0,
) -> Polyline:
    """An axis-aligned rectangle as a closed polyline starting at its south-west corner.

    Anticlockwise visits SW, SE, NE, NW; clockwise visits SW, NW, NE, SE.
    """
    cx, cy = center_xy_m
    hw, hh = size_m[0] / 2.0, size_m[1] / 2.0
    sw, se, ne, nw = (cx - hw, cy - hh), (cx + hw, cy - hh), (cx + hw, cy + hh), (cx - hw, cy + hh)
    corners = (sw, nw, ne, se) if clockwise else (sw, se, ne, nw)
    return Polyline(corners, speed_mps, start_phase)


@dataclass(frozen=True, slots=True)
class Stationary:
    """A node that does not move (the ground station)."""

    xy_m: tuple[float, float]

    loop_period_s = math.inf

    def positions(self, t_s: np.ndarray) -> np.ndarray:
        t = np.asarray(t_s, dtype=np.float64)
        out = np.empty(t.shape + (2,))
        out[..., 0] = self.xy_m[0]
        out[..., 1] = self.xy_m[1]
        return out


@dataclass(frozen=True, slots=True)
class Drifting:
    """A closed path whose whole shape translates at the constant ground velocity ``drift_mps``
    (east, north; m/s): ``positions(t) = base.positions(t) + drift_mps * t``.

    ``base`` is flown as without drift in a frame that moves with the drift (its ``speed_mps`` is
    the speed along the shape in that frame; over the ground a UAV flies the vector sum), and
    ``loop_period_s`` is the base's lap in that frame: positions no longer repeat.
    """

    base: Circle | Polyline
    drift_mps: tuple[float, float]

    @property
    def loop_period_s(self) -> float:
        return self.base.loop_period_s

    def positions(self, t_s: np.ndarray) -> np.ndarray:
        t = np.asarray(t_s, dtype=np.float64)
        out = self.base.positions(t)
        out[..., 0] += float(self.drift_mps[0]) * t
        out[..., 1] += float(self.drift_mps[1]) * t
        return out
