"""The model's pieces of a control period: report reception, sensing, accounting, flight and
the record row. The order they run in is :mod:`relaysim.engine.period`'s alone.

Per-link quantities are rows of one ``(ROWS, n+1)`` array and the relay's position and heading
slots of one small array (names in :mod:`relaysim.engine.state`).
"""

from __future__ import annotations

import math

import numpy as np

from relaysim.channel import link_csi
from relaysim.compiled import kernel
from relaysim.engine.state import (
    AGE,
    CSI_REP,
    CSI_TIME,
    D_REP,
    D_TRUE,
    H_TRUE,
    HX,
    HY,
    MODE,
    RATE_SUM,
    RATE_TRUE,
    RATES_REP,
    X0,
    Y0,
    X,
    Y,
)
from relaysim.kinematics import steer
from relaysim.rates import mode_of


@kernel
def receive(
    t_meas: float,
    csi: np.ndarray,
    dist: np.ndarray,
    xy: np.ndarray,
    received: np.ndarray,
    links: np.ndarray,
    node_rep: np.ndarray,
    table: np.ndarray,
    range_m: float,
) -> tuple[float, int]:
    """A CSI report reaches the relay: keep each node's report that got through, then choose
    modes and rates from the reported CSI (mode -1, rate 0 beyond range). Returns (psi, number
    of nodes that have never reported)."""
    n = csi.shape[0]
    psi = 0.0
    missing = 0
    for i in range(n):
        if received[i]:
            links[CSI_REP, i] = csi[i]
            links[CSI_TIME, i] = t_meas
            links[D_REP, i] = dist[i]
            node_rep[i, 0] = xy[i, 0]
            node_rep[i, 1] = xy[i, 1]
        if math.isnan(links[CSI_TIME, i]):
            missing += 1
            m = -1
        elif links[D_REP, i] <= range_m:
            m = mode_of(links[CSI_REP, i], table)
        else:
            m = -1
        links[MODE, i] = m
        rate = table[1, m] if m >= 0 else 0.0
        links[RATES_REP, i] = rate
        psi += rate
    return psi, missing


@kernel
def sense_at(
    relay: np.ndarray,
    node_xy: np.ndarray,
    fade: np.ndarray,
    dz2: np.ndarray,
    chan: np.ndarray,
    h_true: np.ndarray,
    d_true: np.ndarray,
) -> None:
    """True CSI and distance of every link into the state rows ``h_true`` and ``d_true``, for
    the relay's current position, nodes at ``node_xy`` and fading ``fade``."""
    link_csi(relay[X], relay[Y], node_xy, dz2, fade, chan, h_true, d_true)


@kernel
def advance(
    relay: np.ndarray,
    dx: float,
    dy: float,
    max_turn_rad: float,
    step_m: float,
    t_s: float,
    links: np.ndarray,
    table: np.ndarray,
    range_m: float,
) -> float:
    """End of a control period: account for it (see :func:`account`), then turn towards
    ``(dx, dy)`` within the limit (``dx = dy = 0``: keep the heading) and advance one period.
    The position the period started from stays in ``relay[X0], relay[Y0]``."""
    achieved = account(t_s, links, table, range_m)
    if dx != 0.0 or dy != 0.0:
        relay[HX], relay[HY] = steer(relay[HX], relay[HY], dx, dy, max_turn_rad)
    relay[X0], relay[Y0] = relay[X], relay[Y]
    relay[X] += step_m * relay[HX]
    relay[Y] += step_m * relay[HY]
    return achieved


@kernel
def account(t_s: float, links: np.ndarray, table: np.ndarray, range_m: float) -> float:
    """One period's bookkeeping: the rates actually carried (the planned mode works if the true
    SNR reaches its lower bound and the link is within range), added to the per-link sums, and
    the age of every report at ``t_s``. Returns the achieved throughput."""
    psi = 0.0
    for i in range(links.shape[1]):
        m = int(links[MODE, i])
        r = 0.0
        if m >= 0 and links[D_TRUE, i] <= range_m and links[H_TRUE, i] >= table[0, m]:
            r = table[1, m]
        links[RATE_TRUE, i] = r
        links[RATE_SUM, i] += r
        links[AGE, i] = t_s - links[CSI_TIME, i]
        psi += r
    return psi


@kernel
def end_to_end(links: np.ndarray) -> tuple[float, float]:
    """(flow, fair) of the rates carried this period (docs/model.md, "End-to-end throughput"):
    flow = min(C_0, sum_i C_i), what the relay can carry between the GS and the mission UAVs
    when the GS hop is shared; fair = n * min(C_0 / n, min_i C_i), the max-min fair total."""
    n = links.shape[1] - 1
    c0 = links[RATE_TRUE, 0]
    total = 0.0
    least = math.inf
    for i in range(1, n + 1):
        r = links[RATE_TRUE, i]
        total += r
        least = min(least, r)
    return min(c0, total), n * min(c0 / n, least)


@kernel
def row_sums(links: np.ndarray) -> tuple[float, float]:
    """(sum of true CSI, achieved throughput) of the current period, summed in link order."""
    sum_h = 0.0
    sum_rate = 0.0
    for i in range(links.shape[1]):
        sum_h += links[H_TRUE, i]
        sum_rate += links[RATE_TRUE, i]
    return sum_h, sum_rate


@kernel
def record_row(
    tick: int,
    t_s: float,
    relay: np.ndarray,
    links: np.ndarray,
    planned: float,
    flow: float,
    fair: float,
    trace_row: np.ndarray,
    link_rows: np.ndarray,
) -> None:
    """Write the record of the period just decided: ``trace_row[:10]`` (see
    ``relaysim.columns.TRACE_BASE``; the relay position is where the period started, the heading
    the one it flew) and ``link_rows`` (links x ``LINK_COLUMNS``)."""
    L = links
    sum_h, sum_rate = row_sums(links)
    trace_row[0] = tick
    trace_row[1] = t_s
    trace_row[2] = relay[X0]
    trace_row[3] = relay[Y0]
    trace_row[4] = math.degrees(math.atan2(relay[HY], relay[HX]))
    trace_row[5] = sum_rate
    trace_row[6] = planned
    trace_row[7] = sum_h
    trace_row[8], trace_row[9] = flow, fair  # end_to_end of the period, computed once by the caller
    rows = (H_TRUE, CSI_REP, RATE_TRUE, D_TRUE, AGE)
    for i in range(L.shape[1]):
        for c in range(5):
            link_rows[i, c] = L[rows[c], i]
