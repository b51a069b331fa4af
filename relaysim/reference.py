"""An independent bare loop of the paper's physics, for timing only.

``relaysim bench`` times fused mode against this loop, so that a slowdown of the engine's shared
steps cannot hide in every ratio (the bench's other floor is the engine's own compiled stretch,
which slows down with them). It is written apart from the engine on purpose and imports none of
relaysim's engine, channel, mobility, kinematics, rates or strategies (``tests/test_reference.py``
checks its imports): only the scenario's numbers are read, in Python, before the loop.

Every control period ``k`` (``t = k Tc``) it does the work of a fused CAPF period with perfect CSI
(docs/model.md), in one plain numba loop:

1. the mission UAVs' positions on their closed paths by arc length (circles by angle,
   rectangles and polylines by segment); the ground station stays put;
2. Rician fading per link: a unit complex Gauss-Markov diffuse part, ``z <- rho z + s n`` with
   ``s = sqrt((1 - rho^2) / 2)``, ``|g|^2 = |sqrt(K/(K+1)) + sqrt(1/(K+1)) z|^2``, started in
   its stationary law; the normals come from one numpy generator seeded with the scenario's
   seed, drawn a block of periods at a time (other random numbers than the engine's per-link
   streams: the same law, not the same draws);
3. the CSI ``h = snr_ref (d_ref / d)^2 |g|^2`` on the 3-D distance, the rate mode (the number of
   thresholds ``<= h``), the rate (0 beyond the range ``D``), and ``psi``, their sum;
4. CAPF (Algorithm 1): the force ``sum_i w_i / max(h_i, 1e-12) unit(T_i - R)``; follow it if
   ``psi_k < psi_k-1``, else if the included angle is at least ``delta_min``; else keep the
   heading;
5. the turn towards that direction by at most ``omega_max Tc``, and the move ``v Tc``.

It sums ``psi`` (with perfect CSI the rates planned are the rates carried), the end-to-end
``flow`` and ``fair`` and each link's rate (the summary's means), and keeps the relay's position
every ``every`` periods. What it leaves out, because fused mode's extra work there is bookkeeping:
the report ages, the trace's other columns and writing them. Scenarios with anything else on
(the energy model, CSI latency, loss or error, a CSI period other than the control period, a
link budget, a path-loss exponent other than 2, capf parameters beyond ``delta_min_deg`` and
``angle_rule``, a drifting path: it models fixed paths only; DVB-S2 or Shannon rates) are refused with
:class:`ReferenceUnsupported`.

Parts 1-2 (positions and fading) run a block of periods at a time and parts 3-5 (the periods'
arithmetic) after them; :func:`run_reference` times the two apart, in one thread (fused mode
draws its blocks in a helper thread instead; docs/design.md, "The independent reference").
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numba
import numpy as np

from relaysim.errors import RelaysimError

#: The paper's thresholds (Table 1 / Table 2) and relaysim's rate columns for them (docs/model.md).
PAPER_TABLES = {
    "table1": ((1.8, 3.6, 7.2), (1.0, 2.0, 3.0, 4.0)),
    "table2": ((1.8, 3.6, 7.2), (1.0, 2.0, 4.0, 6.0)),
}
GRAVITY_MPS2 = 9.80665
CSI_FLOOR = 1e-12  # CAPF's guard: CSI below this counts as this (docs/model.md)


class ReferenceUnsupported(RelaysimError, ValueError):
    """The scenario has a feature the independent reference loop does not model."""


@dataclass(frozen=True, slots=True)
class ReferenceInputs:
    """The scenario's numbers, packed for :func:`reference_loop`."""

    seed: int
    dt_s: float
    relay: np.ndarray  # [x, y, heading x, heading y, altitude, speed]
    max_turn_rad: float  # per period; inf: turns at once
    delta_min: float
    inclusive: bool
    kind: np.ndarray  # (n+1,) 0 fixed, 1 circle, 2 closed polyline
    #: (n+1, 6): fixed [x, y]; circle [cx, cy, r, lap s, phase, sign]; polyline [speed, phase, length]
    path: np.ndarray
    vertex_at: np.ndarray  # (n+2,) polyline i's vertices are vertices[vertex_at[i]:vertex_at[i+1]]
    vertices: np.ndarray  # (V, 2)
    cum: np.ndarray  # (V + n+1,) cumulative lengths, each polyline's from 0 to its length
    cum_at: np.ndarray  # (n+2,)
    altitude: np.ndarray  # (n+1,)
    weights: np.ndarray  # (n+1,)
    k_linear: np.ndarray  # (n+1,) Rician K
    rho: float
    channel: np.ndarray  # [snr_ref, d_ref, range]
    thresholds: np.ndarray
    rates: np.ndarray


def _rectangle(center, size, clockwise):
    """Corners from the south-west one: SW, SE, NE, NW anticlockwise; SW, NW, NE, SE clockwise."""
    cx, cy = center
    hw, hh = size[0] / 2.0, size[1] / 2.0
    sw, se, ne, nw = (cx - hw, cy - hh), (cx + hw, cy - hh), (cx + hw, cy + hh), (cx - hw, cy + hh)
    return [sw, nw, ne, se] if clockwise else [sw, se, ne, nw]


def inputs_from(s) -> ReferenceInputs:
    """Pack a loaded :class:`relaysim.scenario.Scenario` (read as plain numbers) for the loop;
    :class:`ReferenceUnsupported` names what it cannot model."""
    ch, csi = s.channel, s.csi
    why = []
    if s.energy is not None:
        why.append("the energy model")
    if csi.latency_s != 0 or csi.loss_probability != 0 or csi.error_db != 0:
        why.append("CSI latency, loss or error")
    if csi.period_s is not None and csi.period_s != s.control_period_s:
        why.append("a CSI period other than the control period")
    if ch.link_budget is not None:
        why.append("a link budget")
    if ch.path_loss_exponent != 2.0:
        why.append("a path-loss exponent other than 2")
    params = s.params_for("capf")
    if set(params) - {"delta_min_deg", "angle_rule"}:
        why.append(f"capf parameters {sorted(set(params) - {'delta_min_deg', 'angle_rule'})}")
    if any(u.path.drift_mps is not None for u in s.mission_uavs):
        why.append("drifting paths")
    if not isinstance(s.rates, str) and not hasattr(s.rates, "table") and not hasattr(s.rates, "thresholds"):
        why.append("rate tables other than the paper's and explicit ones")
    if why:
        raise ReferenceUnsupported(f"the independent reference does not model {', '.join(why)}")
    dt = s.control_period_s
    r = s.relay
    heading = math.radians(r.start_heading_deg)
    relay = np.array(
        [r.start_xy_m[0], r.start_xy_m[1], math.cos(heading), math.sin(heading), r.altitude_m, r.speed_mps]
    )
    # Turn rate: given in deg/s, or the coordinated turn at the bank angle, g tan(bank) / v.
    bank_rate = GRAVITY_MPS2 * math.tan(math.radians(r.bank_angle_deg)) / r.speed_mps
    rate = math.radians(r.max_turn_rate_deg_s) if isinstance(r.max_turn_rate_deg_s, float) else bank_rate
    max_turn = math.inf if r.max_turn_rate_deg_s is None else rate * dt
    if params.get("delta_min_deg") is not None:
        delta_min = math.radians(params["delta_min_deg"])
    else:
        delta_min = 0.5 * rate * dt
    n1 = 1 + len(s.mission_uavs)
    kind = np.zeros(n1, dtype=np.int64)
    path = np.zeros((n1, 6))
    path[0, :2] = s.ground_station.xy_m
    vertices: list = []
    vertex_at = [0, 0]
    cum: list = [0.0]
    cum_at = [0, 1]
    for i, u in enumerate(s.mission_uavs, start=1):
        p = u.path
        if p.kind == "circle":
            kind[i] = 1
            lap = 2.0 * math.pi * p.radius_m / p.speed_mps
            path[i] = [*p.center_xy_m, p.radius_m, lap, p.start_phase, -1.0 if p.clockwise else 1.0]
            corners = []
        else:
            kind[i] = 2
            corners = (
                _rectangle(p.center_xy_m, p.size_m, p.clockwise)
                if p.kind == "rectangle"
                else [tuple(v) for v in p.vertices_m]
            )
            v = np.asarray(corners, dtype=np.float64)
            seg = np.hypot(*(np.roll(v, -1, axis=0) - v).T)
            lengths = np.concatenate(([0.0], np.cumsum(seg)))
            path[i, :3] = [p.speed_mps, p.start_phase, lengths[-1]]
            cum.extend(lengths)
        vertices.extend(corners)
        vertex_at.append(len(vertices))
        cum_at.append(len(cum) if kind[i] == 2 else cum_at[-1])
    alt = np.array([s.ground_station.altitude_m, *(u.altitude_m for u in s.mission_uavs)])
    k_db = np.array([ch.k_factor_gs_db] + [ch.k_factor_air_db] * (n1 - 1))
    if isinstance(s.rates, str):
        thresholds, rates = PAPER_TABLES[s.rates]
    elif hasattr(s.rates, "table"):
        thresholds, rates = PAPER_TABLES[s.rates.table]
    else:
        thresholds, rates = s.rates.thresholds, s.rates.rates_bps
    rates = np.array(rates, dtype=np.float64)
    if not isinstance(s.rates, str) and s.rates.below_first_threshold == "outage":
        rates[0] = 0.0
    return ReferenceInputs(
        seed=int(s.seed) % 2**32,
        dt_s=dt,
        relay=relay,
        max_turn_rad=max_turn,
        delta_min=delta_min,
        inclusive=params.get("angle_rule", ">=") == ">=",
        kind=kind,
        path=path,
        vertex_at=np.array(vertex_at, dtype=np.int64),
        vertices=np.asarray(vertices, dtype=np.float64).reshape(-1, 2),
        cum=np.array(cum),
        cum_at=np.array(cum_at, dtype=np.int64),
        altitude=alt,
        weights=np.array([s.ground_station.weight, *(u.weight for u in s.mission_uavs)]),
        k_linear=10.0 ** (k_db / 10.0),
        rho=math.exp(-dt / ch.coherence_time_s) if ch.coherence_time_s > 0 else 0.0,
        channel=np.array([7.84 if ch.snr_ref is None else ch.snr_ref, ch.d_ref_m, ch.range_m]),
        thresholds=np.array(thresholds, dtype=np.float64),
        rates=rates,
    )


BLOCK = 16_384  # periods drawn at a time (the engine's block length; any length gives the same run)


@numba.njit(cache=True, nogil=True)
def world_block(
    k0, dt, kind, path, vertex_at, vertices, cum, cum_at, seg, normals, zr, zi, los, diffuse, rho,
    node_x, node_y, fade,
):  # fmt: skip
    """Steps 1-2 for periods ``k0 .. k0 + len(normals) - 1``: node positions into ``node_x``,
    ``node_y`` and fading ``|g|^2`` into ``fade`` (rows: periods, columns: links), advancing the
    diffuse parts ``zr``, ``zi`` with the standard ``normals`` (periods, links, 2)."""
    n1 = kind.shape[0]
    spread = math.sqrt((1.0 - rho * rho) / 2.0)
    for b in range(normals.shape[0]):
        t = (k0 + b) * dt
        for i in range(n1):
            if kind[i] == 0:
                node_x[b, i], node_y[b, i] = path[i, 0], path[i, 1]
            elif kind[i] == 1:
                a = 2.0 * math.pi * ((path[i, 4] + t / path[i, 3]) % 1.0) * path[i, 5]
                node_x[b, i] = path[i, 0] + path[i, 2] * math.cos(a)
                node_y[b, i] = path[i, 1] + path[i, 2] * math.sin(a)
            else:
                length = path[i, 2]
                s = (path[i, 1] * length + path[i, 0] * t) % length
                c0, v0, nv = cum_at[i], vertex_at[i], vertex_at[i + 1] - vertex_at[i]
                j = seg[i]
                while not (cum[c0 + j] <= s < cum[c0 + j + 1]):  # ascending times: rarely moves
                    j = j + 1 if j + 1 < nv else 0
                seg[i] = j
                frac = (s - cum[c0 + j]) / (cum[c0 + j + 1] - cum[c0 + j])
                a0, a1 = v0 + j, v0 + (j + 1) % nv
                node_x[b, i] = vertices[a0, 0] + (vertices[a1, 0] - vertices[a0, 0]) * frac
                node_y[b, i] = vertices[a0, 1] + (vertices[a1, 1] - vertices[a0, 1]) * frac
            zr[i] = rho * zr[i] + spread * normals[b, i, 0]
            zi[i] = rho * zi[i] + spread * normals[b, i, 1]
            gr = los[i] + diffuse[i] * zr[i]
            gi = diffuse[i] * zi[i]
            fade[b, i] = gr * gr + gi * gi


@numba.njit(cache=True, nogil=True)
def periods_block(
    k0, periods, every, relay, node_x, node_y, fade, dz2, weights, channel, thresholds, rates,
    max_turn, delta_min, inclusive, sums, track, rows,
):  # fmt: skip
    """Steps 3-5 for periods ``k0 .. k0 + periods - 1`` (row ``b`` of ``node_x``, ``node_y``,
    ``fade`` is period ``k0 + b``); ``relay`` is ``[x, y, hx, hy, psi of the latest period, v Tc]``,
    updated. Adds to ``sums`` = [psi, flow, fair, each link's rate...] (flow and fair as in
    docs/model.md, "End-to-end throughput"). Writes the relay's position at the start of every
    ``every``-th period into ``track[rows:]``; returns the new ``rows``."""
    n1 = dz2.shape[0]
    snr_ref, d_ref2, range2 = channel[0], channel[1] * channel[1], channel[2] * channel[2]
    cos_t, sin_t = math.cos(min(max_turn, math.pi)), math.sin(min(max_turn, math.pi))
    x, y, hx, hy, prev = relay[0], relay[1], relay[2], relay[3], relay[4]
    step = relay[5]
    n = n1 - 1
    for b in range(periods):
        # 3. CSI on the 3-D distance, rate modes and psi; 4. the force, in the same pass.
        psi = 0.0
        fx = 0.0
        fy = 0.0
        c0 = 0.0
        uav_sum = 0.0
        uav_min = math.inf
        for i in range(n1):
            rate = 0.0
            ex, ey = node_x[b, i] - x, node_y[b, i] - y
            r2 = ex * ex + ey * ey
            d2 = r2 + dz2[i]
            h = snr_ref * (d_ref2 / d2) * fade[b, i]
            if d2 <= range2:
                m = 0
                for c in range(thresholds.shape[0]):
                    if h >= thresholds[c]:
                        m = c + 1
                rate = rates[m]
            psi += rate
            sums[3 + i] += rate
            if i == 0:
                c0 = rate
            else:
                uav_sum += rate
                uav_min = min(uav_min, rate)
            if r2 > 0.0:
                pull = weights[i] / (max(h, CSI_FLOOR) * math.sqrt(r2))
                fx += pull * ex
                fy += pull * ey
        if (k0 + b) % every == 0:
            track[rows, 0], track[rows, 1] = x, y
            rows += 1
        sums[0] += psi
        sums[1] += min(c0, uav_sum)
        sums[2] += n * min(c0 / n, uav_min)
        # 4. Algorithm 1: follow the force if psi fell or it is far enough off the heading.
        follow = False
        if fx != 0.0 or fy != 0.0:
            if psi < prev:
                follow = True
            else:
                cosang = (hx * fx + hy * fy) / math.sqrt(fx * fx + fy * fy)
                delta = math.acos(min(1.0, max(-1.0, cosang)))
                follow = delta >= delta_min if inclusive else delta > delta_min
        prev = psi
        # 5. Turn towards it within the limit, and fly one period.
        if follow:
            norm = math.sqrt(fx * fx + fy * fy)
            ux, uy = fx / norm, fy / norm
            cross, dot = hx * uy - hy * ux, hx * ux + hy * uy
            if abs(math.atan2(cross, dot)) <= max_turn:
                hx, hy = ux, uy
            else:
                sn = sin_t if cross > 0.0 else -sin_t
                nx, ny = hx * cos_t - hy * sn, hx * sn + hy * cos_t
                norm = math.sqrt(nx * nx + ny * ny)
                hx, hy = nx / norm, ny / norm
        x += step * hx
        y += step * hy
    relay[0], relay[1], relay[2], relay[3], relay[4] = x, y, hx, hy, prev
    return rows


@dataclass(frozen=True, slots=True)
class ReferenceRun:
    periods: int
    mean_psi: float
    mean_flow: float
    mean_fair: float
    link_mean_rate: np.ndarray  # (n+1,)
    track: np.ndarray  # (rows, 2): the relay's position at the start of every ``every``-th period
    final: np.ndarray  # [x, y, hx, hy] after the last period
    world_s: float  # wall seconds drawing normals, positions and fading (steps 1-2)
    periods_s: float  # wall seconds of the periods' arithmetic (steps 3-5)

    @property
    def wall_s(self) -> float:
        return self.world_s + self.periods_s


def run_reference(s, periods: int | None = None, every: int = 100) -> ReferenceRun:
    """Run the reference on scenario ``s`` (all its periods unless ``periods``), one thread, in
    blocks; the wall time of each part is measured around its compiled call (the first call in
    a process compiles or loads the loop first, outside the timing)."""
    p = inputs_from(s)
    n = s.duration.control_periods if periods is None else periods
    n1 = p.kind.shape[0]
    rng = np.random.default_rng(p.seed)
    zr, zi = rng.standard_normal(n1) * math.sqrt(0.5), rng.standard_normal(n1) * math.sqrt(0.5)
    los = np.sqrt(p.k_linear / (p.k_linear + 1.0))
    diffuse = np.sqrt(1.0 / (p.k_linear + 1.0))
    dz2 = (p.relay[4] - p.altitude) ** 2
    relay = np.array([*p.relay[:4], math.nan, p.relay[5] * p.dt_s])  # ..., psi_-1 = nan, v Tc
    seg = np.zeros(n1, dtype=np.int64)
    size = min(BLOCK, n)
    node_x, node_y, fade = np.empty((size, n1)), np.empty((size, n1)), np.empty((size, n1))
    track = np.empty(((n - 1) // every + 1, 2))
    world = (p.dt_s, p.kind, p.path, p.vertex_at, p.vertices, p.cum, p.cum_at, seg)
    rest = (dz2, p.weights, p.channel, p.thresholds, p.rates, p.max_turn_rad, p.delta_min, p.inclusive)
    # Compile or load both kernels on scratch copies, outside the timing.
    world_block(0, *world[:-1], seg.copy(), np.zeros((1, n1, 2)), zr.copy(), zi.copy(), los, diffuse,
                p.rho, node_x, node_y, fade)  # fmt: skip
    sums = np.zeros(3 + n1)
    periods_block(0, 1, every, relay.copy(), node_x, node_y, fade, *rest, sums.copy(), np.empty((1, 2)), 0)
    rows, world_s, periods_s = 0, 0.0, 0.0
    for k0 in range(0, n, BLOCK):
        b = min(BLOCK, n - k0)
        started = time.perf_counter()
        normals = rng.standard_normal((b, n1, 2))
        world_block(k0, *world, normals, zr, zi, los, diffuse, p.rho, node_x, node_y, fade)
        drawn = time.perf_counter()
        rows = periods_block(k0, b, every, relay, node_x, node_y, fade, *rest, sums, track, rows)
        periods_s += time.perf_counter() - drawn
        world_s += drawn - started
    mean = sums / n
    return ReferenceRun(
        n, mean[0], mean[1], mean[2], mean[3:], track[:rows], relay[:4].copy(), world_s, periods_s
    )
