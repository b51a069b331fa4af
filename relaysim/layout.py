"""Every positional layout of the engine, declared once, by name.

The engine keeps its state in flat float arrays (numba compiles loops over them into plain
loads and stores): the rows of the per-link array, the slots of the relay and of the vehicle,
the columns of a recorded trace row, the packed energy constants. Each such layout is an
:class:`Layout` here (an ``IntEnum`` numbered from 0 in declaration order); code reads and
writes ``links[LinkRow.H_TRUE, i]`` or ``row[at + TraceEnergy.soc]``, never a digit, and
every size and offset is derived from the declarations (``Layout.end()``, a block that starts
where an earlier one ends). numba folds an ``IntEnum`` member read from a module global to a
constant, so the compiled code is the same as with literal indices (docs/design.md, "Layouts
declared by name").

Two kinds of layout:

* **public** ones, whose names users see (trace and link columns, what a strategy sees of its
  own vehicle, its commands): lowercase names, the published names themselves. They are
  *append-only*: a new field goes at the end, so a name keeps its offset and a kernel compiled
  against an earlier list still reads the right slot. tests/test_layout.py freezes each one's
  first names.
* **private** ones (the engine's own slots and rows): uppercase names, free to change.
"""

from __future__ import annotations

from enum import IntEnum, auto


class Layout(IntEnum):
    """A positional layout: members are numbered 0, 1, ... in declaration order, or on from an
    explicit first value (a block placed after another one ends)."""

    @staticmethod
    def _generate_next_value_(name, start, count, last_values):
        return last_values[-1] + 1 if last_values else 0

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The member names, in offset order."""
        return tuple(m.name for m in cls)

    @classmethod
    def end(cls) -> int:
        """The first offset after this layout (where a block that follows it starts)."""
        return int(max(cls)) + 1


# The relay's own state --------------------------------------------------------------------


class OwnField(Layout):
    """Public: what a strategy sees of its own relay (``Observation.energy``, a packed kernel's
    ``own``; a controls kernel's ``energy`` is the first six), the first slots of ``veh`` (so
    what a strategy sees is a view, not a copy). Without the energy model the altitude and
    speed are the scenario's, the energy fields nan; the engine writes the throughputs before
    every decision."""

    altitude_m = auto()
    speed_mps = auto()
    soc = auto()  # battery state of charge in [0, 1]
    solar_w = auto()  # solar power of the latest period
    electrical_w = auto()  # electrical power drawn in the latest period
    sun_elevation_deg = auto()
    throughput_bps = auto()  # psi_k from the reported CSI (the packed contract's; relaysim.contract)
    prev_throughput_bps = auto()  # psi_k-1, nan before the first period
    #: The relay's wind estimate (true wind plus the scenario's estimation error; m/s, the
    #: air's velocity over the ground, docs/model.md "Wind"); 0.0 in still air (no ``wind:``).
    wind_east_mps = auto()
    wind_north_mps = auto()


class VehSlot(Layout):
    """Private: the rest of ``veh``, the solar-powered relay's state (docs/model.md, "Energy"),
    after :class:`OwnField`: the altitude at the start of the latest period, climb rate and bank
    (its tangent) flown in it, battery energy (J), the commands it was given (effective: held
    values when none), the air at the altitude the cache was filled for, the sun (updated once
    a second), and the run's sums and events."""

    Z0 = OwnField.end()
    VZ = auto()
    BANK = auto()
    E = auto()
    V_CMD = auto()
    VZ_CMD = auto()
    RHO = auto()
    RHO_Z = auto()
    PRESSURE = auto()
    SUN_T = auto()
    SUN_E = auto()
    SUN_N = auto()
    SUN_U = auto()
    G_BEAM = auto()
    HARVEST = auto()
    USED = auto()
    CURTAILED = auto()
    UNSERVED = auto()
    E_MIN = auto()
    T_EMPTY = auto()
    T_LOST = auto()
    V_STALL = auto()


class CmdField(Layout):
    """Public: slots of ``command``, what the strategy asks for this period (nan: hold)."""

    speed_mps = auto()
    climb_mps = auto()
    target_altitude_m = auto()


#: ``veh`` holds the commands after its own slots: the flight step reaches all of them through
#: one array (each array field read in compiled code costs reference counting).
VEH_CMD = VehSlot.end()
VEH_SLOTS = VEH_CMD + len(CmdField)
N_OWN = OwnField.end()


class RelaySlot(Layout):
    """Private: slots of ``relay``: position, unit heading, and the position the latest period
    started from."""

    X = auto()
    Y = auto()
    HX = auto()
    HY = auto()
    X0 = auto()
    Y0 = auto()


# Per-link rows ----------------------------------------------------------------------------


class LinkField(Layout):
    """Public: the per-link rows a strategy sees (as ``Observation.csi``, ``csi_time_s`` and
    ``rates_bps``): the reported CSI, when it was measured, the rate chosen from it. The first
    rows of ``links``."""

    csi = auto()
    csi_time_s = auto()
    rates_bps = auto()


class LinkRow(Layout):
    """Private: the engine's own rows of ``links``, after :class:`LinkField`: true CSI, true
    3-D distance, achieved rate and its running sum, the report's age, the mode chosen from it,
    the reported distance."""

    H_TRUE = LinkField.end()
    D_TRUE = auto()
    RATE_TRUE = auto()
    RATE_SUM = auto()
    AGE = auto()
    MODE = auto()
    D_REP = auto()


LINK_ROWS = LinkRow.end()
#: Rows of ``links`` that start as nan (no report yet) and the mode's "none yet".
LINK_NAN_ROWS = (LinkField.csi, LinkField.csi_time_s, LinkRow.AGE)
NO_MODE = -1


# Recorded columns -------------------------------------------------------------------------


class TraceBase(Layout):
    """Public: the columns of a recorded trace row before the energy and info columns.
    ``throughput_bps`` is psi (eq. 10), ``flow_bps`` and ``fair_bps`` the end-to-end metrics
    (docs/model.md), all achieved; the relay position is where the period started, the heading
    the one it flew."""

    tick = auto()
    time_s = auto()
    relay_x_m = auto()
    relay_y_m = auto()
    heading_deg = auto()
    throughput_bps = auto()
    planned_throughput_bps = auto()
    sum_csi = auto()
    flow_bps = auto()
    fair_bps = auto()


class TraceEnergy(Layout):
    """Public: the columns after :class:`TraceBase` when the energy model is on (docs/model.md,
    "Energy"), as offsets from where they start: altitude at the period's start; airspeed,
    climb rate and bank flown in it; the speed (nan: none, held) and climb commanded; state of
    charge after it; solar and electrical power; sun elevation."""

    altitude_m = auto()
    speed_mps = auto()
    climb_mps = auto()
    bank_deg = auto()
    speed_cmd_mps = auto()
    climb_cmd_mps = auto()
    soc = auto()
    solar_w = auto()
    electrical_w = auto()
    sun_elevation_deg = auto()


#: Trace columns stored as integers (the rest are floats).
INT_COLUMNS = frozenset({TraceBase.tick.name})
#: Where the energy columns start in a trace row (when the energy model is on).
ENERGY_AT = TraceBase.end()


class TraceWind(Layout):
    """Public: the columns after :class:`TraceBase` (and :class:`TraceEnergy`, when on) when the
    scenario has a ``wind:`` section (docs/model.md, "Wind"), as offsets from where they start:
    the true wind and the relay's estimate of it in the period, and the ground speed flown."""

    wind_east_mps = auto()
    wind_north_mps = auto()
    wind_est_east_mps = auto()
    wind_est_north_mps = auto()
    ground_speed_mps = auto()


def wind_at(energy_on: bool) -> int:
    """Where the wind columns start in a trace row (when the wind is on)."""
    return ENERGY_AT + (len(TraceEnergy) if energy_on else 0)


class TraceNetwork(Layout):
    """Public: the columns after the model's (:class:`TraceBase`, :class:`TraceEnergy`,
    :class:`TraceWind`) in a run of several relays (docs/model.md, "Several relays"), as offsets
    from where they start: the network's end-to-end flow and fair rate and whether every mission
    UAV had a route (1.0) or not (0.0) in the period, the same in every relay's row of it."""

    network_flow_bps = auto()
    network_fair_bps = auto()
    network_available = auto()


def network_at(energy_on: bool, wind_on: bool) -> int:
    """Where the network columns start in a trace row (several relays)."""
    return wind_at(energy_on) + (len(TraceWind) if wind_on else 0)


def trace_columns(energy_on: bool, wind_on: bool = False, network: bool = False) -> tuple[str, ...]:
    """The trace columns before the strategy's info values: the one place that picks them."""
    return (
        TraceBase.names()
        + (TraceEnergy.names() if energy_on else ())
        + (TraceWind.names() if wind_on else ())
        + (TraceNetwork.names() if network else ())
    )


class LinkColumn(Layout):
    """Public: the columns of one link's recorded row: the rows of ``links`` in
    :data:`LINK_RECORD`, then where the link's node was when the period started (for a replay,
    ``relaysim view``)."""

    csi = auto()
    csi_reported = auto()
    rate_bps = auto()
    distance_m = auto()
    csi_age_s = auto()
    node_x_m = auto()
    node_y_m = auto()


#: The ``links`` row each of the first :class:`LinkColumn` is recorded from, in column order
#: (plain ints: compiled code indexes this tuple in a loop, which needs one element type); the
#: node's position follows them.
LINK_RECORD = tuple(
    int(r) for r in (LinkRow.H_TRUE, LinkField.csi, LinkRow.RATE_TRUE, LinkRow.D_TRUE, LinkRow.AGE)
)


# World models' packed parameters ----------------------------------------------------------


class ChannelParam(Layout):
    """Private: slots of the channel's packed parameters (``ChannelModel.params``, the run
    state's ``chan``; relaysim.channel): the mean SNR at the reference distance, that distance
    (m), the path-loss exponent, the range limit D (m; inf: none); the model (``PAPER`` or
    ``TABULATED``), the round Earth (1.0) or a flat one (0.0), whether a round Earth's horizon
    cuts a link (1.0); a tabulated model's table: its distance nodes and time percentages, the
    median's position among these, its distance index (cell size, cells), and where its
    distances, its index and its SNRs (dB) start in the array (after these slots)."""

    SNR_REF = auto()
    D_REF = auto()
    ALPHA = auto()
    RANGE = auto()
    MODEL = auto()
    SPHERE = auto()
    HORIZON_CUT = auto()
    N_D = auto()
    N_P = auto()
    P_MEDIAN = auto()
    CELL = auto()
    N_CELLS = auto()
    D_AT = auto()
    CELL_AT = auto()
    TABLE_AT = auto()


class TableNode(Layout):
    """Private: a tabulated model's distance node in the channel's packed parameters
    (relaysim.channel): the distance (m), then 1 / the length of the interval it starts (0 for
    the last node)."""

    D = auto()
    INV = auto()


class LinkGeo(Layout):
    """Private: the blocks of a run's link geometry for the relay's altitude (the state's ``dz2``,
    ``ChannelModel.dz2_for``; relaysim.channel), each ``n+1`` long: the squared altitude
    differences, the round Earth's chord factor ``4 (R + h_i)(R + z)`` and the squared radio
    horizon (m^2) of each link."""

    DZ2 = auto()
    CHORD = auto()
    HORIZON2 = auto()


class RateRow(Layout):
    """Private: the rows of a rate table's compiled form (``RateTable.table``, shape
    ``(2, modes)``; relaysim.rates): each mode's lowest SNR, its rate (bit/s)."""

    LOWER = auto()
    RATE = auto()


# A learning agent's observation -----------------------------------------------------------


class ObsPart(Layout):
    """Public: the parts of a learning agent's observation vector (relaysim.agent, docs/rl.md),
    in order. A part's width depends on the run (:func:`obs_width`): the parts in
    :data:`OBS_PER_LINK` hold their values once per link, ground station first; the values of a
    part in :data:`OBS_VALUES` are that layout's, of any other part one value named after it;
    ``energy`` is there only with the energy model on. Frozen whole (tests/test_layout.py): a
    trained policy depends on every offset, so nothing is ever inserted, moved or appended."""

    csi_db = auto()  # reported CSI in dB / 10
    position = auto()  # reported position relative to the relay / D (ObsPosition of each link)
    rate = auto()  # rate chosen from the report / the table's highest rate
    age = auto()  # age of the report / 10 s, capped at 1
    heading = auto()  # ObsHeading
    energy = auto()  # ObsEnergy (energy model on)


class ObsPosition(Layout):
    """Public: one link's values in :attr:`ObsPart.position`."""

    dx = auto()
    dy = auto()


class ObsHeading(Layout):
    """Public: the values of :attr:`ObsPart.heading`."""

    heading_cos = auto()
    heading_sin = auto()


class ObsEnergy(Layout):
    """Public: the values of :attr:`ObsPart.energy`: altitude in the band (0 at its bottom, 1 at
    its top), speed / maximum, state of charge, solar / the panels' power at 1367 W/m2,
    electrical / (motors' maximum + loads), sine of the sun's elevation."""

    altitude = auto()
    speed = auto()
    soc = auto()
    solar = auto()
    electrical = auto()
    sun_sin_elevation = auto()


#: The parts of the observation that hold their values once per link.
OBS_PER_LINK = frozenset({ObsPart.csi_db, ObsPart.position, ObsPart.rate, ObsPart.age})
#: The parts of more than one value (per link, for a part in :data:`OBS_PER_LINK`), by name.
OBS_VALUES = {ObsPart.position: ObsPosition, ObsPart.heading: ObsHeading, ObsPart.energy: ObsEnergy}


def obs_values(part: ObsPart) -> tuple[str, ...]:
    """The names of a part's values (of one link's, for a per-link part)."""
    return OBS_VALUES[part].names() if part in OBS_VALUES else (part.name,)


def obs_width(part: ObsPart, n_links: int, energy_on: bool) -> int:
    """How many values ``part`` holds in a run with ``n_links`` links."""
    if part is ObsPart.energy and not energy_on:
        return 0
    return len(obs_values(part)) * (n_links if part in OBS_PER_LINK else 1)


def obs_at(n_links: int, energy_on: bool) -> tuple[int, ...]:
    """Where each :class:`ObsPart` starts in the observation vector, in order, then the
    vector's size (so part ``p`` is ``[at[p], at[p + 1])``)."""
    at = [0]
    for part in ObsPart:
        at.append(at[-1] + obs_width(part, n_links, energy_on))
    return tuple(at)


class ActField(Layout):
    """Public: the values of a learning agent's action (relaysim.agent, docs/rl.md), each in
    [-1, 1]: the turn, then, with the energy model on only, the speed and the climb rate. Frozen
    whole, as :class:`ObsPart`."""

    turn = auto()
    speed = auto()
    climb = auto()


# Constants of a run -----------------------------------------------------------------------


class IntConst(Layout):
    """Private: the integer constants ``new_state`` takes: control period, CSI period and
    latency (µs), record every this many periods, energy on, the decision kernel's contract
    (``relaysim.contract``: its code), trace column of the first info value."""

    DT_US = auto()
    CSI_PERIOD_US = auto()
    LATENCY_US = auto()
    EVERY = auto()
    ENERGY_ON = auto()
    CONTRACT = auto()
    INFO_AT = auto()


class FloatConst(Layout):
    """Private: the float constants ``new_state`` takes: the turn limit per period (inf: none),
    the distance flown per period, the range limit."""

    MAX_TURN = auto()
    STEP_M = auto()
    RANGE_M = auto()


class EnergyConst(Layout):
    """Private: slots of a run's packed energy constants (``relaysim.energy.pack``)."""

    MASS = auto()
    WEIGHT = auto()
    KA = auto()
    KB = auto()
    KSTALL = auto()
    V_MAX = auto()
    P_MOTOR_MAX = auto()
    ETA = auto()
    P_LOADS = auto()
    E_MAX = auto()
    ETA_C = auto()
    ETA_D = auto()
    TAPER = auto()
    TAPER_K = auto()
    K_PANEL = auto()
    Z_MIN = auto()
    Z_MAX = auto()
    Z_FLOOR = auto()
    S0 = auto()
    SIN_LAT = auto()
    COS_LAT = auto()
    LON = auto()
    DT = auto()
    LAT = auto()


class WindSlot(Layout):
    """Private: slots of the run's wind state (``RunState.wind``, docs/model.md, "Wind"): the
    true wind of the current period and the relay's estimate of it, the mean cached for the
    altitude ``Z_AT`` (a mean constant in time), the control period (s), the ground distance of
    the latest period (m), the run's sums: time with the wind at least the airspeed, ground
    distance, and
    what lets a period whose wind cannot have changed skip it (relaysim.wind.wind_held):
    ``SPEED`` ``|(E, N)|``, the window ``[FROM_US, UNTIL_US)`` (µs) in which the gust and
    estimate-error samples the wind was made from hold and ``STEADY`` (1.0: the mean is
    constant in time)."""

    E = auto()
    N = auto()
    EST_E = auto()
    EST_N = auto()
    MEAN_E = auto()
    MEAN_N = auto()
    Z_AT = auto()
    DT = auto()
    GROUND = auto()
    T_OVER = auto()
    GROUND_SUM = auto()
    SPEED = auto()
    FROM_US = auto()
    UNTIL_US = auto()
    STEADY = auto()


# What compiled steps return ----------------------------------------------------------------


class Sum(Layout):
    """The order of ``relaysim.engine.state.totals``: sums over the periods run."""

    achieved = auto()  # psi achieved
    planned = auto()  # psi planned
    flow = auto()
    fair = auto()


class NetSum(Layout):
    """Private: the network's sums over a run of several relays (relaysim.engine.fleet)."""

    flow = auto()
    fair = auto()
    available = auto()  # periods in which every mission UAV had a route


class NetConst(Layout):
    """Private: the network's integers (relaysim.engine.fleet): the current block's first
    period, the recording interval, whether a previous period's graph is held (1)."""

    BLOCK_START = auto()
    EVERY = auto()
    HAVE_LAST = auto()


#: The ground station's node (link) index.
GS_NODE = 0


class Stretch(Layout):
    """The order of ``relaysim.engine.state.stretch_result``."""

    rows = auto()  # rows recorded
    measured = auto()  # reports measured for later delivery
    status = auto()
    fail_dx = auto()
    fail_dy = auto()
    decided = auto()  # the strategy has decided at least once
    replan = auto()  # the stretch stopped before a period at which the strategy replans
