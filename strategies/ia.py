"""IA: iterative receding-horizon trajectory optimisation with resources fixed (after Li et al.
2018, the paper's ref. [5]).

Plan ``waypoints`` future positions ``q_1..q_N``, one every ``waypoint_dt_s``, each at most
``speed * waypoint_dt_s`` from the one before (``q_0`` is the relay). Mission UAVs are predicted
along their reported motion (constant velocity from their last two reports). Maximise the smooth
rate surrogate ``J = sum_k sum_i w_i log2(1 + h_i(q_k))`` (Shannon rate on the mean CSI; the
range limit is left out because it would make J discontinuous) by projected-gradient ascent with
backtracking, until the relative improvement is below ``tol``; fly towards ``q_1``, re-solve at
the next decision, warm-started from the last plan.

The first guess is numpy; the nodes' prediction (:func:`predict_nodes`) and the ascent
(projection, surrogate and gradient by the channel's ``mean_csi_grad``, the step search) run
compiled (:func:`ascend`), operation for operation as the numpy search did: the sums in numpy's order,
the projection's lengths by CPython's ``math.hypot`` (:func:`py_hypot`), the gradient's by the C
library's, as ``np.hypot``. The surrogate's ``log2`` is the C library's (see
``relaysim_strategies.planning``).
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from relaysim.channel import mean_csi_grad
from relaysim.compiled import kernel

from .planning import (
    MAX_EVALUATIONS,
    MAX_HORIZON_S,
    ModelBasedPlanner,
    Objective,
    evaluations,
    pairwise_sum,
    real,
    whole,
)

LN2 = math.log(2.0)
#: The smallest positive normal double (C's DBL_MIN).
DBL_MIN = 2.2250738585072014e-308


@kernel
def _two_product(a, b):
    """(a b rounded, its exact error): Dekker's product with Veltkamp's split (Ogita, Rump and
    Oishi 2005, algorithm 3.3), the same pair ``fma`` gives."""
    x = a * b
    t = 134217729.0 * a  # 2^27 + 1
    a1 = t - (t - a)
    a2 = a - a1
    t = 134217729.0 * b
    b1 = t - (t - b)
    b2 = b - b1
    return x, a2 * b2 - (((x - a1 * b1) - a2 * b1) - a1 * b2)


@kernel
def _fast_sum(a, b):
    """(a + b rounded, its exact error), for ``|a| >= |b|``."""
    x = a + b
    return x, (a - x) + b


@kernel
def py_hypot(x, y):
    """CPython's ``math.hypot(x, y)`` (Modules/mathmodule.c, ``vector_norm``: scaled squares as
    exact products, a compensated sum and one differential correction), which is not the C
    library's ``hypot``."""
    ax, ay = abs(x), abs(y)
    found_nan = ax != ax or ay != ay
    big = 0.0
    if ax > big:
        big = ax
    if ay > big:
        big = ay
    if math.isinf(big):
        return big
    if found_nan:
        return math.nan
    if big == 0.0:
        return big
    mult = 1.0
    e = math.frexp(big)[1]
    if e < -1023:  # subnormal: scale to normals first
        ax, ay, big, mult = ax / DBL_MIN, ay / DBL_MIN, big / DBL_MIN, DBL_MIN
        e = math.frexp(big)[1]
    scale = math.ldexp(1.0, -e)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for v in (ax, ay):
        hi, lo = _two_product(v * scale, v * scale)
        csum, s_lo = _fast_sum(csum, hi)
        frac1 += lo
        frac2 += s_lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _two_product(-h, h)
    csum, s_lo = _fast_sum(csum, hi)
    frac1 += lo
    frac2 += s_lo
    r = csum - 1.0 + (frac1 + frac2)
    h += r / (2.0 * h)
    return mult * (h / scale)


@kernel
def predict_nodes(xy, t, prev_xy, prev_t, has_prev, time_s, dt_s, out):
    """Where the nodes will be at each waypoint time: node i, last reported at ``xy[i]`` at
    ``t[i]``, at constant velocity from its previous report (``prev_xy``, ``prev_t``; none when
    that report is not newer, or without ``has_prev``) ``dt_s`` x (j + 1) seconds after
    ``time_s``, into ``out`` (N, n+1, 2)."""
    for i in range(xy.shape[0]):
        vx, vy = 0.0, 0.0
        if has_prev:
            dt = t[i] - prev_t[i]
            if dt > 0:
                vx, vy = (xy[i, 0] - prev_xy[i, 0]) / dt, (xy[i, 1] - prev_xy[i, 1]) / dt
        lag = time_s - t[i]
        for j in range(out.shape[0]):
            ahead = (j + 1) * dt_s + lag
            out[j, i, 0] = xy[i, 0] + vx * ahead
            out[j, i, 1] = xy[i, 1] + vy * ahead


@kernel
def project(q, start_x, start_y, step, out):
    """The waypoints ``q`` (N, 2) into ``out`` with each at most ``step`` from the one before
    (the first from the start): a longer hop is shortened along its direction."""
    px, py = start_x, start_y
    for k in range(q.shape[0]):
        dx, dy = q[k, 0] - px, q[k, 1] - py
        norm = py_hypot(dx, dy)
        if norm > step:
            out[k, 0], out[k, 1] = px + dx * (step / norm), py + dy * (step / norm)
        else:
            out[k, 0], out[k, 1] = q[k, 0], q[k, 1]
        px, py = out[k, 0], out[k, 1]


@kernel
def surrogate(q, nodes, dz2, chan, weights, h, dh, terms, grad):
    """The smooth surrogate ``J = sum_k sum_i w_i log2(1 + h_i(q_k))`` and its gradient in each
    waypoint into ``grad`` (N, 2), from the channel's ``mean_csi_grad`` (``h`` (N, n+1), ``dh``
    (N, n+1, 2), ``terms`` (N (n+1),) scratch); the sums in numpy's order (J pairwise over
    every term, the gradient in turn over the links)."""
    mean_csi_grad(q, nodes, dz2, chan, h, dh)
    links = h.shape[1]
    for k in range(q.shape[0]):
        gx, gy = 0.0, 0.0
        for i in range(links):
            terms[k * links + i] = weights[i] * math.log2(1.0 + h[k, i])
            c = weights[i] / (LN2 * (1.0 + h[k, i]))
            gx += c * dh[k, i, 0]
            gy += c * dh[k, i, 1]
        grad[k, 0], grad[k, 1] = gx, gy
    return pairwise_sum(terms, 0, q.shape[0] * links)


@kernel
def ascend(q, start_x, start_y, step, tol, max_iterations, nodes, dz2, chan, weights):
    """Projected-gradient ascent of the surrogate from the first guess ``q`` (module docstring):
    returns (the plan (N, 2), surrogate evaluations)."""
    n, links = q.shape[0], nodes.shape[1]
    h = np.empty((n, links))
    dh = np.empty((n, links, 2))
    terms = np.empty(n * links)
    x = np.empty((n, 2))
    grad = np.empty((n, 2))
    moved = np.empty((n, 2))
    trial = np.empty((n, 2))
    t_grad = np.empty((n, 2))
    project(q, start_x, start_y, step, x)
    value = surrogate(x, nodes, dz2, chan, weights, h, dh, terms, grad)
    evals = n
    lr = step
    for _ in range(max_iterations):
        for k in range(n):
            norm = math.hypot(grad[k, 0], grad[k, 1])
            norm = norm if (norm > 1e-300 or norm != norm) else 1e-300
            moved[k, 0] = x[k, 0] + lr * grad[k, 0] / norm
            moved[k, 1] = x[k, 1] + lr * grad[k, 1] / norm
        project(moved, start_x, start_y, step, trial)
        t_value = surrogate(trial, nodes, dz2, chan, weights, h, dh, terms, t_grad)
        evals += n
        if t_value > value:
            size = abs(value)
            gain = (t_value - value) / (1e-12 if size < 1e-12 else size)
            x, trial = trial, x
            grad, t_grad = t_grad, grad
            value = t_value
            if gain < tol:
                break
        else:
            lr /= 2.0
            if lr < 1e-3:
                break
    return x, evals


class Ia(ModelBasedPlanner):
    """Receding-horizon waypoints by projected-gradient ascent on a smooth rate surrogate."""

    name: ClassVar[str] = "ia"

    def __init__(
        self,
        waypoints: int = 8,
        waypoint_dt_s: float = 100.0,
        tol: float = 1e-6,
        max_iterations: int = 100,
        **kw,
    ) -> None:
        super().__init__(**kw)
        # Each iteration projects the waypoints one by one (in Python) and holds (waypoints, n+1, 2).
        waypoints = whole(waypoints, "waypoints", 1, 1000)
        max_iterations = whole(max_iterations, "max_iterations", 1, MAX_EVALUATIONS)
        evaluations("ia", waypoints * (max_iterations + 1), "waypoints x (max_iterations + 1)")
        waypoint_dt_s = real(waypoint_dt_s, "waypoint_dt_s", 0.0, MAX_HORIZON_S)
        if not (tol > 0 and math.isfinite(tol)):
            raise ValueError(f"tol must be a positive number, got {tol}")
        self.waypoints, self.waypoint_dt_s = waypoints, float(waypoint_dt_s)
        self.tol, self.max_iterations = float(tol), max_iterations

    def reset(self, ctx) -> None:
        super().reset(ctx)
        self.trajectory: np.ndarray | None = None  # the latest plan, (waypoints, 2)
        self._prev: tuple[np.ndarray, np.ndarray] | None = None

    def _predict(self, obs) -> np.ndarray:
        """Node positions at each waypoint time, shape (N, n+1, 2): :func:`predict_nodes` from
        this observation's reports and the previous one's."""
        xy = np.array(obs.node_xy, dtype=np.float64)
        t = np.array(obs.csi_time_s, dtype=np.float64)
        out = np.empty((self.waypoints, *xy.shape))
        pxy, pt = self._prev if self._prev is not None else (xy, t)
        predict_nodes(xy, t, pxy, pt, self._prev is not None, float(obs.time_s), self.waypoint_dt_s, out)
        self._prev = (xy, t)
        return out

    def _surrogate(self, q: np.ndarray, nodes: np.ndarray, objective: Objective):
        """(J, dJ/dq) for waypoints ``q`` (N, 2) and predicted nodes (N, n+1, 2), the relay at
        the objective's altitude (its current one): the compiled :func:`surrogate`."""
        q = np.ascontiguousarray(q, dtype=np.float64)
        nodes = np.ascontiguousarray(nodes, dtype=np.float64)
        n, links = nodes.shape[:2]
        grad = np.empty((n, 2))
        channel = self.ctx.channel
        value = surrogate(
            q, nodes, channel.dz2_for(objective.altitude_m), channel.params, objective.weights,
            np.empty((n, links)), np.empty((n, links, 2)), np.empty(n * links), grad,
        )  # fmt: skip
        objective.evals += len(q)
        return float(value), grad

    def search(self, objective: Objective, center: np.ndarray, radius: float, obs) -> np.ndarray:
        step = self.ctx.relay_speed_mps * self.waypoint_dt_s
        nodes = self._predict(obs)
        if self.trajectory is None:
            heading = np.asarray(obs.heading, dtype=np.float64)
            q = center + step * np.arange(1, self.waypoints + 1)[:, None] * heading
        else:
            q = np.vstack([self.trajectory[1:], self.trajectory[-1:]])
        channel = self.ctx.channel
        q, evals = ascend(
            np.ascontiguousarray(q, dtype=np.float64), float(center[0]), float(center[1]), float(step),
            self.tol, self.max_iterations, nodes, channel.dz2_for(objective.altitude_m), channel.params,
            objective.weights,
        )  # fmt: skip
        objective.evals += evals
        self.trajectory = q
        return q[0]
