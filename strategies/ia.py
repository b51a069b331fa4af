"""IA: iterative receding-horizon trajectory optimisation with resources fixed (after Li et al.
2018, the paper's ref. [5]).

Plan ``waypoints`` future positions ``q_1..q_N``, one every ``waypoint_dt_s``, each at most
``speed * waypoint_dt_s`` from the one before (``q_0`` is the relay). Mission UAVs are predicted
along their reported motion (constant velocity from their last two reports). Maximise the smooth
rate surrogate ``J = sum_k sum_i w_i log2(1 + h_i(q_k))`` (Shannon rate on the mean CSI; the
range limit is left out because it would make J discontinuous) by projected-gradient ascent with
backtracking, until the relative improvement is below ``tol``; fly towards ``q_1``, re-solve at
the next decision, warm-started from the last plan.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from .planning import MAX_EVALUATIONS, MAX_HORIZON_S, ModelBasedPlanner, Objective, evaluations, real, whole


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
        """Node positions at each waypoint time, shape (N, n+1, 2)."""
        xy = np.array(obs.node_xy, dtype=np.float64)
        t = np.array(obs.csi_time_s, dtype=np.float64)
        vel = np.zeros_like(xy)
        if self._prev is not None:
            pxy, pt = self._prev
            dt = t - pt
            moving = dt > 0
            vel[moving] = (xy[moving] - pxy[moving]) / dt[moving, None]
        self._prev = (xy, t)
        k = np.arange(1, self.waypoints + 1)[:, None, None] * self.waypoint_dt_s
        return xy[None] + vel[None] * (k + (obs.time_s - t)[None, :, None])

    def _surrogate(self, q: np.ndarray, nodes: np.ndarray, objective: Objective):
        """(J, dJ/dq) for waypoints ``q`` (N, 2) and predicted nodes (N, n+1, 2), the relay at
        the objective's altitude (its current one)."""
        h, dh = self.ctx.channel.mean_csi_grad(q, nodes, objective.altitude_m)  # h, dh/dq
        w = objective.weights
        objective.evals += len(q)
        value = float((w * np.log2(1.0 + h)).sum())
        grad = ((w / (math.log(2.0) * (1.0 + h)))[..., None] * dh).sum(axis=1)
        return value, grad

    def _project(self, q: np.ndarray, start: np.ndarray, step: float) -> np.ndarray:
        out = q.copy()
        prev = start
        for k in range(len(out)):
            delta = out[k] - prev
            norm = math.hypot(delta[0], delta[1])
            if norm > step:
                out[k] = prev + delta * (step / norm)
            prev = out[k]
        return out

    def search(self, objective: Objective, center: np.ndarray, radius: float, obs) -> np.ndarray:
        step = self.ctx.relay_speed_mps * self.waypoint_dt_s
        nodes = self._predict(obs)
        if self.trajectory is None:
            heading = np.asarray(obs.heading, dtype=np.float64)
            q = center + step * np.arange(1, self.waypoints + 1)[:, None] * heading
        else:
            q = np.vstack([self.trajectory[1:], self.trajectory[-1:]])
        q = self._project(q, center, step)
        value, grad = self._surrogate(q, nodes, objective)
        lr = step
        for _ in range(self.max_iterations):
            norms = np.maximum(np.hypot(grad[:, 0], grad[:, 1]), 1e-300)[:, None]
            trial = self._project(q + lr * grad / norms, center, step)
            t_value, t_grad = self._surrogate(trial, nodes, objective)
            if t_value > value:
                gain = (t_value - value) / max(abs(value), 1e-12)
                q, value, grad = trial, t_value, t_grad
                if gain < self.tol:
                    break
            else:
                lr /= 2.0
                if lr < 1e-3:
                    break
        self.trajectory = q
        return q[0]
