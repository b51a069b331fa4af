"""Link model: 3-D distance, mean SNR from a link budget, Rician fading, and the range limit D.

For link i (0 = ground station, 1..n = mission UAVs) the CSI is the instantaneous linear SNR

    h_i = snr_mean(d_i) * |g_i|^2,    snr_mean(d) = snr_ref * (d_ref / d) ** alpha

(paper assumption 3: LOS, received power falling with the square of distance), with ``d_i`` the
3-D distance from the relay at its current altitude. ``g_i`` is unit-power
Rician fading with K-factor K whose diffuse part follows a first-order Gauss-Markov process with
correlation ``rho = exp(-Tc / coherence_time)`` between control periods. Beyond the range limit D
(paper eq. 1) a link carries nothing. Fading depends on time only, never on what the relay does,
so two strategies run with the same seed see the same fading (common random numbers).

The law is written once, as the compiled scalars :func:`mean_snr` and :func:`dz2_at`. The engine
(:func:`link_csi`, and the altitude term as the relay climbs) and the planners' predictions
(:class:`ChannelModel`, through the compiled batches :func:`mean_csi_grid` and
:func:`mean_csi_grad`) all call them, so a prediction at the relay's position and altitude is
bit for bit the engine's CSI without fading.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from relaysim.compiled import kernel, step
from relaysim.layout import ChannelParam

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


@kernel
def dz2_at(z: float, node_alt: np.ndarray, out: np.ndarray) -> None:
    """The squared altitude differences of the links, ``(z - node_alt) ** 2``, for a relay at
    altitude ``z``, into ``out``."""
    for i in range(out.shape[0]):
        d = z - node_alt[i]
        out[i] = d * d


@kernel
def link_csi(
    relay_x: float,
    relay_y: float,
    node_xy: np.ndarray,  # (n+1, 2)
    dz2: np.ndarray,  # (n+1,) squared altitude differences
    fade: np.ndarray,  # (n+1,) |g|^2
    params: np.ndarray,  # ChannelParam slots
    h_out: np.ndarray,  # (n+1,) filled with CSI
    d_out: np.ndarray,  # (n+1,) filled with 3-D distance
) -> None:
    """True CSI and distance of every link at one instant."""
    snr_ref = params[ChannelParam.SNR_REF]
    d_ref, alpha = params[ChannelParam.D_REF], params[ChannelParam.ALPHA]
    for i in range(node_xy.shape[0]):
        dx = node_xy[i, 0] - relay_x
        dy = node_xy[i, 1] - relay_y
        d = math.sqrt(dx * dx + dy * dy + dz2[i])
        d_out[i] = d
        h_out[i] = mean_snr(d, snr_ref, d_ref, alpha) * fade[i]


@step
def mean_csi_grid(
    q: np.ndarray,  # (m, 2) relay positions
    nodes: np.ndarray,  # (T, n+1, 2) node positions, T sets of them
    dz2: np.ndarray,  # (n+1,)
    params: np.ndarray,  # ChannelParam slots
    h_out: np.ndarray,  # (m, T, n+1) mean CSI, no fading
    d_out: np.ndarray,  # (m, T, n+1) 3-D distance
) -> None:
    """Mean CSI and distance of every link for every relay position against every set of node
    positions: :func:`link_csi` without fading, over a batch."""
    snr_ref = params[ChannelParam.SNR_REF]
    d_ref, alpha = params[ChannelParam.D_REF], params[ChannelParam.ALPHA]
    for k in range(q.shape[0]):
        x, y = q[k, 0], q[k, 1]
        for t in range(nodes.shape[0]):
            for i in range(nodes.shape[1]):
                dx = nodes[t, i, 0] - x
                dy = nodes[t, i, 1] - y
                d = math.sqrt(dx * dx + dy * dy + dz2[i])
                d_out[k, t, i] = d
                h_out[k, t, i] = mean_snr(d, snr_ref, d_ref, alpha)


@step
def mean_csi_grad(
    q: np.ndarray,  # (N, 2) relay positions
    nodes: np.ndarray,  # (N, n+1, 2) node positions, one set for each relay position
    dz2: np.ndarray,  # (n+1,)
    params: np.ndarray,  # ChannelParam slots
    h_out: np.ndarray,  # (N, n+1) mean CSI, no fading
    grad_out: np.ndarray,  # (N, n+1, 2) dh/dq
) -> None:
    """Mean CSI of each relay position ``q[k]`` against its own node positions ``nodes[k]``, and
    its gradient in the relay's position: with ``r = q - p`` and ``d^2 = |r|^2 + dz^2``,
    ``dh/dq = -alpha h / d^2 * r`` (from ``h = snr_ref d_ref^alpha (d^2)^(-alpha/2)``)."""
    snr_ref = params[ChannelParam.SNR_REF]
    d_ref, alpha = params[ChannelParam.D_REF], params[ChannelParam.ALPHA]
    for k in range(q.shape[0]):
        for i in range(nodes.shape[1]):
            rx = q[k, 0] - nodes[k, i, 0]
            ry = q[k, 1] - nodes[k, i, 1]
            d2 = rx * rx + ry * ry + dz2[i]
            h = mean_snr(math.sqrt(d2), snr_ref, d_ref, alpha)
            h_out[k, i] = h
            c = -alpha * (h / d2)
            grad_out[k, i, 0] = c * rx
            grad_out[k, i, 1] = c * ry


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

    def next_block(self, periods: int) -> np.ndarray:
        out = np.empty(periods)
        rician_power_block(
            self._z,
            self._rho,
            self._rng.standard_normal((periods, 2)),
            self._los,
            self._diffuse,
            out,
        )
        return out


def _as_float(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)


@dataclass(frozen=True, slots=True)
class ChannelModel:
    """The deterministic part of the link model, shared by the engine and model-based planners.

    Predictions take the relay's altitude (``altitude_m``); without it, the scenario's
    (``relay_altitude_m``, the relay's constant altitude when the energy model is off). Relay
    positions ``(..., 2)`` are set against node position sets ``(..., n+1, 2)`` as an outer
    product: the result has shape ``relay_xy.shape[:-1] + node_xy.shape[:-2] + (n+1,)``.
    """

    snr_ref: float
    d_ref_m: float
    path_loss_exponent: float
    range_m: float
    relay_altitude_m: float
    node_altitudes_m: np.ndarray  # (n+1,)

    @property
    def params(self) -> np.ndarray:
        """Packed parameters for :func:`link_csi` and the batches (slots: ChannelParam)."""
        p = np.empty(len(ChannelParam))
        p[ChannelParam.SNR_REF], p[ChannelParam.D_REF] = self.snr_ref, self.d_ref_m
        p[ChannelParam.ALPHA], p[ChannelParam.RANGE] = self.path_loss_exponent, self.range_m
        return p

    def dz2_for(self, altitude_m: float | None = None) -> np.ndarray:
        """Squared altitude differences of the links for a relay at ``altitude_m`` (default the
        scenario's), by :func:`dz2_at`."""
        z = self.relay_altitude_m if altitude_m is None else altitude_m
        alts = _as_float(self.node_altitudes_m)
        out = np.empty(alts.shape[0])
        dz2_at(float(z), alts, out)
        return out

    @property
    def dz2(self) -> np.ndarray:
        """:meth:`dz2_for` the scenario's relay altitude."""
        return self.dz2_for()

    def snr_mean(self, distance_m) -> np.ndarray:
        """Mean linear SNR at 3-D distance ``distance_m`` (any shape; :func:`mean_snr`)."""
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
        """Whether a link at ``distance_m`` can carry anything (within the range limit D)."""
        return np.asarray(distance_m) <= self.range_m
