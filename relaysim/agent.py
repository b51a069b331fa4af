"""What a learning agent sees and does: the observation vector and the action's meaning.

Shared by the Gymnasium environment (:mod:`relaysim.gym`) and the ``policy`` strategy, so a
trained policy sees in an ordinary run exactly what it saw in training, and its action moves the
relay exactly as it did there. Needs no gymnasium. Documented in docs/rl.md.

**Observation** (float32, ``observation_size(n_links, energy_on)`` values, in this order; ``n``
mission UAVs, ``n + 1`` links with the ground station first), all from what a strategy may know:

* reported CSI in dB, divided by 10 (``n + 1``; 0 before a node's first report);
* reported position of each node relative to the relay, divided by the range limit D
  (``2 (n + 1)``: x, y of each node);
* the rate chosen from each report, divided by the rate table's highest rate (``n + 1``);
* the age of each report, divided by 10 s and capped at 1 (``n + 1``; 1 before the first);
* the heading as (cos, sin) (2);
* with the energy model on (6 more): altitude within the band (0 at the bottom, 1 at the top),
  speed over the maximum speed, state of charge, solar power over the panels' power at
  1367 W/m², electrical power over the motors' maximum plus the loads, sine of the sun's
  elevation.

**Action** (float32 in [-1, 1], 1 value, or 3 with the energy model on), held for a step:

* the turn, as a fraction of the maximum turn per control period (positive: counter-clockwise);
* speed: -1 the stall speed at the bottom of the altitude band, +1 the maximum speed;
* climb rate: times ``climb_scale_mps`` (default 2 m/s).

The engine keeps every command within the airframe's limits, as for any strategy.
"""

from __future__ import annotations

import math

import numpy as np

from relaysim import energy as E
from relaysim.compiled import kernel
from relaysim.layout import CmdField, OwnField

#: Slots of the action kernel's ``params``.
#: The held action as the kernel uses it (computed once per action by
#: :meth:`Interface.set_action`): the turn's cosine and sine, the speed and climb commands.
MAX_TURN, COS_TURN, SIN_TURN, SPEED_CMD, CLIMB_CMD, V_LO, V_HI, CLIMB_SCALE, ENERGY_ON = range(9)
N_PARAMS = ENERGY_ON + 1
#: Slots of the observation's ``scales``.
S_RANGE, S_RATE, S_ENERGY, S_Z_MIN, S_Z_MAX, S_V_MAX, S_SOLAR, S_POWER = range(8)
N_SCALES = S_POWER + 1
AGE_SCALE_S = 10.0
SOLAR_CONSTANT_WM2 = 1367.0


def observation_size(n_links: int, energy_on: bool) -> int:
    return 5 * n_links + 2 + (6 if energy_on else 0)


def observation_names(node_ids: tuple[str, ...], energy_on: bool) -> list[str]:
    """The name of every value of the observation vector, in order."""
    names = [f"csi_db_{i}" for i in node_ids]
    names += [f"{axis}_{i}" for i in node_ids for axis in ("dx", "dy")]
    names += [f"rate_{i}" for i in node_ids] + [f"age_{i}" for i in node_ids] + ["heading_cos", "heading_sin"]
    if energy_on:
        names += ["altitude", "speed", "soc", "solar", "electrical", "sun_sin_elevation"]
    return names


def observation_bounds(n_links: int, energy_on: bool) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of every value of the observation vector: the Box it lives in (values are
    clipped to it: CSI to [-120, 120] dB, positions to 10 range limits)."""
    n = n_links
    low = np.concatenate([np.full(n, -12.0), np.full(2 * n, -10.0), np.zeros(2 * n), [-1.0, -1.0]])
    high = np.concatenate([np.full(n, 12.0), np.full(2 * n, 10.0), np.ones(2 * n), [1.0, 1.0]])
    if energy_on:  # altitude may leave the band (lost); powers may pass their scales
        low = np.concatenate([low, [-1.0, 0.0, 0.0, 0.0, 0.0, -1.0]])
        high = np.concatenate([high, [2.0, 1.0, 1.0, 2.0, 2.0, 1.0]])
    return low.astype(np.float32), high.astype(np.float32)


def action_size(energy_on: bool) -> int:
    return 3 if energy_on else 1


@kernel
def observe(
    t_s: float,
    relay_xy: np.ndarray,
    heading: np.ndarray,
    node_xy: np.ndarray,
    csi: np.ndarray,
    csi_time: np.ndarray,
    rates: np.ndarray,
    energy: np.ndarray,
    scales: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    out: np.ndarray,
) -> None:
    """Fill ``out`` (float32) with the observation vector (module docstring), clipped to
    ``[low, high]`` (:func:`observation_bounds`)."""
    n = csi.shape[0]
    for i in range(n):
        h = csi[i]
        out[i] = 0.0 if not (h > 0.0) else math.log10(max(h, 1e-12))  # dB / 10
        out[n + 2 * i] = (node_xy[i, 0] - relay_xy[0]) / scales[S_RANGE]
        out[n + 2 * i + 1] = (node_xy[i, 1] - relay_xy[1]) / scales[S_RANGE]
        out[3 * n + i] = rates[i] / scales[S_RATE]
        age = t_s - csi_time[i]
        out[4 * n + i] = 1.0 if not (age < AGE_SCALE_S) else age / AGE_SCALE_S
    out[5 * n] = heading[0]
    out[5 * n + 1] = heading[1]
    if scales[S_ENERGY] != 0.0:
        j = 5 * n + 2
        out[j] = (energy[OwnField.altitude_m] - scales[S_Z_MIN]) / (scales[S_Z_MAX] - scales[S_Z_MIN])
        out[j + 1] = energy[OwnField.speed_mps] / scales[S_V_MAX]
        out[j + 2] = energy[OwnField.soc]
        out[j + 3] = energy[OwnField.solar_w] / scales[S_SOLAR]
        out[j + 4] = energy[OwnField.electrical_w] / scales[S_POWER]
        out[j + 5] = math.sin(math.radians(energy[OwnField.sun_elevation_deg]))
    for i in range(out.shape[0]):
        v = out[i]
        out[i] = 0.0 if v != v else min(max(v, low[i]), high[i])  # (nan: not known yet)


@kernel
def act(
    t_s: float,
    relay_xy: np.ndarray,
    heading: np.ndarray,
    node_xy: np.ndarray,
    csi: np.ndarray,
    csi_time: np.ndarray,
    rates: np.ndarray,
    psi: float,
    prev_psi: float,
    params: np.ndarray,
    info: np.ndarray,
    energy: np.ndarray,
    command: np.ndarray,
) -> tuple[float, float]:
    """The controls kernel of a held action (module docstring): turn by the action's fraction of
    the maximum turn this period; with energy on, command the speed and climb it maps to."""
    c, s = params[COS_TURN], params[SIN_TURN]
    hx, hy = heading[0], heading[1]
    if params[ENERGY_ON] != 0.0:
        command[CmdField.speed_mps], command[CmdField.climb_mps] = params[SPEED_CMD], params[CLIMB_CMD]
    return hx * c - hy * s, hx * s + hy * c


def whole_number(value, name: str) -> int:
    """``value`` as a whole number >= 1 (not a bool), or ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name} must be a whole number >= 1, got {value!r:.60}")
    return int(value)


def real_number(value, name: str, low: float, strict: bool = False) -> float:
    """``value`` as a finite float >= ``low`` (> with ``strict``; not a bool), or ValueError
    naming ``name``."""
    ok = not isinstance(value, bool) and isinstance(value, int | float | np.integer | np.floating)
    x = float(value) if ok and abs(value) < 1e300 else math.nan
    if not (math.isfinite(x) and (x > low if strict else x >= low)):
        bound = f"> {low}" if strict else f">= {low}"
        raise ValueError(f"{name} must be a finite number {bound}, got {value!r:.60}")
    return x


def _numbers(action, want: int) -> list[float]:
    """``action`` as ``want`` floats, or ValueError saying what it should be."""
    what = f"the action must be {want} finite number(s) in [-1, 1]"
    try:
        a = np.asarray(action)
        if a.dtype.kind not in "fiu" or a.size != want:
            raise ValueError
        return [float(x) for x in a.reshape(-1)]
    except (TypeError, ValueError):
        raise ValueError(f"{what}, got {action!r:.80}") from None


class Interface:
    """The observation's scales and the action kernel's parameters for one run, from what a
    strategy knows of it (its :class:`~relaysim.strategy.StrategyContext`)."""

    def __init__(self, ctx, climb_scale_mps: float = 2.0) -> None:
        self.n_links = len(ctx.node_ids)
        self.energy_on = ctx.energy is not None
        self.scales = np.zeros(N_SCALES)
        self.scales[S_RANGE] = ctx.channel.range_m
        self.scales[S_RATE] = max(float(np.max(ctx.rate_table.rates_bps)), 1e-300)
        self.params = np.zeros(N_PARAMS)
        # Unlimited turns (the paper's idealisation): the turn of the bank-angle rate instead.
        turn = ctx.max_turn_rate_rad_s
        rate = turn if turn is not None else ctx.design_turn_rate_rad_s
        self.params[MAX_TURN] = rate * ctx.control_period_s
        if ctx.energy is not None:
            c, a = ctx.energy.constants, ctx.energy.airframe
            self.scales[S_ENERGY] = 1.0
            self.scales[S_Z_MIN], self.scales[S_Z_MAX] = a.min_altitude_m, a.max_altitude_m
            self.scales[S_V_MAX] = a.max_speed_mps
            # (No panels, area 0: solar power is 0 and the scale only must not be.)
            self.scales[S_SOLAR] = c[E.K_PANEL] * SOLAR_CONSTANT_WM2 or 1.0
            self.scales[S_POWER] = a.motor_max_w + c[E.P_LOADS]
            self.params[ENERGY_ON] = 1.0
            self.params[V_LO] = ctx.energy.stall_speed(a.min_altitude_m)
            self.params[V_HI] = a.max_speed_mps
            self.params[CLIMB_SCALE] = climb_scale_mps
        self.size = observation_size(self.n_links, self.energy_on)
        self.low, self.high = observation_bounds(self.n_links, self.energy_on)
        self.out = np.zeros(self.size, dtype=np.float32)
        self.set_action(np.zeros(action_size(self.energy_on)))  # until the first: straight on

    def set_action(self, action) -> np.ndarray:
        """Write an action (clipped to [-1, 1]) into the kernel's parameters; returns it clipped.
        Raises ValueError saying what is wrong with a badly shaped or non-finite action."""
        want = action_size(self.energy_on)
        if type(action) is np.ndarray and action.shape == (want,) and action.dtype.kind == "f":
            values = action.tolist()  # NOTE: the usual case, without numpy's per-call overheads
        else:
            values = _numbers(action, want)
        for i, x in enumerate(values):
            if not math.isfinite(x):
                raise ValueError(f"the action must be {want} finite number(s) in [-1, 1], got {values}")
            values[i] = min(1.0, max(-1.0, x))
        p = self.params
        angle = values[0] * p[MAX_TURN]
        p[COS_TURN], p[SIN_TURN] = math.cos(angle), math.sin(angle)
        if self.energy_on:
            p[SPEED_CMD] = p[V_LO] + 0.5 * (values[1] + 1.0) * (p[V_HI] - p[V_LO])
            p[CLIMB_CMD] = values[2] * p[CLIMB_SCALE]
        return np.array(values)

    def observe(self, t_s, relay_xy, heading, node_xy, csi, csi_time, rates, energy) -> np.ndarray:
        """The observation vector (a new float32 array) from what a strategy sees."""
        lo, hi = self.low, self.high
        observe(t_s, relay_xy, heading, node_xy, csi, csi_time, rates, energy, self.scales, lo, hi, self.out)
        return self.out.copy()
