"""The simulated world of one run: nodes on their paths, the channel and its random streams.

``World`` builds what a run needs from its scenario: the nodes' paths, the channel model, one
random stream per component and link, the blocks of positions, fading and CSI error and loss
the motion process draws, and the compiled run state (:mod:`relaysim.engine.state`) that holds
the relay, the links and the reports. It holds no SimPy objects.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from relaysim import energy, mobility
from relaysim.channel import FadingStream, SlowVariability, link_csi
from relaysim.channel_models import build_channel
from relaysim.contract import CONTRACTS, CONTROLS, PACKED, STEER
from relaysim.engine.decision import held
from relaysim.engine.state import new_state, set_block, set_wind, set_wind_block
from relaysim.layout import (
    LINK_NAN_ROWS,
    LINK_ROWS,
    N_OWN,
    NO_MODE,
    VEH_SLOTS,
    FloatConst,
    IntConst,
    LinkColumn,
    LinkRow,
    OwnField,
    RelaySlot,
    VehSlot,
    trace_columns,
)
from relaysim.scenario import Scenario
from relaysim.sun import sun_vector
from relaysim.wind import GustStream, Samples, new_wind_state

if TYPE_CHECKING:
    from relaysim.strategy import Observation

#: SeedSequence spawn keys: one independent stream per component and link (never reordered).
STREAM_FADING, STREAM_CSI_ERROR, STREAM_CSI_LOSS, STREAM_STRATEGY = 1, 2, 3, 4
#: The wind's gusts and the error of the relay's wind estimate (drawn only in wind).
STREAM_WIND, STREAM_WIND_ESTIMATE = 5, 6
STREAM_SLOW_VARIABILITY = 7
#: The fading of the links between relays (several relays; relaysim.engine.fleet), one a pair.
STREAM_RELAY_FADING = 8

BLOCK_PERIODS = 16384


def stream(seed: int, component: int, link: int = 0, relay: int = 0) -> np.random.Generator:
    """The random generator of one component (and link) of a run with root ``seed``; for the
    relays after the first of several (``relay`` >= 1) a stream of their own (the first relay's
    are the one relay's, so a fleet of one is today's run)."""
    key = (component, link) if relay == 0 else (component, link, relay)
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))


def build_paths(scenario: Scenario) -> list:
    """Path objects for every node, index 0 the (stationary) ground station."""
    paths: list = [mobility.Stationary(scenario.ground_station.xy_m)]
    for uav in scenario.mission_uavs:
        p = uav.path
        if p.kind == "circle":
            paths.append(mobility.Circle(p.center_xy_m, p.radius_m, p.speed_mps, p.clockwise, p.start_phase))
        elif p.kind == "rectangle":
            paths.append(mobility.rectangle(p.center_xy_m, p.size_m, p.speed_mps, p.clockwise, p.start_phase))
        else:
            paths.append(mobility.Polyline(tuple(p.vertices_m), p.speed_mps, p.start_phase))
        if p.drift_mps is not None:  # the whole shape translating (docs/model.md, "Mobility")
            paths[-1] = mobility.Drifting(paths[-1], p.drift_mps)
    return paths


def energy_constants(s: Scenario) -> np.ndarray:
    """The packed energy constants of a run (``relaysim.energy.pack``), with the sun's clock."""
    from relaysim.sun import year_seconds

    _, seconds = year_seconds(s.start_datetime)
    return energy.pack(s, seconds)


def constants(layout, dtype, **values) -> np.ndarray:
    """An array of ``layout``'s slots (``relaysim.layout``) from ``values`` by name: every slot
    given, none unknown."""
    if set(values) != set(layout.names()):
        raise ValueError(f"{layout.__name__}: got {sorted(values)}, want {sorted(layout.names())}")
    out = np.empty(len(layout), dtype=dtype)
    for name, value in values.items():
        out[layout[name]] = value
    return out


class Block(NamedTuple):
    """One block of control periods: what the motion process draws for it."""

    start: int  # first control period
    periods: int
    csi_first: int  # index of its first CSI instant
    node_xy: np.ndarray  # (periods, n+1, 2)
    fade: np.ndarray  # (periods, n+1) |g|^2, then (n+1) slow-variability quantiles when on
    gain: np.ndarray  # (CSI instants, n+1) CSI estimation error factor
    received: np.ndarray  # (CSI instants, n+1) report got through
    # In wind (relaysim.wind.Samples): gust and estimate-error samples from index *_first.
    gust_first: int = 0
    gust: np.ndarray | None = None
    west_first: int = 0
    west: np.ndarray | None = None


class Measured(NamedTuple):
    """Reports measured on a tick in the current stretch, awaiting a delayed delivery."""

    tick: np.ndarray  # (m,) control period of the measurement
    csi: np.ndarray  # (m, n+1) as reported (with its estimation error)
    distance: np.ndarray  # (m, n+1)
    node_xy: np.ndarray  # (m, n+1, 2)
    received: np.ndarray  # (m, n+1) the report got through

    def report(self, i: int, dt_us: int) -> tuple[int, tuple]:
        """(measurement time in µs, the report as ``deliver`` takes it) of entry ``i``, copied."""
        t_us = int(self.tick[i]) * dt_us
        return t_us, (t_us / 1e6, self.csi[i].copy(), self.distance[i].copy(), self.node_xy[i].copy(),
                      self.received[i].copy())  # fmt: skip


class World:
    """What one run needs: the nodes' paths, the channel and its random streams, the relay and
    link arrays (Python's view of them) and the compiled state that shares them."""

    def __init__(self, scenario: Scenario, *, decide=None, params=None, info_size: int = 0,
                 rows_capacity: int = 1024, relay_index: int = 0, network: bool = False) -> None:  # fmt: skip
        """``decide``: the strategy's bound decision kernel (fused mode), any contract.
        ``relay_index``: which relay of several this world flies (``scenario`` is its view,
        :meth:`~relaysim.scenario.Scenario.for_relay`): its random streams are its own.
        ``network``: one of several relays, whose trace rows carry the network's columns too
        (relaysim.layout.TraceNetwork)."""
        s = scenario
        self.scenario = s
        self.relay_index = r = relay_index
        self.n_links = n = len(s.mission_uavs) + 1
        self.paths = build_paths(s)
        self.channel = build_channel(s)
        self.dt_s = s.control_period_s
        self.dt_us = round(s.control_period_s * 1e6)
        self.csi_period_us = round(s.csi_period_s * 1e6)
        self.latency_us = round(s.csi.latency_s * 1e6)
        coherence = s.channel.coherence_time_s
        rho = 0.0 if coherence == 0 else math.exp(-s.control_period_s / coherence)
        kdb = [s.channel.k_factor_gs_db] + [s.channel.k_factor_air_db] * (n - 1)
        self.fading = [FadingStream(stream(s.seed, STREAM_FADING, i, r), kdb[i], rho) for i in range(n)]
        #: A tabulated model's slow time variability (relaysim.channel.SlowVariability), if it has one.
        self.slow: list[SlowVariability] = []
        table = self.channel.table
        if table is not None and table.p.size > 1:
            tv = s.channel.variability_time_s
            hold = max(1, round(s.channel.variability_step_s / s.control_period_s))
            rho_slow = 0.0 if tv == 0 else math.exp(-hold * s.control_period_s / tv)
            slow = [stream(s.seed, STREAM_SLOW_VARIABILITY, i, r) for i in range(n)]
            self.slow = [SlowVariability(rng, rho_slow, hold) for rng in slow]
        # CSI estimation error and loss: one stream per link, drawn per block of CSI instants.
        self.err_db, self.loss_p = s.csi.error_db, s.csi.loss_probability
        err, loss = self.err_db > 0, self.loss_p > 0
        self.err_rngs = [stream(s.seed, STREAM_CSI_ERROR, i, r) for i in range(n)] if err else None
        self.loss_rngs = [stream(s.seed, STREAM_CSI_LOSS, i, r) for i in range(n)] if loss else None
        # The current block (see draw_block): mission positions, fading, CSI error and loss.
        self.block = Block(
            0, 0, 0, np.zeros((0, n, 2)), np.zeros((0, n)), np.ones((0, n)), np.ones((0, n), bool)
        )
        # The relay and the links, shared with the compiled state (slot and row names: layout.py).
        heading = math.radians(s.relay.start_heading_deg)
        x, y = map(float, s.relay.start_xy_m)
        self.relay = np.zeros(len(RelaySlot))
        r = RelaySlot
        self.relay[[r.X, r.Y, r.HX, r.HY, r.X0, r.Y0]] = x, y, math.cos(heading), math.sin(heading), x, y
        self.links = np.zeros((LINK_ROWS, n))
        self.links[list(LINK_NAN_ROWS), :] = np.nan
        self.links[LinkRow.MODE] = NO_MODE
        self.node_rep = np.zeros((n, 2))
        self.table = np.ascontiguousarray(s.rate_table.table)
        self.rows_capacity = rows_capacity
        # Reports measured on a tick, awaiting a delayed delivery (at most latency / period + 1).
        m = self.latency_us // self.csi_period_us + 2
        self.measured = Measured(
            np.zeros(m, dtype=np.int64),
            np.zeros((m, n)),
            np.zeros((m, n)),
            np.zeros((m, n, 2)),
            np.zeros((m, n), bool),
        )
        self.periods_done = 0
        self.lost_after: int | None = None  # periods flown when the relay was lost, if it was
        turn = s.relay.max_turn_rate_rad_s
        # The relay's altitude and energy (docs/model.md, "Energy"); dz2 follows its altitude.
        self.energy_on = s.energy is not None
        self.wind_on = s.wind is not None
        self.trace_columns = trace_columns(self.energy_on, self.wind_on, network)
        self.node_alt = np.ascontiguousarray(self.channel.node_altitudes_m, dtype=np.float64)
        self.dz2 = self.channel.dz2
        self.veh = np.full(VEH_SLOTS, np.nan)
        z0, v0 = s.relay.altitude_m, s.relay.speed_mps
        self.veh[[OwnField.altitude_m, VehSlot.Z0, OwnField.speed_mps]] = z0, z0, v0
        self.veh[[VehSlot.VZ, VehSlot.BANK]] = 0.0
        self.eobs = self.veh[:N_OWN]  # altitude and speed: set just above
        self.veh[[OwnField.wind_east_mps, OwnField.wind_north_mps]] = 0.0  # still air until a period's wind
        self.econst = np.zeros(0)
        if s.energy is not None:
            self.econst = energy_constants(s)
            e0 = s.energy.battery.initial_soc * self.econst[energy.E_MAX]
            self.veh[[VehSlot.E, VehSlot.E_MIN, OwnField.soc]] = e0, e0, s.energy.battery.initial_soc
            self.veh[[VehSlot.T_EMPTY, VehSlot.T_LOST, VehSlot.RHO_Z, VehSlot.SUN_T]] = np.nan
            self.veh[[VehSlot.HARVEST, VehSlot.USED, VehSlot.CURTAILED, VehSlot.UNSERVED]] = 0.0
            # Before the first period: no power yet, the sun where it is at t = 0.
            c = self.econst
            where = energy.where(self.relay[RelaySlot.X], self.relay[RelaySlot.Y], c)
            _, _, up = sun_vector(c[energy.S0], *where)
            self.veh[[OwnField.solar_w, OwnField.electrical_w]] = 0.0
            self.veh[OwnField.sun_elevation_deg] = math.degrees(math.asin(min(1.0, max(-1.0, up))))
        self.info = np.full(info_size, np.nan)
        #: Fused mode: the strategy's replan step and its interval (relaysim.strategy.FusedDecide).
        self.replan: Callable[[Observation], None] | None = None
        self.replan_every = 0
        self.trace_out, self.links_out = self.trace_buffers(info_size)
        decide = held(STEER) if decide is None else decide
        # One kernel slot per contract (relaysim.contract): the strategy's, the others hold.
        slot = {c: decide if c is decide.contract else held(c) for c in CONTRACTS}
        self.state = new_state(
            ints=constants(
                IntConst,
                np.int64,
                DT_US=self.dt_us,
                CSI_PERIOD_US=self.csi_period_us,
                LATENCY_US=self.latency_us,
                EVERY=s.record.every_periods,
                ENERGY_ON=int(self.energy_on),
                CONTRACT=decide.contract.code,
                INFO_AT=len(self.trace_columns),
            ),
            floats=constants(
                FloatConst,
                np.float64,
                MAX_TURN=math.inf if turn is None else turn * self.dt_s,
                STEP_M=s.relay.speed_mps * self.dt_s,
                RANGE_M=self.channel.range_m,
            ),
            dz2=self.dz2,
            chan=self.channel.params,
            table=self.table,
            relay=self.relay,
            links=self.links,
            node_rep=self.node_rep,
            measured=self.measured,
            decide=slot[STEER],
            params=np.zeros(0) if params is None else params,
            info=self.info,
            trace_out=self.trace_out,
            links_out=self.links_out,
            node_alt=self.node_alt,
            econst=self.econst,
            veh=self.veh,
            eobs=self.eobs,
            decide_x=slot[CONTROLS],
            decide_p=slot[PACKED],
        )
        if self.wind_on:
            self._fly_in_wind(s)

    def _fly_in_wind(self, s: Scenario) -> None:
        """The wind's mean, its streams (gusts, estimate error) and slots, given to the state."""
        w = s.wind
        assert w is not None
        field = w.field(s.start_datetime if s.start_utc is not None else None)
        self.wind = new_wind_state(self.dt_s, steady=field.times.shape[0] == 1)
        parts = []
        for part, key in ((w.gusts, STREAM_WIND), (w.estimate_error, STREAM_WIND_ESTIMATE)):
            if part is None:
                parts.append(Samples(None, 1.0))
            else:
                rng = stream(s.seed, key, 0, self.relay_index)
                gusts = GustStream(rng, part.sigma_mps, part.time_scale_s, part.step_s)
                parts.append(Samples(gusts, part.step_s))
        self.gusts, self.west = parts
        self.wind_times = np.ascontiguousarray(field.times, dtype=np.float64)
        self.wind_levels = np.ascontiguousarray(field.levels, dtype=np.float64)
        steps = self.gusts.step_us, self.west.step_us
        set_wind(self.state, self.wind, self.wind_times, self.wind_levels, *steps)

    def trace_buffers(self, info_size: int) -> tuple[np.ndarray, np.ndarray]:
        """Empty (trace rows, link rows) buffers for one stretch, ``info_size`` info columns."""
        cap = self.rows_capacity
        return (
            np.empty((cap, len(self.trace_columns) + info_size)),
            np.empty((cap, self.n_links, len(LinkColumn))),
        )

    @property
    def block_end(self) -> int:
        """The first control period after the current block."""
        return self.block.start + self.block.periods

    def draw_block(self, k0: int, periods: int) -> Block:
        """Positions, fading and CSI error and loss for control periods ``k0 .. k0+periods-1``.

        Touches nothing but the random streams, which only this method draws from, in block
        order: so the motion process may draw the next block in a thread while the current one
        runs (numpy and the fading kernel release the GIL), with the same results."""
        t = (k0 + np.arange(periods)) * self.dt_us / 1e6  # as the engine computes times
        node_xy = np.ascontiguousarray(np.stack([p.positions(t) for p in self.paths], axis=1))
        n = self.n_links
        fade = np.empty((periods, n + len(self.slow)))
        for i, f in enumerate(self.fading):
            f.next_block(periods, fade[:, i])
        for i, v in enumerate(self.slow):  # a tabulated model's slow variability: where it falls in the table
            u, counts = v.steps(k0, periods)
            fade[:, n + i] = np.repeat(self.channel.table.position(u), counts)
        # CSI instants i (at i * csi_period) within [k0, k0 + periods) control periods.
        p_us = self.csi_period_us
        first = -(-k0 * self.dt_us // p_us)
        count = -(-(k0 + periods) * self.dt_us // p_us) - first
        if self.err_rngs is None:
            gain = np.ones((count, n))
        else:
            z = np.stack([r.standard_normal(count) for r in self.err_rngs], axis=1)
            gain = np.ascontiguousarray(10.0 ** (self.err_db * z / 10.0))
        if self.loss_rngs is None:
            received = np.ones((count, n), dtype=np.bool_)
        else:
            received = np.ascontiguousarray(
                np.stack([r.random(count) >= self.loss_p for r in self.loss_rngs], axis=1)
            )
        if not self.wind_on:
            return Block(k0, periods, first, node_xy, fade, gain, received)
        gust_first, gust = self.gusts.block(k0, periods, self.dt_us)
        west_first, west = self.west.block(k0, periods, self.dt_us)
        return Block(k0, periods, first, node_xy, fade, gain, received, gust_first, gust, west_first, west)

    def install_block(self, b: Block) -> None:
        """Make ``b`` the current block (for Python and the compiled state)."""
        self.block = b
        set_block(self.state, b.start, b.csi_first, b.node_xy, b.fade, b.gain, b.received)
        if self.wind_on:
            set_wind_block(self.state, b.gust_first, b.gust, b.west_first, b.west)

    def fill_block(self, k0: int, periods: int) -> None:
        """Draw and install the block of control periods ``k0 .. k0+periods-1``."""
        self.install_block(self.draw_block(k0, periods))

    def sense_between(self, t_s: float, tick: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(csi, distance, node positions) at a time between control ticks: mission UAVs on
        their paths at ``t_s``, the relay part-way along the period ``tick`` it is flying."""
        xy = np.stack([p.positions(np.array([t_s]))[0] for p in self.paths])
        frac = (t_s - tick * self.dt_s) / self.dt_s
        r, veh = self.relay, self.veh
        h, d = np.empty(self.n_links), np.empty(self.n_links)
        dz2 = self.dz2
        if veh[OwnField.altitude_m] != veh[VehSlot.Z0]:  # climbing or descending: the altitude part-way too
            z = veh[VehSlot.Z0] + (veh[OwnField.altitude_m] - veh[VehSlot.Z0]) * frac
            dz2 = self.channel.dz2_for(z)
        link_csi(
            r[RelaySlot.X0] + (r[RelaySlot.X] - r[RelaySlot.X0]) * frac,
            r[RelaySlot.Y0] + (r[RelaySlot.Y] - r[RelaySlot.Y0]) * frac,
            xy,
            dz2,
            self.block.fade[tick - self.block.start],
            self.channel.params,
            h,
            d,
        )
        return h, d, xy
