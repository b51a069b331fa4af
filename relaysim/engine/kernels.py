"""Per-period engine kernels, shared by event mode and the fused compiled loop.

The engine keeps per-link quantities in one ``(ROWS, n+1)`` float array (rows named below) and
the relay's position and heading in one small array, so a kernel takes one argument for each.
Kernels called from Python every period take flat 1-D views and reshape them inside (free in
compiled code): numba unboxes a 1-D array argument about three times faster than a 2-D one.
"""

from __future__ import annotations

import math

import numpy as np

from relaysim._jit import kernel
from relaysim.channel import link_csi
from relaysim.kinematics import steer
from relaysim.rates import mode_of

#: Rows of the per-link state array ``World.links`` (shape ``(ROWS, n+1)``). One packed array
#: keeps numba dispatch cheap: a kernel takes it as one argument instead of ten.
H_TRUE, D_TRUE, RATE_TRUE, RATE_SUM, CSI_REP, CSI_TIME, AGE, RATES_REP, MODE, D_REP = range(10)
ROWS = 10
#: Slots of the relay state array ``World.relay``: position, unit heading, and the position the
#: latest period started from.
X, Y, HX, HY, X0, Y0 = range(6)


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
def sense(
    j: int,
    relay: np.ndarray,
    node_block: np.ndarray,
    fade_block: np.ndarray,
    dz2: np.ndarray,
    chan: np.ndarray,
    links: np.ndarray,
) -> None:
    """:func:`sense_at` row ``j`` of the current block; ``node_block``, ``fade_block`` and
    ``links`` are flat views (for calls from Python)."""
    n = dz2.shape[0]
    L = links.reshape((ROWS, n))
    sense_at(
        relay,
        node_block.reshape((-1, n, 2))[j],
        fade_block.reshape((-1, n))[j],
        dz2,
        chan,
        L[H_TRUE],
        L[D_TRUE],
    )


@kernel
def sense_and_receive(
    j: int,
    t_s: float,
    relay: np.ndarray,
    node_block: np.ndarray,
    fade_block: np.ndarray,
    dz2: np.ndarray,
    chan: np.ndarray,
    links: np.ndarray,
    node_rep: np.ndarray,
    table: np.ndarray,
    received: np.ndarray,
) -> tuple[float, int]:
    """Perfect, instant CSI (the paper's assumption 2): measure at a tick and deliver at once.
    Array arguments are flat views (see above)."""
    n = dz2.shape[0]
    sense(j, relay, node_block, fade_block, dz2, chan, links)
    L = links.reshape((ROWS, n))
    return receive(
        t_s,
        L[H_TRUE],
        L[D_TRUE],
        node_block.reshape((-1, n, 2))[j],
        received,
        L,
        node_rep.reshape((n, 2)),
        table.reshape((2, -1)),
        chan[3],
    )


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
def fly(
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
    """:func:`advance` with flat ``links`` and ``table`` views (for calls from Python)."""
    return advance(
        relay, dx, dy, max_turn_rad, step_m, t_s, links.reshape((ROWS, -1)), table.reshape((2, -1)), range_m
    )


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
def row_sums(links: np.ndarray) -> tuple[float, float]:
    """(sum of true CSI, achieved throughput) of the current period, summed in link order."""
    L = links.reshape((ROWS, -1))
    sum_h = 0.0
    sum_rate = 0.0
    for i in range(L.shape[1]):
        sum_h += L[H_TRUE, i]
        sum_rate += L[RATE_TRUE, i]
    return sum_h, sum_rate


#: Columns of a recorded trace row before the strategy's info values, and of a link row.
TRACE_BASE = (
    "tick",
    "time_s",
    "relay_x_m",
    "relay_y_m",
    "heading_deg",
    "throughput_bps",
    "planned_throughput_bps",
    "sum_csi",
)
LINK_COLUMNS = ("csi", "csi_reported", "rate_bps", "distance_m", "csi_age_s")


@kernel
def record_row(
    tick: int,
    t_s: float,
    relay: np.ndarray,
    links: np.ndarray,
    planned: float,
    trace_row: np.ndarray,
    link_rows: np.ndarray,
) -> None:
    """Write the record of the period just decided: ``trace_row[:8]`` (see ``TRACE_BASE``; the
    relay position is where the period started, the heading the one it flew) and ``link_rows``
    (links x ``LINK_COLUMNS``)."""
    L = links.reshape((ROWS, -1))
    sum_h, sum_rate = row_sums(links)
    trace_row[0] = tick
    trace_row[1] = t_s
    trace_row[2] = relay[X0]
    trace_row[3] = relay[Y0]
    trace_row[4] = math.degrees(math.atan2(relay[HY], relay[HX]))
    trace_row[5] = sum_rate
    trace_row[6] = planned
    trace_row[7] = sum_h
    rows = (H_TRUE, CSI_REP, RATE_TRUE, D_TRUE, AGE)
    for i in range(L.shape[1]):
        for c in range(5):
            link_rows[i, c] = L[rows[c], i]
