"""CAPF with cooperative-game weight feedback (paper Section IV, eqs. 12-14, Algorithm 2).

Every control period the weights are recomputed from the reported CSI h_i and rates C_i:
``I = argmax_i ln(C_i / h_i)``, ``w_I = 1`` and ``w_i = (h_i C_I) / (h_I C_i)`` (eq. 14); then
the CAPF force and decision rule of Algorithm 1 run with those weights. Guards (not in the paper):
a link with ``C_i = 0`` has ``ln(C_i/h_i) = -inf`` and weight ``max_weight``; if every rate is 0
all weights are 1. The weights are recorded each period as ``info.w_<i>``. In wind the
direction is a ground track, as for CAPF (``capf.capf_decide``; docs/planners.md, "In wind").
"""

from __future__ import annotations

import math
from enum import auto
from typing import ClassVar

import numpy as np

from relaysim.compiled import kernel
from relaysim.layout import Layout, LinkField, OwnField
from relaysim.strategy import KernelStrategy, StrategyContext

from .capf import H_FLOOR, INFO_KEYS, capf_decide, parse_angle_rule, resolve_delta_min
from .capf import Info as CapfInfo


class Param(Layout):
    """Slots of the kernel's ``params``."""

    MAX_WEIGHT = auto()
    DELTA_MIN = auto()
    INCLUSIVE = auto()


#: ``info``: the n weights, then CAPF's info (``capf.Info``) from ``n`` on, then I at ``n + BEST_LINK``.
BEST_LINK = CapfInfo.end()


@kernel
def game_weights(csi: np.ndarray, rates: np.ndarray, max_weight: float, out: np.ndarray) -> int:
    """Eq. 14 weights into ``out[:n]``; returns I, the index of the largest ln(C_i / h_i)."""
    n = csi.shape[0]
    best = -1
    best_ratio = 0.0
    for i in range(n):
        h = csi[i] if csi[i] > H_FLOOR else H_FLOOR
        ratio = rates[i] / h
        if rates[i] > 0.0 and (best < 0 or ratio > best_ratio):
            best = i
            best_ratio = ratio
    for i in range(n):
        if best < 0 or i == best:
            out[i] = 1.0
        elif rates[i] > 0.0:
            h = csi[i] if csi[i] > H_FLOOR else H_FLOOR
            out[i] = min(max_weight, best_ratio / (rates[i] / h))
        else:
            out[i] = max_weight
    return best


@kernel
def game_decide(
    relay_xy: np.ndarray,
    heading: np.ndarray,
    node_xy: np.ndarray,
    csi: np.ndarray,
    rates: np.ndarray,
    max_weight: float,
    psi: float,
    prev_psi: float,
    delta_min: float,
    inclusive: bool,
    info: np.ndarray,
    wind_e: float = 0.0,
    wind_n: float = 0.0,
    speed: float = math.nan,
) -> tuple[float, float]:
    """Algorithm 2: eq. 14 weights into ``info[:n]`` (n links), then the CAPF decision with them
    (``info[n:]``: rule, delta_k), and I in ``info[n + BEST_LINK]``. Returns the heading (in the
    wind estimate ``(wind_e, wind_n)`` at airspeed ``speed``, the one that flies the direction
    over the ground)."""
    n = csi.shape[0]
    info[n + BEST_LINK] = game_weights(csi, rates, max_weight, info)
    return capf_decide(
        relay_xy, heading, node_xy, csi, info, psi, prev_psi, delta_min, inclusive, info, 0, n,
        wind_e, wind_n, speed,
    )  # fmt: skip


@kernel
def game_fused(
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
    return game_decide(
        relay_xy, heading, node_xy, links[LinkField.csi], links[LinkField.rates_bps], p[Param.MAX_WEIGHT],
        own[OwnField.throughput_bps], own[OwnField.prev_throughput_bps], p[Param.DELTA_MIN],
        p[Param.INCLUSIVE] != 0.0, info, own[OwnField.wind_east_mps], own[OwnField.wind_north_mps],
        own[OwnField.speed_mps],
    )  # fmt: skip


class CapfGame(KernelStrategy):
    """CAPF with eq. 14 weights recomputed every period (Algorithm 2)."""

    name: ClassVar[str] = "capf-game"
    kernel = game_fused

    def __init__(
        self, delta_min_deg: float | None = None, angle_rule: str = ">=", max_weight: float = 1e6
    ) -> None:
        if not (max_weight >= 1 and math.isfinite(max_weight)):
            raise ValueError(f"max_weight must be a number >= 1, got {max_weight}")
        if delta_min_deg is not None and not (delta_min_deg >= 0 and math.isfinite(delta_min_deg)):
            raise ValueError(f"delta_min_deg must be a non-negative number, got {delta_min_deg}")
        self.delta_min_deg = delta_min_deg
        self.max_weight = float(max_weight)
        self._inclusive = parse_angle_rule(angle_rule)

    def setup(self, ctx: StrategyContext) -> np.ndarray:
        delta_min = resolve_delta_min(self.delta_min_deg, ctx)
        p = np.empty(len(Param))
        p[Param.MAX_WEIGHT], p[Param.DELTA_MIN] = self.max_weight, delta_min
        p[Param.INCLUSIVE] = float(self._inclusive)
        return p

    def keys(self, ctx: StrategyContext) -> tuple[str, ...]:
        weights = tuple(f"w_{i}" for i in range(len(ctx.node_ids)))
        return (*weights, *INFO_KEYS, "best_link")
