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
  with the motors off down to the airframe's lowest altitude and hold it there.

Thresholds and powers come from the scenario's airframe and battery (``ctx.energy``: the packed
constants the engine itself uses, so the policy's threshold is the battery model's own taper
onset, not a second number); the engine enforces every limit (stall, maximum speed, power,
altitude band) whatever is commanded.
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


KA, KB, KSTALL, WEIGHT, ETA, LOADS, MARGIN, SOC_FULL, Z_MIN, V_MAX, HOLD_MARGIN = Policy
N_POLICY = len(Policy)
#: ``info``: CAPF's (``capf.Info``), then the policy code.
POLICY_INFO = CapfInfo.end()


@kernel
def policy(energy: np.ndarray, c: np.ndarray, j: int, command: np.ndarray) -> int:
    """The energy policy (module docstring) with constants ``c[j:]``: writes the speed and
    climb commands, returns the policy code."""
    z = energy[ALTITUDE]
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
    """The decision kernel (relaysim.contract's packed contract, commanding speed and climb):
    params in :class:`Param` order, with the policy's constants (:class:`Policy`) from
    ``params[j]`` on, ``j = params[Param.POLICY_AT]``."""
    j = int(params[Param.POLICY_AT])
    info[POLICY_INFO] = policy(own, params, j, command)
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
    #: Runs only with the energy model on (benchmarks give it a scenario with one).
    needs_energy: ClassVar[bool] = True

    def __init__(
        self,
        delta_min_deg: float | None = None,
        angle_rule: str = ">=",
        stall_margin: float = 1.1,
        soc_full: float | None = None,
        hold_margin_mps: float = 3.0,
    ) -> None:
        """``soc_full``: the state of charge from which surplus sun is stored as height; None
        (the default) takes the battery's taper onset from the scenario at setup.
        ``hold_margin_mps``: in wind, the airspeed is at least the wind estimate's speed plus
        this (when that is more than the least-power speed; at most the airframe's maximum)."""
        super().__init__(delta_min_deg, angle_rule)
        if not (1.0 <= stall_margin <= 3.0):
            raise ValueError(f"stall_margin must be in [1, 3], got {stall_margin}")
        if soc_full is not None and not (0.0 < soc_full <= 1.0):
            raise ValueError(
                f"soc_full must be in (0, 1] or null (the battery's taper onset), got {soc_full}"
            )
        if not (0.0 <= hold_margin_mps <= 50.0):
            raise ValueError(f"hold_margin_mps must be in [0, 50] m/s, got {hold_margin_mps}")
        self.stall_margin = float(stall_margin)
        self.hold_margin_mps = float(hold_margin_mps)
        self.soc_full = None if soc_full is None else float(soc_full)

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
        return np.concatenate((head, weights, own))
