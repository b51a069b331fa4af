"""RUSA: recursive uniform search (after Alsharoa et al. 2018, the paper's ref. [4]).

A G x G grid over the search box (the square around the reachable disk); keep the best point,
shrink the box by ``shrink`` around it and repeat until the box is smaller than ``min_size_m`` or
``rounds`` are done. Points outside the reachable disk are projected onto it.

The whole search runs compiled (:func:`uniform_search`), operation for operation as the numpy
search did (the grid's ticks as ``np.linspace`` computes them).
"""

from __future__ import annotations

import math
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
    evaluations,
    objective_values,
    whole,
)


@kernel
def linspace_into(start, stop, out):
    """``np.linspace(start, stop, len(out))`` (at least 2 points) into ``out``, as numpy computes
    it: ``j * step + start`` with ``step = (stop - start) / (num - 1)`` (``j / (num - 1) * delta``
    when that step is 0), the last point ``stop`` itself."""
    num = out.shape[0]
    div = num - 1
    delta = stop - start
    step = delta / div
    for j in range(num):
        out[j] = (j / div * delta if step == 0 else j * step) + start
    out[num - 1] = stop


@kernel
def uniform_search(center, radius, grid, shrink, min_size, rounds, args, scratch):
    """The recursive uniform search from ``center`` (module docstring): returns (best x, best
    y, objective evaluations). ``args``, ``scratch``: the objective's, for batches of grid^2."""
    cx, cy = center[0], center[1]
    ticks = np.empty(grid)
    q = np.empty((grid * grid, 2))
    f = np.empty(grid * grid)
    q[0, 0], q[0, 1] = cx, cy
    objective_values(q[:1], args, scratch, f)
    best_x, best_y, best_f = cx, cy, f[0]
    evals = 1
    half = radius
    for _ in range(rounds):
        linspace_into(-half, half, ticks)
        for a in range(grid):  # the meshgrid's rows: y = best_y + ticks[a]; columns: x
            for b in range(grid):
                k = a * grid + b
                q[k, 0], q[k, 1] = clip_point(best_x + ticks[b], best_y + ticks[a], cx, cy, radius)
        objective_values(q, args, scratch, f)
        evals += grid * grid
        i = argmax(f, grid * grid)
        if f[i] > best_f:
            best_x, best_y, best_f = q[i, 0], q[i, 1], f[i]
        half *= shrink
        if 2 * half < min_size:
            break
    return best_x, best_y, evals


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
        x, y, evals = uniform_search(
            np.ascontiguousarray(center, dtype=np.float64), float(radius), self.grid, float(self.shrink),
            self.min_size_m, self.rounds, objective.args, objective.scratch(self.grid * self.grid),
        )  # fmt: skip
        objective.evals += evals
        return np.array([x, y])
