"""The simulated world of one run: nodes on their paths, the relay, the channel and its fading.

``World`` owns the mutable state the SimPy processes share: mission-UAV positions and fading for
the current block of control periods, the relay's position and heading, the latest CSI reports
the relay holds, and per-link accumulators for the run summary. It holds no SimPy objects.
"""

from __future__ import annotations

import math

import numpy as np

from relaysim import mobility
from relaysim.channel import ChannelModel, FadingStream, link_csi
from relaysim.engine.kernels import AGE, CSI_REP, CSI_TIME, MODE, ROWS, X0, Y0, X, Y, receive, sense
from relaysim.scenario import Scenario

#: SeedSequence spawn keys: one independent stream per component and link (never reordered).
STREAM_FADING, STREAM_CSI_ERROR, STREAM_CSI_LOSS, STREAM_STRATEGY = 1, 2, 3, 4

BLOCK_PERIODS = 16384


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
        self.table = s.rate_table.table
        self.dt_s = s.control_period_s
        self.dt_us = round(s.control_period_s * 1e6)
        coherence = s.channel.coherence_time_s
        rho = 0.0 if coherence == 0 else math.exp(-s.control_period_s / coherence)
        kdb = [s.channel.k_factor_gs_db] + [s.channel.k_factor_air_db] * (n - 1)
        self.fading = [FadingStream(stream(s.seed, STREAM_FADING, i), kdb[i], rho) for i in range(n)]
        # CSI estimation error and loss: one stream per link, drawn per block of CSI instants.
        self.csi_period_us = round(s.csi_period_s * 1e6)
        self.err_db, self.loss_p = s.csi.error_db, s.csi.loss_probability
        self.err_rngs = [stream(s.seed, STREAM_CSI_ERROR, i) for i in range(n)] if self.err_db > 0 else None
        self.loss_rngs = [stream(s.seed, STREAM_CSI_LOSS, i) for i in range(n)] if self.loss_p > 0 else None
        self.csi_first = 0  # index of the first CSI instant of the block
        self.csi_gain_block = np.ones((0, n))  # 10^(error_db * z / 10) per instant and link
        self.csi_recv_block = np.ones((0, n), dtype=np.bool_)  # report got through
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
        """Positions, fading and CSI error and loss for control periods ``k0 .. k0+periods-1``."""
        t = (k0 + np.arange(periods)) * self.dt_us / 1e6  # as the engine computes times
        self.node_xy_block = np.ascontiguousarray(np.stack([p.positions(t) for p in self.paths], axis=1))
        self.fade_block = np.ascontiguousarray(np.stack([f.next_block(periods) for f in self.fading], axis=1))
        self.node_block_flat = self.node_xy_block.reshape(-1)
        self.fade_block_flat = self.fade_block.reshape(-1)
        self.block_start = k0
        # CSI instants i (at i * csi_period) within [k0, k0 + periods) control periods.
        p_us = self.csi_period_us
        first = -(-k0 * self.dt_us // p_us)
        count = -(-(k0 + periods) * self.dt_us // p_us) - first
        n = self.n_links
        if self.err_rngs is None:
            self.csi_gain_block = np.ones((count, n))
        else:
            z = np.stack([r.standard_normal(count) for r in self.err_rngs], axis=1)
            self.csi_gain_block = 10.0 ** (self.err_db * z / 10.0)
        if self.loss_rngs is None:
            self.csi_recv_block = np.ones((count, n), dtype=np.bool_)
        else:
            self.csi_recv_block = np.stack([r.random(count) >= self.loss_p for r in self.loss_rngs], axis=1)
        self.csi_first = first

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
