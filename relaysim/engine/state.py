"""The named state of one run, shared by compiled code and the Python side of the engine.

``RunState`` is a numba structref: one object with named fields that compiled steps read and
write as ``st.planned`` or ``st.links``, and that Python passes to them as a single argument
(numba unboxes it in one step, where ten array arguments cost ten). Python keeps references to
the same numpy arrays (``World``), so it reads relay position, links and reports without copies.
The state's array fields are borrowed views of them (:func:`_borrowed`: no reference counting in
compiled code), and its Python handle owns the arrays (``st.owners``): install an array only
through the functions here.
Scalars change only in compiled code; Python reads them through :func:`totals` and
:func:`stretch_result` and sets them through the ``set_*`` functions here.

Per-link quantities are rows of ``links`` (shape ``(LINK_ROWS, n+1)``), the relay's position and
heading slots of ``relay``, its energy state and commands slots of ``veh``: every layout is
declared by name in :mod:`relaysim.layout`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numba import types
from numba.core import cgutils
from numba.experimental import structref
from numba.extending import intrinsic

from relaysim.compiled import step
from relaysim.contract import CONTROLS, N_LINK_FIELDS, PACKED, STEER
from relaysim.layout import VEH_CMD, VEH_SLOTS, FloatConst, IntConst, LinkField

if TYPE_CHECKING:
    from relaysim.engine.world import Measured

#: ``replan_next`` of a strategy that never replans: beyond any run.
NO_REPLAN_TICK = 2**62

#: ``status`` after a stretch: every period ran, the decision of the last one was invalid, or
#: the relay fell below its floor altitude in the last one (the run ends, results kept).
OK, INVALID_HEADING, RELAY_LOST = 0, 1, 2

f8, i8, b1 = types.float64, types.int64, types.boolean
_v, _m, _c = f8[::1], f8[:, ::1], f8[:, :, ::1]

#: The decision kernels' signatures, one per contract (relaysim.contract: steer, controls, packed).
DECIDE_SIGNATURE, DECIDE_CONTROLS_SIGNATURE = STEER.signature, CONTROLS.signature
DECIDE_PACKED_SIGNATURE = PACKED.signature

FIELDS = (
    # Constants of the run.
    ("dt_us", i8),  # control period, µs
    ("csi_period_us", i8),
    ("latency_us", i8),
    ("every", i8),  # record every this many periods
    ("max_turn_rad", f8),  # per period; inf: no limit
    ("step_m", f8),  # distance flown per period
    ("range_m", f8),  # range limit D
    ("dz2", _v),  # the links' geometry for the relay's altitude (LinkGeo blocks: dz^2 first)
    ("chan", _v),  # channel parameters (ChannelParam slots, then a tabulated model's table)
    ("table", _m),  # rate table: row 0 lower bounds, row 1 rates
    ("energy_on", b1),  # the energy model flies the relay (else: constant speed and altitude)
    ("contract", i8),  # the decision kernel's contract code (relaysim.contract): decide, decide_x or decide_p
    ("info_offset", i8),  # trace column of the first info value
    ("node_alt", _v),  # altitude of each node (dz2 follows the relay's altitude)
    ("econst", _v),  # energy constants (relaysim.energy.pack)
    ("veh", _v),  # VEH_SLOTS: OwnField, then VehSlot, then CmdField (relaysim.layout)
    ("command", _v),  # veh[VEH_CMD:]: this period's speed / climb / target commands (nan: hold)
    ("eobs", _v),  # veh[:N_OWN]: what a strategy sees of it (OwnField: a packed kernel's own)
    # The relay and the links.
    ("relay", _v),  # RelaySlot
    ("links", _m),  # LINK_ROWS x (n+1): LinkField, then LinkRow
    ("node_rep", _m),  # (n+1, 2) node positions as last reported
    ("csi_buf", _v),  # scratch: the CSI being reported
    # The current block of control periods (filled by the motion process).
    ("block_start", i8),  # first control period of the block
    ("csi_first", i8),  # index of the block's first CSI instant
    ("node_block", _c),  # (B, n+1, 2) node positions
    ("fade_block", _m),  # (B, n+1) |g|^2
    ("gain_block", _m),  # (CSI instants, n+1) CSI estimation error factor
    ("recv_block", b1[:, ::1]),  # (CSI instants, n+1) report got through
    # What the relay holds.
    ("planned", f8),  # psi from the reported CSI
    ("missing", i8),  # nodes that have never reported
    ("true_tick", i8),  # the period the true link rows are for
    # Reports measured on a tick and not yet delivered (CSI latency).
    ("measured", i8),
    ("meas_tick", i8[::1]),
    ("meas_csi", _m),
    ("meas_d", _m),
    ("meas_xy", _c),
    ("meas_recv", b1[:, ::1]),
    # Control.
    ("prev", f8),  # psi of the previous period (nan before the first)
    ("achieved_sum", f8),
    ("planned_sum", f8),
    ("flow_sum", f8),  # end-to-end metrics, summed (docs/model.md)
    ("fair_sum", f8),
    ("decided", b1),  # the strategy has decided at least once
    ("status", i8),
    ("fail_dx", f8),
    ("fail_dy", f8),
    ("replan_next", i8),  # a stretch stops before the first decision at or after this tick (replan)
    ("replan_stop", b1),  # the latest stretch stopped there
    # The decision kernel (fused mode) and its arrays.
    ("decide", types.FunctionType(DECIDE_SIGNATURE)),
    ("decide_x", types.FunctionType(DECIDE_CONTROLS_SIGNATURE)),
    ("decide_p", types.FunctionType(DECIDE_PACKED_SIGNATURE)),
    ("params", _v),
    ("info", _v),  # the strategy's diagnostics of the latest decision
    # What a Python strategy is handed (event mode): copies, so it cannot write into the state.
    ("obs_xy", _v),  # relay position
    ("obs_heading", _v),
    ("obs_node", _m),  # reported node positions
    ("obs_links", _m),  # (N_LINK_FIELDS, n+1): the LinkField rows; obs_csi .. obs_rates are rows of it
    ("obs_csi", _v),
    ("obs_time", _v),  # when each report was measured
    ("obs_rates", _v),
    ("obs_energy", _v),
    # Recording: rows of the current stretch.
    ("rows", i8),
    ("trace_out", _m),
    ("links_out", _c),
    # The wind (relaysim.wind; set by set_wind, only when the scenario has a wind: section).
    ("wind_on", b1),  # the relay flies in moving air (else: still air, nothing of this is used)
    ("wind", _v),  # WindSlot (relaysim.layout)
    ("wind_times", _v),  # the mean's times (T,) and levels (T, L, 3): relaysim.wind.WindField
    ("wind_levels", _c),
    ("gust_us", i8),  # the gusts' sample step (µs) and the current block's samples from gust_first
    ("gust_first", i8),
    ("gust_block", _m),
    ("west_us", i8),  # the same for the wind estimate's error
    ("west_first", i8),
    ("west_block", _m),
)


@structref.register
class RunStateType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class RunState(structref.StructRefProxy):
    """Python handle of a run's compiled state (see the module docstring)."""


structref.define_boxing(RunStateType, RunState)
RUN_STATE = RunStateType(list(FIELDS))


@intrinsic
def _borrowed(typingctx, arr):
    """A view of ``arr`` that holds no reference to its memory (its meminfo is null).

    Why: every read of an array field of a structref and every array argument of a compiled
    call takes and drops a reference, and numba's references are atomic counts: measured, they
    took about half of a fused period (docs/design.md, "Borrowed arrays"). For a view without a
    meminfo both are a test of a null pointer. The memory stays alive by other means: the
    state's Python handle keeps the owning arrays (:func:`_own`)."""
    if not isinstance(arr, types.Array):
        return None

    def codegen(context, builder, sig, args):
        (value,) = args
        view = context.make_array(arr)(context, builder, value=value)
        view.meminfo = cgutils.get_null_value(view.meminfo.type)
        return view._getvalue()

    return arr(arr), codegen


def _own(st: RunState, **arrays: np.ndarray) -> None:
    """Keep the arrays the state borrows (:func:`_borrowed`) alive as long as its handle, by
    field name: a field set again drops its previous array."""
    st.__dict__.setdefault("owners", {}).update(arrays)


@step
def _new_state(
    ints, floats, dz2, chan, table, relay, links, node_rep, meas_tick, meas_csi, meas_d, meas_xy,
    meas_recv, decide, params, info, trace_out, links_out, node_block, fade_block, gain_block,
    recv_block, node_alt, econst, veh, eobs, decide_x, decide_p, csi_buf, obs_xy, obs_heading,
    obs_node, obs_links, obs_energy, empty_v, empty_m, empty_c,
):  # fmt: skip
    b = _borrowed
    st = structref.new(RUN_STATE)
    st.dt_us, st.csi_period_us = ints[IntConst.DT_US], ints[IntConst.CSI_PERIOD_US]
    st.latency_us, st.every = ints[IntConst.LATENCY_US], ints[IntConst.EVERY]
    st.energy_on, st.contract = ints[IntConst.ENERGY_ON] != 0, ints[IntConst.CONTRACT]
    st.info_offset = ints[IntConst.INFO_AT]
    st.node_alt, st.econst, st.veh, st.eobs = b(node_alt), b(econst), b(veh), b(eobs)
    st.command = b(veh[VEH_CMD:VEH_SLOTS])
    st.obs_energy = b(obs_energy)
    st.decide_x, st.decide_p = decide_x, decide_p
    st.max_turn_rad, st.step_m = floats[FloatConst.MAX_TURN], floats[FloatConst.STEP_M]
    st.range_m = floats[FloatConst.RANGE_M]
    st.dz2, st.chan, st.table = b(dz2), b(chan), b(table)
    st.relay, st.links, st.node_rep = b(relay), b(links), b(node_rep)
    st.csi_buf = b(csi_buf)
    st.block_start, st.csi_first = 0, 0
    st.node_block, st.fade_block = b(node_block), b(fade_block)
    st.gain_block, st.recv_block = b(gain_block), b(recv_block)
    st.planned, st.missing, st.true_tick = 0.0, node_alt.shape[0], -1
    st.measured = 0
    st.meas_tick, st.meas_csi, st.meas_d, st.meas_xy, st.meas_recv = (
        b(meas_tick), b(meas_csi), b(meas_d), b(meas_xy), b(meas_recv),
    )  # fmt: skip
    st.prev, st.achieved_sum, st.planned_sum = np.nan, 0.0, 0.0
    st.flow_sum, st.fair_sum = 0.0, 0.0
    st.decided, st.status, st.fail_dx, st.fail_dy = False, 0, 0.0, 0.0
    st.replan_next, st.replan_stop = NO_REPLAN_TICK, False
    st.decide, st.params, st.info = decide, b(params), b(info)
    st.rows, st.trace_out, st.links_out = 0, b(trace_out), b(links_out)
    st.obs_xy, st.obs_heading, st.obs_node = b(obs_xy), b(obs_heading), b(obs_node)
    obs_links = b(obs_links)
    st.obs_links = obs_links
    st.obs_csi, st.obs_time = obs_links[LinkField.csi], obs_links[LinkField.csi_time_s]
    st.obs_rates = obs_links[LinkField.rates_bps]
    st.wind_on, st.wind, st.wind_times, st.wind_levels = False, b(empty_v), b(empty_v), b(empty_c)
    st.gust_us, st.gust_first, st.gust_block = 1, 0, b(empty_m)
    st.west_us, st.west_first, st.west_block = 1, 0, b(empty_m)
    return st


def new_state(
    *,
    ints: np.ndarray,
    floats: np.ndarray,
    dz2: np.ndarray,
    chan: np.ndarray,
    table: np.ndarray,
    relay: np.ndarray,
    links: np.ndarray,
    node_rep: np.ndarray,
    measured: Measured,
    decide,
    params: np.ndarray,
    info: np.ndarray,
    trace_out: np.ndarray,
    links_out: np.ndarray,
    node_alt: np.ndarray,
    econst: np.ndarray,
    veh: np.ndarray,
    eobs: np.ndarray,
    decide_x,
    decide_p,
) -> RunState:
    """A run's state: ``ints`` in :class:`~relaysim.layout.IntConst` order, ``floats`` in
    :class:`~relaysim.layout.FloatConst` order; ``measured`` =
    buffers (tick, csi, distance, position, received) for reports awaiting a delayed delivery.
    The block is empty until :func:`set_block`."""
    n = node_alt.shape[0]
    owned = dict(
        ints=ints, floats=floats, dz2=dz2, chan=chan, table=table, relay=relay, links=links,
        node_rep=node_rep, meas_tick=measured.tick, meas_csi=measured.csi, meas_d=measured.distance,
        meas_xy=measured.node_xy, meas_recv=measured.received, params=params, info=info, trace_out=trace_out,
        links_out=links_out, node_block=np.zeros((0, n, 2)), fade_block=np.zeros((0, n)),
        gain_block=np.zeros((0, n)), recv_block=np.zeros((0, n), dtype=np.bool_),
        node_alt=node_alt, econst=econst, veh=veh, eobs=eobs, csi_buf=np.empty(n),
        obs_xy=np.empty(2), obs_heading=np.empty(2), obs_node=np.empty((n, 2)),
        obs_links=np.empty((N_LINK_FIELDS, n)), obs_energy=eobs.copy(), empty_v=np.zeros(0),
        empty_m=np.zeros((0, 0)), empty_c=np.zeros((0, 0, 0)),
    )  # fmt: skip
    a = owned
    st = _new_state(
        ints, floats, dz2, chan, table, relay, links, node_rep, *measured, decide, params, info,
        trace_out, links_out, a["node_block"], a["fade_block"], a["gain_block"], a["recv_block"],
        node_alt, econst, veh, eobs, decide_x, decide_p, a["csi_buf"], a["obs_xy"],
        a["obs_heading"], a["obs_node"], a["obs_links"], a["obs_energy"], a["empty_v"], a["empty_m"],
        a["empty_c"],
    )  # fmt: skip
    _own(st, **owned)
    return st


def set_block(st, block_start, csi_first, node_block, fade_block, gain_block, recv_block):
    """Install a new block of positions, fading and CSI error and loss."""
    _own(st, node_block=node_block, fade_block=fade_block, gain_block=gain_block, recv_block=recv_block)
    _set_block(st, block_start, csi_first, node_block, fade_block, gain_block, recv_block)


@step
def _set_block(st, block_start, csi_first, node_block, fade_block, gain_block, recv_block):
    st.block_start, st.csi_first = block_start, csi_first
    st.node_block, st.fade_block = _borrowed(node_block), _borrowed(fade_block)
    st.gain_block, st.recv_block = _borrowed(gain_block), _borrowed(recv_block)


def set_wind(st, wind, times, levels, gust_us, west_us):
    """Fly in wind (relaysim.wind): its slots, the mean's table and the sample steps (µs) of the
    gusts and of the estimate's error. The samples come with each block (:func:`set_wind_block`)."""
    _own(st, wind=wind, wind_times=times, wind_levels=levels)
    _set_wind(st, wind, times, levels, gust_us, west_us)


@step
def _set_wind(st, wind, times, levels, gust_us, west_us):
    st.wind_on, st.wind = True, _borrowed(wind)
    st.wind_times, st.wind_levels = _borrowed(times), _borrowed(levels)
    st.gust_us, st.west_us = gust_us, west_us


def set_wind_block(st, gust_first, gust_block, west_first, west_block):
    """Install a new block's wind samples: gusts and estimate errors, rows from sample
    ``gust_first`` and ``west_first``."""
    _own(st, gust_block=gust_block, west_block=west_block)
    _set_wind_block(st, gust_first, gust_block, west_first, west_block)


@step
def _set_wind_block(st, gust_first, gust_block, west_first, west_block):
    st.gust_first, st.gust_block = gust_first, _borrowed(gust_block)
    st.west_first, st.west_block = west_first, _borrowed(west_block)


def set_recording(st, trace_out, links_out, info):
    """Install new trace buffers and the info array recorded with each row; rows restart at 0."""
    _own(st, trace_out=trace_out, links_out=links_out, info=info)
    _set_recording(st, trace_out, links_out, info)


@step
def _set_recording(st, trace_out, links_out, info):
    st.trace_out, st.links_out, st.info = _borrowed(trace_out), _borrowed(links_out), _borrowed(info)
    st.rows = 0


@step
def set_rows(st, rows):
    """The rows recorded so far in this stretch (kept across new buffers that hold them)."""
    st.rows = rows


@step
def reset_stretch(st):
    """Start a stretch: no rows recorded, no reports measured, status OK."""
    st.rows, st.measured, st.status, st.replan_stop = 0, 0, 0, False


@step
def set_replan(st, tick):
    """The strategy replans (in Python) at its first decision at or after ``tick``: a stretch
    stops before that period (``Stretch.replan``)."""
    st.replan_next = tick


@step
def stretch_result(st):
    """(rows recorded, reports measured for later delivery, status, failed dx, failed dy,
    whether the strategy has decided at least once, whether it stopped for a replan):
    :class:`~relaysim.layout.Stretch` order."""
    return st.rows, st.measured, st.status, st.fail_dx, st.fail_dy, st.decided, st.replan_stop


def observation_arrays(st):
    """The arrays a Python strategy is handed, (relay_xy, heading, node_xy, csi, csi_time_s,
    rates_bps, energy, links): copies of the state, refreshed by the event-mode steps every
    period (csi, csi_time_s and rates_bps are rows of links). The owning numpy arrays, not the
    state's borrowed views (:func:`_borrowed`): a strategy may keep them beyond the run."""
    o = st.owners
    links = o["obs_links"]
    csi, time, rates = links[LinkField.csi], links[LinkField.csi_time_s], links[LinkField.rates_bps]
    return o["obs_xy"], o["obs_heading"], o["obs_node"], csi, time, rates, o["obs_energy"], links


@step
def totals(st):
    """Sums over the periods run: (achieved psi, planned psi, flow, fair), :class:`~relaysim.layout.Sum`
    order."""
    return st.achieved_sum, st.planned_sum, st.flow_sum, st.fair_sum
