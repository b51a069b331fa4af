"""Discrete-rate adaptive modulation: SNR thresholds to transmit rates (paper Table 1 / Table 2).

A link whose SNR ``h`` lies in ``[thresholds[m-1], thresholds[m])`` uses mode ``m`` (lower bound
inclusive; mode 0 covers ``[0, thresholds[0])``) and carries ``rates_bps[m]``. The paper leaves
the rate column blank; the defaults are documented in ``docs/model.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from relaysim.compiled import kernel
from relaysim.layout import RateRow

#: Named tables. Thresholds are the paper's (1.8, 3.6, 7.2); the rates are our assumption.
NAMED_TABLES: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    "table1": ((1.8, 3.6, 7.2), (1.0, 2.0, 3.0, 4.0)),
    "table2": ((1.8, 3.6, 7.2), (1.0, 2.0, 4.0, 6.0)),
}


@kernel
def mode_of(h: float, table: np.ndarray) -> int:
    """Index of the rate mode for SNR ``h``: the number of thresholds ``<= h``. ``table`` is
    :attr:`RateTable.table` (rows: RateRow), each mode's lower bound and its rate."""
    m = 0
    for c in range(1, table.shape[1]):  # thresholds ascend, so counting them finds the mode
        m += h >= table[RateRow.LOWER, c]  # NOTE: branch-free; an early break was 10x slower here
    return m


@dataclass(frozen=True, slots=True)
class RateTable:
    """Thresholds on SNR(h) = h and the rate of each mode, in bit/s."""

    thresholds: np.ndarray  # (M,) ascending
    rates_bps: np.ndarray  # (M+1,) non-negative, non-decreasing

    @classmethod
    def from_values(cls, thresholds, rates_bps) -> RateTable:
        thr = np.asarray(thresholds, dtype=np.float64)
        rates = np.asarray(rates_bps, dtype=np.float64)
        if rates.shape != (thr.size + 1,):
            raise ValueError(
                f"a rate table needs one more rate than thresholds "
                f"(got {thr.size} thresholds, {rates.size} rates)"
            )
        if np.any(np.diff(thr) <= 0) or np.any(thr < 0):
            raise ValueError(f"thresholds must be non-negative and strictly ascending: {thr}")
        if np.any(rates < 0) or np.any(np.diff(rates) < 0):
            raise ValueError(f"rates must be non-negative and non-decreasing: {rates}")
        thr.setflags(write=False)
        rates.setflags(write=False)
        return cls(thr, rates)

    @classmethod
    def named(cls, name: str) -> RateTable:
        return cls.from_values(*NAMED_TABLES[name])

    @property
    def table(self) -> np.ndarray:
        """Each mode's lower bound and its rate, shape (2, modes), rows :class:`RateRow`: the
        compiled form."""
        t = np.empty((len(RateRow), self.rates_bps.size))
        t[RateRow.LOWER], t[RateRow.RATE] = self.lower_bounds, self.rates_bps
        return t

    @property
    def lower_bounds(self) -> np.ndarray:
        """Lowest SNR at which each mode works: ``[0, thresholds...]``."""
        return np.concatenate(([0.0], self.thresholds))

    def mode(self, h) -> np.ndarray:
        """Mode index for SNR values ``h`` (vectorised): :func:`mode_of`'s, so NaN maps to mode 0
        (no threshold is ``<= NaN``; ``searchsorted`` alone would sort it last, the top mode)."""
        h = np.asarray(h, dtype=np.float64)
        return np.where(np.isnan(h), 0, np.searchsorted(self.thresholds, h, side="right"))

    def rate(self, h) -> np.ndarray:
        """Transmit rate in bit/s for SNR values ``h`` (vectorised; NaN maps to mode 0)."""
        return self.rates_bps[self.mode(h)]
