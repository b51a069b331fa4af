"""What a learning agent sees and does: the observation vector and the action's meaning.

Shared by the Gymnasium environment (:mod:`relaysim.gym`) and the ``policy`` strategy, so a
trained policy sees in an ordinary run exactly what it saw in training, and its action moves the
relay exactly as it did there. Needs no gymnasium. Documented in docs/rl.md.

**Observation** (float32, ``observation_size(n_links, energy_on)`` values; ``n`` mission UAVs,
``n + 1`` links with the ground station first), all from what a strategy may know. Its parts are
:class:`relaysim.layout.ObsPart`'s, in this order (their offsets: :func:`relaysim.layout.obs_at`;
:func:`observation_parts` splits a vector into them by name):

* ``csi_db``: reported CSI in dB, divided by 10 (``n + 1``; 0 before a node's first report);
* ``position``: reported position of each node relative to the relay, divided by the range limit
  D (``2 (n + 1)``: ``dx``, ``dy`` of each node, :class:`~relaysim.layout.ObsPosition`);
* ``rate``: the rate chosen from each report, divided by the rate table's highest rate (``n + 1``);
* ``age``: the age of each report, divided by 10 s and capped at 1 (``n + 1``; 1 before the first);
* ``heading``: the heading as (cos, sin) (2, :class:`~relaysim.layout.ObsHeading`);
* ``energy``, with the energy model on (6 more, :class:`~relaysim.layout.ObsEnergy`): altitude
  within the band (0 at the bottom, 1 at the top), speed over the maximum speed, state of charge,
  solar power over the panels' power at 1367 W/m², electrical power over the motors' maximum
  plus the loads, sine of the sun's elevation.

**Action** (float32 in [-1, 1], 1 value, or 3 with the energy model on; its values are
:class:`relaysim.layout.ActField`'s), held for a step:

* ``turn``: a fraction of the maximum turn per control period (positive: counter-clockwise);
* ``speed``: -1 the stall speed at the bottom of the altitude band, +1 the maximum speed;
* ``climb``: the climb rate, times ``climb_scale_mps`` (default 2 m/s).

The engine keeps every command within the airframe's limits, as for any strategy.
"""

from __future__ import annotations

import math

import numpy as np

from relaysim import energy as E
from relaysim.compiled import kernel
from relaysim.layout import (
    OBS_PER_LINK,
    ActField,
    CmdField,
    ObsEnergy,
    ObsHeading,
    ObsPart,
    ObsPosition,
    OwnField,
    obs_at,
    obs_values,
    obs_width,
)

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


#: Values of one link in :attr:`ObsPart.position`.
N_POSITION = len(ObsPosition)
#: Each observation value's bounds (low, high), by its name in its part (what it is clipped to:
#: CSI to [-120, 120] dB, positions to 10 range limits; altitude may leave the band, lost; powers
#: may pass their scales).
BOUNDS = {
    ObsPart.csi_db.name: (-12.0, 12.0),
    ObsPosition.dx.name: (-10.0, 10.0),
    ObsPosition.dy.name: (-10.0, 10.0),
    ObsPart.rate.name: (0.0, 1.0),
    ObsPart.age.name: (0.0, 1.0),
    ObsHeading.heading_cos.name: (-1.0, 1.0),
    ObsHeading.heading_sin.name: (-1.0, 1.0),
    ObsEnergy.altitude.name: (-1.0, 2.0),
    ObsEnergy.speed.name: (0.0, 1.0),
    ObsEnergy.soc.name: (0.0, 1.0),
    ObsEnergy.solar.name: (0.0, 2.0),
    ObsEnergy.electrical.name: (0.0, 2.0),
    ObsEnergy.sun_sin_elevation.name: (-1.0, 1.0),
}


def observation_size(n_links: int, energy_on: bool) -> int:
    return obs_at(n_links, energy_on)[-1]


def _value_names(part: ObsPart, node_ids: tuple[str, ...], energy_on: bool) -> list[str]:
    """The names of ``part``'s values, in order (a per-link one's suffixed with the node)."""
    if obs_width(part, len(node_ids), energy_on) == 0:
        return []
    values = obs_values(part)
    return [f"{v}_{i}" for i in node_ids for v in values] if part in OBS_PER_LINK else list(values)


def observation_names(node_ids: tuple[str, ...], energy_on: bool) -> list[str]:
    """The name of every value of the observation vector, in order."""
    return [name for part in ObsPart for name in _value_names(part, node_ids, energy_on)]


def observation_parts(vector: np.ndarray, n_links: int, energy_on: bool) -> dict[str, np.ndarray]:
    """The observation vector's parts by :class:`~relaysim.layout.ObsPart` name (views; absent:
    the energy part with the energy model off). ValueError if ``vector`` is not that long."""
    v = np.asarray(vector)
    at = obs_at(n_links, energy_on)
    if v.shape != (at[-1],):
        raise ValueError(f"an observation of {n_links} links has {at[-1]} values, got shape {v.shape}")
    spans = zip(ObsPart, at[:-1], at[1:], strict=True)
    return {part.name: v[start:end] for part, start, end in spans if end > start}


def observation_bounds(n_links: int, energy_on: bool) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of every value of the observation vector: the Box it lives in (values are
    clipped to it, :data:`BOUNDS`)."""
    per_value = []
    for part in ObsPart:
        if obs_width(part, n_links, energy_on):
            reps = n_links if part in OBS_PER_LINK else 1
            per_value += [BOUNDS[v] for v in obs_values(part)] * reps
    low, high = np.array(per_value, dtype=np.float64).reshape(-1, 2).T
    return low.astype(np.float32), high.astype(np.float32)


def action_size(energy_on: bool) -> int:
    """The action's values: all of :class:`~relaysim.layout.ActField` with energy, else the turn."""
    return len(ActField) if energy_on else ActField.turn + 1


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
    at: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    out: np.ndarray,
) -> None:
    """Fill ``out`` (float32) with the observation vector (module docstring), its parts starting
    at ``at`` (:func:`relaysim.layout.obs_at`), clipped to ``[low, high]``
    (:func:`observation_bounds`)."""
    n = csi.shape[0]
    c0, p0, r0, a0 = at[ObsPart.csi_db], at[ObsPart.position], at[ObsPart.rate], at[ObsPart.age]
    for i in range(n):
        h = csi[i]
        out[c0 + i] = 0.0 if not (h > 0.0) else math.log10(max(h, 1e-12))  # dB / 10
        p = p0 + N_POSITION * i
        out[p + ObsPosition.dx] = (node_xy[i, 0] - relay_xy[0]) / scales[S_RANGE]
        out[p + ObsPosition.dy] = (node_xy[i, 1] - relay_xy[1]) / scales[S_RANGE]
        out[r0 + i] = rates[i] / scales[S_RATE]
        age = t_s - csi_time[i]
        out[a0 + i] = 1.0 if not (age < AGE_SCALE_S) else age / AGE_SCALE_S
    j = at[ObsPart.heading]
    out[j + ObsHeading.heading_cos] = heading[0]
    out[j + ObsHeading.heading_sin] = heading[1]
    if scales[S_ENERGY] != 0.0:
        j = at[ObsPart.energy]
        z_lo, z_hi = scales[S_Z_MIN], scales[S_Z_MAX]
        out[j + ObsEnergy.altitude] = (energy[OwnField.altitude_m] - z_lo) / (z_hi - z_lo)
        out[j + ObsEnergy.speed] = energy[OwnField.speed_mps] / scales[S_V_MAX]
        out[j + ObsEnergy.soc] = energy[OwnField.soc]
        out[j + ObsEnergy.solar] = energy[OwnField.solar_w] / scales[S_SOLAR]
        out[j + ObsEnergy.electrical] = energy[OwnField.electrical_w] / scales[S_POWER]
        out[j + ObsEnergy.sun_sin_elevation] = math.sin(math.radians(energy[OwnField.sun_elevation_deg]))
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
        self.at = np.array(obs_at(self.n_links, self.energy_on), dtype=np.int64)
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
        angle = values[ActField.turn] * p[MAX_TURN]
        p[COS_TURN], p[SIN_TURN] = math.cos(angle), math.sin(angle)
        if self.energy_on:
            p[SPEED_CMD] = p[V_LO] + 0.5 * (values[ActField.speed] + 1.0) * (p[V_HI] - p[V_LO])
            p[CLIMB_CMD] = values[ActField.climb] * p[CLIMB_SCALE]
        return np.array(values)

    def observe(self, t_s, relay_xy, heading, node_xy, csi, csi_time, rates, energy) -> np.ndarray:
        """The observation vector (a new float32 array) from what a strategy sees."""
        lo, hi = self.low, self.high
        at, scales = self.at, self.scales
        observe(t_s, relay_xy, heading, node_xy, csi, csi_time, rates, energy, scales, at, lo, hi, self.out)
        return self.out.copy()
