"""The search for the best static orbit centre, shared by ``static-best`` and ``learn-static``.

Both maximise the time average, over a set of node positions ``node_xy`` (T, n+1, 2), of the
objective on a mean channel (no fading),

    J(q) = mean_t  M(C(h_0(q, t)), ..., C(h_n(q, t))),   M = psi | flow | fair (docs/model.md)

``static-best`` with the scenario's channel and the oracle's positions over the whole run,
``learn-static`` with a channel law fitted to the reports and the positions it has kept. The
channel is any :class:`relaysim.channel.ChannelModel` (the scenario's or one built from fitted
parameters); :func:`time_average` is J for it, :func:`search_center` the search: a coarse grid
over the box holding every position (and the extra points given), then Nelder-Mead (scipy)
from the best three grid points (``starts``) on J plus a small continuous tie-breaker (J is piecewise
constant), never worse than the best grid point.

:class:`PowerLawAverage` is the same J, compiled, for a planner that searches many times a run
(``learn-static`` replans every few minutes): with ``h = snr_ref (d_ref / d)^alpha`` a mode
works where ``h`` reaches its lower bound, that is within a *reach* ``d_ref (snr_ref /
bound)^(1/alpha)``, so each link's rate is found by comparing its squared 3-D distance with
each mode's squared reach (and D's): no power or square root per link. It equals
:func:`time_average` except where rounding puts a distance on the other side of a mode's
boundary (tests/test_learn_static.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.optimize import minimize

from relaysim.channel import ChannelModel
from relaysim.compiled import step
from relaysim.rates import RateTable

from .planning import OBJECTIVES, metric

#: Candidate centres are evaluated MAX_CHUNK distances at a time (16 MB an array; one
#: candidate's at a time when that is more).
MAX_CHUNK = 2_000_000


def time_average(
    model: ChannelModel,
    table: RateTable,
    objective: str,
    q: np.ndarray,
    node_xy: np.ndarray,
    altitude_m: float,
) -> np.ndarray:
    """J at candidate centres ``q`` (m, 2) over node positions ``node_xy`` (T, n+1, 2) with the
    channel ``model`` (its range limit D included) and the rate ``table``, the relay at
    ``altitude_m``: shape (m,)."""
    h, d = model.predict(q, node_xy, altitude_m)  # (m, T, n+1)
    rates = table.rate(h) * (d <= model.range_m)
    return metric(rates, objective).mean(axis=1)


#: The objectives' codes in the compiled J (``OBJECTIVES``' order).
PSI, FLOW, FAIR = range(3)


@step
def power_law_j(
    q: np.ndarray,  # (m, 2) candidate centres
    nodes: np.ndarray,  # (T, n+1, 2) node positions
    dz2: np.ndarray,  # (n+1,) squared altitude differences
    reach2: np.ndarray,  # (modes,) squared reach of each mode (inf for mode 0)
    rates: np.ndarray,  # (modes,) each mode's rate
    range2: float,  # D squared
    objective: int,  # PSI, FLOW or FAIR
    out: np.ndarray,  # (m,) J
) -> None:
    """J at each centre: the mean over the T position sets of the objective of the links'
    rates, each link's mode the number of modes after the first whose reach it is within."""
    links, modes, count = nodes.shape[1], reach2.shape[0], nodes.shape[0]
    n = links - 1
    for k in range(q.shape[0]):
        x, y = q[k, 0], q[k, 1]
        total = 0.0
        for t in range(count):
            c0 = 0.0
            uav_sum = 0.0
            uav_min = math.inf
            for i in range(links):
                dx = nodes[t, i, 0] - x
                dy = nodes[t, i, 1] - y
                d2 = dx * dx + dy * dy + dz2[i]
                r = 0.0
                if d2 <= range2:
                    m = 0
                    for j in range(1, modes):
                        m += d2 <= reach2[j]
                    r = rates[m]
                if i == 0:
                    c0 = r
                else:
                    uav_sum += r
                    uav_min = min(uav_min, r)
            if objective == PSI:
                total += c0 + uav_sum
            elif objective == FLOW:
                total += min(c0, uav_sum)
            else:
                total += n * min(c0 / n, uav_min)
        out[k] = total / count


class PowerLawAverage:
    """J (:func:`time_average`) at centres for a power-law channel ``model`` and rate ``table``,
    the relay at ``altitude_m``, compiled (:func:`power_law_j`): call it with ``(q, node_xy)``."""

    def __init__(self, model: ChannelModel, table: RateTable, objective: str, altitude_m: float) -> None:
        bounds = np.asarray(table.lower_bounds, dtype=np.float64)
        with np.errstate(divide="ignore"):
            reach = model.d_ref_m * (model.snr_ref / bounds) ** (1.0 / model.path_loss_exponent)
        self.reach2 = np.ascontiguousarray(reach * reach)
        self.reach2[0] = math.inf  # the first mode works anywhere within D
        self.rates = np.ascontiguousarray(table.rates_bps, dtype=np.float64)
        self.range2 = float(model.range_m) ** 2
        self.dz2 = model.dz2_for(altitude_m)
        self.objective = OBJECTIVES.index(objective)

    def __call__(self, q: np.ndarray, node_xy: np.ndarray) -> np.ndarray:
        q = np.ascontiguousarray(q, dtype=np.float64)
        out = np.empty(q.shape[0])
        nodes = np.ascontiguousarray(node_xy, dtype=np.float64)
        power_law_j(q, nodes, self.dz2, self.reach2, self.rates, self.range2, self.objective, out)
        return out


def search_center(
    average: Callable[[np.ndarray, np.ndarray], np.ndarray],
    node_xy: np.ndarray,
    extra_xy: np.ndarray,
    grid: int,
    coarse_xy: np.ndarray | None = None,
    starts: int = 3,
) -> tuple[tuple[float, float], float]:
    """(centre, J there) maximising ``average(q, node_xy)`` (J at centres ``q`` (m, 2)) over the
    box holding every position of ``node_xy`` (T, n+1, 2) and the points ``extra_xy`` (k, 2): a
    ``grid`` x ``grid`` lattice, then Nelder-Mead from its ``starts`` best points. ``coarse_xy``:
    the lattice is scored on these positions instead (a subset of ``node_xy``, to save time)."""
    count, nodes = node_xy.shape[0], node_xy.shape[1]
    pts = np.concatenate([node_xy.reshape(-1, 2), np.asarray(extra_xy, dtype=np.float64).reshape(-1, 2)])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    xs = np.linspace(lo[0], hi[0], grid)
    ys = np.linspace(lo[1], hi[1], grid)
    cand = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)
    per_chunk = max(1, MAX_CHUNK // (count * nodes))  # candidates a chunk (64 chunks at least)
    chunks = np.array_split(cand, max(64, -(-len(cand) // per_chunk)))
    scored = node_xy if coarse_xy is None else coarse_xy
    values = np.concatenate([average(c, scored) for c in chunks])
    # Tie-breaker: J is piecewise constant; prefer the centre of a plateau (nearer the mean of
    # the nodes' positions), without changing which plateau is best.
    spread = float(np.hypot(*(hi - lo))) or 1.0
    mid = node_xy.reshape(-1, 2).mean(axis=0)

    def loss(q: np.ndarray) -> float:
        value = average(q[None, :], node_xy)[0]
        return -value + 1e-6 * float(np.hypot(*(q - mid))) / spread

    best_q, best_loss = cand[int(np.argmax(values))], math.inf
    for start in cand[np.argsort(-values)[:starts]]:
        res = minimize(
            loss, start, method="Nelder-Mead", options={"xatol": 10.0, "fatol": 1e-9, "maxiter": 400}
        )
        if res.fun < best_loss:
            best_q, best_loss = res.x, float(res.fun)
    value = float(average(best_q[None, :], node_xy)[0])
    top = cand[int(np.argmax(values))]
    on_top = float(values.max()) if coarse_xy is None else float(average(top[None, :], node_xy)[0])
    if value < on_top:  # never worse than the best grid point
        best_q, value = top, on_top
    return (float(best_q[0]), float(best_q[1])), value
