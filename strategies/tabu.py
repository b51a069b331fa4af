"""TSBA: Tabu-search positioning (after Rahman & Cho 2018, the paper's ref. [11]).

From the current position, evaluate the 8 neighbours at distance ``step`` (N, NE, E, ...); move
to the best neighbour that is not tabu, or to a tabu one if it beats the best so far
(aspiration). Visited positions, snapped to a grid of ``step``, stay tabu for ``tabu_size``
moves. After ``patience`` moves without improvement the step halves, down to ``min_step_m``;
the search stops after ``iterations`` moves or when the step cannot shrink further. With
``require_range``, candidates that leave any node beyond the range limit D are rejected.
"""

from __future__ import annotations

from collections import deque
from typing import ClassVar

import numpy as np

from .planning import ModelBasedPlanner, Objective, clip_to_disk, real, whole

#: The longest first step: half the Earth's circumference.
MAX_STEP_M = 2e7
_DIRS = np.array([(np.cos(a), np.sin(a)) for a in np.arange(8) * np.pi / 4])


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

    def _score(self, objective: Objective, q: np.ndarray) -> np.ndarray:
        f = objective(q)
        if self.require_range:
            d = objective.predict(q)[1]
            f = np.where((d <= objective.channel.range_m).all(axis=1), f, -np.inf)
        return f

    def search(self, objective: Objective, center: np.ndarray, radius: float, obs) -> np.ndarray:
        step = self.step_m
        x = center.copy()
        best, best_f = x.copy(), float(self._score(objective, x[None])[0])
        tabu: deque = deque(maxlen=self.tabu_size)
        tabu.append(self._cell(x, step))
        stale = 0
        for _ in range(self.iterations):
            cand = clip_to_disk(x + step * _DIRS, center, radius)
            f = self._score(objective, cand)
            order = np.argsort(-f, kind="stable")
            moved = False
            for i in order:
                cell = self._cell(cand[i], step)
                if cell not in tabu or f[i] > best_f:  # aspiration
                    x = cand[i]
                    tabu.append(cell)
                    moved = True
                    break
            if moved and f[i] > best_f:
                best, best_f, stale = x.copy(), float(f[i]), 0
            else:
                stale += 1
            if stale >= self.patience:
                if step / 2 < self.min_step_m:
                    break
                step /= 2
                stale = 0
                x = best.copy()
        return best

    @staticmethod
    def _cell(q: np.ndarray, step: float) -> tuple[int, int]:
        return int(np.floor(q[0] / step + 0.5)), int(np.floor(q[1] / step + 0.5))
