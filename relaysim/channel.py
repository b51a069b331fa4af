"""Link model: geometry (a flat or a round Earth), mean SNR (the paper's law or a tabulated
model such as ITU-R P.528), fading and slow variability, and the range limit D.

For link i (0 = ground station, 1..n = mission UAVs) the CSI is the instantaneous linear SNR

    h_i = snr_mean_i(geometry, u_i(t)) * |g_i(t)|^2

Under the paper's law (``channel.model: paper``, the default) ``snr_mean(d) = snr_ref (d_ref /
d) ** alpha`` in the 3-D distance ``d_i`` from the relay at its current altitude (paper
assumption 3: LOS, power falling with the square of distance). A tabulated model
(relaysim.channel_models) gives each link's SNR in dB over the ground distance and the time
percentage; ``u_i`` is its slow variability (:class:`SlowVariability`; the median when off).
``g_i`` is unit-power Rician fading with K-factor K whose diffuse part follows a first-order
Gauss-Markov process with correlation ``rho = exp(-Tc / coherence_time)`` between control
periods. On a round Earth (``channel.earth: sphere``) the distance is the chord between the two
heights over the ground distance, and a link beyond the two radio horizons (4/3 Earth) has no
signal. A link carries something only within the range limit D (paper eq. 1; none if null)
and with a signal (h > 0). Fading and the slow variability depend on time only, never on what
the relay does, so two strategies run with the same seed see the same channel (common random
numbers).

The law is written once, as the compiled scalar :func:`link_mean_snr` (with :func:`mean_snr`,
:func:`table_snr_db` and :func:`dz2_at`). The engine (:func:`link_csi`, and the geometry as the
relay climbs) and the planners' predictions (:class:`ChannelModel`, through the compiled
batches :func:`mean_csi_grid` and :func:`mean_csi_grad`) all call it, so a prediction at the
relay's position and altitude is bit for bit the engine's CSI without fading (at the median).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from relaysim.compiled import kernel, step
from relaysim.layout import ChannelParam, LinkGeo, TableNode

if TYPE_CHECKING:
    from relaysim.channel_models import Table

BOLTZMANN_J_K = 1.380649e-23
SPEED_OF_LIGHT_MPS = 299_792_458.0
NOISE_TEMPERATURE_K = 290.0


def snr_ref_from_link_budget(
    carrier_hz: float,
    tx_power_w: float,
    tx_gain_dbi: float,
    rx_gain_dbi: float,
    bandwidth_hz: float,
    noise_figure_db: float,
    d_ref_m: float,
) -> float:
    """Linear SNR at ``d_ref_m`` in free space (Friis) over thermal noise at 290 K."""
    wavelength = SPEED_OF_LIGHT_MPS / carrier_hz
    gain = 10.0 ** ((tx_gain_dbi + rx_gain_dbi) / 10.0)
    rx_power = tx_power_w * gain * (wavelength / (4.0 * math.pi * d_ref_m)) ** 2
    noise = BOLTZMANN_J_K * NOISE_TEMPERATURE_K * bandwidth_hz * 10.0 ** (noise_figure_db / 10.0)
    return rx_power / noise


@kernel
def mean_snr(d: float, snr_ref: float, d_ref: float, alpha: float) -> float:
    """Mean linear SNR at 3-D distance ``d``: ``snr_ref * (d_ref / d) ** alpha``, the channel's
    one law."""
    g = d_ref / d
    # NOTE: alpha = 2 (the paper's LOS law) as a product: pow() is several times slower, and the
    # product is what numpy's power gives at 2, so predictions made before this kernel are kept.
    return snr_ref * (g * g if alpha == 2.0 else g**alpha)


#: The round Earth: its mean radius (m) and the effective-radius factor of the standard
#: atmosphere's refraction (the 4/3 Earth of ITU-R P.834 and P.528's radio horizon).
EARTH_RADIUS_M = 6_371_000.0
EFFECTIVE_EARTH_K = 4.0 / 3.0

#: ChannelParam.MODEL codes: the paper's law in 3-D distance, or a table over ground distance.
PAPER, TABULATED = 0.0, 1.0


@kernel
def horizon_m(h: float) -> float:
    """Ground distance (m) from a point at height ``h`` (m) to its radio horizon on the 4/3
    Earth: the arc ``a_e acos(a_e / (a_e + h))`` of the effective sphere of radius ``a_e``."""
    a_e = EFFECTIVE_EARTH_K * EARTH_RADIUS_M
    return a_e * math.acos(a_e / (a_e + max(h, 0.0)))


def elevation_deg(ground_m, h_from_m, h_to_m, sphere: bool = True):
    """Elevation angle (degrees) at which a terminal at height ``h_from_m`` sees one at
    ``h_to_m`` a ground distance ``ground_m`` away: on the 4/3 Earth (the apparent angle, with the
    standard atmosphere's refraction), or on a flat one (``sphere=False``)."""
    s = np.asarray(ground_m, dtype=np.float64)
    if not sphere:
        return np.degrees(np.arctan2(np.asarray(h_to_m) - np.asarray(h_from_m), s))
    a_e = EFFECTIVE_EARTH_K * EARTH_RADIUS_M
    theta = s / a_e
    r_to = a_e + np.asarray(h_to_m, dtype=np.float64)
    return np.degrees(np.arctan2(r_to * np.cos(theta) - (a_e + np.asarray(h_from_m)), r_to * np.sin(theta)))


@kernel
def dz2_at(z: float, node_alt: np.ndarray, out: np.ndarray) -> None:
    """The links' geometry for a relay at altitude ``z`` into ``out`` (LinkGeo blocks): the
    squared altitude differences ``(z - node_alt) ** 2``, then (when ``out`` holds them) the
    round Earth's chord factors ``4 (R + h_i)(R + z)`` and squared radio horizons."""
    n = node_alt.shape[0]
    for i in range(n):
        d = z - node_alt[i]
        out[i] = d * d
    if out.shape[0] >= 3 * n:
        r = EARTH_RADIUS_M
        reach = horizon_m(z)
        for i in range(n):
            out[LinkGeo.CHORD * n + i] = 4.0 * (r + node_alt[i]) * (r + z)
            s = reach + horizon_m(node_alt[i])
            out[LinkGeo.HORIZON2 * n + i] = s * s


class Law(NamedTuple):
    """The channel's constants as the per-link kernels read them (:func:`law_of`): taken from
    the packed parameters once per batch of links, not at every link."""

    paper: bool  # the paper's law (else a table)
    sphere: bool  # a round Earth
    cut: bool  # on a round Earth, no signal beyond the radio horizons
    snr_ref: float
    d_ref: float
    alpha: float
    n_d: int  # a table's distance nodes,
    n_p: int  # time percentages,
    n_cells: int  # and index cells
    d_at: int  # where its (node, 1 / interval) pairs start in the parameters,
    cell_at: int  # its cell index,
    table_at: int  # and its SNRs


@kernel
def law_of(chan: np.ndarray) -> Law:
    """The :class:`Law` of the packed parameters ``chan`` (ChannelParam slots)."""
    return Law(
        chan[ChannelParam.MODEL] == PAPER,
        chan[ChannelParam.SPHERE] != 0.0,
        chan[ChannelParam.HORIZON_CUT] != 0.0,
        chan[ChannelParam.SNR_REF],
        chan[ChannelParam.D_REF],
        chan[ChannelParam.ALPHA],
        int(chan[ChannelParam.N_D]),
        int(chan[ChannelParam.N_P]),
        int(chan[ChannelParam.N_CELLS]),
        int(chan[ChannelParam.D_AT]),
        int(chan[ChannelParam.CELL_AT]),
        int(chan[ChannelParam.TABLE_AT]),
    )


@kernel
def table_snr_db(s: float, at_p: float, i: int, chan: np.ndarray) -> tuple[float, float]:
    """A tabulated model's SNR (dB) of link ``i`` at ground distance ``s`` (m) and fractional
    position ``at_p`` among the table's time percentages, and its slope in ``s`` (dB/m):
    :func:`law_table_snr_db` with the law read from ``chan``."""
    return law_table_snr_db(s, at_p, i, law_of(chan), chan)


@kernel
def law_table_snr_db(s: float, at_p: float, i: int, law: Law, chan: np.ndarray) -> tuple[float, float]:
    """A tabulated model's SNR (dB) of link ``i`` at ground distance ``s`` (m) and fractional
    position ``at_p`` among the table's time percentages (``j + b``: ``b`` of the way from the
    j-th percentage to the next; :meth:`relaysim.channel_models.Table.position`), and its slope in
    ``s`` (dB/m): linear in both between the table's nodes. The distance nodes need not be evenly
    spaced (a model refines them where its loss bends or jumps): a cell index every ``CELL``
    metres gives the node at or before the cell's start, and a short walk the node before ``s``.
    Beyond the table's last distance: -inf (nothing gets through)."""
    n_d, n_p, d_at = law.n_d, law.n_p, law.d_at  # (node, 1 / its interval's length) pairs
    c = int(s * (1.0 / TABLE_CELL_M))
    if c >= law.n_cells:
        return -math.inf, 0.0
    k = int(chan[law.cell_at + c])
    while k < n_d - 2 and chan[d_at + NODE * (k + 1) + TableNode.D] <= s:
        k += 1
    while k > 0 and chan[d_at + NODE * k + TableNode.D] > s:  # s * (1 / cell) rounded into the next cell
        k -= 1
    inv = chan[d_at + NODE * k + TableNode.INV]
    a = (s - chan[d_at + NODE * k + TableNode.D]) * inv
    if a >= 1.0:  # past the last node
        return -math.inf, 0.0
    at = law.table_at + (i * n_d + k) * n_p
    if n_p > 1:
        j = min(int(at_p), n_p - 2)
        b = at_p - j
        lo = chan[at + j] + b * (chan[at + j + 1] - chan[at + j])
        hi = chan[at + n_p + j] + b * (chan[at + n_p + j + 1] - chan[at + n_p + j])
    else:
        lo, hi = chan[at], chan[at + n_p]  # n_p = 1: the next node's
    if lo == -math.inf or hi == -math.inf:  # no signal at one end (0 * inf would be nan)
        return -math.inf, 0.0
    return lo + a * (hi - lo), (hi - lo) * inv


#: Floats a distance node takes.
NODE = TableNode.end()

#: The cell of a table's distance index (m): a lookup walks from the node at or before its cell.
TABLE_CELL_M = 100.0

#: dB to a linear ratio: 10^(x/10) = exp(x * DB).
DB = math.log(10.0) / 10.0


@kernel
def is_paper_flat(chan: np.ndarray) -> bool:
    """Whether ``chan`` is the paper's world (its law on a flat Earth): the batches then run
    :func:`link_mean_snr`'s first branch for every link, without testing it each time."""
    return chan[ChannelParam.MODEL] == PAPER and chan[ChannelParam.SPHERE] == 0.0


@kernel
def link_mean_snr(
    dx: float, dy: float, i: int, at_p: float, geo: np.ndarray, chan: np.ndarray
) -> tuple[float, float]:
    """(mean SNR, 3-D distance) of link ``i`` with the node ``(dx, dy)`` from the relay:
    :func:`law_link_mean_snr` with the law read from ``chan``."""
    return law_link_mean_snr(dx, dy, i, at_p, geo, law_of(chan), chan)


@kernel
def law_link_mean_snr(
    dx: float, dy: float, i: int, at_p: float, geo: np.ndarray, law: Law, chan: np.ndarray
) -> tuple[float, float]:
    """(mean SNR, 3-D distance) of link ``i`` with the node ``(dx, dy)`` from the relay, the
    links' geometry ``geo`` (LinkGeo) and, for a tabulated model, the position ``at_p`` among its
    time percentages (the slow variability's; ``chan[ChannelParam.P_MEDIAN]``: the median): the
    channel's one law. A flat Earth's distance is ``sqrt(dx^2 + dy^2 + dz^2)``; a round one's is
    the chord between the two heights over the ground distance ``s = sqrt(dx^2 + dy^2)`` (the
    plane's distances read as distances along the ground), and a link beyond the two radio
    horizons has no signal (SNR 0). ``law``: :func:`law_of` ``chan``, read once for many links."""
    s2 = dx * dx + dy * dy
    if not law.sphere:
        d = math.sqrt(s2 + geo[i])
    else:
        n = geo.shape[0] // 3
        d = math.sqrt(geo[i] + geo[LinkGeo.CHORD * n + i] * sin2_half(s2))
        if s2 > geo[LinkGeo.HORIZON2 * n + i] and law.cut:
            return 0.0, d
    if law.paper:
        return mean_snr(d, law.snr_ref, law.d_ref, law.alpha), d
    db, _ = law_table_snr_db(math.sqrt(s2), at_p, i, law, chan)
    return math.exp(db * DB), d


@kernel
def sin2_half(s2: float) -> float:
    """``sin^2(s / 2R)`` from ``s^2``, by its series in ``x^2 = s^2 / 4R^2``: ``x^2 - x^4/3 + 2x^6/45
    - x^8/315``; the next term, ``2x^10/14175``, is below 1e-14 of the sum within 600 km (x <
    0.05), so no square root and no sine a link."""
    x2 = s2 * (0.25 / (EARTH_RADIUS_M * EARTH_RADIUS_M))
    return x2 * (1.0 - x2 * (1.0 / 3.0 - x2 * (2.0 / 45.0 - x2 * (1.0 / 315.0))))


@kernel
def link_csi(
    relay_x: float,
    relay_y: float,
    node_xy: np.ndarray,  # (n+1, 2)
    dz2: np.ndarray,  # LinkGeo blocks of (n+1,)
    fade: np.ndarray,  # (n+1,) |g|^2, then (n+1,) the slow variability's table positions when on
    params: np.ndarray,  # ChannelParam slots
    h_out: np.ndarray,  # (n+1,) filled with CSI
    d_out: np.ndarray,  # (n+1,) filled with 3-D distance
) -> None:
    """True CSI and distance of every link at one instant: the links' time-only randomness
    ``fade`` is their fast fading |g|^2 and, for a tabulated model with time variability, its
    slow process's positions among the table's percentages after them (:class:`SlowVariability`,
    :meth:`relaysim.channel_models.Table.position`)."""
    n = node_xy.shape[0]
    if is_paper_flat(params):  # NOTE: the paper's world, branch-free: LLVM vectorises this loop
        snr_ref, d_ref, alpha = (
            params[ChannelParam.SNR_REF],
            params[ChannelParam.D_REF],
            params[ChannelParam.ALPHA],
        )
        for i in range(n):
            dx = node_xy[i, 0] - relay_x
            dy = node_xy[i, 1] - relay_y
            d = math.sqrt(dx * dx + dy * dy + dz2[i])
            d_out[i] = d
            h_out[i] = mean_snr(d, snr_ref, d_ref, alpha) * fade[i]
        return
    slow = fade.shape[0] > n
    median = params[ChannelParam.P_MEDIAN]
    law = law_of(params)
    for i in range(n):
        at_p = fade[n + i] if slow else median
        h, d = law_link_mean_snr(node_xy[i, 0] - relay_x, node_xy[i, 1] - relay_y, i, at_p, dz2, law, params)
        d_out[i] = d
        h_out[i] = h * fade[i]


@step
def mean_csi_grid(
    q: np.ndarray,  # (m, 2) relay positions
    nodes: np.ndarray,  # (T, n+1, 2) node positions, T sets of them
    dz2: np.ndarray,  # LinkGeo blocks of (n+1,)
    params: np.ndarray,  # ChannelParam slots
    h_out: np.ndarray,  # (m, T, n+1) mean CSI, no fading
    d_out: np.ndarray,  # (m, T, n+1) 3-D distance
) -> None:
    """Mean CSI and distance of every link for every relay position against every set of node
    positions: :func:`link_csi` without fading (and a tabulated model's median), over a batch."""
    median = params[ChannelParam.P_MEDIAN]
    paper_flat = is_paper_flat(params)
    law = law_of(params)
    snr_ref, d_ref, alpha = law.snr_ref, law.d_ref, law.alpha
    for k in range(q.shape[0]):
        x, y = q[k, 0], q[k, 1]
        for t in range(nodes.shape[0]):
            if paper_flat:  # as link_csi: the paper's world, branch-free
                for i in range(nodes.shape[1]):
                    dx = nodes[t, i, 0] - x
                    dy = nodes[t, i, 1] - y
                    d = math.sqrt(dx * dx + dy * dy + dz2[i])
                    d_out[k, t, i] = d
                    h_out[k, t, i] = mean_snr(d, snr_ref, d_ref, alpha)
                continue
            for i in range(nodes.shape[1]):
                h, d = law_link_mean_snr(nodes[t, i, 0] - x, nodes[t, i, 1] - y, i, median, dz2, law, params)
                d_out[k, t, i] = d
                h_out[k, t, i] = h


@step
def mean_csi_grad(
    q: np.ndarray,  # (N, 2) relay positions
    nodes: np.ndarray,  # (N, n+1, 2) node positions, one set for each relay position
    dz2: np.ndarray,  # LinkGeo blocks of (n+1,)
    params: np.ndarray,  # ChannelParam slots
    h_out: np.ndarray,  # (N, n+1) mean CSI, no fading
    grad_out: np.ndarray,  # (N, n+1, 2) dh/dq
) -> None:
    """Mean CSI of each relay position ``q[k]`` against its own node positions ``nodes[k]``, and
    its gradient in the relay's position. With ``r = q - p``: on a flat Earth under the paper's
    law, ``d^2 = |r|^2 + dz^2`` and ``dh/dq = -alpha h / d^2 * r`` (from ``h = snr_ref
    d_ref^alpha (d^2)^(-alpha/2)``); otherwise ``dh/dq = dh/ds r / s`` with ``s = |r|`` the ground
    distance (a round Earth's chord, or a table's slope; 0 beyond the horizon)."""
    law = law_of(params)
    paper, alpha = law.paper, law.alpha
    median = params[ChannelParam.P_MEDIAN]
    n = nodes.shape[1]
    for k in range(q.shape[0]):
        for i in range(n):
            rx = q[k, 0] - nodes[k, i, 0]
            ry = q[k, 1] - nodes[k, i, 1]
            if paper and not law.sphere:
                d2 = rx * rx + ry * ry + dz2[i]
                h = mean_snr(math.sqrt(d2), law.snr_ref, law.d_ref, alpha)
                h_out[k, i] = h
                c = -alpha * (h / d2)
                grad_out[k, i, 0] = c * rx
                grad_out[k, i, 1] = c * ry
                continue
            h, d = law_link_mean_snr(-rx, -ry, i, median, dz2, law, params)
            h_out[k, i] = h
            s = math.sqrt(rx * rx + ry * ry)
            dh_ds = 0.0
            if h > 0.0 and s > 0.0:
                if paper:  # h ~ d^-alpha, d^2 = dz^2 + chord sin^2(s / 2R)
                    dd_ds = (
                        dz2[LinkGeo.CHORD * (dz2.shape[0] // 3) + i]
                        * math.sin(s / EARTH_RADIUS_M)
                        / (4.0 * EARTH_RADIUS_M * d)
                    )
                    dh_ds = -alpha * h / d * dd_ds
                else:
                    _, slope = law_table_snr_db(s, median, i, law, params)
                    dh_ds = h * DB * slope
            grad_out[k, i, 0] = dh_ds * rx / s if s > 0.0 else 0.0
            grad_out[k, i, 1] = dh_ds * ry / s if s > 0.0 else 0.0


@step
def _mean_snr_of(d: np.ndarray, params: np.ndarray, out: np.ndarray) -> None:
    snr_ref = params[ChannelParam.SNR_REF]
    d_ref, alpha = params[ChannelParam.D_REF], params[ChannelParam.ALPHA]
    for j in range(d.shape[0]):
        out[j] = mean_snr(d[j], snr_ref, d_ref, alpha)


@kernel
def rician_power_block(
    z: np.ndarray,  # (2,) diffuse state (re, im), updated in place
    rho: float,
    innovations: np.ndarray,  # (B, 2) standard normals
    los_amp: float,
    diffuse_amp: float,
    out: np.ndarray,  # (B,) |g|^2
) -> None:
    """Advance the Gauss-Markov diffuse component over a block and write |g|^2 per period."""
    s = math.sqrt((1.0 - rho * rho) / 2.0)
    re, im = z[0], z[1]
    for j in range(innovations.shape[0]):
        re = rho * re + s * innovations[j, 0]
        im = rho * im + s * innovations[j, 1]
        a = los_amp + diffuse_amp * re
        b = diffuse_amp * im
        out[j] = a * a + b * b
    z[0], z[1] = re, im


class FadingStream:
    """Unit-power Rician fading |g|^2 for one link, drawn in blocks from its own generator.

    The sequence depends only on the generator and the parameters, not on the block sizes asked
    for (normals are consumed one pair per period).
    """

    def __init__(self, rng: np.random.Generator, k_factor_db: float, rho: float) -> None:
        k = 10.0 ** (k_factor_db / 10.0)
        self._rng = rng
        self._rho = float(rho)
        self._los = math.sqrt(k / (k + 1.0))
        self._diffuse = math.sqrt(1.0 / (k + 1.0))
        # Start in the stationary distribution: z ~ CN(0, 1).
        self._z = rng.standard_normal(2) * math.sqrt(0.5)

    def next_block(self, periods: int, out: np.ndarray | None = None) -> np.ndarray:
        """The next ``periods`` values of |g|^2, into ``out`` if given (a view will do)."""
        out = np.empty(periods) if out is None else out
        rician_power_block(
            self._z,
            self._rho,
            self._rng.standard_normal((periods, 2)),
            self._los,
            self._diffuse,
            out,
        )
        return out


@kernel
def gauss_markov_block(x: float, rho: float, innovations: np.ndarray, out: np.ndarray) -> float:
    """Advance a stationary standard-normal first-order Gauss-Markov process from ``x`` over a
    block, one value per period into ``out``: ``x <- rho x + sqrt(1 - rho^2) e``; returns the last."""
    s = math.sqrt(1.0 - rho * rho)
    for j in range(innovations.shape[0]):
        x = rho * x + s * innovations[j]
        out[j] = x
    return x


class SlowVariability:
    """The slow time variability of one link under a tabulated model: a standard normal ``u``
    that takes a new value every ``hold`` control periods (a step; held in between), with
    correlation ``rho = exp(-step / correlation_time)`` from one step to the next, read as the
    time percentage ``p = 100 Phi(u)`` at which the table is looked up. Like fading, it depends
    on time only (common random numbers). Step ``m`` covers periods ``m hold .. (m+1) hold - 1``
    whatever the blocks, which must come in order (as :meth:`relaysim.engine.world.World.draw_block`
    draws them)."""

    def __init__(self, rng: np.random.Generator, rho: float, hold: int = 1) -> None:
        self._rng = rng
        self._rho = float(rho)
        self._hold = int(hold)
        self._u = float(rng.standard_normal())  # step 0's, from the stationary distribution
        self._step = 0  # the step whose value ``_u`` is

    def steps(self, k0: int, periods: int) -> tuple[np.ndarray, np.ndarray]:
        """(the values of the steps that control periods ``k0 .. k0+periods-1`` span, how many
        of those periods each covers)."""
        h = self._hold
        first, last = k0 // h, (k0 + periods - 1) // h
        held, before = self._step, self._u
        if first not in (held, held + 1):
            raise RuntimeError(f"slow variability: blocks out of order (step {first} after {held})")
        fresh = np.empty(last - held)  # steps held+1 .. last
        if fresh.size:
            self._u = gauss_markov_block(before, self._rho, self._rng.standard_normal(fresh.size), fresh)
        self._step = last
        values = np.concatenate(([before], fresh)) if first == held else fresh
        edges = np.clip(np.arange(first, last + 2) * h, k0, k0 + periods)
        return values, np.diff(edges)


def _as_float(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)


@dataclass(frozen=True, slots=True)
class ChannelModel:
    """The deterministic part of the link model, shared by the engine and model-based planners.

    Predictions take the relay's altitude (``altitude_m``); without it, the scenario's
    (``relay_altitude_m``, the relay's constant altitude when the energy model is off). Relay
    positions ``(..., 2)`` are set against node position sets ``(..., n+1, 2)`` as an outer
    product: the result has shape ``relay_xy.shape[:-1] + node_xy.shape[:-2] + (n+1,)``.

    ``table`` (a tabulated model's, :class:`relaysim.channel_models.Table`): the SNR in dB of
    each link over ground distance and time percentage, in place of the paper's law; ``sphere``:
    the round Earth's geometry and radio horizon (docs/model.md, "Propagation").
    """

    snr_ref: float
    d_ref_m: float
    path_loss_exponent: float
    range_m: float
    relay_altitude_m: float
    node_altitudes_m: np.ndarray  # (n+1,)
    sphere: bool = False
    table: Table | None = None
    horizon_cut: bool = True  # on a round Earth, no signal beyond the 4/3-Earth horizons

    @property
    def params(self) -> np.ndarray:
        """Packed parameters for :func:`link_csi` and the batches (slots: ChannelParam, then a
        tabulated model's quantiles and SNRs)."""
        t = self.table
        cells = 0 if t is None else int(math.ceil(t.d_m[-1] / TABLE_CELL_M))
        extra = 0 if t is None else NODE * t.d_m.size + cells + t.snr_db.size
        p = np.zeros(len(ChannelParam) + extra)
        p[ChannelParam.SNR_REF], p[ChannelParam.D_REF] = self.snr_ref, self.d_ref_m
        p[ChannelParam.ALPHA], p[ChannelParam.RANGE] = self.path_loss_exponent, self.range_m
        p[ChannelParam.MODEL] = PAPER if t is None else TABULATED
        p[ChannelParam.SPHERE] = 1.0 if self.sphere else 0.0
        p[ChannelParam.HORIZON_CUT] = 1.0 if self.horizon_cut else 0.0
        if t is not None:
            cell = TABLE_CELL_M
            index = np.searchsorted(t.d_m, np.arange(cells) * cell, side="right") - 1
            p[ChannelParam.N_D], p[ChannelParam.N_P] = t.d_m.size, t.p.size
            p[ChannelParam.P_MEDIAN] = float(t.position_of(np.array(50.0)))
            p[ChannelParam.CELL], p[ChannelParam.N_CELLS] = cell, cells
            at, nodes = len(ChannelParam), NODE * t.d_m.size
            p[ChannelParam.D_AT], p[ChannelParam.CELL_AT] = at, at + nodes
            p[ChannelParam.TABLE_AT] = at + nodes + cells
            p[at + TableNode.D : at + nodes : NODE] = t.d_m
            p[at + TableNode.INV : at + nodes - NODE : NODE] = 1.0 / np.diff(t.d_m)
            p[at + nodes : at + nodes + cells] = np.maximum(index, 0)
            p[at + nodes + cells :] = t.snr_db.reshape(-1)
        return p

    def dz2_for(self, altitude_m: float | None = None) -> np.ndarray:
        """The links' geometry for a relay at ``altitude_m`` (default the scenario's), by
        :func:`dz2_at`: LinkGeo blocks, the squared altitude differences first."""
        z = self.relay_altitude_m if altitude_m is None else altitude_m
        alts = _as_float(self.node_altitudes_m)
        out = np.empty(len(LinkGeo) * alts.shape[0])
        dz2_at(float(z), alts, out)
        return out

    @property
    def dz2(self) -> np.ndarray:
        """:meth:`dz2_for` the scenario's relay altitude."""
        return self.dz2_for()

    def snr_mean(self, distance_m) -> np.ndarray:
        """The paper's law: mean linear SNR at 3-D distance ``distance_m`` (any shape;
        :func:`mean_snr`)."""
        d = _as_float(distance_m)
        out = np.empty(d.size)
        _mean_snr_of(d.reshape(-1), self.params, out)
        return out.reshape(d.shape)

    def predict(self, relay_xy, node_xy, altitude_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(mean CSI without fading, 3-D distance) for relay position(s) ``(..., 2)`` against
        node position set(s) ``(..., n+1, 2)`` (shapes: see the class), by :func:`mean_csi_grid`."""
        q = _as_float(relay_xy)
        nodes = _as_float(node_xy)
        if q.shape[-1:] != (2,) or nodes.ndim < 2 or nodes.shape[-1] != 2:
            raise ValueError(f"positions must be (..., 2) and (..., n+1, 2), got {q.shape} and {nodes.shape}")
        lead_q, lead_n, links = q.shape[:-1], nodes.shape[:-2], nodes.shape[-2]
        qq = q.reshape(-1, 2)
        nn = nodes.reshape(-1, links, 2)
        h = np.empty((qq.shape[0], nn.shape[0], links))
        d = np.empty_like(h)
        mean_csi_grid(qq, nn, self.dz2_for(altitude_m), self.params, h, d)
        shape = lead_q + lead_n + (links,)
        return h.reshape(shape), d.reshape(shape)

    def distances(self, relay_xy, node_xy, altitude_m: float | None = None) -> np.ndarray:
        """3-D distances from relay position(s) ``(..., 2)`` to every node ``(..., n+1, 2)``."""
        return self.predict(relay_xy, node_xy, altitude_m)[1]

    def mean_csi(self, relay_xy, node_xy, altitude_m: float | None = None) -> np.ndarray:
        """Predicted CSI without fading for relay position(s) ``(..., 2)``: shape ``(..., n+1)``."""
        return self.predict(relay_xy, node_xy, altitude_m)[0]

    def mean_csi_grad(self, q, nodes, altitude_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(h, dh/dq) for relay positions ``q`` (N, 2), each against its own node positions
        ``nodes`` (N, n+1, 2): shapes (N, n+1) and (N, n+1, 2), by :func:`mean_csi_grad`."""
        q = _as_float(q)
        nodes = _as_float(nodes)
        h = np.empty(nodes.shape[:2])
        grad = np.empty(nodes.shape)
        mean_csi_grad(q, nodes, self.dz2_for(altitude_m), self.params, h, grad)
        return h, grad

    def in_range(self, distance_m) -> np.ndarray:
        """Whether a link at ``distance_m`` is within the range limit D (a link carries
        something only there and with a signal: SNR > 0)."""
        return np.asarray(distance_m) <= self.range_m
