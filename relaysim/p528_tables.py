"""ITU-R P.528-5 basic transmission loss, from the optional package ``p528``, as tables.

P.528 (the ITU's curves for aeronautical links, 100 MHz to 30 GHz, terminals 1.5 m to 20 km
high) gives the basic transmission loss ``A(d, h_1, h_2, f, p)`` in dB not exceeded for ``p`` %
of the time at great-circle distance ``d`` between a lower terminal at ``h_1`` and an upper one
at ``h_2``. The PyPI package ``p528`` (MIT, pure Python, a port of NTIA's reference
implementation, with ``p676`` and ``p835``) computes it in about 0.1 s a call, far too slow for a
simulation's inner loop, so this module turns it into tables that compiled code interpolates
(docs/p528.md says what is assumed and measured):

* :func:`basic_loss_db`: one validated call of ``p528.p528`` (its ``A__db``). Inputs outside
  P.528's domain raise :class:`~relaysim.errors.ScenarioError` in one line; the package itself
  returns a zero loss for them without a word (``p528()`` drops ``p528_ex``'s error code, and
  ``p528_ex`` reports success for equal heights at zero distance, ``ERROR_HEIGHT_AND_DISTANCE``).
  Two failures of the package's own (where NTIA's C++ divides by zero or takes log10(0) and
  carries on): terminals at equal heights (refused), and the last metre before the radio
  horizon (answered with the loss just beyond it, :data:`HORIZON_BELOW_KM`).
* :func:`loss_table`: the loss for each height pair x distance x time percentage of given grids,
  the package's own numbers from its own code. While a table is built, the package's two pure,
  costly functions (``p676``'s ray trace through the atmosphere, and the layer properties it
  evaluates) answer repeated arguments from a memo, exact by construction (a pure function of the
  same floats), so a terminal's geometry is traced once instead of twice a call and a distance's
  traces once for all its percentages: 0.66 ms a value on the default grids against about 117 ms
  a direct call, and equal (``==``) to direct calls.
* :func:`build_table`: a table on :data:`DEFAULT_D_KM` refined where linear interpolation in d
  is off (each interval's midpoint checked against the package), with nodes on each side of the
  jump at each pair's radio horizon, on the percentages :data:`DEFAULT_P`; and
  :func:`interpolate`, the pure-numpy reference of the interpolation (linear in d, then linear
  in p) that compiled code is tested against. Within 0.1 dB of direct calls (docs/p528.md).
* :func:`cached_loss_table`: :func:`build_table` done once, stored under
  ``cache_root() / "p528"`` with a file name from a sha256 of everything its numbers depend on;
  ``relaysim cache`` lists the files (:func:`cached_tables`).

``p528`` is imported only when a loss is computed (``pip install 'relaysim[p528]'``); reading a
cached table and :func:`interpolate` need only numpy.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import sys
import tempfile
import threading
import zipfile
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from importlib.metadata import PackageNotFoundError, version
from numbers import Real
from pathlib import Path
from typing import Any

import numpy as np

from relaysim.errors import ScenarioError

#: Bumped whenever what a cached table holds, or how its numbers are computed, changes.
TABLE_FORMAT_VERSION = 1

#: P.528-5's domain (the package's ``validate_inputs``).
H_MIN_M = 1.5
H_MAX_M = 20_000.0
F_MIN_MHZ = 100.0
F_MAX_MHZ = 30_000.0
P_MIN = 1.0
P_MAX = 99.0

POLARIZATIONS = {"horizontal": 0, "vertical": 1}

#: The distances every table starts from: 0 to 1200 km (past the package's radio horizons of a
#: 20 km relay: 571 km from a 1.5 m antenna, 954 km from an aircraft at 9 km, at 2.4 GHz), every
#: 4 km.
#: :func:`build_table` adds each interval's midpoint (so 2 km apart at most) and refines where
#: the midpoint is off the chord by more than :data:`REFINE_TOL_DB`.
DEFAULT_D_KM = np.arange(0.0, 1200.0 + 1e-9, 4.0)

#: The time percentages of a table, 1 to 99: P.528's own 17 (1, 2, 5, 10, 15, ..., 95, 98, 99:
#: where its Nakagami-Rice table is given, so that term is exactly linear in p between them),
#: 9.999 (P.528's loss jumps at p = 10 %, by 2.6 dB for 9 to 15 km at 800 km: its correction
#: for p < 10 stops there; with nodes at 9.999 and 10 the jump is confined to 0.001 %), and 13
#: more where linear
#: interpolation in p was off by most (measured: within 0.043 dB of direct calls at every 0.25 %
#: at 2.4 GHz, 5 height pairs x 15 distances 0-1200 km).
# fmt: off
DEFAULT_P = np.array([1, 2, 5, 5.5, 6, 7, 8, 9, 9.999, 10, 12.5, 15, 20, 25, 30, 40, 50, 60, 70, 75, 80,
                      85, 87.5, 90, 92.5, 95, 96, 97, 98, 98.5, 99], dtype=float)
# fmt: on

#: :func:`build_table` splits an interval further when the loss at its midpoint (at any pair and
#: percentage) is off the interval's chord by more than this. An interval whose midpoint is
#: within it is linear to within twice it for a single kink, far better where the loss is smooth.
REFINE_TOL_DB = 0.05

#: No interval is split below this.
MIN_STEP_KM = 0.01

#: A table's d = 0 is computed at this distance (1 m). The package treats d = 0 apart (its
#: elevation search returns exactly 90 deg) and its loss there differs from the limit d -> 0+ by
#: about 11 dB at p = 99 % (9 and 15 km, 2.4 GHz); its search resolves distances to 1 m, so
#: below 1 m the loss is flat. Interpolating from the value at d = 0 would carry that step over
#: the whole first interval.
D_ZERO_KM = 1e-3

#: The package computes a distance as line of sight when ``d_ML - d > 0.001`` km (``d_ML`` the
#: sum of the two terminals' ray-traced horizon distances, :func:`horizon_km`) and fails (a
#: division by zero in its ray trace: no troposcatter path yet) for ``d_ML - 0.001 <= d <=
#: d_ML``. A loss asked for between these two offsets from ``d_ML`` is the loss at the upper one
#: (the branch, beyond the horizon, that NTIA's C++ takes there, continuous from above), and
#: :func:`build_table` puts a node at each, so the jump at the horizon stays within 1.2 m.
HORIZON_BELOW_KM = 0.0011
HORIZON_ABOVE_KM = 0.0001

#: The packages whose code the numbers come from (their versions key the cache).
_PACKAGES = ("p528", "p676", "p835")

Progress = Callable[[int, int], None]


def _package():
    """The ``p528`` package, or a one-line error saying how to install it."""
    try:
        import p528
    except ImportError:
        raise ScenarioError(
            "the P.528 channel model needs the optional package p528: pip install 'relaysim[p528]'"
        ) from None
    return p528


def package_versions() -> dict[str, str]:
    """The installed versions of p528 and of the packages it computes with (p676, p835)."""
    _package()
    out = {}
    for name in _PACKAGES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:  # pragma: no cover - importable but not installed
            out[name] = "unknown"
    return out


# ---------------------------------------------------------------------------------------------
# Validation: P.528's domain, one line for each way out of it
# ---------------------------------------------------------------------------------------------


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, Real | np.floating | np.integer):
        raise ScenarioError(f"P.528: {name} must be a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise ScenarioError(f"P.528: {name} must be a finite number, got {x}")
    return x


def _polarization(polarization: Any) -> int:
    if not isinstance(polarization, str) or polarization not in POLARIZATIONS:
        raise ScenarioError(f"P.528: polarization must be 'vertical' or 'horizontal', got {polarization!r}")
    return POLARIZATIONS[polarization]


def _check_frequency(f_mhz: Any) -> float:
    f = _number("f_mhz", f_mhz)
    if not F_MIN_MHZ <= f <= F_MAX_MHZ:
        raise ScenarioError(
            f"P.528 covers 100 MHz to 30 GHz: f_mhz = {f:g} is outside; use a carrier in that band"
        )
    return f


def _check_heights(h_1_m: Any, h_2_m: Any) -> tuple[float, float]:
    h_1, h_2 = _number("h_1_m", h_1_m), _number("h_2_m", h_2_m)
    for name, h in (("h_1_m", h_1), ("h_2_m", h_2)):
        if h > H_MAX_M:
            raise ScenarioError(
                f"P.528 covers terminal heights up to 20 km: {name} = {h:g} m is above; "
                "fly the node at 20000 m or lower, or clamp its height to 20000 m"
            )
        if h < H_MIN_M:
            raise ScenarioError(
                f"P.528 covers terminal heights from 1.5 m: {name} = {h:g} m is below; "
                "put the antenna at least 1.5 m above the ground"
            )
    if h_1 > h_2:
        raise ScenarioError(
            f"P.528 takes the lower terminal first: h_1_m = {h_1:g} m is above h_2_m = {h_2:g} m; swap them"
        )
    if h_1 == h_2:
        # The package fails here with a bare "math domain error" (a ray traced from a height to
        # the same height has length 0, and it takes its log), and at d = 0 it returns 0 dB.
        raise ScenarioError(
            f"P.528 (package p528) cannot compute two terminals at the same height "
            f"(h_1_m = h_2_m = {h_1:g} m); give them different heights (1 m apart is enough)"
        )
    return h_1, h_2


def _check_distance(d_km: Any) -> float:
    d = _number("d_km", d_km)
    if d < 0:
        raise ScenarioError(f"P.528: the distance d_km = {d:g} must not be negative")
    return d


def _check_percentage(p: Any) -> float:
    q = _number("p", p)
    if not P_MIN <= q <= P_MAX:
        raise ScenarioError(
            f"P.528 gives time percentages from 1 to 99: p = {q:g} is outside; use 1 <= p <= 99"
        )
    return q


# ---------------------------------------------------------------------------------------------
# One call
# ---------------------------------------------------------------------------------------------


def _call(p528, d: float, h_1: float, h_2: float, f: float, t_pol: int, p: float) -> float:
    """``p528.p528(...).A__db`` for validated inputs. Within the band below the radio horizon
    where the package fails (:data:`HORIZON_BELOW_KM`), the loss just beyond the horizon (the
    branch NTIA's C++ takes there); the package's other failures in one line."""
    try:
        result = p528.p528(d, h_1, h_2, f, t_pol, p)
    except (ArithmeticError, ValueError) as exc:  # the package's own, e.g. a division by zero
        horizon = _horizon(f, h_1, h_2, t_pol)
        if horizon - HORIZON_BELOW_KM < d < horizon + HORIZON_ABOVE_KM:
            return _call(p528, horizon + HORIZON_ABOVE_KM, h_1, h_2, f, t_pol, p)
        raise ScenarioError(
            f"the p528 package failed at d = {d:g} km, h_1 = {h_1:g} m, h_2 = {h_2:g} m, f = {f:g} MHz, "
            f"p = {p:g} % ({type(exc).__name__}: {exc})"
        ) from None
    if result.propagation_mode == p528.PROP_MODE__NOT_SET:
        # What p528() returns for any input its validation refused: a zeroed result.
        raise ScenarioError(
            f"the p528 package refused d = {d:g} km, h_1 = {h_1:g} m, h_2 = {h_2:g} m, "
            f"f = {f:g} MHz, p = {p:g} % (it returned no propagation mode and 0 dB)"
        )
    return float(result.A__db)


def basic_loss_db(
    d_km: float, h_1_m: float, h_2_m: float, f_mhz: float, p: float, polarization: str = "vertical"
) -> float:
    """P.528-5's basic transmission loss in dB not exceeded for ``p`` % of the time, at
    great-circle distance ``d_km`` between a lower terminal at ``h_1_m`` and an upper one at
    ``h_2_m`` (metres above the ground), at ``f_mhz``: ``p528.p528(...).A__db``.

    Inputs outside P.528's domain (heights 1.5 m to 20 km with ``h_1_m < h_2_m``, 100 MHz to
    30 GHz, 1 to 99 %, ``d_km >= 0``) raise :class:`~relaysim.errors.ScenarioError`. Within
    1.1 m below the radio horizon (:func:`horizon_km`), where the package fails, it is the loss
    0.1 m beyond the horizon."""
    t_pol = _polarization(polarization)
    f = _check_frequency(f_mhz)
    h_1, h_2 = _check_heights(h_1_m, h_2_m)
    d, q = _check_distance(d_km), _check_percentage(p)
    return _call(_package(), d, h_1, h_2, f, t_pol, q)


# ---------------------------------------------------------------------------------------------
# The memo: the package's pure, costly functions answer repeated arguments from a dict
# ---------------------------------------------------------------------------------------------

#: Where the package's code looks each memoised function up (module, attribute): the ray trace
#: is imported by name into p528.p528 and p528.los, and looked up in p676.ray_trace by p528's
#: terminal geometry (at call time); the ray trace looks the layer properties up in its module.
_TRACE_SITES = (("p676.ray_trace", "ray_trace"), ("p528.p528", "ray_trace"), ("p528.los", "ray_trace"))
_LAYER_SITE = ("p676.ray_trace", "_get_layer_properties")

#: A memo is emptied when it grows past this many entries: a trace over the horizon brings some
#: 500 new layers a distance; traces are a few a distance.
_MEMO_MAX = 200_000


class _Memo:
    """Exact memos of ``p676.ray_trace.ray_trace`` and ``_get_layer_properties``, keyed on their
    arguments (the floats themselves; the atmosphere config by identity: p528 passes its one
    cached config, kept alive with each entry so that its id cannot be reused). Both are pure:
    the same arguments give the same floats, so the package's results are unchanged. A trace
    result is copied on the way out (callers only read it; a copy keeps the memo safe anyway)."""

    def __init__(self) -> None:
        self.traces: dict[tuple, Any] = {}
        self.layers: dict[tuple, Any] = {}
        self.trace_calls = 0  # traces actually computed
        self._depth = 0
        self._saved: list[tuple[Any, str, Any]] = []
        self._lock = threading.RLock()

    @contextmanager
    def active(self, keep: bool = False):
        """The memoised functions in place of the package's, the package's own restored on exit
        (re-entrant), and the memos emptied then unless ``keep`` (a pool's worker keeps them for
        its next task). Without the expected functions (another version of the package): the
        package as it is, slower but still its own numbers."""
        _package()
        import p528.los  # noqa: F401 - loads the modules whose attributes are replaced
        import p676.ray_trace  # noqa: F401

        with self._lock:
            if self._depth == 0 and all(
                hasattr(sys.modules[name], attr) for name, attr in (*_TRACE_SITES, _LAYER_SITE)
            ):
                self._patch()
            self._depth += 1
        try:
            yield self
        finally:
            with self._lock:
                self._depth -= 1
                if self._depth == 0:
                    for module, attr, fn in reversed(self._saved):
                        setattr(module, attr, fn)
                    self._saved = []
                    if not keep:
                        self.traces.clear()
                        self.layers.clear()

    def _patch(self) -> None:
        rt = sys.modules[_LAYER_SITE[0]]
        trace, layer = rt.ray_trace, getattr(rt, _LAYER_SITE[1])
        traces, layers = self.traces, self.layers

        def memo_layer(f__ghz, h_i__km, config):
            key = (f__ghz, h_i__km, id(config))
            hit = layers.get(key)
            if hit is None:
                if len(layers) >= _MEMO_MAX:
                    layers.clear()
                hit = layers[key] = (layer(f__ghz, h_i__km, config), config)
            return hit[0]

        def memo_trace(f__ghz, h_1__km, h_2__km, beta_1__rad, config):
            key = (f__ghz, h_1__km, h_2__km, beta_1__rad, id(config))
            hit = traces.get(key)
            if hit is None:
                if len(traces) >= _MEMO_MAX:
                    traces.clear()
                self.trace_calls += 1
                hit = traces[key] = (trace(f__ghz, h_1__km, h_2__km, beta_1__rad, config), config)
            return replace(hit[0])

        self._saved = []
        for (name, attr), fn in ((_LAYER_SITE, memo_layer), *((s, memo_trace) for s in _TRACE_SITES)):
            module = sys.modules[name]
            self._saved.append((module, attr, getattr(module, attr)))
            setattr(module, attr, fn)


#: The memo of this process: a table's build holds it active throughout (its rows share the
#: terminals' geometry), and empties it at the end.
_MEMO = _Memo()


def horizon_km(f_mhz: float, h_1_m: float, h_2_m: float, polarization: str = "vertical") -> float:
    """The package's line-of-sight limit ``d_ML`` in km (the sum of the two terminals'
    ray-traced horizon distances): it computes a distance as line of sight when
    ``d_ML - d > 0.001`` and beyond the horizon otherwise; the loss jumps there."""
    t_pol = _polarization(polarization)
    f = _check_frequency(f_mhz)
    h_1, h_2 = _check_heights(h_1_m, h_2_m)
    return _horizon(f, h_1, h_2, t_pol)


@functools.lru_cache(maxsize=4096)
def _horizon(f: float, h_1: float, h_2: float, t_pol: int) -> float:
    p528 = _package()
    path = p528.Path()
    with _MEMO.active():
        p528.p528_ex(
            0.0, h_1, h_2, f, t_pol, 50.0, p528.Result(), p528.Terminal(), p528.Terminal(),
            p528.TroposcatterParams(), path, p528.LineOfSightParams(),
        )  # fmt: skip
    return float(path.d_ML__km)


# ---------------------------------------------------------------------------------------------
# Tables on given grids
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Spec:
    """A validated table request (picklable, for the workers)."""

    f_mhz: float
    pairs: tuple[tuple[float, float], ...]
    d_km: tuple[float, ...]
    p: tuple[float, ...]
    t_pol: int


def _grid(name: str, values: Any, check: Callable[[Any], float]) -> tuple[float, ...]:
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(f"P.528 table: {name} must be a list of numbers, got {values!r}") from None
    if arr.ndim != 1 or arr.size == 0:
        raise ScenarioError(f"P.528 table: {name} must be a non-empty 1-D list of numbers")
    out = tuple(check(float(x)) for x in arr)
    if any(b <= a for a, b in zip(out, out[1:], strict=False)):
        raise ScenarioError(f"P.528 table: {name} must be strictly ascending")
    return out


def _spec(f_mhz, pairs, d_km, p, polarization) -> _Spec:
    t_pol = _polarization(polarization)
    f = _check_frequency(f_mhz)
    try:
        items = [tuple(pair) for pair in pairs]
    except TypeError:
        raise ScenarioError(f"P.528 table: pairs must be (h_1_m, h_2_m) pairs, got {pairs!r}") from None
    if not items or any(len(pair) != 2 for pair in items):
        raise ScenarioError("P.528 table: pairs must be a non-empty list of (h_1_m, h_2_m) pairs")
    checked = tuple(_check_heights(h_1, h_2) for h_1, h_2 in items)
    if len(set(checked)) != len(checked):
        raise ScenarioError("P.528 table: the same height pair is listed twice")
    return _Spec(f, checked, _grid("d_km", d_km, _check_distance), _grid("p", p, _check_percentage), t_pol)


def _rows(spec: _Spec, pair: int, d_indices: Sequence[int], keep: bool = False) -> np.ndarray:
    """The loss at ``spec.pairs[pair]``, the distances ``d_indices`` and every p."""
    p528 = _package()
    h_1, h_2 = spec.pairs[pair]
    out = np.empty((len(d_indices), len(spec.p)))
    with _MEMO.active(keep):
        for row, j in enumerate(d_indices):
            d = spec.d_km[j] if spec.d_km[j] > 0.0 else D_ZERO_KM
            for k, q in enumerate(spec.p):  # p innermost: every p of a distance reuses its traces
                out[row, k] = _call(p528, d, h_1, h_2, spec.f_mhz, spec.t_pol, q)
    return out


def _worker_rows(task: tuple[_Spec, int, tuple[int, ...]]) -> tuple[int, tuple[int, ...], np.ndarray]:
    spec, pair, d_indices = task
    return pair, d_indices, _rows(spec, pair, d_indices, keep=True)


#: A table with at least this many rows (pair x distance) runs on a process pool by default, in
#: tasks of about this many rows.
_POOL_MIN_ROWS = 200
_CHUNK_ROWS = 25


def _workers(workers: Any, rows: int) -> int:
    if workers is None:
        return 1 if rows < _POOL_MIN_ROWS else max(1, os.cpu_count() or 1)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ScenarioError(f"P.528 table: workers must be a positive integer, got {workers!r}")
    return workers


def loss_table(
    f_mhz: float,
    pairs: Sequence[tuple[float, float]],
    d_km: Sequence[float],
    p: Sequence[float],
    polarization: str = "vertical",
    progress: Progress | None = None,
    workers: int | None = None,
) -> np.ndarray:
    """P.528's basic transmission loss in dB, shape ``(len(pairs), len(d_km), len(p))``: for
    each ``(h_1_m, h_2_m)`` height pair (lower terminal first), each distance of the strictly
    ascending grid ``d_km`` and each time percentage of the strictly ascending ``p``.

    Each value is ``p528.p528(d, h_1, h_2, f_mhz, polarization, p).A__db`` (see the module
    docstring), except at d = 0: the limit from above, computed at :data:`D_ZERO_KM`.
    ``progress(done, total)`` is called as rows (pair x distance) finish. ``workers``: processes
    (None: one per core for a table of 200 rows or more, else this process only)."""
    spec = _spec(f_mhz, pairs, d_km, p, polarization)
    _package()
    n_d = len(spec.d_km)
    total = len(spec.pairs) * n_d
    out = np.empty((len(spec.pairs), n_d, len(spec.p)))
    done = 0
    if _workers(workers, total) == 1:
        with _MEMO.active():
            for i in range(len(spec.pairs)):
                for j in range(n_d):
                    out[i, j] = _rows(spec, i, [j])[0]
                    done += 1
                    if progress is not None:
                        progress(done, total)
        return out
    # Tasks of a pair's distances, each taking every n-th one so that the costly distances
    # (beyond the horizon) spread over the tasks; on relaysim's pool (its workers die with this
    # process, and SIGTERM stops them).
    from relaysim.experiment import map_unordered

    n_tasks = max(1, round(n_d / _CHUNK_ROWS))
    tasks = [(spec, i, tuple(range(c, n_d, n_tasks))) for i in range(len(spec.pairs)) for c in range(n_tasks)]
    for i, js, rows in map_unordered(_worker_rows, tasks, _workers(workers, total)):
        out[i, list(js)] = rows
        done += len(js)
        if progress is not None:
            progress(done, total)
    return out


# ---------------------------------------------------------------------------------------------
# Refined tables, and their interpolation
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class LossTable:
    """A P.528 loss table: ``loss_db[i, j, k]`` for height pair ``pairs[i]``, distance
    ``d_km[j]`` and time percentage ``p[k]``; ``horizon_km[i]`` is pair i's :func:`horizon_km`."""

    f_mhz: float
    polarization: str
    pairs: np.ndarray  # (n, 2) metres, lower terminal first
    d_km: np.ndarray  # (D,)
    p: np.ndarray  # (Q,)
    loss_db: np.ndarray  # (n, D, Q)
    horizon_km: np.ndarray  # (n,)
    path: Path | None = field(default=None, compare=False)  # the cache file it was read from or written to

    def interpolate(self, pair: int, d_km, p):
        """:func:`interpolate` in this table."""
        return interpolate(self.loss_db, self.d_km, self.p, pair, d_km, p)


def _off_horizons(x: float, horizons: Sequence[float], low: float, high: float) -> float:
    """``x``, or the nearer of the two nodes beside a pair's horizon when ``x`` falls between
    them (where the package fails), the other one if the nearer is outside ``[low, high]``."""
    for h in horizons:
        below, above = h - HORIZON_BELOW_KM, h + HORIZON_ABOVE_KM
        if below < x < above:
            nearer, other = (below, above) if x - below <= above - x else (above, below)
            x = nearer if low <= nearer <= high else other
    return x


def build_table(
    f_mhz: float,
    pairs: Sequence[tuple[float, float]],
    d_km: Sequence[float] = DEFAULT_D_KM,
    p: Sequence[float] = DEFAULT_P,
    polarization: str = "vertical",
    progress: Progress | None = None,
    workers: int | None = None,
    tol_db: float = REFINE_TOL_DB,
) -> LossTable:
    """A :class:`LossTable` on the distances ``d_km`` (default :data:`DEFAULT_D_KM`) refined
    for linear interpolation, and the percentages ``p`` (default :data:`DEFAULT_P`).

    The grid starts as ``d_km`` plus, for each pair within its range, a node on each side of
    the pair's radio horizon (:data:`HORIZON_BELOW_KM`, :data:`HORIZON_ABOVE_KM`: the loss
    jumps there, by 5.7 dB from 15 to 20 km at 2.4 GHz). Then every interval gets its midpoint, and an
    interval whose midpoint loss (at any pair and percentage) is off the chord of its ends by
    more than ``tol_db`` has both halves split in turn, down to :data:`MIN_STEP_KM`. Every pair
    gets every distance. ``progress(done, total)`` counts rows (pair x distance); the total
    grows as the grid is refined."""
    spec = _spec(f_mhz, pairs, d_km, p, polarization)
    tol = _number("tol_db", tol_db)
    if tol <= 0:
        raise ScenarioError(f"P.528 table: tol_db must be positive, got {tol:g}")
    with _MEMO.active():  # the whole build shares the terminals' geometry
        horizons = [horizon_km(spec.f_mhz, h_1, h_2, polarization) for h_1, h_2 in spec.pairs]
        low, high = spec.d_km[0], spec.d_km[-1]
        nodes = {_off_horizons(x, horizons, low, high) for x in spec.d_km}
        for h in horizons:
            nodes |= {x for x in (h - HORIZON_BELOW_KM, h + HORIZON_ABOVE_KM) if low <= x <= high}
        values: dict[float, np.ndarray] = {}
        counts = [0, 0]  # rows done, rows planned

        def evaluate(ds: set[float]) -> None:
            new = sorted(ds - values.keys())
            if not new:
                return
            base = counts[0]
            counts[1] += len(new) * len(spec.pairs)

            def step(done: int, _total: int) -> None:
                counts[0] = base + done
                if progress is not None:
                    progress(counts[0], counts[1])

            table = loss_table(spec.f_mhz, spec.pairs, new, spec.p, polarization, step, workers)
            for j, x in enumerate(new):
                values[x] = table[:, j, :]

        evaluate(nodes)
        grid = sorted(values)
        todo = [(a, b) for a, b in zip(grid, grid[1:], strict=False) if b - a >= 2 * MIN_STEP_KM]
        while todo:
            mids = {(a, b): _off_horizons(0.5 * (a + b), horizons, a, b) for a, b in todo}
            evaluate({m for m in mids.values()})
            split = []
            for (a, b), m in mids.items():
                if m in (a, b):
                    continue
                va, vb = values[a], values[b]
                chord = va + (m - a) / (b - a) * (vb - va)
                if float(np.max(np.abs(values[m] - chord))) > tol:
                    split += [(x, y) for x, y in ((a, m), (m, b)) if y - x >= 2 * MIN_STEP_KM]
            todo = split
    grid = sorted(values)
    return LossTable(
        f_mhz=spec.f_mhz,
        polarization=polarization,
        pairs=np.array(spec.pairs, dtype=float),
        d_km=np.array(grid, dtype=float),
        p=np.array(spec.p, dtype=float),
        loss_db=np.stack([values[x] for x in grid], axis=1),
        horizon_km=np.array(horizons, dtype=float),
    )


def _bracket(grid: np.ndarray, x: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lower and upper node indices around each ``x`` and the weight of the upper one."""
    if np.any(~np.isfinite(x)) or np.any(x < grid[0]) or np.any(x > grid[-1]):
        bad = x[~np.isfinite(x) | (x < grid[0]) | (x > grid[-1])].flat[0]
        raise ScenarioError(
            f"P.528 table: {name} = {bad:g} is outside the table's {grid[0]:g} to {grid[-1]:g}"
        )
    if grid.size == 1:
        zero = np.zeros(x.shape, dtype=np.intp)
        return zero, zero, np.zeros(x.shape)
    lo = np.clip(np.searchsorted(grid, x, side="right") - 1, 0, grid.size - 2)
    return lo, lo + 1, (x - grid[lo]) / (grid[lo + 1] - grid[lo])


def interpolate(table, d_km_grid, p_grid, pair: int, d_km, p):
    """The reference interpolation of a loss table (``table[pair, j, k]`` at ``d_km_grid[j]``,
    ``p_grid[k]``) at distance(s) ``d_km`` and percentage(s) ``p`` (broadcast together): linear
    in d, then linear in p::

        j, k: the intervals holding d and p (the last one at the grid's end)
        u = (d - d_j) / (d_j+1 - d_j),   v = (p - p_k) / (p_k+1 - p_k)
        a = T[j, k] + u * (T[j+1, k] - T[j, k]);   b = T[j, k+1] + u * (T[j+1, k+1] - T[j, k+1])
        loss = a + v * (b - a)

    Linear in p, not in its normal quantile: between P.528's own percentages its Nakagami-Rice
    term is linear in p, and it dominates the tails (measured on :data:`DEFAULT_P`: linear in
    the quantile is off by up to 0.37 dB where linear in p is within 0.043 dB). A d or p outside
    the table raises :class:`~relaysim.errors.ScenarioError`. Returns a float for scalar inputs."""
    loss = np.asarray(table, dtype=float)
    dg, pg = np.asarray(d_km_grid, dtype=float), np.asarray(p_grid, dtype=float)
    if loss.ndim != 3 or loss.shape[1:] != (dg.size, pg.size):
        raise ScenarioError(
            f"P.528 table: a table of shape {loss.shape} does not match "
            f"{dg.size} distances x {pg.size} percentages"
        )
    if isinstance(pair, bool) or not isinstance(pair, int | np.integer) or not 0 <= pair < loss.shape[0]:
        raise ScenarioError(f"P.528 table: pair must be an index below {loss.shape[0]}, got {pair!r}")
    d, q = np.broadcast_arrays(np.asarray(d_km, dtype=float), np.asarray(p, dtype=float))
    t = loss[pair]
    j0, j1, u = _bracket(dg, d, "d_km")
    k0, k1, v = _bracket(pg, q, "p")
    a = t[j0, k0] + u * (t[j1, k0] - t[j0, k0])
    b = t[j0, k1] + u * (t[j1, k1] - t[j0, k1])
    out = a + v * (b - a)
    return float(out) if out.ndim == 0 else out


# ---------------------------------------------------------------------------------------------
# The cache
# ---------------------------------------------------------------------------------------------


def cache_folder() -> Path:
    """Where cached tables live: ``relaysim.compiled.cache_root() / "p528"``."""
    from relaysim.compiled import cache_root

    return cache_root() / "p528"


def _key(spec: _Spec, polarization: str, tol: float) -> dict[str, Any]:
    """Everything a refined table's numbers depend on (floats as exact hex)."""
    return {
        "format": TABLE_FORMAT_VERSION,
        "packages": package_versions(),
        "f_mhz": spec.f_mhz.hex(),
        "pairs": [[h_1.hex(), h_2.hex()] for h_1, h_2 in spec.pairs],
        "d_km": [x.hex() for x in spec.d_km],
        "p": [x.hex() for x in spec.p],
        "polarization": polarization,
        "refine": [
            tol.hex(),
            MIN_STEP_KM.hex(),
            D_ZERO_KM.hex(),
            HORIZON_BELOW_KM.hex(),
            HORIZON_ABOVE_KM.hex(),
        ],
    }


def table_file(
    f_mhz: float,
    pairs: Sequence[tuple[float, float]],
    d_km: Sequence[float] = DEFAULT_D_KM,
    p: Sequence[float] = DEFAULT_P,
    polarization: str = "vertical",
    tol_db: float = REFINE_TOL_DB,
) -> Path:
    """The cache file of :func:`cached_loss_table` for these arguments (present or not)."""
    spec = _spec(f_mhz, pairs, d_km, p, polarization)
    return _file(spec, _key(spec, polarization, _number("tol_db", tol_db)))


def _file(spec: _Spec, key: dict[str, Any]) -> Path:
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()
    return cache_folder() / f"p528-{spec.f_mhz:g}MHz-{len(spec.pairs)}pairs-{digest[:20]}.npz"


_READ_ERRORS = (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile)


def _read(path: Path, key: dict[str, Any]) -> LossTable | None:
    """The table in ``path`` if it is one for ``key``; None if absent, unreadable or another's."""
    try:
        with np.load(path, allow_pickle=False) as npz:
            meta = json.loads(str(npz["meta"]))
            if meta.get("key") != key:
                return None
            table = LossTable(
                f_mhz=float(meta["f_mhz"]),
                polarization=str(meta["polarization"]),
                pairs=npz["pairs"],
                d_km=npz["d_km"],
                p=npz["p"],
                loss_db=npz["loss_db"],
                horizon_km=npz["horizon_km"],
                path=path,
            )
    except _READ_ERRORS:
        return None
    n, D, Q = table.loss_db.shape if table.loss_db.ndim == 3 else (-1, -1, -1)
    if (n, D, Q) != (len(table.pairs), len(table.d_km), len(table.p)):
        return None
    return table


def _write(path: Path, table: LossTable, key: dict[str, Any]) -> Path | None:
    """Write ``table`` to ``path`` through a temporary file and a rename, so that a reader (or a
    second writer racing this one) never sees half a file; None if the folder cannot be written
    (the table is still returned to the caller; only the next build pays again)."""
    meta = {
        "key": key,
        "f_mhz": table.f_mhz,
        "polarization": table.polarization,
        "pairs_m": table.pairs.tolist(),
        "distances": int(table.d_km.size),
        "percentages": int(table.p.size),
    }
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.stem + ".", suffix=".tmp")
        with os.fdopen(fd, "wb") as fh:
            np.savez(
                fh,
                meta=np.array(json.dumps(meta, sort_keys=True)),
                pairs=table.pairs,
                d_km=table.d_km,
                p=table.p,
                loss_db=table.loss_db,
                horizon_km=table.horizon_km,
            )
        os.replace(tmp, path)
    except OSError:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        return None
    return path


def cached_loss_table(
    f_mhz: float,
    pairs: Sequence[tuple[float, float]],
    d_km: Sequence[float] = DEFAULT_D_KM,
    p: Sequence[float] = DEFAULT_P,
    polarization: str = "vertical",
    progress: Progress | None = None,
    workers: int | None = None,
    tol_db: float = REFINE_TOL_DB,
) -> LossTable:
    """:func:`build_table`, read from the cache when it was built before with the same inputs
    and the same versions of p528, p676 and p835 (and of this module's table format), else
    built and written there (see :func:`table_file`). Two processes building the same table at
    once both build it; each writes it whole and the last rename wins."""
    spec = _spec(f_mhz, pairs, d_km, p, polarization)
    tol = _number("tol_db", tol_db)
    key = _key(spec, polarization, tol)
    path = _file(spec, key)
    found = _read(path, key)
    if found is not None:
        return found
    table = build_table(spec.f_mhz, spec.pairs, spec.d_km, spec.p, polarization, progress, workers, tol)
    return replace(table, path=_write(path, table, key))


@dataclass(frozen=True, slots=True)
class CachedTable:
    """One file in :func:`cache_folder` (for ``relaysim cache``)."""

    name: str
    bytes: int
    f_mhz: float | None  # None: unreadable
    pairs_m: tuple[tuple[float, float], ...]
    distances: int
    percentages: int


def cached_tables() -> list[CachedTable]:
    """Every table file in :func:`cache_folder`, with what it holds (needs only numpy)."""
    folder = cache_folder()
    if not folder.is_dir():
        return []
    out = []
    for path in sorted(folder.glob("*.npz")):
        try:
            with np.load(path, allow_pickle=False) as npz:
                meta = json.loads(str(npz["meta"]))
            out.append(
                CachedTable(
                    path.name,
                    path.stat().st_size,
                    float(meta["f_mhz"]),
                    tuple((float(a), float(b)) for a, b in meta["pairs_m"]),
                    int(meta["distances"]),
                    int(meta["percentages"]),
                )
            )
        except (*_READ_ERRORS, TypeError):
            size = path.stat().st_size if path.exists() else 0
            out.append(CachedTable(path.name, size, None, (), 0, 0))
    return out
