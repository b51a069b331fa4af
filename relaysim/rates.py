"""Discrete-rate adaptive modulation: SNR thresholds to transmit rates.

A link whose SNR ``h`` lies in ``[thresholds[m-1], thresholds[m])`` uses mode ``m`` (lower bound
inclusive; mode 0 covers ``[0, thresholds[0])``) and carries ``rates_bps[m]``. Every rate model is
such a table, chosen by :func:`mode_of` in compiled code:

* the paper's Table 1 / Table 2 (:data:`NAMED_TABLES`; the paper leaves the rate column blank, the
  defaults are documented in ``docs/model.md``), or a table given explicitly;
* DVB-S2's MODCODs (:func:`dvbs2_table`, ETSI EN 302 307-1 Table 13, :data:`DVBS2_MODCODS`);
* Shannon's ``B log2(1 + SNR / gap)`` as a staircase of fine SNR steps (:func:`shannon_table`).

``h`` is the linear SNR over the channel's noise bandwidth (the link budget's ``bandwidth_hz``,
1 MHz by default); the DVB-S2 and Shannon tables convert it to their own bandwidth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from relaysim.compiled import kernel
from relaysim.layout import RateRow

#: Named tables. Thresholds are the paper's (1.8, 3.6, 7.2); the rates are our assumption.
NAMED_TABLES: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    "table1": ((1.8, 3.6, 7.2), (1.0, 2.0, 3.0, 4.0)),
    "table2": ((1.8, 3.6, 7.2), (1.0, 2.0, 4.0, 6.0)),
}


#: Tables with at most this many thresholds are counted whole by :func:`mode_of` (the paper's,
#: every explicit table, DVB-S2's); larger ones (Shannon's) are narrowed by halving first.
COUNT_ALL_UP_TO = 64
#: The window :func:`mode_of` halves a large table down to before it counts.
COUNT_WINDOW = 16


@kernel
def mode_of(h: float, table: np.ndarray) -> int:
    """Index of the rate mode for SNR ``h``: the number of thresholds ``<= h`` (0 for NaN: no
    threshold is ``<= NaN``). ``table`` is :attr:`RateTable.table` (rows: RateRow), each mode's
    lower bound and its rate; its thresholds (columns 1..) ascend."""
    n = table.shape[1] - 1  # thresholds, in columns 1..n
    if n <= COUNT_ALL_UP_TO:
        m = 0
        for c in range(1, n + 1):  # thresholds ascend, so counting them finds the mode
            m += h >= table[RateRow.LOWER, c]  # NOTE: branch-free; an early break was 10x slower here
        return m
    # A large table: halve the window [base, base + n) while every threshold before it is <= h
    # and every one after it is > h (or h is NaN and none is <= h), then count the window. The
    # comparison's outcome only moves base (a conditional move, no branch to mispredict); the
    # window keeps the ceiling of its half, so it may keep one threshold known to be > h.
    base = 1
    while n > COUNT_WINDOW:
        half = n >> 1
        if h >= table[RateRow.LOWER, base + half]:
            base += half
        n -= half
    m = base - 1
    for c in range(base, base + n):
        m += h >= table[RateRow.LOWER, c]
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


# DVB-S2 -------------------------------------------------------------------------------------

#: DVB-S2's MODCODs: (name, spectral efficiency in information bits per transmitted symbol,
#: ideal Es/N0 in dB for quasi-error-free operation). Source: ETSI EN 302 307-1 V1.4.1
#: (2014-11), Table 13, "Es/No performance at Quasi Error Free PER = 10^-7 (AWGN channel)",
#: normal FECFRAME (64 800 bits), no pilots, with the table's own assumptions: perfect carrier
#: and synchronisation recovery, no phase noise, 50 LDPC decoder iterations. The efficiency is
#: ``(K_bch - 80) / (64800 / log2(M) + 90)``: the BCH code's information bits less the 80-bit
#: BBHEADER, over the frame's symbols and its 90-symbol PLHEADER (K_bch from the standard's
#: Table 5a).
DVBS2_MODCODS: tuple[tuple[str, float, float], ...] = (
    ("QPSK 1/4", 0.490243, -2.35),
    ("QPSK 1/3", 0.656448, -1.24),
    ("QPSK 2/5", 0.789412, -0.30),
    ("QPSK 1/2", 0.988858, 1.00),
    ("QPSK 3/5", 1.188304, 2.23),
    ("QPSK 2/3", 1.322253, 3.10),
    ("QPSK 3/4", 1.487473, 4.03),
    ("QPSK 4/5", 1.587196, 4.68),
    ("QPSK 5/6", 1.654663, 5.18),
    ("QPSK 8/9", 1.766451, 6.20),
    ("QPSK 9/10", 1.788612, 6.42),
    ("8PSK 3/5", 1.779991, 5.50),
    ("8PSK 2/3", 1.980636, 6.62),
    ("8PSK 3/4", 2.228124, 7.91),
    ("8PSK 5/6", 2.478562, 9.35),
    ("8PSK 8/9", 2.646012, 10.69),
    ("8PSK 9/10", 2.679207, 10.98),
    ("16APSK 2/3", 2.637201, 8.97),
    ("16APSK 3/4", 2.966728, 10.21),
    ("16APSK 4/5", 3.165623, 11.03),
    ("16APSK 5/6", 3.300184, 11.61),
    ("16APSK 8/9", 3.523143, 12.89),
    ("16APSK 9/10", 3.567342, 13.13),
    ("32APSK 3/4", 3.703295, 12.73),
    ("32APSK 4/5", 3.951571, 13.64),
    ("32APSK 5/6", 4.119540, 14.28),
    ("32APSK 8/9", 4.397854, 15.69),
    ("32APSK 9/10", 4.453027, 16.05),
)

#: Named MODCOD sets: every MODCOD of Table 13, or only the constant-envelope constellations
#: (QPSK and 8PSK), for a transmitter whose amplifier runs at saturation (APSK needs back-off).
DVBS2_SETS: dict[str, tuple[str, ...]] = {
    "all": tuple(name for name, _, _ in DVBS2_MODCODS),
    "qpsk-8psk": tuple(name for name, _, _ in DVBS2_MODCODS if name.split()[0] in ("QPSK", "8PSK")),
}


def dvbs2_modcods(modcods: str | list[str] | tuple[str, ...]) -> tuple[str, ...]:
    """The MODCOD names of a set's name or of a list of names; ValueError in one line for an
    unknown set or MODCOD, or a MODCOD listed twice."""
    import difflib

    if isinstance(modcods, str):
        if modcods not in DVBS2_SETS:
            raise ValueError(
                f"unknown DVB-S2 MODCOD set {modcods!r}; the sets are "
                f"{', '.join(map(repr, DVBS2_SETS))}, or give a list of MODCOD names"
            )
        return DVBS2_SETS[modcods]
    if not modcods:
        raise ValueError("a DVB-S2 MODCOD list needs at least one MODCOD")
    known = DVBS2_SETS["all"]
    for name in modcods:
        if name not in known:
            hint = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
            more = f"; did you mean {hint[0]!r}?" if hint else f" (Table 13: {known[0]!r} ... {known[-1]!r})"
            raise ValueError(f"unknown DVB-S2 MODCOD {name!r}{more}")
    if len(set(modcods)) != len(modcods):
        twice = sorted({n for n in modcods if list(modcods).count(n) > 1})
        raise ValueError(f"DVB-S2 MODCOD {twice[0]!r} is listed twice")
    return tuple(modcods)


def dvbs2_table(
    symbol_rate_baud: float,
    margin_db: float = 0.0,
    modcods: str | list[str] | tuple[str, ...] = "all",
    noise_bandwidth_hz: float | None = None,
) -> RateTable:
    """DVB-S2 adaptive coding and modulation as a rate table: the fastest MODCOD whose ideal
    Es/N0 plus ``margin_db`` is met, at ``symbol_rate_baud x`` its spectral efficiency; below
    the lowest threshold an outage (rate 0).

    ``Es/N0 = h x noise_bandwidth_hz / symbol_rate_baud``: ``h`` is the SNR over the channel's
    noise bandwidth, and a root-raised-cosine matched filter's noise bandwidth is the symbol rate
    whatever the roll-off. ``noise_bandwidth_hz`` None: the symbol rate (Es/N0 = h). A MODCOD
    that needs more Es/N0 than a faster one (QPSK 8/9 beside 8PSK 3/5, say) is never the fastest
    whose threshold is met, so it is left out."""
    names = set(dvbs2_modcods(modcods))
    scale = 1.0 if noise_bandwidth_hz is None else symbol_rate_baud / noise_bandwidth_hz
    chosen = sorted((esn0, eff) for name, eff, esn0 in DVBS2_MODCODS if name in names)
    thresholds, rates, best = [], [0.0], 0.0
    for esn0_db, eff in chosen:
        if eff > best:  # else a MODCOD with a lower threshold is faster
            thresholds.append(10.0 ** ((esn0_db + margin_db) / 10.0) * scale)
            rates.append(symbol_rate_baud * eff)
            best = eff
    return RateTable.from_values(thresholds, rates)


# Shannon ------------------------------------------------------------------------------------

#: The most thresholds a Shannon staircase may have (memory, and the planners' per-mode loops).
MAX_SHANNON_THRESHOLDS = 10_000


def shannon_thresholds_db(step_db: float, floor_db: float, ceiling_db: float) -> np.ndarray:
    """The staircase's band edges in dB of SNR (over its own bandwidth): ``floor_db`` and every
    ``step_db`` above it up to ``ceiling_db`` (within 1e-9 of a step)."""
    count = int(math.floor((ceiling_db - floor_db) / step_db + 1e-9)) + 1
    return floor_db + step_db * np.arange(count, dtype=np.float64)


def shannon_table(
    bandwidth_hz: float,
    gap_db: float = 0.0,
    step_db: float = 0.05,
    floor_db: float = -10.0,
    ceiling_db: float = 40.0,
    noise_bandwidth_hz: float | None = None,
) -> RateTable:
    """Shannon's rate with a gap, ``B log2(1 + SNR / gap)``, as a staircase: bands of
    ``step_db`` of SNR from ``floor_db`` to ``ceiling_db``, each carrying the rate at its LOWER
    edge (so it never exceeds the continuous rate); rate 0 below the floor, the ceiling's rate
    above it. Within ``[floor, ceiling]`` it falls short of the continuous rate by less than
    ``B step_db / (10 log10 2)`` bit/s and by less than a fraction ``1 - 10^(-step_db / 10)``
    (docs/model.md).

    ``SNR = h x noise_bandwidth_hz / bandwidth_hz`` (the same power over a different noise
    bandwidth); ``noise_bandwidth_hz`` None: ``bandwidth_hz`` (SNR = h)."""
    edges_db = shannon_thresholds_db(step_db, floor_db, ceiling_db)
    if edges_db.size > MAX_SHANNON_THRESHOLDS:
        raise ValueError(
            f"a Shannon staircase of {step_db:g} dB steps from {floor_db:g} to {ceiling_db:g} dB "
            f"has {edges_db.size} thresholds, more than {MAX_SHANNON_THRESHOLDS}; take larger steps"
        )
    snr = 10.0 ** (edges_db / 10.0)
    scale = 1.0 if noise_bandwidth_hz is None else bandwidth_hz / noise_bandwidth_hz
    rates = bandwidth_hz * np.log2(1.0 + snr / 10.0 ** (gap_db / 10.0))
    return RateTable.from_values(snr * scale, np.concatenate(([0.0], rates)))
