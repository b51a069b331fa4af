"""Wind: the moving air the relay flies in (issue 17). The scenario's ``wind:`` section and the
model's compiled parts, which the engine flies in (:func:`wind_now`, :func:`drift`,
:func:`record_wind`, :class:`Samples`; docs/model.md, "Flight in wind").

The wind is a horizontal vector ``[east, north]`` in m/s, the velocity of the air over the
ground (a wind ``[10, 0]`` blows TOWARDS the east, from the west). It is the same everywhere
horizontally and is, at time ``t`` and geometric altitude ``z``,

    w(t, z) = mean(t, z) + gust(t)

* **mean**: one of ``mean_mps`` (a constant vector), ``profile`` (levels over altitude, linear in
  altitude between levels, constant beyond the first and last), ``preset`` (a named constant
  from radiosonde climatologies, :data:`PRESETS`), ``file`` (a table of time_s, altitude_m,
  east_mps, north_mps, CSV or Parquet, linear in time and altitude, constant beyond its ends) or
  ``era5`` (u/v on pressure levels from an ERA5 netCDF file, read with xarray: the ``[wind]``
  extra);
* **gust**: an optional first-order Gauss-Markov process per component (``gusts:``, the defaults
  are Loon's published wind-forecast error model, :data:`LOON_SIGMA_MPS`,
  :data:`LOON_TIME_SCALE_S`), sampled every ``step_s`` on the absolute time grid.

What the relay *believes* is the true wind plus ``estimate_error:``, another Gauss-Markov process.
Every number and its source is in docs/model.md, "Wind".

Compiled parts, each testable on its own: :func:`mean_wind` (the altitude interpolation),
:func:`table_wind` (time and altitude), :class:`GustStream` (the AR(1) draw, like
:class:`relaysim.channel.FadingStream`); the wind triangle is
:func:`relaysim.kinematics.air_heading`.
"""

from __future__ import annotations

import math
import os
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from relaysim.compiled import kernel
from relaysim.errors import ScenarioError
from relaysim.layout import OwnField, RelaySlot, TraceWind, WindSlot

#: Bound on any wind component (m/s). The strongest jet-stream cores are about 100 m/s.
MAX_WIND_MPS = 200.0
#: Bounds on a wind table: levels of a profile, file size and rows.
MAX_LEVELS = 1000
MAX_TABLE_BYTES = 64 * 2**20
MAX_TABLE_ROWS = 2_000_000
#: Altitudes a wind may be given at (geometric, m): the US76 range and a little below sea level.
MIN_ALTITUDE_M, MAX_ALTITUDE_M = -1_000.0, 86_000.0

#: Loon's published wind-forecast error model, as issue 17 gives it: a Gauss-Markov process of
#: standard deviation 3.6 m/s, time scale 9.6 h and length scale 357 km. The length scale is not
#: used: this wind is the same everywhere horizontally (docs/model.md, "Wind").
LOON_SIGMA_MPS = 3.6
LOON_TIME_SCALE_S = 9.6 * 3600.0
LOON_LENGTH_SCALE_M = 357_000.0

Component = Annotated[float, Field(ge=-MAX_WIND_MPS, le=MAX_WIND_MPS)]
Vector = tuple[Component, Component]
Altitude = Annotated[float, Field(ge=MIN_ALTITUDE_M, le=MAX_ALTITUDE_M)]
TimeScale = Annotated[float, Field(gt=0, le=1e9)]
Sigma = Annotated[float, Field(ge=0, le=MAX_WIND_MPS)]


class _Model(BaseModel):
    # relaysim.scenario._Model's configuration (strict, frozen, no unknown keys, finite numbers):
    # scenario.py imports this module, so this one cannot import it (tests/test_wind.py checks
    # that the two agree).
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)


@dataclass(frozen=True, slots=True)
class Preset:
    """A named constant wind: its vector and where its number comes from."""

    east_mps: float
    north_mps: float
    source: str


#: Named winds at 19-22 km, from the radiosonde climatologies (IGRA station tables) that
#: Facebook's HALE trajectory optimiser FBHALETO ships, as summarised in issue 17. Which number of
#: each range was taken, and why, is in docs/model.md, "Wind". Directions: mid-latitude winter
#: stratospheric westerlies (towards the east), summer easterlies (towards the west), the QBO's
#: easterly phase (towards the west), its stronger one.
PRESETS: dict[str, Preset] = {
    "calm": Preset(0.0, 0.0, "still air"),
    "midlat-summer": Preset(-7.0, 0.0, "summer/equinox wind minimum, median 3-11 m/s: the middle, 7"),
    "midlat-winter-median": Preset(19.0, 0.0, "median at 19-22 km 3-19 m/s: the top, 19, is winter's"),
    "midlat-winter-p95": Preset(38.0, 0.0, "mid-latitude winter (30-35 N) 95th percentile 28-38 m/s: 38"),
    "midlat-winter-p99": Preset(46.0, 0.0, "mid-latitude winter (30-35 N) 99th percentile about 46 m/s"),
    "tropical-qbo": Preset(-35.0, 0.0, "tropical QBO above 21 km, 95th percentiles 22-35 m/s: 35"),
}


class Level(_Model):
    """One level of a profile: the mean wind at a geometric altitude."""

    altitude_m: Altitude
    mean_mps: Vector


class Gusts(_Model):
    """A first-order Gauss-Markov perturbation of each component (defaults: Loon's model)."""

    sigma_mps: Sigma = LOON_SIGMA_MPS
    time_scale_s: TimeScale = LOON_TIME_SCALE_S
    #: Samples fall on the absolute grid i * step_s (a whole number of control periods).
    step_s: Annotated[float, Field(ge=1e-6, le=3600.0)] = 1.0


class EstimateError(_Model):
    """What the relay believes is the true wind plus this Gauss-Markov error (per component)."""

    sigma_mps: Sigma
    time_scale_s: TimeScale
    step_s: Annotated[float, Field(ge=1e-6, le=3600.0)] = 1.0


class Era5(_Model):
    """An ERA5 netCDF file of u and v on pressure levels (read with xarray, the ``[wind]`` extra).

    Altitudes come from the file's geopotential ``z`` when it has one, else from the pressure
    level through the US76 atmosphere. With several grid points, the nearest to
    ``latitude_deg``/``longitude_deg`` is taken (both needed then)."""

    path: Annotated[str, Field(min_length=1, max_length=4096)]
    latitude_deg: Annotated[float, Field(ge=-90, le=90)] | None = None
    longitude_deg: Annotated[float, Field(ge=-180, le=360)] | None = None
    altitude_from: Literal["auto", "geopotential", "us76"] = "auto"


SOURCES = ("mean_mps", "profile", "preset", "file", "era5")


class Wind(_Model):
    """The ``wind:`` section: one mean (``mean_mps``, ``profile``, ``preset``, ``file`` or
    ``era5``), optional ``gusts`` and an optional ``estimate_error``."""

    mean_mps: Vector | None = None
    profile: Annotated[list[Level], Field(min_length=1, max_length=MAX_LEVELS)] | None = None
    preset: Literal[tuple(PRESETS)] | None = None  # type: ignore[valid-type]
    #: A table (time_s, altitude_m, east_mps, north_mps); a relative path is read from the
    #: working directory relaysim runs in.
    file: Annotated[str, Field(min_length=1, max_length=4096)] | None = None
    era5: Era5 | None = None
    gusts: Gusts | None = None
    estimate_error: EstimateError | None = None

    @model_validator(mode="after")
    def _one_mean(self) -> Wind:
        given = [k for k in SOURCES if getattr(self, k) is not None]
        if len(given) != 1:
            what = "none" if not given else " and ".join(given)
            raise ValueError(
                f"give exactly one of {', '.join(SOURCES)} (got {what}); preset: calm for still air"
            )
        if self.profile is not None:
            z = [lv.altitude_m for lv in self.profile]
            for a, b in zip(z, z[1:], strict=False):
                if not b > a:
                    raise ValueError(f"profile altitudes must be strictly ascending, got {a} then {b}")
        return self

    @property
    def source(self) -> str:
        """What the mean is, in a few words (``preset midlat-winter-median``)."""
        key = next(k for k in SOURCES if getattr(self, k) is not None)
        if key == "preset":
            return f"preset {self.preset}"
        if key == "file":
            return f"file {self.file}"
        if key == "era5":
            assert self.era5 is not None
            return f"era5 {self.era5.path}"
        return key

    def check_clock(self, control_period_s: float) -> None:
        """ValueError unless every sample step is a whole number of control periods and of
        microseconds (the clock's unit)."""
        for key, part in (("gusts", self.gusts), ("estimate_error", self.estimate_error)):
            if part is None:
                continue
            step = part.step_s
            if abs(step * 1e6 - round(step * 1e6)) > 1e-6:
                raise ValueError(f"wind.{key}.step_s = {step} is not a whole number of microseconds")
            ratio = step / control_period_s
            if ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
                raise ValueError(
                    f"wind.{key}.step_s = {step} is not a whole multiple of "
                    f"control_period_s = {control_period_s}"
                )

    def field(self, start_utc: Any = None) -> WindField:
        """The mean as a :class:`WindField` (reads the file of ``file``/``era5``; ScenarioError
        in one line if it cannot). ``start_utc`` (an aware datetime) is t = 0 for ERA5 times."""
        if self.mean_mps is not None:
            return WindField.constant(*self.mean_mps)
        if self.preset is not None:
            p = PRESETS[self.preset]
            return WindField.constant(p.east_mps, p.north_mps)
        if self.profile is not None:
            levels = np.array([[lv.altitude_m, *lv.mean_mps] for lv in self.profile], dtype=np.float64)
            return WindField(np.zeros(1), levels[None])
        if self.file is not None:
            return read_table(self.file)
        assert self.era5 is not None
        return read_era5(self.era5, start_utc)

    def describe(self, altitude_m: float, start_utc: Any = None) -> dict[str, Any]:
        """What the section resolves to at ``altitude_m`` at t = 0 (for ``relaysim validate``)."""
        f = self.field(start_utc)
        e, n = f.at(0.0, altitude_m)
        out: dict[str, Any] = {
            "source": self.source,
            "at_altitude_m": altitude_m,
            "east_mps": e,
            "north_mps": n,
            **_speed_direction(e, n),
        }
        if f.times.shape[0] > 1 or f.levels.shape[1] > 1:
            out["table"] = {
                "times": int(f.times.shape[0]),
                "levels": int(f.levels.shape[1]),
                "time_s": [float(f.times[0]), float(f.times[-1])],
            }
        for key in ("gusts", "estimate_error"):
            part = getattr(self, key)
            if part is not None:
                out[key] = {
                    "sigma_mps": part.sigma_mps,
                    "time_scale_s": part.time_scale_s,
                    "step_s": part.step_s,
                }
        return out


def _speed_direction(e: float, n: float) -> dict[str, float]:
    """Speed, the compass bearing it blows towards and the one it blows from (meteorological),
    degrees clockwise from north."""
    speed = math.hypot(e, n)
    toward = math.degrees(math.atan2(e, n)) % 360.0 if speed > 0 else 0.0
    return {
        "speed_mps": speed,
        "toward_deg": toward,
        "from_deg": (toward + 180.0) % 360.0 if speed > 0 else 0.0,
    }


# The compiled parts ------------------------------------------------------------------------------


@kernel
def mean_wind(levels: np.ndarray, z: float) -> tuple[float, float]:
    """(east, north) at altitude ``z`` from ``levels`` (L, 3) rows [altitude_m, east, north] with
    strictly ascending altitudes: linear between levels, the end level's value beyond the ends."""
    last = levels.shape[0] - 1
    if z <= levels[0, 0]:
        return levels[0, 1], levels[0, 2]
    if z >= levels[last, 0]:
        return levels[last, 1], levels[last, 2]
    lo, hi = 0, last
    while hi - lo > 1:  # bisection: levels[lo, 0] < z < levels[hi, 0]
        mid = (lo + hi) // 2
        if levels[mid, 0] <= z:
            lo = mid
        else:
            hi = mid
    f = (z - levels[lo, 0]) / (levels[hi, 0] - levels[lo, 0])
    return (
        levels[lo, 1] + f * (levels[hi, 1] - levels[lo, 1]),
        levels[lo, 2] + f * (levels[hi, 2] - levels[lo, 2]),
    )


@kernel
def table_wind(times: np.ndarray, levels: np.ndarray, t: float, z: float) -> tuple[float, float]:
    """(east, north) at time ``t`` and altitude ``z`` from ``times`` (T,) non-decreasing and
    ``levels`` (T, L, 3): :func:`mean_wind` at the two times around ``t``, linear between them,
    the end time's value beyond the ends (of two equal times, the later row is taken from t on)."""
    last = times.shape[0] - 1
    if t < times[0] or last == 0:
        return mean_wind(levels[0], z)
    if t >= times[last]:
        return mean_wind(levels[last], z)
    lo, hi = 0, last
    while hi - lo > 1:  # times[lo] <= t < times[hi]
        mid = (lo + hi) // 2
        if times[mid] <= t:
            lo = mid
        else:
            hi = mid
    e0, n0 = mean_wind(levels[lo], z)
    e1, n1 = mean_wind(levels[hi], z)
    f = (t - times[lo]) / (times[hi] - times[lo])
    return e0 + f * (e1 - e0), n0 + f * (n1 - n0)


@kernel
def gust_block(x: np.ndarray, rho: float, s: float, innovations: np.ndarray, out: np.ndarray) -> None:
    """Advance the AR(1) state ``x`` (2,) over a block, ``x <- rho x + s n`` per sample with one
    normal pair ``n`` per row of ``innovations`` (B, 2), and write each new state to ``out``."""
    e, n = x[0], x[1]
    for j in range(innovations.shape[0]):
        e = rho * e + s * innovations[j, 0]
        n = rho * n + s * innovations[j, 1]
        out[j, 0] = e
        out[j, 1] = n
    x[0], x[1] = e, n


class GustStream:
    """A first-order Gauss-Markov wind perturbation (east, north) sampled every ``step_s``,
    drawn in blocks from the generator it is given.

    Stationary from the start (``sigma N(0, 1)`` per component); then per sample
    ``x <- rho x + sigma sqrt(1 - rho^2) n`` with ``rho = exp(-step_s / time_scale_s)`` and one
    standard normal pair ``n`` per sample, in time order, so the sequence depends only on the
    generator and the parameters, never on the block sizes asked for."""

    def __init__(
        self, rng: np.random.Generator, sigma_mps: float, time_scale_s: float, step_s: float
    ) -> None:
        self._rng = rng
        ratio = step_s / time_scale_s
        self.rho = math.exp(-ratio)
        # sqrt(1 - rho^2) = sqrt(-expm1(-2 h / tau)): exact for h << tau too.
        self.innovation_sigma = sigma_mps * math.sqrt(-math.expm1(-2.0 * ratio))
        self._x = rng.standard_normal(2) * sigma_mps

    def state(self) -> np.ndarray:
        """The current sample (east, north): the stationary start before any block is drawn."""
        return self._x.copy()

    def next_block(self, samples: int) -> np.ndarray:
        """The next ``samples`` samples, (samples, 2) [east, north] m/s."""
        out = np.empty((samples, 2))
        gust_block(self._x, self.rho, self.innovation_sigma, self._rng.standard_normal((samples, 2)), out)
        return out


# The engine's parts: the wind of a period, the drift and the record -------------------------
#
# The engine keeps the wind's state in one array of WindSlot slots (relaysim.layout) and calls
# these only when the scenario has a wind: section (docs/model.md, "Wind").

#: A sample step (µs) so long that every tick falls in sample 0: a part that is not drawn
#: (no gusts, no estimation error) is one row of zeros.
NO_STEP_US = 2**62


@kernel
def wind_held(w: np.ndarray, z: float, t_us: int) -> bool:
    """True when the wind of the period at ``t_us`` is the one in ``w`` already: the mean is
    constant in time (``STEADY``) and cached for altitude ``z``, and ``t_us`` lies in the window
    ``[FROM_US, UNTIL_US)`` in which the gust and estimate-error samples it was made from hold
    (:func:`sample_window`). Then :func:`wind_now` would compute the same numbers, so it need not
    run (nor its tables be loaded, nor the samples' indices be divided out)."""
    steady = w[WindSlot.STEADY] != 0.0
    return steady and z == w[WindSlot.Z_AT] and w[WindSlot.FROM_US] <= t_us < w[WindSlot.UNTIL_US]


@kernel
def sample_window(t_us: int, step_us: int) -> tuple[int, int, int]:
    """(index, from, until): the absolute index of the sample of a stream drawn every ``step_us``
    that holds at ``t_us``, and the window ``[from, until)`` (µs) it holds in. A part not drawn
    (``NO_STEP_US``) is sample 0 for ever, without a division."""
    if step_us == NO_STEP_US:
        return 0, 0, NO_STEP_US
    i = t_us // step_us
    return i, i * step_us, (i + 1) * step_us


@kernel
def wind_now(w: np.ndarray, times: np.ndarray, levels: np.ndarray, gust: np.ndarray, g: int,
             err: np.ndarray, r: int, t: float, z: float, own: np.ndarray) -> None:  # fmt: skip
    """The wind of the period that starts at time ``t`` at altitude ``z``: the mean
    (:func:`table_wind`; a mean constant in time is computed once per altitude and cached in
    ``w``) plus gust sample ``gust[g]``, into ``w[E], w[N]`` (and its speed into ``w[SPEED]``,
    again only when it changed); the relay's estimate, that plus ``err[r]``, into ``w[EST_E],
    w[EST_N]`` and what the strategy sees (``own``'s ``wind_east_mps, wind_north_mps``).
    The caller keeps the window the samples hold in (:func:`wind_held`)."""
    if times.shape[0] == 1:
        if z != w[WindSlot.Z_AT]:
            w[WindSlot.MEAN_E], w[WindSlot.MEAN_N] = mean_wind(levels[0], z)
            w[WindSlot.Z_AT] = z
        me, mn = w[WindSlot.MEAN_E], w[WindSlot.MEAN_N]
    else:
        me, mn = table_wind(times, levels, t, z)
    e = me + gust[g, 0]
    n = mn + gust[g, 1]
    if e != w[WindSlot.E] or n != w[WindSlot.N]:
        w[WindSlot.SPEED] = math.hypot(e, n)
    w[WindSlot.E], w[WindSlot.N] = e, n
    ee = e + err[r, 0]
    en = n + err[r, 1]
    w[WindSlot.EST_E], w[WindSlot.EST_N] = ee, en
    own[OwnField.wind_east_mps], own[OwnField.wind_north_mps] = ee, en


@kernel
def wind_seen(w: np.ndarray, own: np.ndarray) -> None:
    """What the strategy sees of a held wind (:func:`wind_held`): the estimate in ``w``."""
    own[OwnField.wind_east_mps], own[OwnField.wind_north_mps] = w[WindSlot.EST_E], w[WindSlot.EST_N]


@kernel
def drift(relay: np.ndarray, w: np.ndarray, airspeed: float) -> None:
    """After the period's flight through the air: the air carries the relay ``wind * dt`` (an
    addition of its own after the move along the heading), then the distance it made over the
    ground this period and the run's sums (ground distance; time with the wind, ``w[SPEED]``, at
    least the airspeed). Speeds are that distance over ``dt``, divided only where they are read
    (:func:`record_wind`, the summary): a division every period costs more than the rest here."""
    dt = w[WindSlot.DT]
    relay[RelaySlot.X] += w[WindSlot.E] * dt
    relay[RelaySlot.Y] += w[WindSlot.N] * dt
    gx, gy = relay[RelaySlot.X] - relay[RelaySlot.X0], relay[RelaySlot.Y] - relay[RelaySlot.Y0]
    ground = math.sqrt(gx * gx + gy * gy)  # NOTE: not hypot, several times slower here
    w[WindSlot.GROUND] = ground
    w[WindSlot.GROUND_SUM] += ground
    if w[WindSlot.SPEED] >= airspeed:
        w[WindSlot.T_OVER] += dt


@kernel
def record_wind(w: np.ndarray, row: np.ndarray, at: int) -> None:
    """The wind columns of a recorded period (:class:`~relaysim.layout.TraceWind`) at ``row[at:]``."""
    row[at + TraceWind.wind_east_mps] = w[WindSlot.E]
    row[at + TraceWind.wind_north_mps] = w[WindSlot.N]
    row[at + TraceWind.wind_est_east_mps] = w[WindSlot.EST_E]
    row[at + TraceWind.wind_est_north_mps] = w[WindSlot.EST_N]
    row[at + TraceWind.ground_speed_mps] = w[WindSlot.GROUND] / w[WindSlot.DT]


def new_wind_state(dt_s: float, steady: bool = False) -> np.ndarray:
    """A run's wind slots before its first period (no mean cached yet, no samples used, sums
    zero; the wind (0, 0), of speed 0). ``steady``: the mean is constant in time."""
    w = np.zeros(len(WindSlot))
    w[WindSlot.Z_AT] = np.nan
    w[WindSlot.FROM_US] = w[WindSlot.UNTIL_US] = 0.0  # an empty window: nothing held
    w[WindSlot.DT] = dt_s
    w[WindSlot.STEADY] = 1.0 if steady else 0.0
    return w


class Samples:
    """One part of the wind drawn on its grid ``i * step`` (a :class:`GustStream`, or nothing:
    zeros), handed out per block of control periods as rows ``first .. last`` where ``first``
    is the last sample of the block before (carried, not drawn twice) and ``last`` the one the
    block's last period falls in."""

    def __init__(self, stream: GustStream | None, step_s: float) -> None:
        self._stream = stream
        self.step_us = round(step_s * 1e6) if stream is not None else NO_STEP_US
        self._at = 0  # index of the carried sample
        self._last = np.zeros(2) if stream is None else stream.state()

    def block(self, k0: int, periods: int, dt_us: int) -> tuple[int, np.ndarray]:
        """(index of row 0, rows (S, 2)) covering control periods ``k0 .. k0+periods-1``."""
        if self._stream is None:
            return 0, np.zeros((1, 2))
        last = (k0 + periods - 1) * dt_us // self.step_us
        first = self._at
        rows = np.empty((last - first + 1, 2))
        rows[0] = self._last
        if last > first:
            rows[1:] = self._stream.next_block(last - first)
        self._at, self._last = last, rows[-1].copy()
        return first, rows


# The mean wind as a table -----------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class WindField:
    """The mean wind: ``times`` (T,) non-decreasing seconds from t = 0, ``levels`` (T, L, 3) rows
    [altitude_m, east, north] with strictly ascending altitudes at each time."""

    times: np.ndarray
    levels: np.ndarray

    @classmethod
    def constant(cls, east: float, north: float) -> WindField:
        return cls(np.zeros(1), np.array([[[0.0, float(east), float(north)]]]))

    def at(self, t: float, z: float) -> tuple[float, float]:
        e, n = table_wind(self.times, self.levels, float(t), float(z))
        return float(e), float(n)


TABLE_COLUMNS = ("time_s", "altitude_m", "east_mps", "north_mps")


def _regular_file(path: str, what: str) -> Path:
    p = Path(path)
    try:
        info = p.stat()
    except FileNotFoundError:
        raise ScenarioError(f"wind.{what}: {path}: no such file") from None
    except OSError as exc:
        raise ScenarioError(f"wind.{what}: {path}: cannot read ({exc.strerror})") from None
    if not stat.S_ISREG(info.st_mode):
        raise ScenarioError(f"wind.{what}: {path}: not a regular file")
    if info.st_size > MAX_TABLE_BYTES:
        raise ScenarioError(f"wind.{what}: {path}: more than {MAX_TABLE_BYTES} bytes is too large")
    if not os.access(p, os.R_OK):
        raise ScenarioError(f"wind.{what}: {path}: cannot read (permission denied)")
    return p


def read_table(path: str) -> WindField:
    """Read a wind table (CSV or Parquet, by suffix) with columns time_s, altitude_m, east_mps,
    north_mps; one row per time and altitude, rows sorted by time, altitudes strictly ascending
    within a time, the same number of altitudes at every time. ScenarioError in one line."""
    import pandas as pd

    p = _regular_file(path, "file")
    suffix = p.suffix.lower()
    try:
        if suffix == ".csv":
            df = pd.read_csv(p, nrows=MAX_TABLE_ROWS + 1)
        elif suffix in (".parquet", ".pq"):
            import pyarrow.parquet as pq

            meta = pq.ParquetFile(p).metadata
            if meta.num_rows > MAX_TABLE_ROWS:
                raise ScenarioError(f"wind.file: {path}: more than {MAX_TABLE_ROWS} rows")
            df = pq.read_table(p, columns=[c for c in TABLE_COLUMNS if c in meta.schema.names]).to_pandas()
        else:
            raise ScenarioError(f"wind.file: {path}: expected a .csv or .parquet file, got '{p.suffix}'")
    except ScenarioError:
        raise
    except Exception as exc:  # noqa: BLE001 - any parser's complaint is a bad file
        text = " ".join(str(exc).split())[:200]
        raise ScenarioError(f"wind.file: {path}: cannot read as {suffix[1:]}: {text}") from None
    return table_from_frame(df, f"wind.file: {path}")


def table_from_frame(df: Any, where: str) -> WindField:
    """A :class:`WindField` from a frame with :data:`TABLE_COLUMNS` (see :func:`read_table`)."""
    missing = [c for c in TABLE_COLUMNS if c not in df.columns]
    if missing:
        raise ScenarioError(
            f"{where}: missing column(s) {', '.join(missing)} (needs {', '.join(TABLE_COLUMNS)})"
        )
    if len(df) > MAX_TABLE_ROWS:
        raise ScenarioError(f"{where}: more than {MAX_TABLE_ROWS} rows")
    if len(df) == 0:
        raise ScenarioError(f"{where}: no rows")
    cols = {}
    for c in TABLE_COLUMNS:
        try:
            values = np.asarray(df[c], dtype=np.float64)
        except (TypeError, ValueError):
            raise ScenarioError(f"{where}: column {c} is not numeric") from None
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise ScenarioError(
                f"{where}: column {c} has a missing or non-finite value in data row {bad[0] + 1}"
            )
        cols[c] = values
    t, z, e, n = (cols[c] for c in TABLE_COLUMNS)
    if np.any(np.abs(e) > MAX_WIND_MPS) or np.any(np.abs(n) > MAX_WIND_MPS):
        raise ScenarioError(f"{where}: a wind component beyond +-{MAX_WIND_MPS:g} m/s")
    if np.any(z < MIN_ALTITUDE_M) or np.any(z > MAX_ALTITUDE_M):
        raise ScenarioError(f"{where}: an altitude_m outside [{MIN_ALTITUDE_M:g}, {MAX_ALTITUDE_M:g}]")
    if np.any(np.abs(t) > 1e12):
        raise ScenarioError(f"{where}: a time_s beyond +-1e12 s")
    back = np.flatnonzero(np.diff(t) < 0)
    if back.size:
        i = back[0]
        raise ScenarioError(
            f"{where}: time_s must not decrease: {t[i]:g} then {t[i + 1]:g} (data rows {i + 1}, {i + 2})"
        )
    starts = np.flatnonzero(np.r_[True, np.diff(t) > 0])
    counts = np.diff(np.r_[starts, t.size])
    if np.any(counts != counts[0]):
        j = int(np.flatnonzero(counts != counts[0])[0])
        raise ScenarioError(
            f"{where}: time_s {t[starts[j]]:g} has {counts[j]} altitudes, time_s {t[0]:g} has {counts[0]}: "
            "every time needs the same number"
        )
    L = int(counts[0])
    zz = z.reshape(-1, L)
    flat = np.flatnonzero(np.diff(zz, axis=1) <= 0)
    if flat.size:
        row, col = divmod(int(flat[0]), L - 1)
        raise ScenarioError(
            f"{where}: at time_s {t[starts[row]]:g} the altitudes must be strictly ascending: "
            f"{zz[row, col]:g} then {zz[row, col + 1]:g}"
        )
    levels = np.stack([zz, e.reshape(-1, L), n.reshape(-1, L)], axis=-1)
    return WindField(np.ascontiguousarray(t[starts]), np.ascontiguousarray(levels))


# ERA5 --------------------------------------------------------------------------------------------

#: Names ERA5 files use (the CDS has changed them over time).
_TIME = ("valid_time", "time")
_LEVEL = ("pressure_level", "level", "isobaricInhPa")
_LAT = ("latitude", "lat")
_LON = ("longitude", "lon")


def _name(ds: Any, options: tuple[str, ...]) -> str | None:
    """The first of ``options`` the dataset has as a variable or dimension."""
    for name in options:
        if name in ds.variables or name in ds.dims:
            return name
    return None


def altitude_of_pressure(p_pa: np.ndarray) -> np.ndarray:
    """Geometric altitudes (m) at which the US76 atmosphere has pressure ``p_pa`` (bisection
    to 1 mm on [MIN_ALTITUDE_M, MAX_ALTITUDE_M]; pressure falls with altitude)."""
    from relaysim.atmosphere import pressure_pa

    out = np.empty(len(p_pa))
    for i, p in enumerate(np.asarray(p_pa, dtype=np.float64)):
        lo, hi = MIN_ALTITUDE_M, MAX_ALTITUDE_M
        while hi - lo > 1e-3:
            mid = 0.5 * (lo + hi)
            if pressure_pa(mid) > p:
                lo = mid
            else:
                hi = mid
        out[i] = 0.5 * (lo + hi)
    return out


def geometric_of_geopotential(phi: np.ndarray) -> np.ndarray:
    """Geometric altitude from geopotential (m^2/s^2): H = phi / g0, z = r0 H / (r0 - H) (US76's
    g0 and r0, the inverse of relaysim.atmosphere's conversion)."""
    from relaysim.atmosphere import EARTH_RADIUS_M, STANDARD_GRAVITY_MPS2

    h = np.asarray(phi, dtype=np.float64) / STANDARD_GRAVITY_MPS2
    return EARTH_RADIUS_M * h / (EARTH_RADIUS_M - h)


def read_era5(spec: Era5, start_utc: Any = None) -> WindField:
    """Read u/v (m/s, towards the east/north) on pressure levels from an ERA5 netCDF file into a
    :class:`WindField`. Times are seconds from ``start_utc`` (an aware datetime), or from the
    file's first time without one. ScenarioError in one line."""
    where = f"wind.era5.path: {spec.path}"
    p = _regular_file(spec.path, "era5.path")
    try:
        import xarray as xr
    except ImportError:
        raise ScenarioError(f"{where}: reading ERA5 needs xarray: pip install 'relaysim[wind]'") from None
    try:
        ds = xr.open_dataset(p, decode_timedelta=False)
    except Exception as exc:  # noqa: BLE001 - any engine's complaint is a bad file
        text = " ".join(str(exc).split())[:200]
        raise ScenarioError(f"{where}: cannot read as netCDF: {text}") from None
    with ds:
        for var in ("u", "v"):
            if var not in ds.variables:
                raise ScenarioError(f"{where}: no variable '{var}' (ERA5 u and v on pressure levels)")
        tname, lname = _name(ds, _TIME), _name(ds, _LEVEL)
        if lname is None:
            raise ScenarioError(f"{where}: no pressure-level coordinate ({', '.join(_LEVEL)})")
        sel: dict[str, Any] = {}
        for names, value, key in (
            (_LAT, spec.latitude_deg, "latitude_deg"),
            (_LON, spec.longitude_deg, "longitude_deg"),
        ):
            name = _name(ds, names)
            if name is None or name not in ds["u"].dims:
                continue
            if ds.sizes[name] == 1:
                sel[name] = 0
            elif value is None:
                raise ScenarioError(f"{where}: the file has {ds.sizes[name]} {name}s: give wind.era5.{key}")
            else:
                coord = np.asarray(ds[name], dtype=np.float64)
                sel[name] = int(np.argmin(np.abs(coord - value)))
        ds = ds.isel(sel)
        if ds["u"].size > MAX_TABLE_ROWS:
            raise ScenarioError(f"{where}: more than {MAX_TABLE_ROWS} values of u at one point")
        dims = ((tname,) if tname is not None and tname in ds["u"].dims else ()) + (lname,)
        extra = [d for d in ds["u"].dims if d not in dims]
        if extra:
            raise ScenarioError(f"{where}: u has unexpected dimension(s) {', '.join(map(str, extra))}")
        u = np.asarray(ds["u"].transpose(*dims), dtype=np.float64).reshape(-1, ds.sizes[lname])
        v = np.asarray(ds["v"].transpose(*dims), dtype=np.float64).reshape(-1, ds.sizes[lname])
        use_z = spec.altitude_from == "geopotential" or (spec.altitude_from == "auto" and "z" in ds.variables)
        if use_z:
            if "z" not in ds.variables:
                raise ScenarioError(f"{where}: no geopotential 'z' (altitude_from: geopotential)")
            z = geometric_of_geopotential(np.asarray(ds["z"].transpose(*dims), dtype=np.float64)).reshape(
                u.shape
            )
        else:
            hpa = np.asarray(ds[lname], dtype=np.float64)
            units = str(ds[lname].attrs.get("units", "hPa")).lower()
            pa = hpa if units in ("pa", "pascal") else hpa * 100.0
            z = np.broadcast_to(altitude_of_pressure(pa), u.shape)
        if tname is not None and tname in ds["u"].dims:
            stamps = np.asarray(ds[tname].values)
            if not np.issubdtype(stamps.dtype, np.datetime64):
                raise ScenarioError(f"{where}: '{tname}' is not a time coordinate")
            t0 = np.datetime64(start_utc.replace(tzinfo=None), "ns") if start_utc is not None else stamps[0]
            times = (stamps - t0) / np.timedelta64(1, "s")
        else:
            times = np.zeros(1)
    # Pressure levels may come in either order: sort each time by altitude.
    order = np.argsort(z, axis=1, kind="stable")
    rows = (
        np.take_along_axis(np.asarray(z), order, 1),
        np.take_along_axis(u, order, 1),
        np.take_along_axis(v, order, 1),
    )
    t_rows = np.repeat(np.asarray(times, dtype=np.float64), u.shape[1])
    import pandas as pd

    frame = pd.DataFrame(
        {
            "time_s": t_rows,
            "altitude_m": rows[0].ravel(),
            "east_mps": rows[1].ravel(),
            "north_mps": rows[2].ravel(),
        }
    )
    return table_from_frame(frame, where)
