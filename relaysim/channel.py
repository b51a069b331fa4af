"""Link model: 3-D distance, mean SNR from a link budget, Rician fading, and the range limit D.

For link i (0 = ground station, 1..n = mission UAVs) the CSI is the instantaneous linear SNR

    h_i = snr_mean(d_i) * |g_i|^2,    snr_mean(d) = snr_ref * (d_ref / d) ** alpha

(paper assumption 3: LOS, received power falling with the square of distance). ``g_i`` is unit-power
Rician fading with K-factor K whose diffuse part follows a first-order Gauss-Markov process with
correlation ``rho = exp(-Tc / coherence_time)`` between control periods. Beyond the range limit D
(paper eq. 1) a link carries nothing. Fading depends on time only, never on what the relay does,
so two strategies run with the same seed see the same fading (common random numbers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from relaysim.compiled import kernel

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
def link_csi(
    relay_x: float,
    relay_y: float,
    node_xy: np.ndarray,  # (n+1, 2)
    dz2: np.ndarray,  # (n+1,) squared altitude differences
    fade: np.ndarray,  # (n+1,) |g|^2
    params: np.ndarray,  # [snr_ref, d_ref_m, alpha, range_m]
    h_out: np.ndarray,  # (n+1,) filled with CSI
    d_out: np.ndarray,  # (n+1,) filled with 3-D distance
) -> None:
    """True CSI and distance of every link at one instant."""
    snr_ref, d_ref, alpha = params[0], params[1], params[2]
    for i in range(node_xy.shape[0]):
        dx = node_xy[i, 0] - relay_x
        dy = node_xy[i, 1] - relay_y
        d = math.sqrt(dx * dx + dy * dy + dz2[i])
        d_out[i] = d
        g = d_ref / d
        # NOTE: alpha = 2 (the paper's LOS law) as a product: pow() is several times slower.
        h_out[i] = snr_ref * (g * g if alpha == 2.0 else g**alpha) * fade[i]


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


@dataclass(frozen=True, slots=True)
class ChannelModel:
    """The deterministic part of the link model, shared by the engine and model-based planners."""

    snr_ref: float
    d_ref_m: float
    path_loss_exponent: float
    range_m: float
    relay_altitude_m: float
    node_altitudes_m: np.ndarray  # (n+1,)

    @property
    def params(self) -> np.ndarray:
        """Packed parameters for :func:`link_csi`."""
        return np.array([self.snr_ref, self.d_ref_m, self.path_loss_exponent, self.range_m])

    @property
    def dz2(self) -> np.ndarray:
        return (self.relay_altitude_m - np.asarray(self.node_altitudes_m)) ** 2

    def snr_mean(self, distance_m) -> np.ndarray:
        """Mean linear SNR at 3-D distance ``distance_m`` (vectorised)."""
        d = np.asarray(distance_m, dtype=np.float64)
        return self.snr_ref * (self.d_ref_m / d) ** self.path_loss_exponent

    def distances(self, relay_xy, node_xy) -> np.ndarray:
        """3-D distances from relay position(s) ``(..., 2)`` to every node ``(n+1, 2)``."""
        rel = np.asarray(node_xy, dtype=np.float64) - np.asarray(relay_xy)[..., None, :]
        return np.sqrt((rel**2).sum(axis=-1) + self.dz2)

    def mean_csi(self, relay_xy, node_xy) -> np.ndarray:
        """Predicted CSI without fading for relay position(s) ``(..., 2)``: shape ``(..., n+1)``."""
        return self.snr_mean(self.distances(relay_xy, node_xy))

    def in_range(self, distance_m) -> np.ndarray:
        return np.asarray(distance_m) <= self.range_m
