"""PSO: particle-swarm search for the relay's target position (refs. [9], [10] of the paper).

Constriction-coefficient PSO (Clerc & Kennedy 2002): inertia w = 0.7298, c1 = c2 = 1.4962,
velocities clamped to ``vmax_fraction`` of the search diameter, particles kept inside the
reachable disk. The swarm starts uniformly in the disk, with one particle on the last target,
and is drawn from the strategy's own generator, so a seed reproduces the search.

The swarm's start and every random number are drawn in Python, in the order the numpy search
drew them (the iterations' ``r1, r2`` in chunks: one draw of ``k x 2m`` numbers is ``k`` pairs of
draws of ``m``); the iterations (velocity, position, objective, bests) run in the compiled
:func:`swarm_iterations`.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from relaysim.compiled import kernel

from .planning import (
    MAX_BATCH,
    MAX_EVALUATIONS,
    ModelBasedPlanner,
    Objective,
    argmax,
    clip_point,
    clip_to_disk,
    evaluations,
    objective_values,
    whole,
)

#: At most this many random numbers are drawn (and held) at once: the iterations' r1, r2 come in
#: chunks of whole iterations.
DRAW_CHUNK = 1 << 16


@kernel
def swarm_iterations(x, v, best_x, best_f, g, draws, center, radius, vmax, inertia, c1, c2, f, args, scratch):
    """Run ``len(draws)`` PSO iterations in place (``draws[j]``: iteration j's ``r1``, ``r2``,
    each (m,)) from the swarm ``x``, ``v`` (m, 2), the particles' bests and the best particle
    ``g``; returns the new ``g``. Each iteration, as the numpy search computed it::

        v = inertia v + c1 r1 (best_x - x) + c2 r2 (best_x[g] - x), clipped to [-vmax, vmax]
        x = clip_to_disk(x + v);  f = objective(x);  bests where f > best_f;  g = argmax(best_f)

    ``args`` and ``scratch`` are the objective's (``Objective.args``, ``Objective.scratch``)."""
    m = x.shape[0]
    cx, cy = center[0], center[1]
    for j in range(draws.shape[0]):
        gx, gy = best_x[g, 0], best_x[g, 1]
        for p in range(m):
            a1 = c1 * draws[j, 0, p]
            a2 = c2 * draws[j, 1, p]
            for c in range(2):
                w = (
                    inertia * v[p, c]
                    + a1 * (best_x[p, c] - x[p, c])
                    + a2 * ((gx if c == 0 else gy) - x[p, c])
                )
                v[p, c] = -vmax if w < -vmax else (vmax if w > vmax else w)
            x[p, 0], x[p, 1] = clip_point(x[p, 0] + v[p, 0], x[p, 1] + v[p, 1], cx, cy, radius)
        objective_values(x, args, scratch, f)
        for p in range(m):
            if f[p] > best_f[p]:
                best_x[p, 0], best_x[p, 1] = x[p, 0], x[p, 1]
                best_f[p] = f[p]
        g = argmax(best_f, m)
    return g


class Pso(ModelBasedPlanner):
    """Particle swarm over 2-D targets in the reachable disk (constriction coefficients)."""

    name: ClassVar[str] = "pso"

    def __init__(
        self,
        particles: int = 30,
        iterations: int = 60,
        inertia: float = 0.7298,
        c1: float = 1.4962,
        c2: float = 1.4962,
        vmax_fraction: float = 0.2,
        **kw,
    ) -> None:
        super().__init__(**kw)
        particles = whole(particles, "particles", 2, MAX_BATCH)
        iterations = whole(iterations, "iterations", 1, MAX_EVALUATIONS)
        evaluations("pso", particles * (iterations + 1), "particles x (iterations + 1)")
        if not 0 < vmax_fraction <= 1:
            raise ValueError(f"vmax_fraction must be in (0, 1], got {vmax_fraction}")
        self.particles, self.iterations = particles, iterations
        self.inertia, self.c1, self.c2, self.vmax_fraction = inertia, c1, c2, vmax_fraction

    def search(self, objective: Objective, center: np.ndarray, radius: float, obs) -> np.ndarray:
        rng = self.rng
        m = self.particles
        r = radius * np.sqrt(rng.random(m))
        a = rng.uniform(0.0, 2.0 * np.pi, m)
        x = center + np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
        if self._target is not None:
            x[0] = clip_to_disk(self._target, center, radius)
        vmax = self.vmax_fraction * 2.0 * radius
        v = rng.uniform(-vmax, vmax, (m, 2))
        f = objective(x)
        best_x, best_f = x.copy(), f.copy()
        g = int(np.argmax(f))
        scratch = objective.scratch(m)
        chunk = max(1, DRAW_CHUNK // (2 * m))
        done = 0
        while done < self.iterations:
            k = min(chunk, self.iterations - done)
            draws = rng.random((k, 2, m))  # per iteration: r1 then r2, as two draws of m
            g = swarm_iterations(
                x, v, best_x, best_f, g, draws, center, radius, vmax,
                self.inertia, self.c1, self.c2, f, objective.args, scratch,
            )  # fmt: skip
            done += k
        objective.evals += m * self.iterations
        return best_x[g]
