"""CAPF: the channel-aware potential field planner (paper Section III, Algorithm 1).

Each node i pulls the relay with force ``w_i / h_i`` along the unit vector towards it (eqs. 4-9,
unit force F folded into the direction). The relay flies along the synthetic force ``f_sum`` if
the throughput fell (``psi_k < psi_k-1``); otherwise it compares the included angle ``delta_k``
(eq. 11) between its heading and ``f_sum`` with ``delta_min`` (half the maximum turning angle
per control period, footnote 2): ``delta_k >= delta_min`` (Algorithm 1, line 9; the prose says
``>``, selectable with ``angle_rule``) turns to ``f_sum``, else it keeps its heading.

In wind (docs/planners.md, "In wind"; not in the paper) the direction is a *ground* track: the
flight direction ``f_k`` the rule compares and keeps is the relay's ground course ``v h + w``
(airspeed, air-relative heading, the wind estimate), and the direction decided is turned into
the air-relative heading that flies it (``fixed.ground_track``, the wind triangle). In still air
(an estimate of exactly 0.0) both are the heading and the direction exactly, untouched.
"""

from __future__ import annotations

import math
from enum import auto
from typing import ClassVar

import numpy as np

from relaysim.compiled import kernel
from relaysim.layout import Layout, LinkField, OwnField
from relaysim.strategy import KernelStrategy, StrategyContext

from .fixed import ground_course, ground_track

#: Codes recorded as ``info.rule``: which branch of Algorithm 1 decided.
RULE_THROUGHPUT_FELL = 0  # psi_k < psi_k-1: follow f_sum (line 6)
RULE_ANGLE_TURN = 1  # delta_k >= delta_min: follow f_sum (line 10)
RULE_ANGLE_KEEP = 2  # delta_k < delta_min: keep f_k (line 12)
RULE_NO_FORCE = 3  # the forces cancel exactly: keep f_k (not in the paper)


class Info(Layout):
    """Diagnostics recorded every period: slots of ``info`` from where capf_decide writes them."""

    rule = auto()
    delta_rad = auto()


class Param(Layout):
    """Slots of capf's ``params``: delta_min (rad), the angle rule (1: ``>=``), then the weights."""

    DELTA_MIN = auto()
    INCLUSIVE = auto()
    W0 = auto()  # w_0 .. w_n from here on


#: The info keys, in the order capf_decide writes them.
INFO_KEYS = Info.names()

#: CSI below this is treated as this (a zero or negative report would make the force infinite).
H_FLOOR = 1e-12


@kernel
def synthetic_force(
    relay_x: float,
    relay_y: float,
    node_xy: np.ndarray,
    csi: np.ndarray,
    weights: np.ndarray,
    w0: int = 0,
) -> tuple[float, float]:
    """F_sum / F (eq. 8): sum_i (w_i / h_i) * unit(node_i - relay), with w_i = weights[w0 + i].
    A node exactly under the relay has no direction and contributes nothing."""
    fx = 0.0
    fy = 0.0
    for i in range(node_xy.shape[0]):
        dx = node_xy[i, 0] - relay_x
        dy = node_xy[i, 1] - relay_y
        r = math.sqrt(dx * dx + dy * dy)
        if r == 0.0:
            continue
        h = csi[i] if csi[i] > H_FLOOR else H_FLOOR
        c = weights[w0 + i] / (h * r)
        fx += c * dx
        fy += c * dy
    return fx, fy


@kernel
def included_angle(hx: float, hy: float, fx: float, fy: float) -> float:
    """delta_k (eq. 11), in radians, in [0, pi]."""
    c = (hx * fx + hy * fy) / (math.sqrt(hx * hx + hy * hy) * math.sqrt(fx * fx + fy * fy))
    return math.acos(min(1.0, max(-1.0, c)))


@kernel
def capf_rule(
    hx: float,
    hy: float,
    fx: float,
    fy: float,
    psi: float,
    prev_psi: float,
    delta_min: float,
    inclusive: bool,
) -> tuple[float, float, float, int]:
    """Algorithm 1 lines 5-14: (direction x, direction y, delta_k, rule code).

    At k = 0 ``prev_psi`` is NaN, so ``psi < prev_psi`` is false and the angle rule decides."""
    if fx == 0.0 and fy == 0.0:
        return hx, hy, math.nan, RULE_NO_FORCE
    if psi < prev_psi:
        return fx, fy, math.nan, RULE_THROUGHPUT_FELL
    delta = included_angle(hx, hy, fx, fy)
    turn = delta >= delta_min if inclusive else delta > delta_min
    if turn:
        return fx, fy, delta, RULE_ANGLE_TURN
    return hx, hy, delta, RULE_ANGLE_KEEP


@kernel
def capf_decide(
    relay_xy: np.ndarray,
    heading: np.ndarray,
    node_xy: np.ndarray,
    csi: np.ndarray,
    weights: np.ndarray,
    psi: float,
    prev_psi: float,
    delta_min: float,
    inclusive: bool,
    info: np.ndarray,
    w0: int = 0,
    i0: int = 0,
    wind_e: float = 0.0,
    wind_n: float = 0.0,
    speed: float = math.nan,
) -> tuple[float, float]:
    """One CAPF decision: synthetic force (eq. 8) then the decision rule. The weights are
    ``weights[w0:]``; writes the rule code and delta_k into ``info[i0:]`` (:class:`Info`)
    (offsets rather than slices: a slice per period costs reference counting in compiled code).
    Returns the heading to fly: in the wind estimate ``(wind_e, wind_n)`` at airspeed ``speed``
    the rule works on the ground course and the direction it decides is the ground track
    (module docstring); in still air the direction itself."""
    hx, hy = ground_course(heading[0], heading[1], wind_e, wind_n, speed)
    fx, fy = synthetic_force(relay_xy[0], relay_xy[1], node_xy, csi, weights, w0)
    dx, dy, delta, rule = capf_rule(hx, hy, fx, fy, psi, prev_psi, delta_min, inclusive)
    info[i0 + Info.rule] = rule
    info[i0 + Info.delta_rad] = delta
    return ground_track(dx, dy, wind_e, wind_n, speed)


@kernel
def capf_fused(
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
    delta_min, inclusive = params[Param.DELTA_MIN], params[Param.INCLUSIVE] != 0.0
    psi, prev_psi = own[OwnField.throughput_bps], own[OwnField.prev_throughput_bps]
    return capf_decide(
        relay_xy, heading, node_xy, links[LinkField.csi], params, psi, prev_psi, delta_min, inclusive, info,
        Param.W0, 0, own[OwnField.wind_east_mps], own[OwnField.wind_north_mps], own[OwnField.speed_mps],
    )  # fmt: skip


def parse_angle_rule(angle_rule: str) -> bool:
    if angle_rule not in (">=", ">"):
        raise ValueError(f"angle_rule must be '>=' (Algorithm 1) or '>' (the prose), got {angle_rule!r}")
    return angle_rule == ">="


def resolve_delta_min(delta_min_deg: float | None, ctx: StrategyContext) -> float:
    """delta_min in radians: given, or half the maximum turning angle per control period."""
    if delta_min_deg is not None:
        return math.radians(delta_min_deg)
    return 0.5 * ctx.design_turn_rate_rad_s * ctx.control_period_s


class Capf(KernelStrategy):
    """Channel-aware potential field, Algorithm 1 exactly as written (fixed weights)."""

    name: ClassVar[str] = "capf"
    kernel = capf_fused
    info_keys = INFO_KEYS

    def __init__(self, delta_min_deg: float | None = None, angle_rule: str = ">=") -> None:
        if delta_min_deg is not None and not (delta_min_deg >= 0 and math.isfinite(delta_min_deg)):
            raise ValueError(f"delta_min_deg must be a non-negative number, got {delta_min_deg}")
        self.delta_min_deg = delta_min_deg
        self._inclusive = parse_angle_rule(angle_rule)

    def setup(self, ctx: StrategyContext) -> np.ndarray:
        delta_min = resolve_delta_min(self.delta_min_deg, ctx)
        head = np.empty(Param.W0)
        head[Param.DELTA_MIN], head[Param.INCLUSIVE] = delta_min, float(self._inclusive)
        return np.concatenate((head, np.asarray(ctx.weights, dtype=np.float64)))
