"""The model's pieces of a control period: report reception, sensing, accounting, flight and
the record row. The order they run in is :mod:`relaysim.engine.period`'s alone.

Per-link quantities are rows of one ``(LINK_ROWS, n+1)`` array and the relay's position and
heading slots of one small array (names in :mod:`relaysim.layout`).
"""

from __future__ import annotations

import math

import numpy as np

from relaysim import energy as E
from relaysim.atmosphere import state as air
from relaysim.channel import dz2_at, link_csi
from relaysim.compiled import kernel
from relaysim.kinematics import STANDARD_GRAVITY_MPS2, steer, turn
from relaysim.layout import (
    LINK_RECORD,
    VEH_CMD,
    CmdField,
    LinkColumn,
    LinkField,
    LinkRow,
    OwnField,
    RateRow,
    RelaySlot,
    TraceBase,
    TraceEnergy,
    VehSlot,
)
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
    modes and rates from the reported CSI (mode -1, rate 0 beyond range or with no signal).
    Returns (psi, number of nodes that have never reported)."""
    n = csi.shape[0]
    psi = 0.0
    missing = 0
    for i in range(n):
        if received[i]:
            links[LinkField.csi, i] = csi[i]
            links[LinkField.csi_time_s, i] = t_meas
            links[LinkRow.D_REP, i] = dist[i]
            node_rep[i, 0] = xy[i, 0]
            node_rep[i, 1] = xy[i, 1]
        if math.isnan(links[LinkField.csi_time_s, i]):
            missing += 1
            m = -1
        elif links[LinkRow.D_REP, i] <= range_m and links[LinkField.csi, i] > 0.0:
            m = mode_of(links[LinkField.csi, i], table)
        else:
            m = -1
        links[LinkRow.MODE, i] = m
        rate = table[RateRow.RATE, m] if m >= 0 else 0.0
        links[LinkField.rates_bps, i] = rate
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
    link_csi(relay[RelaySlot.X], relay[RelaySlot.Y], node_xy, dz2, fade, chan, h_true, d_true)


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
    The position the period started from stays in ``relay[RelaySlot.X0], relay[RelaySlot.Y0]``."""
    achieved = account(t_s, links, table, range_m)
    if dx != 0.0 or dy != 0.0:
        hx, hy = steer(relay[RelaySlot.HX], relay[RelaySlot.HY], dx, dy, max_turn_rad)
        relay[RelaySlot.HX], relay[RelaySlot.HY] = hx, hy
    move(relay, step_m)
    return achieved


@kernel
def move(relay: np.ndarray, step_m: float) -> None:
    """Fly ``step_m`` along the heading; the position the period started from stays in
    ``relay[RelaySlot.X0], relay[RelaySlot.Y0]``."""
    relay[RelaySlot.X0], relay[RelaySlot.Y0] = relay[RelaySlot.X], relay[RelaySlot.Y]
    relay[RelaySlot.X] += step_m * relay[RelaySlot.HX]
    relay[RelaySlot.Y] += step_m * relay[RelaySlot.HY]


@kernel
def fly(relay: np.ndarray, veh: np.ndarray, c: np.ndarray, dx: float, dy: float, max_turn_rad: float,
        t_s: float) -> float:  # fmt: skip
    """One period of the solar-powered relay (energy on; docs/model.md, "Energy"), after
    :func:`account`: turn towards ``(dx, dy)`` within the limit, take the commands in
    ``veh[VEH_CMD:]`` within the airframe's limits, draw the power that costs from the sun and the
    battery and fly the period (what the strategy sees, ``veh[:N_OWN]``, follows). Returns the
    altitude before the period (the caller moves the links when it changed)."""
    dt = c[E.DT]
    turned = 0.0
    if dx != 0.0 or dy != 0.0:
        hx, hy, turned = turn(relay[RelaySlot.HX], relay[RelaySlot.HY], dx, dy, max_turn_rad)
        relay[RelaySlot.HX], relay[RelaySlot.HY] = hx, hy
    hx, hy = relay[RelaySlot.HX], relay[RelaySlot.HY]
    z = veh[OwnField.altitude_m]
    if z != veh[VehSlot.RHO_Z]:  # the air at this altitude and what follows from it (level flight: once)
        _, veh[VehSlot.PRESSURE], rho = air(z)
        veh[VehSlot.RHO], veh[VehSlot.RHO_Z] = rho, z
        veh[VehSlot.V_STALL] = E.stall_speed(c[E.KSTALL], rho)
    rho = veh[VehSlot.RHO]
    # Speed: as commanded (else held), at least the stall speed, at most the maximum.
    v = veh[VEH_CMD + CmdField.speed_mps]
    if math.isnan(v):
        v = veh[OwnField.speed_mps]
    v = min(max(v, veh[VehSlot.V_STALL]), c[E.V_MAX])
    # Bank of the coordinated turn flown this period: tan(bank) = omega v / g.
    # (turned > 0: counter-clockwise, a left turn; positive bank: right wing down.)
    tan_b = -(turned / dt) * v / STANDARD_GRAVITY_MPS2
    n = math.sqrt(1.0 + tan_b * tan_b)
    p_drag = E.drag_power(v, n, c[E.KA], c[E.KB], rho)
    # The sun, once a simulated second (it moves 0.004 degrees in one).
    second = math.floor(t_s)
    if second != veh[VehSlot.SUN_T]:
        s = c[E.S0] + second
        # The sun where the relay is.
        sin_lat, cos_lat, lon = E.where(relay[RelaySlot.X], relay[RelaySlot.Y], c)
        se, sn, su = sun_vector(s, sin_lat, cos_lat, lon)
        veh[VehSlot.SUN_E], veh[VehSlot.SUN_N], veh[VehSlot.SUN_U] = se, sn, su
        veh[OwnField.sun_elevation_deg] = math.degrees(math.asin(min(1.0, max(-1.0, su))))
        veh[VehSlot.G_BEAM] = beam_wm2(su, veh[VehSlot.PRESSURE], extraterrestrial_wm2(s))
        veh[VehSlot.SUN_T] = second
    p_solar = 0.0
    if veh[VehSlot.G_BEAM] > 0.0:
        # The panels' tilt: this period's bank, the latest period's climb angle.
        sin_p, cos_p = 0.0, 1.0
        if veh[VehSlot.VZ] != 0.0:
            sin_p = min(1.0, max(-1.0, veh[VehSlot.VZ] / v))
            cos_p = math.sqrt(1.0 - sin_p * sin_p)
        cos_b = 1.0 / n
        se, sn, su = veh[VehSlot.SUN_E], veh[VehSlot.SUN_N], veh[VehSlot.SUN_U]
        cos_i = E.panel_cosine(hx, hy, tan_b * cos_b, cos_b, sin_p, cos_p, se, sn, su)
        p_solar = c[E.K_PANEL] * veh[VehSlot.G_BEAM] * max(0.0, cos_i)
    # Climb: as commanded (else hold the altitude), kept in the altitude band, at most what the
    # motors can give (all they have; only the sun's surplus over the loads when the battery
    # is empty), at least the glide with the motors off.
    e = veh[VehSlot.E]
    motor_w = c[E.P_MOTOR_MAX] if e > 0.0 else min(c[E.P_MOTOR_MAX], max(0.0, p_solar - c[E.P_LOADS]))
    weight = c[E.WEIGHT]
    vz = 0.0
    target, climb = veh[VEH_CMD + CmdField.target_altitude_m], veh[VEH_CMD + CmdField.climb_mps]
    if not math.isnan(target):
        vz = (target - z) / dt
    elif not math.isnan(climb):
        vz = climb
    veh[VehSlot.V_CMD], veh[VehSlot.VZ_CMD] = veh[VEH_CMD + CmdField.speed_mps], vz
    if vz > 0.0 and z + vz * dt > c[E.Z_MAX]:
        vz = max(0.0, (c[E.Z_MAX] - z) / dt)
    elif vz < 0.0 and z + vz * dt < c[E.Z_MIN]:
        vz = min(0.0, (c[E.Z_MIN] - z) / dt)
    vz = max(min(vz, (c[E.ETA] * motor_w - p_drag) / weight), -p_drag / weight)
    p_elec = max(0.0, p_drag + weight * vz) / c[E.ETA] + c[E.P_LOADS]
    e_new, curtailed, unserved = E.battery_step(
        e, c[E.E_MAX], p_solar - p_elec, dt, c[E.ETA_C], c[E.ETA_D], c[E.TAPER], c[E.TAPER_K]
    )
    veh[VehSlot.E] = e_new
    veh[OwnField.soc] = e_new / c[E.E_MAX]
    veh[VehSlot.HARVEST] += p_solar * dt
    veh[VehSlot.USED] += p_elec * dt
    veh[VehSlot.CURTAILED] += curtailed * dt
    veh[VehSlot.UNSERVED] += unserved * dt
    veh[VehSlot.E_MIN] = min(veh[VehSlot.E_MIN], e_new)
    if e_new == 0.0 and math.isnan(veh[VehSlot.T_EMPTY]):
        veh[VehSlot.T_EMPTY] = t_s + dt
    veh[OwnField.solar_w], veh[OwnField.electrical_w] = p_solar, p_elec
    veh[OwnField.speed_mps], veh[VehSlot.VZ] = v, vz
    veh[VehSlot.BANK] = tan_b  # the angle is taken when a period is recorded
    # Fly the period.
    move(relay, v * dt)
    veh[VehSlot.Z0] = z
    z_new = z + vz * dt
    veh[OwnField.altitude_m] = z_new
    return z


@kernel
def move_links(z: float, node_alt: np.ndarray, dz2: np.ndarray) -> None:
    """The squared altitude differences of the links for a relay at altitude ``z``: the
    channel's law, :func:`relaysim.channel.dz2_at`."""
    dz2_at(z, node_alt, dz2)


@kernel
def record_energy(veh: np.ndarray, row: np.ndarray, at: int) -> None:
    """The energy columns of a recorded period (:class:`~relaysim.layout.TraceEnergy`) at
    ``row[at:]``: altitude at the period's start, what it flew and was commanded, and the
    battery's state of charge after it."""
    row[at + TraceEnergy.altitude_m] = veh[VehSlot.Z0]
    row[at + TraceEnergy.speed_mps] = veh[OwnField.speed_mps]
    row[at + TraceEnergy.climb_mps] = veh[VehSlot.VZ]
    row[at + TraceEnergy.bank_deg] = math.degrees(math.atan(veh[VehSlot.BANK]))
    row[at + TraceEnergy.speed_cmd_mps] = veh[VehSlot.V_CMD]
    row[at + TraceEnergy.climb_cmd_mps] = veh[VehSlot.VZ_CMD]
    row[at + TraceEnergy.soc] = veh[OwnField.soc]
    row[at + TraceEnergy.solar_w] = veh[OwnField.solar_w]
    row[at + TraceEnergy.electrical_w] = veh[OwnField.electrical_w]
    row[at + TraceEnergy.sun_elevation_deg] = veh[OwnField.sun_elevation_deg]


@kernel
def account(t_s: float, links: np.ndarray, table: np.ndarray, range_m: float) -> float:
    """One period's bookkeeping: the rates actually carried (the planned mode works if the true
    SNR is above 0, reaches its lower bound and the link is within range), added to the per-link sums, and
    the age of every report at ``t_s``. Returns the achieved throughput."""
    psi = 0.0
    for i in range(links.shape[1]):
        m = int(links[LinkRow.MODE, i])
        r = 0.0
        if (
            m >= 0
            and links[LinkRow.D_TRUE, i] <= range_m
            and links[LinkRow.H_TRUE, i] > 0.0
            and links[LinkRow.H_TRUE, i] >= table[RateRow.LOWER, m]
        ):
            r = table[RateRow.RATE, m]
        links[LinkRow.RATE_TRUE, i] = r
        links[LinkRow.RATE_SUM, i] += r
        links[LinkRow.AGE, i] = t_s - links[LinkField.csi_time_s, i]
        psi += r
    return psi


@kernel
def end_to_end(links: np.ndarray) -> tuple[float, float]:
    """(flow, fair) of the rates carried this period (docs/model.md, "End-to-end throughput"):
    flow = min(C_0, sum_i C_i), what the relay can carry between the GS and the mission UAVs
    when the GS hop is shared; fair = n * min(C_0 / n, min_i C_i), the max-min fair total."""
    n = links.shape[1] - 1
    c0 = links[LinkRow.RATE_TRUE, 0]
    total = 0.0
    least = math.inf
    for i in range(1, n + 1):
        r = links[LinkRow.RATE_TRUE, i]
        total += r
        least = min(least, r)
    return min(c0, total), n * min(c0 / n, least)


@kernel
def row_sums(links: np.ndarray) -> tuple[float, float]:
    """(sum of true CSI, achieved throughput) of the current period, summed in link order."""
    sum_h = 0.0
    sum_rate = 0.0
    for i in range(links.shape[1]):
        sum_h += links[LinkRow.H_TRUE, i]
        sum_rate += links[LinkRow.RATE_TRUE, i]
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
    node_xy: np.ndarray,
    trace_row: np.ndarray,
    link_rows: np.ndarray,
) -> None:
    """Write the record of the period just decided: ``trace_row``'s :class:`~relaysim.layout.TraceBase`
    columns (the relay position is where the period started, the heading the one it flew) and
    ``link_rows`` (links x :class:`~relaysim.layout.LinkColumn`, from the rows ``LINK_RECORD``
    and the nodes' positions ``node_xy`` at the period's start)."""
    L = links
    sum_h, sum_rate = row_sums(links)
    trace_row[TraceBase.tick] = tick
    trace_row[TraceBase.time_s] = t_s
    trace_row[TraceBase.relay_x_m] = relay[RelaySlot.X0]
    trace_row[TraceBase.relay_y_m] = relay[RelaySlot.Y0]
    trace_row[TraceBase.heading_deg] = math.degrees(math.atan2(relay[RelaySlot.HY], relay[RelaySlot.HX]))
    trace_row[TraceBase.throughput_bps] = sum_rate
    trace_row[TraceBase.planned_throughput_bps] = planned
    trace_row[TraceBase.sum_csi] = sum_h
    # end_to_end of the period, computed once by the caller
    trace_row[TraceBase.flow_bps], trace_row[TraceBase.fair_bps] = flow, fair
    for i in range(L.shape[1]):
        for c in range(len(LINK_RECORD)):
            link_rows[i, c] = L[LINK_RECORD[c], i]
        link_rows[i, LinkColumn.node_x_m] = node_xy[i, 0]
        link_rows[i, LinkColumn.node_y_m] = node_xy[i, 1]
