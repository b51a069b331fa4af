"""One control period, written once: the compiled steps and the compiled loop that runs them.

A period k runs in this order (the phases of :mod:`relaysim.engine.processes`):

1. CSI (:func:`csi_phase`): if a CSI instant falls on the tick, every node measures its CSI
   (true CSI times the estimation error) and reports it with its position; the report is
   received at once (no latency) or kept for a delayed delivery the event loop schedules.
2. Delivery of earlier reports due now (SimPy events, between the steps).
3. Control, before the decision (:func:`before_decision`): the true link state at the relay's
   position; the strategy may decide once every node has reported at least once.
4. The decision: the strategy's ``decide`` (event mode, from Python) or its decision kernel
   (fused mode, compiled).
5. Control, after the decision (:func:`after_decision`): check the heading, account for the
   period (rates actually carried, running sums, report ages), turn within the limit, advance,
   and record the period if it is a recorded one.

Event mode calls :func:`pre` (1 and 3) for the first period of a stretch and then
:func:`post_pre` (5, then 1 and 3 of the next period) from Python after each ``decide``;
:func:`run_stretch` runs the same steps with the decision kernel for a stretch of periods in
compiled code (fused mode), and the bench floor is :func:`run_stretch` over one block with
nothing else around it. Nothing else knows the order of work within a period.
"""

from __future__ import annotations

import math

import numpy as np

from relaysim.compiled import step
from relaysim.contract import CONTROLS, N_ENERGY, N_LINK_FIELDS, PACKED
from relaysim.energy import Z_FLOOR
from relaysim.engine.kernels import (
    account,
    advance,
    end_to_end,
    fly,
    move_links,
    receive,
    record_energy,
    record_row,
    sense_at,
)
from relaysim.engine.state import INVALID_HEADING, RELAY_LOST
from relaysim.layout import (
    ENERGY_AT,
    CmdField,
    LinkField,
    LinkRow,
    OwnField,
    RelaySlot,
    VehSlot,
    WindSlot,
    wind_at,
)
from relaysim.wind import drift, record_wind, sample_window, wind_held, wind_now, wind_seen

#: Where the wind columns start in a trace row, with the energy model off and on.
WIND_AT, WIND_AT_ENERGY = wind_at(False), wind_at(True)

#: The contract codes run_stretch tells apart (relaysim.contract).
PACKED_CODE, CONTROLS_CODE = PACKED.code, CONTROLS.code


@step
def csi_phase(st, tick):
    """Step 1: the CSI instant on this tick, if there is one."""
    t_us = tick * st.dt_us
    if t_us % st.csi_period_us != 0:
        return
    links = st.links
    j = tick - st.block_start
    node_xy = st.node_block[j]
    h, d = links[LinkRow.H_TRUE], links[LinkRow.D_TRUE]
    sense_at(st.relay, node_xy, st.fade_block[j], st.dz2, st.chan, h, d)
    st.true_tick = tick
    r = t_us // st.csi_period_us - st.csi_first
    csi = st.csi_buf
    gain = st.gain_block[r]
    for i in range(csi.shape[0]):
        csi[i] = h[i] * gain[i]
    if st.latency_us == 0:
        st.planned, st.missing = receive(
            t_us / 1e6, csi, d, node_xy, st.recv_block[r], links, st.node_rep, st.table, st.range_m
        )
        return
    # Keep the report for a delayed delivery. NOTE: element loops, not row assignments: those
    # compile a shape check with string formatting that takes seconds to compile.
    m = st.measured
    st.meas_tick[m] = tick
    meas_csi, meas_d, meas_xy, meas_recv, recv = (
        st.meas_csi,
        st.meas_d,
        st.meas_xy,
        st.meas_recv,
        st.recv_block,
    )
    for i in range(csi.shape[0]):
        meas_csi[m, i] = csi[i]
        meas_d[m, i] = d[i]
        meas_xy[m, i, 0] = node_xy[i, 0]
        meas_xy[m, i, 1] = node_xy[i, 1]
        meas_recv[m, i] = recv[r, i]
    st.measured = m + 1


@step
def before_decision(st, tick):
    """Step 3: true link state for this tick (unless the CSI phase measured it); returns
    (ready, psi_k, psi_k-1): the strategy decides only when every node has reported. In wind,
    first the period's wind (true and as the relay estimates it, at its current altitude)."""
    if st.wind_on:
        # NOTE: the tables are loaded and the sample indices divided out only when the wind may
        # have changed (wind_held): loading five arrays and two divisions every period cost more
        # than the rest of the wind.
        t_us = tick * st.dt_us
        z, w = st.veh[OwnField.altitude_m], st.wind
        if wind_held(w, z, t_us):
            wind_seen(w, st.veh)
        else:
            g, g_from, g_until = sample_window(t_us, st.gust_us)
            r, r_from, r_until = sample_window(t_us, st.west_us)
            wind_now(w, st.wind_times, st.wind_levels, st.gust_block, g - st.gust_first, st.west_block,
                     r - st.west_first, t_us / 1e6, z, st.veh)  # fmt: skip
            w[WindSlot.FROM_US], w[WindSlot.UNTIL_US] = max(g_from, r_from), min(g_until, r_until)
    if st.true_tick != tick:
        j = tick - st.block_start
        links = st.links
        h, d = links[LinkRow.H_TRUE], links[LinkRow.D_TRUE]
        sense_at(st.relay, st.node_block[j], st.fade_block[j], st.dz2, st.chan, h, d)
        st.true_tick = tick
    veh = st.veh  # what the strategy sees: a packed kernel's own (relaysim.contract)
    veh[OwnField.throughput_bps], veh[OwnField.prev_throughput_bps] = st.planned, st.prev
    return st.missing == 0, st.planned, st.prev


@step
def after_decision(st, tick, dx, dy, decided):
    """Step 5: fly the period towards ``(dx, dy)`` (keep the heading if not ``decided``) and
    record it. Returns the status: ``INVALID_HEADING`` (and nothing changed) if a decided
    heading is not finite and non-zero."""
    if decided:
        if not (math.isfinite(dx) and math.isfinite(dy)) or (dx == 0.0 and dy == 0.0):
            st.status = INVALID_HEADING
            st.fail_dx, st.fail_dy = dx, dy
            return INVALID_HEADING
        st.decided = True
    else:
        dx = dy = 0.0
    t_s = tick * st.dt_us / 1e6
    psi = st.planned
    lost = False
    if st.energy_on:
        st.achieved_sum += account(t_s, st.links, st.table, st.range_m)
        veh, c = st.veh, st.econst
        z = fly(st.relay, veh, c, dx, dy, st.max_turn_rad, t_s)
        if veh[OwnField.altitude_m] != z:
            move_links(veh[OwnField.altitude_m], st.node_alt, st.dz2)
            lost = veh[OwnField.altitude_m] < c[Z_FLOOR]
    else:
        st.achieved_sum += advance(
            st.relay, dx, dy, st.max_turn_rad, st.step_m, t_s, st.links, st.table, st.range_m
        )
    if st.wind_on:  # the air carries the relay (after its flight through the air)
        drift(st.relay, st.wind, st.veh[OwnField.speed_mps])
    st.planned_sum += psi
    flow, fair = end_to_end(st.links)
    st.flow_sum += flow
    st.fair_sum += fair
    st.prev = psi
    if tick % st.every == 0 or lost:  # the period the relay was lost is always recorded
        r = st.rows
        row = st.trace_out[r]
        record_row(
            tick,
            t_s,
            st.relay,
            st.links,
            psi,
            flow,
            fair,
            st.node_block[tick - st.block_start],
            row,
            st.links_out[r],
        )
        if st.energy_on:
            record_energy(st.veh, row, ENERGY_AT)
        if st.wind_on:
            record_wind(st.wind, row, WIND_AT_ENERGY if st.energy_on else WIND_AT)
        record_info(st, row)
        st.rows = r + 1
    if lost:
        st.veh[VehSlot.T_LOST] = t_s + st.dt_us / 1e6
        st.status = RELAY_LOST
    return st.status


@step
def record_info(st, row):
    """The info columns of a recorded ``row``: the latest decision's diagnostics (``st.info``),
    nan before the strategy's first decision."""
    info, at = st.info, st.info_offset
    for c in range(info.shape[0]):
        row[at + c] = info[c] if st.decided else math.nan


@step
def rerecord_info(st):
    """The info columns of the latest row recorded in this stretch, again from ``st.info``:
    event mode copies a decision's diagnostics into ``st.info`` only on the periods it records
    (``tick % every == 0``); when the relay is lost in another period, that period is recorded
    all the same, and this gives its row the diagnostics of its own decision, as fused mode's
    kernel wrote them into ``st.info`` before the row was recorded."""
    if st.rows > 0:
        record_info(st, st.trace_out[st.rows - 1])


@step
def expose(st):
    """Copy what a Python strategy may see into its observation arrays (element loops: cheap,
    and the strategy can write into them without touching the state)."""
    relay, links = st.relay, st.links
    st.obs_xy[0], st.obs_xy[1] = relay[RelaySlot.X], relay[RelaySlot.Y]
    st.obs_heading[0], st.obs_heading[1] = relay[RelaySlot.HX], relay[RelaySlot.HY]
    node, obs_node, obs_links = st.node_rep, st.obs_node, st.obs_links
    for i in range(obs_links.shape[1]):
        obs_node[i, 0] = node[i, 0]
        obs_node[i, 1] = node[i, 1]
        for r in range(obs_links.shape[0]):  # the LinkField rows, the first of links
            obs_links[r, i] = links[r, i]
    eobs, obs_energy = st.eobs, st.obs_energy
    for i in range(eobs.shape[0]):
        obs_energy[i] = eobs[i]


#: What :func:`post_pre` does after a period: nothing, the CSI phase of the next period only
#: (deliveries are due before its control), or the next period's steps 1 and 3.
NEXT_NONE, NEXT_CSI, NEXT_PERIOD = 0, 1, 2


@step
def pre(st, tick, do_csi):
    """Steps 1 (if ``do_csi``) and 3 of ``tick`` (event mode, the first period of a stretch)."""
    if do_csi:
        csi_phase(st, tick)
    ready, psi, prev = before_decision(st, tick)
    if ready:
        expose(st)
    return ready, psi, prev


@step
def post_pre(st, tick, dx, dy, decided, then, speed, climb, target):
    """Step 5 of ``tick`` with the decision ``(dx, dy)`` and its commands (nan: hold), then
    (``then``) the next period's first steps: one compiled call per period in event mode.
    Returns (status, ready, psi, prev) for the next period."""
    cmd = st.command
    cmd[CmdField.speed_mps], cmd[CmdField.climb_mps], cmd[CmdField.target_altitude_m] = speed, climb, target
    status = after_decision(st, tick, dx, dy, decided)
    if status != 0 or then == NEXT_NONE:
        return status, False, 0.0, 0.0
    if then == NEXT_CSI:
        csi_phase(st, tick + 1)
        return status, False, 0.0, 0.0
    csi_phase(st, tick + 1)
    ready, psi, prev = before_decision(st, tick + 1)
    if ready:
        expose(st)
    return status, ready, psi, prev


@step
def run_stretch(st, k, k_end, skip_csi, csi_at_end):
    """Periods ``k .. k_end-1`` with the decision kernel ``st.decide``, then (``csi_at_end``)
    the CSI phase of ``k_end``; ``skip_csi``: the CSI phase of ``k`` has run already. Stops
    early after a period whose decision was invalid, and before (after its CSI phase) the first
    period at or after ``st.replan_next`` at which the strategy decides (``st.replan_stop``:
    Python replans, then the stretch goes on from there). Returns the first period not run."""
    relay, links = st.relay, st.links
    # Views made once: making them every period costs reference counting in compiled code.
    relay_xy, heading = relay[RelaySlot.X : RelaySlot.Y + 1], relay[RelaySlot.HX : RelaySlot.HY + 1]
    csi_rep, csi_time = links[LinkField.csi], links[LinkField.csi_time_s]
    rates_rep = links[LinkField.rates_bps]
    node_rep, params, info, decide = st.node_rep, st.params, st.info, st.decide
    contract, own, cmd, decide_x, decide_p = (
        st.contract,
        st.eobs,
        st.command,
        st.decide_x,
        st.decide_p,
    )  # NOTE: a function first warns
    # A packed kernel's links and own (LinkField rows, OwnField slots: whatever they hold now),
    # a controls kernel's energy (always the first N_ENERGY of own).
    link_fields, energy = links[:N_LINK_FIELDS], own[:N_ENERGY]
    dt_us = st.dt_us
    tick = k
    while True:
        if tick != k or not skip_csi:
            csi_phase(st, tick)
        if tick == k_end:
            break  # csi_at_end: deliveries are due before this period's control
        ready, psi, prev = before_decision(st, tick)
        if ready and tick >= st.replan_next:  # the strategy replans in Python first
            st.replan_stop = True
            break
        dx = dy = 0.0
        if ready:
            if contract == PACKED_CODE:
                cmd[CmdField.speed_mps] = cmd[CmdField.climb_mps] = cmd[CmdField.target_altitude_m] = np.nan
                dx, dy = decide_p(tick * dt_us / 1e6, relay_xy, heading, node_rep, link_fields, own, params,
                                  info, cmd)  # fmt: skip
            elif contract == CONTROLS_CODE:
                cmd[CmdField.speed_mps] = cmd[CmdField.climb_mps] = cmd[CmdField.target_altitude_m] = np.nan
                dx, dy = decide_x(tick * dt_us / 1e6, relay_xy, heading, node_rep, csi_rep, csi_time,
                                  rates_rep, psi, prev, params, info, energy, cmd)  # fmt: skip
            else:
                dx, dy = decide(tick * dt_us / 1e6, relay_xy, heading, node_rep, csi_rep, csi_time,
                                rates_rep, psi, prev, params, info)  # fmt: skip
        if after_decision(st, tick, dx, dy, ready):
            break
        tick += 1
        if tick == k_end and not csi_at_end:
            break
    return tick


@step
def deliver(st, t_meas_s, csi, dist, node_xy, received):
    """Step 2: a delayed (or between-ticks) CSI report reaches the relay (see ``receive``)."""
    st.planned, st.missing = receive(
        t_meas_s, csi, dist, node_xy, received, st.links, st.node_rep, st.table, st.range_m
    )
