"""RUSA: recursive uniform search (after Alsharoa et al. 2018, the paper's ref. [4]).

A G x G grid over the search box (the square around the reachable disk); keep the best point,
shrink the box by ``shrink`` around it and repeat until the box is smaller than ``min_size_m`` or
``rounds`` are done. Points outside the reachable disk are projected onto it.
"""

from __future__ import annotations

import math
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


class Rusa(ModelBasedPlanner):
    """Recursive uniform grid search with a shrinking box."""

    name: ClassVar[str] = "rusa"

    def __init__(
        self, grid: int = 9, shrink: float = 0.5, min_size_m: float = 50.0, rounds: int = 12, **kw
    ) -> None:
        super().__init__(**kw)
        grid = whole(grid, "grid", 2, math.isqrt(MAX_BATCH))  # grid^2 points a round
        if not 0 < shrink < 1:
            raise ValueError(f"shrink must be in (0, 1), got {shrink}")
        rounds = whole(rounds, "rounds", 1, MAX_EVALUATIONS)
        evaluations("rusa", grid * grid * rounds, "grid^2 x rounds")
        if not (min_size_m > 0 and math.isfinite(min_size_m)):
            raise ValueError(f"min_size_m must be a positive number, got {min_size_m}")
        self.grid, self.shrink, self.min_size_m, self.rounds = grid, shrink, float(min_size_m), rounds

    def search(self, objective: Objective, center: np.ndarray, radius: float, obs) -> np.ndarray:
        best = center.copy()
        half = radius
        best_f = float(objective(best)[0])
        for _ in range(self.rounds):
            ticks = np.linspace(-half, half, self.grid)
            gx, gy = np.meshgrid(best[0] + ticks, best[1] + ticks)
            q = clip_to_disk(np.stack([gx.ravel(), gy.ravel()], axis=1), center, radius)
            f = objective(q)
            i = int(np.argmax(f))
            if f[i] > best_f:
                best, best_f = q[i], float(f[i])
            half *= self.shrink
            if 2 * half < self.min_size_m:
                break
        return best
