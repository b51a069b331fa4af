"""Log-distance path loss with log-normal shadowing, as a relaysim channel model.

    L(d, p) = FSPL(d0) + 10 n log10(d / d0) + sigma * Phi^-1(p / 100)

with ``d`` the straight-line distance between the terminals (ground distance and height
difference), free space below ``d0``. relaysim tabulates it once per scenario and interpolates
it in compiled code, so it runs in fused mode like the built-in models (docs/plugins.md,
"Channel models").
"""

from __future__ import annotations

import math
from statistics import NormalDist

import numpy as np

from relaysim.channel_models import TabulatedModel, free_space_loss_db


class LogDistance(TabulatedModel):
    """Log-distance path loss (exponent ``n`` beyond ``d0_m``) with log-normal shadowing."""

    name = "log-distance"
    version = "1"
    earth = "sphere"
    percentages = (1.0, 10.0, 50.0, 90.0, 99.0)
    step_m = 1_000.0
    max_distance_m = 900_000.0

    def __init__(self, exponent: float = 2.2, d0_m: float = 10_000.0, sigma_db: float = 4.0) -> None:
        for key, value in (("exponent", exponent), ("d0_m", d0_m), ("sigma_db", sigma_db)):
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ValueError(f"{key} must be a number, got {value!r}")
        if exponent < 1 or d0_m <= 0 or sigma_db < 0:
            raise ValueError("want exponent >= 1, d0_m > 0 and sigma_db >= 0")
        self.exponent, self.d0_m, self.sigma_db = float(exponent), float(d0_m), float(sigma_db)

    def loss_db(self, d_km, h_1_m, h_2_m, f_mhz, p):
        d = np.maximum(np.hypot(np.asarray(d_km) * 1000.0, h_2_m - h_1_m), 1.0)
        f_hz = f_mhz * 1e6
        near = np.array([free_space_loss_db(x, f_hz) for x in d])
        far = free_space_loss_db(self.d0_m, f_hz) + 10.0 * self.exponent * np.log10(d / self.d0_m)
        median = np.where(d <= self.d0_m, near, far)
        shadow = self.sigma_db * np.array([NormalDist().inv_cdf(x / 100.0) for x in p])
        return median[:, None] + shadow[None, :]
