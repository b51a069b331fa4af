"""The model's pieces of a control period: report reception, sensing, accounting, flight and
the record row. The order they run in is :mod:`relaysim.engine.period`'s alone.

Per-link quantities are rows of one ``(ROWS, n+1)`` array and the relay's position and heading
slots of one small array (names in :mod:`relaysim.engine.state`).
"""

from __future__ import annotations

import math

import numpy as np

from relaysim import energy as E
from relaysim.atmosphere import state as air
from relaysim.channel import dz2_at, link_csi
from relaysim.compiled import kernel
from relaysim.engine.state import (
    AGE,
    BANK,
    CMD,
    CMD_CLIMB,
    CMD_SPEED,
    CMD_TARGET,
    CSI_REP,
    CSI_TIME,
    CURTAILED,
    D_REP,
    D_TRUE,
    E_MIN,
    G_BEAM,
    H_TRUE,
    HARVEST,
    HX,
    HY,
    MODE,
    P_ELEC,
    P_SOLAR,
    PRESSURE,
    RATE_SUM,
    RATE_TRUE,
    RATES_REP,
    RHO,
    RHO_Z,
    SOC,
    SUN_E,
    SUN_EL,
    SUN_N,
    SUN_T,
    SUN_U,
    T_EMPTY,
    UNSERVED,
    USED,
    V_CMD,
    V_STALL,
    VZ,
    VZ_CMD,
    X0,
    Y0,
    Z0,
    V,
    X,
    Y,
    Z,
)
from relaysim.engine.state import E as E_J
from relaysim.kinematics import STANDARD_GRAVITY_MPS2, steer, turn
from relaysim.rates import mode_of
from relaysim.sun import beam_wm2, extraterrestrial_wm2, sun_vector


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
    move(relay, step_m)
    return achieved


@kernel
def move(relay: np.ndarray, step_m: float) -> None:
    """Fly ``step_m`` along the heading; the position the period started from stays in
    ``relay[X0], relay[Y0]``."""
    relay[X0], relay[Y0] = relay[X], relay[Y]
    relay[X] += step_m * relay[HX]
    relay[Y] += step_m * relay[HY]


@kernel
def fly(relay: np.ndarray, veh: np.ndarray, c: np.ndarray, dx: float, dy: float, max_turn_rad: float,
        t_s: float) -> float:  # fmt: skip
    """One period of the solar-powered relay (energy on; docs/model.md, "Energy"), after
    :func:`account`: turn towards ``(dx, dy)`` within the limit, take the commands in
    ``veh[CMD:]`` within the airframe's limits, draw the power that costs from the sun and the
    battery and fly the period (what the strategy sees, ``veh[EOBS:]``, follows). Returns the
    altitude before the period (the caller moves the links when it changed)."""
    dt = c[E.DT]
    turned = 0.0
    if dx != 0.0 or dy != 0.0:
        relay[HX], relay[HY], turned = turn(relay[HX], relay[HY], dx, dy, max_turn_rad)
    hx, hy = relay[HX], relay[HY]
    z = veh[Z]
    if z != veh[RHO_Z]:  # the air at this altitude and what follows from it (level flight: once)
        _, veh[PRESSURE], rho = air(z)
        veh[RHO], veh[RHO_Z] = rho, z
        veh[V_STALL] = E.stall_speed(c[E.KSTALL], rho)
    rho = veh[RHO]
    # Speed: as commanded (else held), at least the stall speed, at most the maximum.
    v = veh[CMD + CMD_SPEED]
    if math.isnan(v):
        v = veh[V]
    v = min(max(v, veh[V_STALL]), c[E.V_MAX])
    # Bank of the coordinated turn flown this period: tan(bank) = omega v / g.
    # (turned > 0: counter-clockwise, a left turn; positive bank: right wing down.)
    tan_b = -(turned / dt) * v / STANDARD_GRAVITY_MPS2
    n = math.sqrt(1.0 + tan_b * tan_b)
    p_drag = E.drag_power(v, n, c[E.KA], c[E.KB], rho)
    # The sun, once a simulated second (it moves 0.004 degrees in one).
    second = math.floor(t_s)
    if second != veh[SUN_T]:
        s = c[E.S0] + second
        sin_lat, cos_lat, lon = E.where(relay[X], relay[Y], c)  # the sun where the relay is
        se, sn, su = sun_vector(s, sin_lat, cos_lat, lon)
        veh[SUN_E], veh[SUN_N], veh[SUN_U] = se, sn, su
        veh[SUN_EL] = math.degrees(math.asin(min(1.0, max(-1.0, su))))
        veh[G_BEAM] = beam_wm2(su, veh[PRESSURE], extraterrestrial_wm2(s))
        veh[SUN_T] = second
    p_solar = 0.0
    if veh[G_BEAM] > 0.0:
        # The panels' tilt: this period's bank, the latest period's climb angle.
        sin_p, cos_p = 0.0, 1.0
        if veh[VZ] != 0.0:
            sin_p = min(1.0, max(-1.0, veh[VZ] / v))
            cos_p = math.sqrt(1.0 - sin_p * sin_p)
        cos_b = 1.0 / n
        cos_i = E.panel_cosine(hx, hy, tan_b * cos_b, cos_b, sin_p, cos_p, veh[SUN_E], veh[SUN_N], veh[SUN_U])
        p_solar = c[E.K_PANEL] * veh[G_BEAM] * max(0.0, cos_i)
    # Climb: as commanded (else hold the altitude), kept in the altitude band, at most what the
    # motors can give (all they have; only the sun's surplus over the loads when the battery
    # is empty), at least the glide with the motors off.
    e = veh[E_J]
    motor_w = c[E.P_MOTOR_MAX] if e > 0.0 else min(c[E.P_MOTOR_MAX], max(0.0, p_solar - c[E.P_LOADS]))
    weight = c[E.WEIGHT]
    vz = 0.0
    target, climb = veh[CMD + CMD_TARGET], veh[CMD + CMD_CLIMB]
    if not math.isnan(target):
        vz = (target - z) / dt
    elif not math.isnan(climb):
        vz = climb
    veh[V_CMD], veh[VZ_CMD] = veh[CMD + CMD_SPEED], vz
    if vz > 0.0 and z + vz * dt > c[E.Z_MAX]:
        vz = max(0.0, (c[E.Z_MAX] - z) / dt)
    elif vz < 0.0 and z + vz * dt < c[E.Z_MIN]:
        vz = min(0.0, (c[E.Z_MIN] - z) / dt)
    vz = max(min(vz, (c[E.ETA] * motor_w - p_drag) / weight), -p_drag / weight)
    p_elec = max(0.0, p_drag + weight * vz) / c[E.ETA] + c[E.P_LOADS]
    e_new, curtailed, unserved = E.battery_step(
        e, c[E.E_MAX], p_solar - p_elec, dt, c[E.ETA_C], c[E.ETA_D], c[E.TAPER], c[E.TAPER_K]
    )
    veh[E_J] = e_new
    veh[SOC] = e_new / c[E.E_MAX]
    veh[HARVEST] += p_solar * dt
    veh[USED] += p_elec * dt
    veh[CURTAILED] += curtailed * dt
    veh[UNSERVED] += unserved * dt
    veh[E_MIN] = min(veh[E_MIN], e_new)
    if e_new == 0.0 and math.isnan(veh[T_EMPTY]):
        veh[T_EMPTY] = t_s + dt
    veh[P_SOLAR], veh[P_ELEC], veh[V], veh[VZ] = p_solar, p_elec, v, vz
    veh[BANK] = tan_b  # the angle is taken when a period is recorded
    # Fly the period.
    move(relay, v * dt)
    veh[Z0] = z
    z_new = z + vz * dt
    veh[Z] = z_new
    return z


@kernel
def move_links(z: float, node_alt: np.ndarray, dz2: np.ndarray) -> None:
    """The squared altitude differences of the links for a relay at altitude ``z``: the
    channel's law, :func:`relaysim.channel.dz2_at`."""
    dz2_at(z, node_alt, dz2)


@kernel
def record_energy(veh: np.ndarray, row: np.ndarray, at: int) -> None:
    """The energy columns of a recorded period (``relaysim.columns.TRACE_ENERGY``) at
    ``row[at:]``: altitude at the period's start, what it flew and was commanded, and the
    battery's state of charge after it."""
    row[at] = veh[Z0]
    row[at + 1] = veh[V]
    row[at + 2] = veh[VZ]
    row[at + 3] = math.degrees(math.atan(veh[BANK]))
    row[at + 4] = veh[V_CMD]
    row[at + 5] = veh[VZ_CMD]
    row[at + 6] = veh[SOC]
    row[at + 7] = veh[P_SOLAR]
    row[at + 8] = veh[P_ELEC]
    row[at + 9] = veh[SUN_EL]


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
