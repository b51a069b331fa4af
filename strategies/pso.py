"""PSO: particle-swarm search for the relay's target position (refs. [9], [10] of the paper).

Constriction-coefficient PSO (Clerc & Kennedy 2002): inertia w = 0.7298, c1 = c2 = 1.4962,
velocities clamped to ``vmax_fraction`` of the search diameter, particles kept inside the
reachable disk. The swarm starts uniformly in the disk, with one particle on the last target,
and is drawn from the strategy's own generator, so a seed reproduces the search.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from .planning import (
    MAX_BATCH,
    MAX_EVALUATIONS,
    ModelBasedPlanner,
    Objective,
    clip_to_disk,
    evaluations,
    whole,
)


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
        for _ in range(self.iterations):
            r1, r2 = rng.random((m, 1)), rng.random((m, 1))
            v = self.inertia * v + self.c1 * r1 * (best_x - x) + self.c2 * r2 * (best_x[g] - x)
            v = np.clip(v, -vmax, vmax)
            x = clip_to_disk(x + v, center, radius)
            f = objective(x)
            better = f > best_f
            best_x[better], best_f[better] = x[better], f[better]
            g = int(np.argmax(best_f))
        return best_x[g]
