"""The simulated world of one run: nodes on their paths, the relay, the channel and its fading.

``World`` owns the mutable state the SimPy processes share: mission-UAV positions and fading for
the current block of control periods, the relay's position and heading, the latest CSI reports
the relay holds, and per-link accumulators for the run summary. It holds no SimPy objects.
"""

from __future__ import annotations

import math

import numpy as np

from relaysim import mobility
from relaysim._jit import kernel
from relaysim.channel import ChannelModel, FadingStream, link_csi
from relaysim.kinematics import steer
from relaysim.rates import mode_of
from relaysim.scenario import Scenario

#: SeedSequence spawn keys: one independent stream per component and link (never reordered).
STREAM_FADING, STREAM_CSI_ERROR, STREAM_CSI_LOSS, STREAM_STRATEGY = 1, 2, 3, 4

BLOCK_PERIODS = 4096


def stream(seed: int, component: int, link: int = 0) -> np.random.Generator:
    """The random generator of one component (and link) of a run with root ``seed``."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(component, link)))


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
    return paths


def build_channel(scenario: Scenario) -> ChannelModel:
    alts = [scenario.ground_station.altitude_m] + [u.altitude_m for u in scenario.mission_uavs]
    c = scenario.channel
    return ChannelModel(
        snr_ref=c.resolved_snr_ref,
        d_ref_m=c.d_ref_m,
        path_loss_exponent=c.path_loss_exponent,
        range_m=c.range_m,
        relay_altitude_m=scenario.relay.altitude_m,
        node_altitudes_m=np.array(alts, dtype=np.float64),
    )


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
    thresholds = table[0, 1:]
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
            m = mode_of(links[CSI_REP, i], thresholds)
        else:
            m = -1
        links[MODE, i] = m
        rate = table[1, m] if m >= 0 else 0.0
        links[RATES_REP, i] = rate
        psi += rate
    return psi, missing


# The kernels below are called from Python every control period. They take flat 1-D arrays
# and reshape them inside (free in compiled code): numba's dispatcher unboxes a 1-D array
# argument about three times faster than a 2-D one (docs/design.md).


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
    """True CSI and distance of every link at row ``j`` of the current block (a control tick).
    ``node_block``, ``fade_block`` and ``links`` are flat views of the block and state arrays."""
    n = dz2.shape[0]
    L = links.reshape((ROWS, n))
    link_csi(
        relay[X],
        relay[Y],
        node_block.reshape((-1, n, 2))[j],
        dz2,
        fade_block.reshape((-1, n))[j],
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
    """End of a control period: account for it (see :func:`account`), then turn towards
    ``(dx, dy)`` within the limit (``dx = dy = 0``: keep the heading) and advance one period.
    The position the period started from stays in ``relay[X0], relay[Y0]``. ``links`` and
    ``table`` are flat views."""
    achieved = account(t_s, links.reshape((ROWS, -1)), table.reshape((2, -1)), range_m)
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


class World:
    """Mutable state of one run shared by the engine's processes."""

    def __init__(self, scenario: Scenario) -> None:
        s = scenario
        self.scenario = s
        self.n_links = n = len(s.mission_uavs) + 1
        self.paths = build_paths(s)
        self.channel = build_channel(s)
        self.chan_params = self.channel.params
        self.dz2 = self.channel.dz2
        self.range_m = s.channel.range_m
        #: [lower bound of each mode; its rate]: shape (2, modes)
        self.table = np.stack([s.rate_table.lower_bounds, s.rate_table.rates_bps])
        self.dt_s = s.control_period_s
        self.dt_us = round(s.control_period_s * 1e6)
        coherence = s.channel.coherence_time_s
        rho = 0.0 if coherence == 0 else math.exp(-s.control_period_s / coherence)
        kdb = [s.channel.k_factor_gs_db] + [s.channel.k_factor_air_db] * (n - 1)
        self.fading = [FadingStream(stream(s.seed, STREAM_FADING, i), kdb[i], rho) for i in range(n)]
        # Mission positions and fading of the current block, filled by the motion process.
        self.block_start = 0
        self.node_xy_block = np.zeros((0, n, 2))
        self.fade_block = np.zeros((0, n))
        self.node_block_flat = self.node_xy_block.reshape(-1)
        self.fade_block_flat = self.fade_block.reshape(-1)
        heading = math.radians(s.relay.start_heading_deg)
        x, y = map(float, s.relay.start_xy_m)
        self.relay = np.array([x, y, math.cos(heading), math.sin(heading), x, y])
        # Per-link state (see the row constants) and the reported node positions.
        self.links = np.zeros((ROWS, n))
        self.links[[CSI_REP, CSI_TIME, AGE], :] = np.nan
        self.links[MODE] = -1
        self.node_rep = np.zeros((n, 2))
        self.links_flat = self.links.reshape(-1)  # views of the same memory, for the kernels
        self.node_rep_flat = self.node_rep.reshape(-1)
        self.table_flat = self.table.reshape(-1)
        self.true_tick = -1
        self.planned_psi = 0.0
        self.missing_reports = n
        self.info: dict = {}
        # Totals over every period.
        self.achieved_sum = 0.0
        self.planned_sum = 0.0
        self.periods_done = 0

    def fill_block(self, k0: int, periods: int) -> None:
        """Positions and fading for control periods ``k0 .. k0+periods-1``."""
        t = (k0 + np.arange(periods)) * self.dt_us / 1e6  # as the engine computes times
        self.node_xy_block = np.ascontiguousarray(np.stack([p.positions(t) for p in self.paths], axis=1))
        self.fade_block = np.ascontiguousarray(np.stack([f.next_block(periods) for f in self.fading], axis=1))
        self.node_block_flat = self.node_xy_block.reshape(-1)
        self.fade_block_flat = self.fade_block.reshape(-1)
        self.block_start = k0

    def true_link_state(self, tick: int) -> None:
        """Fill the true CSI and distance rows for control period ``tick`` (once per tick)."""
        if self.true_tick != tick:
            sense(
                tick - self.block_start,
                self.relay,
                self.node_block_flat,
                self.fade_block_flat,
                self.dz2,
                self.chan_params,
                self.links_flat,
            )
            self.true_tick = tick

    def sense_between(self, t_s: float, tick: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(csi, distance, node positions) at a time between control ticks: mission UAVs on
        their paths at ``t_s``, the relay part-way along the period it is flying."""
        xy = np.stack([p.positions(np.array([t_s]))[0] for p in self.paths])
        frac = (t_s - tick * self.dt_s) / self.dt_s
        r = self.relay
        h, d = np.empty(self.n_links), np.empty(self.n_links)
        link_csi(
            r[X0] + (r[X] - r[X0]) * frac,
            r[Y0] + (r[Y] - r[Y0]) * frac,
            xy,
            self.dz2,
            self.fade_block[tick - self.block_start],
            self.chan_params,
            h,
            d,
        )
        return h, d, xy

    def deliver(
        self, t_meas_s: float, csi: np.ndarray, dist: np.ndarray, node_xy: np.ndarray, received: np.ndarray
    ) -> None:
        """A CSI report arrives at the relay (see :func:`receive`)."""
        self.planned_psi, self.missing_reports = receive(
            t_meas_s, csi, dist, node_xy, received, self.links, self.node_rep, self.table, self.range_m
        )
