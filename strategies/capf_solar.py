"""capf-solar: CAPF's heading plus an energy policy for the solar-powered relay (relaysim's own
strategy, not the paper's; docs/planners.md, "capf-solar").

The heading is exactly CAPF's (Algorithm 1; in wind a ground track, as CAPF's: ``capf``'s
docstring). On top, every control period:

* **speed**: the airspeed of least power at the current altitude, but never below
  ``stall_margin`` times the stall speed (a high-aspect-ratio airframe reaches its least power
  near CL_max, so the margin usually decides); in wind, at least the wind estimate's speed plus
  ``hold_margin_mps`` (so it can hold its ground against the wind), at most the airframe's
  maximum speed (relaysim's own rule, not the paper's; docs/planners.md);
* **altitude**: when the battery no longer takes charge freely (state of charge at least
  ``soc_full``: by default the battery's taper onset, ``battery.taper_soc``, above which it
  accepts an exponentially falling fraction of what it is offered) and the sun gives more than
  level flight needs, climb with that surplus (store it as height, up to the airframe's
  ceiling); when the sun gives less than level flight needs (evening, night, morning), glide
  with the motors off down to the airframe's lowest altitude and hold it there;
* **altitude by the wind** (``wind_altitude=True``, off by default; relaysim's own rule, not the
  paper's): in a period the policy would *hold* and the sun pays for level flight (the battery
  below ``soc_full``, the surplus at least 0), the target altitude is the one in the airframe's
  band where the *forecast* wind (``ctx.wind_forecast``: the scenario's mean wind, no gusts,
  no estimate error) is weakest at the current time (:func:`weakest_wind`, exact), taken only
  when it is at least ``wind_min_gain_mps`` weaker than at the target held so far (at first:
  the current altitude). At night on the floor and while it climbs or glides, the energy
  rules above decide as before.

Thresholds and powers come from the scenario's airframe and battery (``ctx.energy``: the packed
constants the engine itself uses, so the policy's threshold is the battery model's own taper
onset, not a second number); the engine enforces every limit (stall, maximum speed, power,
altitude band) whatever is commanded. With ``wind_altitude`` the forecast goes into ``params``
after the policy's constants (:class:`Forecast`), so both modes fly the same kernel, and the
target held (the hysteresis's only state) is kept in ``info`` (``info.wind_target_m``), which
both modes keep between calls.
"""

from __future__ import annotations

import math
from enum import auto
from typing import ClassVar

import numpy as np

from relaysim import energy as E
from relaysim.atmosphere import density_kgm3
from relaysim.compiled import kernel
from relaysim.layout import CmdField, Layout, LinkField, OwnField
from relaysim.strategy import ALTITUDE, SOC, SOLAR_W, StrategyContext
from relaysim.wind import table_wind

from .capf import INFO_KEYS, Capf, capf_decide
from .capf import Info as CapfInfo
from .capf import Param as CapfParam

#: Codes recorded as ``info.policy``.
POLICY_HOLD = 0  # hold the altitude
POLICY_CLIMB = 1  # the battery past its taper onset and a solar surplus: store it as height
POLICY_GLIDE = 2  # the sun gives less than level flight needs: glide down (motors off)


class Param(Layout):
    """Slots of the kernel's ``params``: CAPF's delta_min and angle rule, where the policy's
    constants start (``j``), then the weights w_0 .. w_n, then the policy's constants."""

    DELTA_MIN = auto()
    INCLUSIVE = auto()
    POLICY_AT = auto()
    W0 = auto()


class Policy(Layout):
    """Slots of the policy's constants, from ``params[j]`` on."""

    KA = auto()
    KB = auto()
    KSTALL = auto()
    WEIGHT = auto()
    ETA = auto()
    LOADS = auto()
    MARGIN = auto()
    SOC_FULL = auto()
    Z_MIN = auto()
    V_MAX = auto()
    HOLD_MARGIN = auto()
    WIND_AT = auto()  # where the forecast starts in params (:class:`Forecast`); 0: wind_altitude off
    WIND_GAIN = auto()  # wind_min_gain_mps


KA, KB, KSTALL, WEIGHT, ETA, LOADS, MARGIN, SOC_FULL, Z_MIN, V_MAX, HOLD_MARGIN, WIND_AT, WIND_GAIN = Policy
N_POLICY = len(Policy)


class Forecast(Layout):
    """Slots of the forecast (with ``wind_altitude``), from ``params[Policy.WIND_AT]`` on: the
    number of times T and of levels L, the top of the band, then the T times and the (T, L, 3)
    levels [altitude_m, east, north] flattened (``relaysim.wind.WindField``)."""

    NT = auto()
    NL = auto()
    Z_MAX = auto()
    TIMES = auto()  # times[0] from here on, then the levels


#: ``info``: CAPF's (``capf.Info``), then the policy code.
POLICY_INFO = CapfInfo.end()


class WindInfo(Layout):
    """``info`` after the policy code, with ``wind_altitude`` on and a forecast: the target
    altitude held (nan: none yet), this period's weakest-wind altitude and its forecast speed
    (nan in a period that did not look)."""

    wind_target_m = POLICY_INFO + 1
    wind_best_m = auto()
    wind_best_mps = auto()


@kernel
def weakest_wind(
    times: np.ndarray, levels: np.ndarray, t: float, z_lo: float, z_hi: float
) -> tuple[float, float]:
    """(altitude, speed) of the weakest forecast wind ``|table_wind(times, levels, t, z)|`` over
    ``z`` in ``[z_lo, z_hi]``; of equal speeds, the lowest altitude.

    Exact: between two neighbouring breakpoints (the band's ends and the levels inside it of
    the one or two times ``table_wind`` interpolates between at ``t``) the wind is linear in
    ``z``, so ``|w|^2`` is a quadratic whose least value on the segment is at an end or at
    ``u = -w0.d / d.d`` (``w = w0 + u d``, ``u`` in (0, 1)), found in closed form."""
    nt, nl = levels.shape[0], levels.shape[1]
    # The rows table_wind uses at t: times[a] <= t < times[b], or one end row.
    k = np.searchsorted(times, t, side="right")
    a = min(max(k - 1, 0), nt - 1)
    b = min(k, nt - 1)
    i = j = 0
    z0 = e0 = n0 = math.nan
    best_z, best_s = math.nan, math.inf
    z1 = z_lo
    while True:
        e1, n1 = table_wind(times, levels, t, z1)
        if z1 > z0:  # a segment (z0, z1): its interior least value (false for the first point)
            de, dn = e1 - e0, n1 - n0
            dd = de * de + dn * dn
            if dd > 0.0:
                u = -(e0 * de + n0 * dn) / dd
                if 0.0 < u < 1.0:
                    s = math.hypot(e0 + u * de, n0 + u * dn)
                    if s < best_s:
                        best_z, best_s = z0 + u * (z1 - z0), s
        s = math.hypot(e1, n1)
        if s < best_s:
            best_z, best_s = z1, s
        if z1 >= z_hi:
            return best_z, best_s
        z0, e0, n0 = z1, e1, n1
        # The next breakpoint above z0: a level of row a or b, or the band's top.
        while i < nl and levels[a, i, 0] <= z0:
            i += 1
        while j < nl and levels[b, j, 0] <= z0:
            j += 1
        z1 = z_hi
        if i < nl and levels[a, i, 0] < z1:
            z1 = levels[a, i, 0]
        if j < nl and levels[b, j, 0] < z1:
            z1 = levels[b, j, 0]


@kernel
def wind_target(c: np.ndarray, j: int, t: float, z: float, info: np.ndarray) -> float:
    """The target altitude by the forecast in ``c[c[j + WIND_AT]:]`` at time ``t`` (module
    docstring), the relay at ``z``: the weakest-wind altitude of the band when its wind is at
    least ``c[j + WIND_GAIN]`` weaker than at the target held (``info.wind_target_m``, at first
    ``z``), else the target held; nan while there is none. Records it and what it looked at."""
    o = int(c[j + WIND_AT])
    nt, nl = int(c[o + Forecast.NT]), int(c[o + Forecast.NL])
    at = o + Forecast.TIMES
    times = c[at : at + nt]
    levels = c[at + nt : at + nt + nt * nl * 3].reshape((nt, nl, 3))
    best_z, best_s = weakest_wind(times, levels, t, c[j + Z_MIN], c[o + Forecast.Z_MAX])
    info[WindInfo.wind_best_m], info[WindInfo.wind_best_mps] = best_z, best_s
    held = info[WindInfo.wind_target_m]
    e, n = table_wind(times, levels, t, z if math.isnan(held) else held)
    if math.hypot(e, n) - best_s >= c[j + WIND_GAIN]:
        info[WindInfo.wind_target_m] = best_z
    return info[WindInfo.wind_target_m]


@kernel
def policy(energy: np.ndarray, c: np.ndarray, j: int, command: np.ndarray, t: float, info: np.ndarray) -> int:
    """The energy policy (module docstring) with constants ``c[j:]`` at time ``t``: writes the
    speed and climb (or target altitude) commands, returns the policy code; with
    ``wind_altitude``, the :class:`WindInfo` slots of ``info`` too."""
    z = energy[ALTITUDE]
    wind = c[j + WIND_AT] != 0.0
    if wind:
        info[WindInfo.wind_best_m] = info[WindInfo.wind_best_mps] = math.nan
    rho = density_kgm3(z)
    ka, kb = c[j + KA], c[j + KB]
    v = max(E.min_power_speed(ka, kb, c[j + KSTALL], rho), c[j + MARGIN] * E.stall_speed(c[j + KSTALL], rho))
    we, wn = energy[OwnField.wind_east_mps], energy[OwnField.wind_north_mps]
    if not (we == 0.0 and wn == 0.0):  # in wind: fast enough to hold against it (still air: v as is)
        hold = math.hypot(we, wn) + c[j + HOLD_MARGIN]
        if hold > v:  # (false for a nan estimate)
            v = min(hold, c[j + V_MAX])
    command[CmdField.speed_mps] = v
    level_w = E.drag_power(v, 1.0, ka, kb, rho) / c[j + ETA] + c[j + LOADS]
    surplus = energy[SOLAR_W] - level_w
    if surplus > 0.0 and energy[SOC] >= c[j + SOC_FULL]:
        command[CmdField.climb_mps] = c[j + ETA] * surplus / c[j + WEIGHT]
        return POLICY_CLIMB
    if surplus < 0.0 and z > c[j + Z_MIN]:
        command[CmdField.climb_mps] = -math.inf  # as steep as the engine allows: the glide, motors off
        return POLICY_GLIDE
    if wind and surplus >= 0.0:  # a hold the sun pays for: the altitude by the forecast wind
        target = wind_target(c, j, t, z, info)
        if not math.isnan(target):
            command[CmdField.target_altitude_m] = target
            return POLICY_HOLD
    command[CmdField.climb_mps] = 0.0
    return POLICY_HOLD


@kernel
def capf_solar_fused(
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
    """The decision kernel (relaysim.contract's packed contract, commanding speed and climb or
    a target altitude): params in :class:`Param` order, with the policy's constants
    (:class:`Policy`) from ``params[j]`` on, ``j = params[Param.POLICY_AT]``, and with
    ``wind_altitude`` the forecast (:class:`Forecast`) after them."""
    j = int(params[Param.POLICY_AT])
    info[POLICY_INFO] = policy(own, params, j, command, t_s, info)
    # The heading for the airspeed the engine will fly: the command, at most the maximum (the
    # policy's speed is above the stall speed already).
    speed = min(command[CmdField.speed_mps], params[j + V_MAX])
    delta_min, inclusive = params[Param.DELTA_MIN], params[Param.INCLUSIVE] != 0.0
    psi, prev_psi = own[OwnField.throughput_bps], own[OwnField.prev_throughput_bps]
    return capf_decide(
        relay_xy, heading, node_xy, links[LinkField.csi], params, psi, prev_psi, delta_min, inclusive, info,
        Param.W0, 0, own[OwnField.wind_east_mps], own[OwnField.wind_north_mps], speed,
    )  # fmt: skip


class CapfSolar(Capf):
    """CAPF's heading with a speed and altitude policy for the solar-powered relay."""

    name: ClassVar[str] = "capf-solar"
    kernel = capf_solar_fused
    info_keys = (*INFO_KEYS, "policy")
    #: With ``wind_altitude`` and a forecast, after those (:class:`WindInfo`).
    wind_keys = WindInfo.names()
    #: Runs only with the energy model on (benchmarks give it a scenario with one).
    needs_energy: ClassVar[bool] = True

    def __init__(
        self,
        delta_min_deg: float | None = None,
        angle_rule: str = ">=",
        stall_margin: float = 1.1,
        soc_full: float | None = None,
        hold_margin_mps: float = 3.0,
        wind_altitude: bool = False,
        wind_min_gain_mps: float = 1.0,
    ) -> None:
        """``soc_full``: the state of charge from which surplus sun is stored as height; None
        (the default) takes the battery's taper onset from the scenario at setup.
        ``hold_margin_mps``: in wind, the airspeed is at least the wind estimate's speed plus
        this (when that is more than the least-power speed; at most the airframe's maximum).
        ``wind_altitude``: in a hold the sun pays for, fly to the altitude of the band where the
        forecast wind is weakest, moving only for a gain of at least ``wind_min_gain_mps``
        (module docstring; no effect in still air)."""
        super().__init__(delta_min_deg, angle_rule)
        numbers = {"stall_margin": stall_margin, "soc_full": soc_full, "hold_margin_mps": hold_margin_mps,
                   "wind_min_gain_mps": wind_min_gain_mps}  # fmt: skip
        for key, value in numbers.items():
            if not (value is None and key == "soc_full") and (
                isinstance(value, bool) or not isinstance(value, int | float)
            ):
                raise ValueError(f"{key} must be a number, got {value!r:.60}")
        if not (1.0 <= stall_margin <= 3.0):
            raise ValueError(f"stall_margin must be in [1, 3], got {stall_margin}")
        if soc_full is not None and not (0.0 < soc_full <= 1.0):
            raise ValueError(
                f"soc_full must be in (0, 1] or null (the battery's taper onset), got {soc_full}"
            )
        if not (0.0 <= hold_margin_mps <= 50.0):
            raise ValueError(f"hold_margin_mps must be in [0, 50] m/s, got {hold_margin_mps}")
        if not isinstance(wind_altitude, bool):
            raise ValueError(f"wind_altitude must be true or false, got {wind_altitude!r}")
        if not (0.0 < wind_min_gain_mps <= 50.0):
            raise ValueError(f"wind_min_gain_mps must be in (0, 50] m/s, got {wind_min_gain_mps}")
        self.wind_altitude = wind_altitude
        self.wind_min_gain_mps = float(wind_min_gain_mps)
        self.stall_margin = float(stall_margin)
        self.hold_margin_mps = float(hold_margin_mps)
        self.soc_full = None if soc_full is None else float(soc_full)

    def _forecast(self, ctx: StrategyContext):
        """The forecast the altitude rule flies by: None when ``wind_altitude`` is off or the
        air is still."""
        return ctx.wind_forecast if self.wind_altitude else None

    def keys(self, ctx: StrategyContext) -> tuple[str, ...]:
        extra = self.wind_keys if self._forecast(ctx) is not None else ()
        return (*self.info_keys, *extra)

    def setup(self, ctx: StrategyContext) -> np.ndarray:
        if ctx.energy is None:
            raise ValueError(
                "capf-solar needs the energy model: give the scenario energy: {} (and site, start_utc)"
            )
        capf = super().setup(ctx)  # capf.Param order: delta_min, inclusive, weights...
        c = ctx.energy.constants
        own = np.zeros(N_POLICY)
        own[[KA, KB, KSTALL, WEIGHT, ETA, LOADS]] = c[[E.KA, E.KB, E.KSTALL, E.WEIGHT, E.ETA, E.P_LOADS]]
        own[MARGIN], own[Z_MIN] = self.stall_margin, c[E.Z_MIN]
        own[V_MAX], own[HOLD_MARGIN] = c[E.V_MAX], self.hold_margin_mps
        own[SOC_FULL] = c[E.TAPER] if self.soc_full is None else self.soc_full
        weights = capf[CapfParam.W0 :]
        j = Param.W0 + len(weights)
        head = np.empty(Param.W0)
        head[Param.DELTA_MIN] = capf[CapfParam.DELTA_MIN]
        head[Param.INCLUSIVE] = capf[CapfParam.INCLUSIVE]
        head[Param.POLICY_AT] = float(j)
        forecast = self._forecast(ctx)
        if forecast is None:
            return np.concatenate((head, weights, own))
        times = np.asarray(forecast.times, dtype=np.float64)
        levels = np.asarray(forecast.levels, dtype=np.float64)
        block = np.empty(Forecast.TIMES)
        block[Forecast.NT], block[Forecast.NL] = levels.shape[0], levels.shape[1]
        block[Forecast.Z_MAX] = c[E.Z_MAX]
        own[WIND_AT], own[WIND_GAIN] = j + N_POLICY, self.wind_min_gain_mps
        return np.concatenate((head, weights, own, block, times, levels.ravel()))
