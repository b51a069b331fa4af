"""TSBA: Tabu-search positioning (after Rahman & Cho 2018, the paper's ref. [11]).

From the current position, evaluate the 8 neighbours at distance ``step`` (N, NE, E, ...); move
to the best neighbour that is not tabu, or to a tabu one if it beats the best so far
(aspiration). Visited positions, snapped to a grid of ``step``, stay tabu for ``tabu_size``
moves. After ``patience`` moves without improvement the step halves, down to ``min_step_m``;
the search stops after ``iterations`` moves or when the step cannot shrink further. With
``require_range``, candidates that leave any node beyond the range limit D are rejected.

The whole search runs compiled (:func:`tabu_search`), operation for operation as the numpy
search did (the moves ordered by a stable sort of the scores, best first).
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from relaysim.compiled import kernel

from .planning import ModelBasedPlanner, Objective, clip_point, objective_values, real, whole

#: The longest first step: half the Earth's circumference.
MAX_STEP_M = 2e7
_DIRS = np.array([(np.cos(a), np.sin(a)) for a in np.arange(8) * np.pi / 4])


@kernel
def _precedes(a, b):
    """Whether score ``a`` sorts before ``b``, best first, NaN last (numpy's order of ``-f``)."""
    return -a < -b or (b != b and a == a)


@kernel
def _cell(x, y, step):
    """The tabu cell of ``(x, y)``: its position snapped to the grid of ``step`` (whole numbers,
    kept as floats)."""
    return np.floor(x / step + 0.5), np.floor(y / step + 0.5)


@kernel
def _score(q, args, scratch, require_range, range_m, f):
    """The objective at the candidates ``q`` into ``f``; with ``require_range``, -inf where a
    node is beyond the range limit (or has no signal: beyond a round Earth's horizon)."""
    objective_values(q, args, scratch, f)
    h, d = scratch[0], scratch[1]
    if require_range:
        for k in range(q.shape[0]):
            for i in range(d.shape[2]):
                if not (d[k, 0, i] <= range_m and h[k, 0, i] > 0.0):
                    f[k] = -math.inf
                    break


@kernel
def tabu_search(
    center, radius, step, min_step, tabu_size, iterations, patience, require_range, dirs, args, scratch
):
    """The tabu search from ``center`` (module docstring): returns (best x, best y, objective
    evaluations). ``args``, ``scratch``: the objective's, for batches of 8."""
    range_m = args[3]
    cx, cy = center[0], center[1]
    q = np.empty((1, 2))
    cand = np.empty((8, 2))
    f = np.empty(8)
    order = np.empty(8, dtype=np.int64)
    cells = np.empty((tabu_size, 2))  # a ring: the latest tabu_size cells
    q[0, 0], q[0, 1] = cx, cy
    _score(q, args, scratch, require_range, range_m, f)
    x, y = cx, cy
    best_x, best_y, best_f = x, y, f[0]
    evals = 1
    cells[0, 0], cells[0, 1] = _cell(x, y, step)
    added = 1
    stale = 0
    for _ in range(iterations):
        for j in range(8):
            cand[j, 0], cand[j, 1] = clip_point(x + step * dirs[j, 0], y + step * dirs[j, 1], cx, cy, radius)
        _score(cand, args, scratch, require_range, range_m, f)
        evals += 8
        for j in range(8):  # stable insertion sort, best first
            k = j
            while k > 0 and _precedes(f[j], f[order[k - 1]]):
                order[k] = order[k - 1]
                k -= 1
            order[k] = j
        moved = False
        i = 0
        for j in range(8):
            i = order[j]
            kx, ky = _cell(cand[i, 0], cand[i, 1], step)
            tabu = False
            for t in range(min(added, tabu_size)):
                if cells[t, 0] == kx and cells[t, 1] == ky:
                    tabu = True
                    break
            if not tabu or f[i] > best_f:  # aspiration
                x, y = cand[i, 0], cand[i, 1]
                cells[added % tabu_size, 0], cells[added % tabu_size, 1] = kx, ky
                added += 1
                moved = True
                break
        if moved and f[i] > best_f:
            best_x, best_y, best_f, stale = x, y, f[i], 0
        else:
            stale += 1
        if stale >= patience:
            if step / 2 < min_step:
                break
            step /= 2
            stale = 0
            x, y = best_x, best_y
    return best_x, best_y, evals


class Tabu(ModelBasedPlanner):
    """Tabu search over 8-neighbour moves with a halving step and aspiration."""

    name: ClassVar[str] = "tabu"

    def __init__(
        self,
        step_m: float = 20000.0,
        min_step_m: float = 50.0,
        tabu_size: int = 20,
        iterations: int = 200,
        patience: int = 5,
        require_range: bool = False,
        **kw,
    ) -> None:
        super().__init__(**kw)
        step_m = real(step_m, "step_m", 0.0, MAX_STEP_M)
        if not (step_m > min_step_m > 0):
            raise ValueError(f"need step_m > min_step_m > 0, got {step_m}, {min_step_m}")
        # Each move compares its candidates with every tabu cell: tabu_size x 8 x iterations.
        tabu_size = whole(tabu_size, "tabu_size", 1, 1000)
        iterations = whole(iterations, "iterations", 1, 100_000)
        patience = whole(patience, "patience", 1, 100_000)
        self.step_m, self.min_step_m = float(step_m), float(min_step_m)
        self.tabu_size, self.iterations, self.patience = tabu_size, iterations, patience
        self.require_range = bool(require_range)

    def search(self, objective: Objective, center: np.ndarray, radius: float, obs) -> np.ndarray:
        x, y, evals = tabu_search(
            np.ascontiguousarray(center, dtype=np.float64), float(radius), self.step_m, self.min_step_m,
            self.tabu_size, self.iterations, self.patience, self.require_range, _DIRS,
            objective.args, objective.scratch(8),
        )  # fmt: skip
        objective.evals += evals
        return np.array([x, y])
