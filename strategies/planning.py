"""Shared pieces of the model-based planners (PSO, Tabu, RUSA, IA): the objective and the flight.

Every planner, each ``replan_every_periods`` control periods, searches candidate relay positions
``q`` for the objective

    psi(q) = sum_i w_i C(h_i(q)) + eps * sum_i log2(1 + h_i(q))

with ``h_i(q)`` the channel model's predicted CSI (``ctx.channel.predict``, no fading) for the
latest reported node positions and the relay at its current altitude (``obs.altitude_m`` with the
energy model on; the scenario's, constant, otherwise), ``C`` the rate table (0 beyond range D)
and a small continuous tie-breaker, because psi itself is piecewise constant. ``objective: flow``
or ``fair`` replaces the weighted sum by the end-to-end metric of the predicted rates
(docs/model.md; unweighted; IA's smooth surrogate stays psi-like, its plans are scored on the
objective). The search region is the disk the relay can reach within ``horizon_s`` at cruise
speed. Between plans the relay flies towards the chosen target (a compiled kernel, so fused mode
runs the flight in the compiled loop and calls Python only for the plans); the engine applies
the same turn-rate limit as for CAPF. Each decision records the number of objective evaluations and its
wall time.

The objective of a batch is one compiled function, :func:`objective_values`: the channel's own
batch prediction (``relaysim.channel.mean_csi_grid``, the engine's law), the rate table's
``relaysim.rates.mode_of``, the metric and the tie-breaker, summed in numpy's order
(:func:`pairwise_sum`), so it gives the numbers the numpy formula gave, with one exception: the
tie-breaker's ``log2`` is the C library's, which on a machine where numpy uses SIMD (SVML) for
``np.log2`` can differ from numpy's in the last bit (docs/planners.md). The searches'
loops are compiled too (each planner's module); what stays in Python draws the random numbers
from the strategy's generator, in the order the numpy searches drew them.
"""

from __future__ import annotations

import math
import time
from typing import ClassVar

import numpy as np

from relaysim.channel import mean_csi_grid
from relaysim.compiled import kernel, step
from relaysim.rates import mode_of
from relaysim.strategy import KernelStrategy, Observation, StrategyContext

INFO_KEYS = ("target_x_m", "target_y_m", "evals", "decision_s", "objective")

#: What a planner may maximise (docs/model.md): psi (eq. 10, weighted), or the end-to-end flow
#: or max-min fair total.
OBJECTIVES = ("psi", "flow", "fair")
#: The compiled objective's code for each of OBJECTIVES (its position).
PSI, FLOW, FAIR = range(3)

#: Bounds on what one decision may cost, so that a file cannot ask a planner for more memory or
#: time than a machine has (docs/planners.md, "Bounds"): candidate positions evaluated in one
#: decision, and in one batch (an array of batch x (n+1) distances, n at most 1000).
MAX_EVALUATIONS = 10**7
MAX_BATCH = 10_000
#: Longest search horizon (and IA waypoint spacing): 11.6 days of flight.
MAX_HORIZON_S = 1e6
#: At most the scenario's longest run (relaysim.scenario.MAX_CONTROL_PERIODS).
MAX_PERIODS = 10**12


def whole(value, name: str, low: int, high: int) -> int:
    """``value`` as a whole number in ``[low, high]`` (not a bool), or ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or not low <= value <= high:
        raise ValueError(f"{name} must be a whole number from {low} to {high:,}, got {value!r:.60}")
    return int(value)


def real(value, name: str, low: float, high: float, *, open_low: bool = True) -> float:
    """``value`` as a finite number in ``(low, high]`` (``[low, high]`` unless ``open_low``; not
    a bool), or ValueError naming ``name``."""
    ok = not isinstance(value, bool) and isinstance(value, int | float | np.integer | np.floating)
    x = float(value) if ok and abs(value) <= 1e308 else math.nan
    if not ((x > low if open_low else x >= low) and x <= high):
        interval = f"{'(' if open_low else '['}{low:g}, {high:g}]"
        raise ValueError(f"{name} must be a number in {interval}, got {value!r:.60}")
    return x


def evaluations(name: str, count: int, what: str) -> None:
    """ValueError unless one decision's ``count`` evaluations are at most MAX_EVALUATIONS."""
    if count > MAX_EVALUATIONS:
        raise ValueError(
            f"{name}: {what} = {count:,} candidate positions a decision, more than {MAX_EVALUATIONS:,}"
        )


def metric(rates: np.ndarray, objective: str) -> np.ndarray:
    """psi, flow or fair of rates ``(..., n+1)`` (link 0 the ground station), unweighted."""
    if objective == "psi":
        return rates.sum(axis=-1)
    c0, uavs = rates[..., 0], rates[..., 1:]
    if objective == "flow":
        return np.minimum(c0, uavs.sum(axis=-1))
    n = uavs.shape[-1]
    return n * np.minimum(c0 / n, uavs.min(axis=-1))


def prediction_altitude(ctx: StrategyContext, obs: Observation) -> float:
    """The relay altitude a planner predicts the channel at: the relay's current one
    (``obs.altitude_m``) when the energy model is on and the observation carries it; the
    scenario's otherwise (the relay's constant altitude when the energy model is off)."""
    if ctx.energy is not None:
        z = obs.altitude_m
        if math.isfinite(z):
            return z
    return ctx.channel.relay_altitude_m


@kernel
def _block_sum(a, lo, n):
    """numpy's sum of ``a[lo:lo + n]`` for ``n <= 128`` (its pairwise summation's leaf: a plain
    loop below 8 values, else eight running sums added pairwise, then the rest in turn)."""
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - n % 8:
        j = lo + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@kernel
def _split(n):
    """Where numpy's pairwise summation splits ``n > 128`` values: half, down to a multiple of 8."""
    n2 = n // 2
    return n2 - n2 % 8


@kernel
def pairwise_sum(a, lo, n):
    """``a[lo:lo + n].sum()`` exactly as numpy sums a contiguous float64 row (``np.add.reduce``:
    0.0 plus the pairwise sum, blocks of at most 128 values), so a compiled objective adds its
    terms in numpy's order. The recursion of numpy's C code is walked with an explicit stack
    (a kernel is inlined, so it cannot call itself)."""
    if n <= 128:
        return 0.0 + _block_sum(a, lo, n)
    # Each level at least halves n (n > 128), so 64 levels hold any array.
    los = np.empty(64, dtype=np.int64)
    ns = np.empty(64, dtype=np.int64)
    left = np.empty(64)
    right_due = np.zeros(64, dtype=np.bool_)  # the node's left half is summed, in left[]
    top = 0
    los[0], ns[0] = lo, n
    while True:
        if ns[top] > 128:  # descend into the left half
            right_due[top] = False
            n2 = _split(ns[top])
            los[top + 1], ns[top + 1] = los[top], n2
            top += 1
            continue
        v = _block_sum(a, los[top], ns[top])
        while True:  # hand v up to the parents until one still has its right half to do
            if top == 0:
                return 0.0 + v
            top -= 1
            if right_due[top]:
                v = left[top] + v
                continue
            left[top], right_due[top] = v, True
            n2 = _split(ns[top])
            los[top + 1], ns[top + 1] = los[top] + n2, ns[top] - n2
            top += 1
            break


@kernel
def _minimum(a, b):
    """``np.minimum(a, b)`` of two floats (a NaN wins)."""
    return a if (a < b or a != a) else b


@kernel
def _rate(h, d, k, i, range_m, table, rates_bps):
    """Link i's rate at candidate k: its mode's, times 0 beyond the range limit or with no
    signal (beyond a round Earth's horizon)."""
    carries = d[k, 0, i] <= range_m and h[k, 0, i] > 0.0
    return rates_bps[mode_of(h[k, 0, i], table)] * (1.0 if carries else 0.0)


@kernel
def _rates_and_logs(h, d, k, range_m, table, rates_bps, rates, logs):
    """Candidate k's link rates into ``rates`` and ``log2(1 + h)`` into ``logs``."""
    for i in range(h.shape[2]):
        rates[i] = _rate(h, d, k, i, range_m, table, rates_bps)
        logs[i] = math.log2(1.0 + h[k, 0, i])


@kernel
def psi_value(h, d, k, range_m, table, rates_bps, weights, eps, rates, logs):
    """psi at candidate ``k`` from its links' mean CSI ``h[k, 0]`` and 3-D distances ``d[k, 0]``
    (arrays (m, 1, n+1), as ``mean_csi_grid`` fills them): ``sum_i w_i C_i + eps sum_i log2(1 +
    h_i)``, with ``C_i = rates_bps[mode_of(h_i)]``, 0 beyond ``range_m``; ``rates`` and ``logs``
    (n+1,) are scratch. The operations and the order of the sums are numpy's (below 8 values
    numpy adds in turn from 0.0, which needs no arrays). Indices, not row views: a view costs
    reference counting."""
    links = h.shape[2]
    if links < 8:
        tie = 0.0
        for i in range(links):
            tie += math.log2(1.0 + h[k, 0, i])
        total = 0.0
        for i in range(links):
            total += _rate(h, d, k, i, range_m, table, rates_bps) * weights[i]
        return (0.0 + total) + eps * (0.0 + tie)
    _rates_and_logs(h, d, k, range_m, table, rates_bps, rates, logs)
    for i in range(links):
        rates[i] = rates[i] * weights[i]
    return pairwise_sum(rates, 0, links) + eps * pairwise_sum(logs, 0, links)


@kernel
def flow_value(h, d, k, range_m, table, rates_bps, eps, rates, logs):
    """The end-to-end flow at candidate ``k`` (unweighted; link 0 the ground station),
    ``min(C_0, sum_{i>0} C_i)``, plus the tie-breaker (see :func:`psi_value`)."""
    links = h.shape[2]
    _rates_and_logs(h, d, k, range_m, table, rates_bps, rates, logs)
    return _minimum(rates[0], pairwise_sum(rates, 1, links - 1)) + eps * pairwise_sum(logs, 0, links)


@kernel
def fair_value(h, d, k, range_m, table, rates_bps, eps, rates, logs):
    """The max-min fair total at candidate ``k``, ``n min(C_0 / n, min_{i>0} C_i)``, plus the
    tie-breaker (see :func:`psi_value`)."""
    links = h.shape[2]
    _rates_and_logs(h, d, k, range_m, table, rates_bps, rates, logs)
    n = links - 1
    least = rates[1]
    for i in range(2, links):
        least = _minimum(least, rates[i])
    return n * _minimum(rates[0] / n, least) + eps * pairwise_sum(logs, 0, links)


@step
def objective_values(q, args, scratch, out):
    """The objective at every relay position ``q`` (m, 2) into ``out`` (m,), the mean CSI and
    distances predicted by the channel's own batch (``mean_csi_grid``). ``args``: the
    objective's :attr:`Objective.args` (the nodes (1, n+1, 2), ``dz2``, the channel's packed
    parameters, the range, the rate table (compiled form, rates), the weights, eps, the kind:
    PSI, FLOW or FAIR); ``scratch``: (h, d, rates, logs), :meth:`Objective.scratch` for at
    least m positions. (The kind is tested once a batch: tested at every point, it made the
    loop several times slower. Compiled on its own, not inlined into the searches, which made
    them slower too.)"""
    nodes, dz2, chan, range_m, table, rates_bps, weights, eps, kind = args
    h, d, rates, logs = scratch
    mean_csi_grid(q, nodes, dz2, chan, h, d)
    if kind == PSI:
        for k in range(q.shape[0]):
            out[k] = psi_value(h, d, k, range_m, table, rates_bps, weights, eps, rates, logs)
    elif kind == FLOW:
        for k in range(q.shape[0]):
            out[k] = flow_value(h, d, k, range_m, table, rates_bps, eps, rates, logs)
    else:
        for k in range(q.shape[0]):
            out[k] = fair_value(h, d, k, range_m, table, rates_bps, eps, rates, logs)


class Objective:
    """The objective at a batch of candidate positions, counting evaluations: weighted psi (the
    default), or the unweighted end-to-end ``flow`` or ``fair``, plus the tie-breaker. The
    channel is predicted for a relay at ``altitude_m`` (default: the scenario's altitude).

    Calling it runs the compiled :func:`objective_values`; :attr:`args` are the arrays and
    numbers the compiled searches pass on to it (``objective_values(q, args, scratch, out)``)."""

    def __init__(
        self,
        ctx: StrategyContext,
        node_xy: np.ndarray,
        weights: np.ndarray,
        eps: float,
        objective: str = "psi",
        altitude_m: float | None = None,
        constants: tuple | None = None,
    ) -> None:
        self.channel = ctx.channel
        self.table = ctx.rate_table
        self.node_xy = np.array(node_xy, dtype=np.float64)
        links = self.links = self.node_xy.shape[0]
        w = np.asarray(weights, dtype=np.float64)
        self.weights = np.ascontiguousarray(w if w.shape == (links,) else np.broadcast_to(w, (links,)))
        self.eps = eps
        self.objective = objective
        self.altitude_m = ctx.channel.relay_altitude_m if altitude_m is None else float(altitude_m)
        self.evals = 0
        chan, range_m, table, rates_bps = constants or Objective.constants(ctx)
        self.args = (
            self.node_xy.reshape(1, links, 2),
            self.channel.dz2_for(self.altitude_m),
            chan,
            range_m,
            table,
            rates_bps,
            self.weights,
            float(eps),
            OBJECTIVES.index(objective),
        )

    @staticmethod
    def constants(ctx: StrategyContext) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
        """What the compiled objective needs of the run, the same at every decision: the
        channel's packed parameters, the range limit, the rate table (compiled form) and its
        rates. A planner computes them once (``constants=``)."""
        table = ctx.rate_table
        rates = np.ascontiguousarray(table.rates_bps, dtype=np.float64)
        return ctx.channel.params, float(ctx.channel.range_m), table.table, rates

    def scratch(self, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The compiled objective's scratch arrays (h, d, rates, logs) for batches of up to ``m``."""
        links = self.links
        return np.empty((m, 1, links)), np.empty((m, 1, links)), np.empty(links), np.empty(links)

    def predict(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(mean CSI, 3-D distance) of every link, shape (m, n+1), for relay positions ``q``
        (m, 2) at the objective's altitude (not counted as evaluations)."""
        return self.channel.predict(np.atleast_2d(q), self.node_xy, self.altitude_m)

    def __call__(self, q: np.ndarray) -> np.ndarray:
        q = np.ascontiguousarray(np.atleast_2d(q), dtype=np.float64)
        out = np.empty(q.shape[0])
        objective_values(q, self.args, self.scratch(q.shape[0]), out)
        self.evals += len(q)
        return out


def clip_to_disk(q: np.ndarray, center: np.ndarray, radius: float) -> np.ndarray:
    """Project points onto the disk of ``radius`` about ``center`` (numpy; :func:`clip_point`
    is the compiled form)."""
    rel = q - center
    r = np.hypot(rel[..., 0], rel[..., 1])
    scale = np.where(r > radius, radius / np.maximum(r, 1e-300), 1.0)
    return center + rel * scale[..., None]


@kernel
def clip_point(x, y, cx, cy, radius):
    """:func:`clip_to_disk` of one point ``(x, y)``, operation for operation (numpy's hypot is
    the C library's, as numba's is)."""
    rx, ry = x - cx, y - cy
    # Clearly inside (hypot is within an ulp of the true length, the squares' sum within a few):
    # no need for the hypot, whose only use there is the comparison.
    if rx * rx + ry * ry < radius * radius * (1.0 - 1e-9):
        return cx + rx * 1.0, cy + ry * 1.0
    r = math.hypot(rx, ry)
    scale = radius / (r if (r > 1e-300 or r != r) else 1e-300) if r > radius else 1.0
    return cx + rx * scale, cy + ry * scale


@kernel
def argmax(a, n):
    """``np.argmax(a[:n])``: the first largest (the first NaN, if any)."""
    best, at = a[0], 0
    if best != best:
        return 0
    for i in range(1, n):
        if not a[i] <= best:
            best, at = a[i], i
            if best != best:
                break
    return at


@kernel
def fly_to_target(t_s, relay_xy, heading, node_xy, links, own, params, info, command):
    """The flight between plans (packed contract): towards the target ``params[0:2]``; the
    current heading once it is (almost) there, within 1 m."""
    dx = params[0] - relay_xy[0]
    dy = params[1] - relay_xy[1]
    if dx * dx + dy * dy < 1.0:
        return heading[0], heading[1]
    return dx, dy


class ModelBasedPlanner(KernelStrategy):
    """Base of the built-in model-based planners: they think slowly and fly fast. The search
    runs in Python as the strategy's replan step (``relaysim.strategy.KernelStrategy.replan``) at
    the first decision and then every ``replan_every_periods`` periods; between plans the
    compiled kernel :func:`fly_to_target` flies towards the target, in both modes (fused mode
    runs it in the compiled loop and stops only for the plans).

    Subclasses implement ``search(objective, center, radius, obs) -> target`` (and may use
    ``self.ctx``, ``self.rng`` and ``self._target``, the previous plan); the objective counts its
    own evaluations.
    """

    name: ClassVar[str] = "planner"
    kernel = fly_to_target
    info_keys = INFO_KEYS
    wall_clock_info: ClassVar[tuple[str, ...]] = ("decision_s",)  # timing: not repeatable (testing.py)

    def __init__(
        self,
        replan_every_periods: int = 100,
        horizon_s: float = 6000.0,
        eps: float = 1e-3,
        objective: str = "psi",
    ) -> None:
        if objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
        self.objective = objective
        self.replan_every_periods = whole(replan_every_periods, "replan_every_periods", 1, MAX_PERIODS)
        self.horizon_s = real(horizon_s, "horizon_s", 0.0, MAX_HORIZON_S)
        if not (eps >= 0 and math.isfinite(eps)):
            raise ValueError(f"eps must be a non-negative number, got {eps}")
        self.eps = float(eps)

    def reset(self, ctx: StrategyContext) -> None:
        self.ctx = ctx
        self.rng = ctx.rng
        self.radius_m = ctx.relay_speed_mps * self.horizon_s
        self._target: np.ndarray | None = None
        self._constants = Objective.constants(ctx)
        super().reset(ctx)

    def setup(self, ctx: StrategyContext) -> np.ndarray:
        return np.full(2, np.nan)  # the target: set by the first plan, before the first decision

    def objective_for(self, obs: Observation) -> Objective:
        """The objective a decision on ``obs`` searches: the latest reported node positions, the
        relay at :func:`prediction_altitude`."""
        altitude = prediction_altitude(self.ctx, obs)
        return Objective(
            self.ctx, obs.node_xy, self.ctx.weights, self.eps, self.objective, altitude, self._constants
        )

    def plan(self, obs: Observation) -> tuple[np.ndarray, int, float]:
        """(target, objective evaluations, objective at target) for this observation."""
        objective = self.objective_for(obs)
        center = np.array(obs.relay_xy, dtype=np.float64)
        target = np.asarray(self.search(objective, center, self.radius_m, obs), dtype=np.float64)
        evals = objective.evals
        value = float(objective(target)[0])
        return target, evals, value

    def search(self, objective: Objective, center: np.ndarray, radius: float, obs: Observation):
        raise NotImplementedError

    def replan(self, obs: Observation) -> None:
        started = time.perf_counter()
        self._target, evals, value = self.plan(obs)
        info = self.info.array
        info[2], info[3], info[4] = evals, time.perf_counter() - started, value
        info[0], info[1] = self._target
        self.params[0], self.params[1] = self._target
