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
boundary (tests/test_learn_static.py). Its Nelder-Mead is compiled too
(:func:`power_law_refine`): scipy's algorithm step for step, so the same iterates, without a
Python call per evaluation (scipy's took half of a replan: 5 ms became 2.5). scipy has no
compiled form of it, and the port is checked against scipy's result bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import partial

import numpy as np

from relaysim.channel import ChannelModel
from relaysim.compiled import step
from relaysim.rates import RateTable

from .planning import OBJECTIVES, metric

#: Candidate centres are evaluated MAX_CHUNK distances at a time (16 MB an array; one
#: candidate's at a time when that is more).
MAX_CHUNK = 2_000_000

#: Nelder-Mead's stopping rule (scipy's names): centres within XATOL_M metres and losses
#: within FATOL, or MAXITER iterations.
XATOL_M, FATOL, MAXITER = 10.0, 1e-9, 400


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
    rates = table.rate(h) * ((d <= model.range_m) & (h > 0))  # a link carries within D, with a signal
    return metric(rates, objective).mean(axis=1)


#: The objectives' codes in the compiled J (``OBJECTIVES``' order).
PSI, FLOW, FAIR = range(3)


@step
def power_law_at(
    x: float,
    y: float,  # the centre
    nodes: np.ndarray,  # (T, n+1, 2) node positions
    dz2: np.ndarray,  # (n+1,) squared altitude differences
    reach2: np.ndarray,  # (modes,) squared reach of each mode (inf for mode 0)
    rates: np.ndarray,  # (modes,) each mode's rate
    range2: float,  # D squared
    objective: int,  # PSI, FLOW or FAIR
) -> float:
    """J at one centre: the mean over the T position sets of the objective of the links'
    rates, each link's mode the number of modes after the first whose reach it is within."""
    links, modes, count = nodes.shape[1], reach2.shape[0], nodes.shape[0]
    n = links - 1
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
    return total / count


@step
def power_law_j(
    q: np.ndarray,  # (m, 2) candidate centres
    nodes: np.ndarray,
    dz2: np.ndarray,
    reach2: np.ndarray,
    rates: np.ndarray,
    range2: float,
    objective: int,
    out: np.ndarray,  # (m,) J
) -> None:
    """J (:func:`power_law_at`) at each centre of ``q``."""
    for k in range(q.shape[0]):
        out[k] = power_law_at(q[k, 0], q[k, 1], nodes, dz2, reach2, rates, range2, objective)


@step
def _search_loss(
    x: float,
    y: float,
    nodes: np.ndarray,
    dz2: np.ndarray,
    reach2: np.ndarray,
    rates: np.ndarray,
    range2: float,
    objective: int,
    mid_x: float,
    mid_y: float,
    spread: float,
) -> float:
    """:func:`search_center`'s loss at ``(x, y)``: -J plus its tie-breaker."""
    value = power_law_at(x, y, nodes, dz2, reach2, rates, range2, objective)
    return -value + 1e-6 * math.hypot(x - mid_x, y - mid_y) / spread


@step
def _sort_simplex(sim: np.ndarray, fsim: np.ndarray) -> None:
    """Order the vertices by loss, ties kept in place (as numpy's argsort on three values)."""
    for i in range(1, fsim.shape[0]):
        j = i
        while j > 0 and fsim[j] < fsim[j - 1]:
            fsim[j], fsim[j - 1] = fsim[j - 1], fsim[j]
            for k in range(sim.shape[1]):
                sim[j, k], sim[j - 1, k] = sim[j - 1, k], sim[j, k]
            j -= 1


@step
def power_law_refine(
    x0: float,
    y0: float,
    nodes: np.ndarray,
    dz2: np.ndarray,
    reach2: np.ndarray,
    rates: np.ndarray,
    range2: float,
    objective: int,
    mid_x: float,
    mid_y: float,
    spread: float,
    xatol: float,
    fatol: float,
    maxiter: int,
    out: np.ndarray,  # (2,) the minimiser found
) -> float:
    """Minimise :func:`_search_loss` from ``(x0, y0)`` by Nelder-Mead: scipy 1.17's
    ``_minimize_neldermead`` step for step (its initial simplex, coefficients rho 1, chi 2,
    psi 0.5, sigma 0.5, stopping rule and ordering; no bounds, no function-call limit), so the
    same iterates; returns the loss there. tests/test_learn_static.py checks it against scipy."""
    at = (nodes, dz2, reach2, rates, range2, objective, mid_x, mid_y, spread)  # the loss's arguments
    sim = np.empty((3, 2))
    fsim = np.empty(3)
    sim[0, 0], sim[0, 1] = x0, y0
    for k in range(2):
        sim[k + 1, 0], sim[k + 1, 1] = x0, y0
        sim[k + 1, k] = (1.0 + 0.05) * sim[k + 1, k] if sim[k + 1, k] != 0.0 else 0.00025
    for k in range(3):
        fsim[k] = _search_loss(sim[k, 0], sim[k, 1], *at)
    _sort_simplex(sim, fsim)
    iterations = 1
    while iterations < maxiter:
        size = 0.0
        gap = 0.0
        for j in range(1, 3):
            size = max(size, abs(sim[j, 0] - sim[0, 0]), abs(sim[j, 1] - sim[0, 1]))
            gap = max(gap, abs(fsim[0] - fsim[j]))
        if size <= xatol and gap <= fatol:
            break
        bx = (sim[0, 0] + sim[1, 0]) / 2
        by = (sim[0, 1] + sim[1, 1]) / 2
        wx, wy = sim[2, 0], sim[2, 1]
        xr, yr = 2.0 * bx - 1.0 * wx, 2.0 * by - 1.0 * wy
        fxr = _search_loss(xr, yr, *at)
        shrink = False
        if fxr < fsim[0]:
            xe, ye = 3.0 * bx - 2.0 * wx, 3.0 * by - 2.0 * wy
            fxe = _search_loss(xe, ye, *at)
            if fxe < fxr:
                sim[2, 0], sim[2, 1], fsim[2] = xe, ye, fxe
            else:
                sim[2, 0], sim[2, 1], fsim[2] = xr, yr, fxr
        elif fxr < fsim[1]:
            sim[2, 0], sim[2, 1], fsim[2] = xr, yr, fxr
        elif fxr < fsim[2]:  # outside contraction
            xc, yc = 1.5 * bx - 0.5 * wx, 1.5 * by - 0.5 * wy
            fxc = _search_loss(xc, yc, *at)
            if fxc <= fxr:
                sim[2, 0], sim[2, 1], fsim[2] = xc, yc, fxc
            else:
                shrink = True
        else:  # inside contraction
            xcc, ycc = 0.5 * bx + 0.5 * wx, 0.5 * by + 0.5 * wy
            fxcc = _search_loss(xcc, ycc, *at)
            if fxcc < fsim[2]:
                sim[2, 0], sim[2, 1], fsim[2] = xcc, ycc, fxcc
            else:
                shrink = True
        if shrink:
            for j in range(1, 3):
                sim[j, 0] = sim[0, 0] + 0.5 * (sim[j, 0] - sim[0, 0])
                sim[j, 1] = sim[0, 1] + 0.5 * (sim[j, 1] - sim[0, 1])
                fsim[j] = _search_loss(sim[j, 0], sim[j, 1], *at)
        iterations += 1
        _sort_simplex(sim, fsim)
    out[0], out[1] = sim[0, 0], sim[0, 1]
    return fsim[0]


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

    def refine(
        self, start: np.ndarray, node_xy: np.ndarray, mid: np.ndarray, spread: float
    ) -> tuple[np.ndarray, float]:
        """:func:`search_center`'s Nelder-Mead from ``start``, compiled (:func:`power_law_refine`):
        (the minimiser, the loss there), as scipy's ``minimize`` would return them."""
        nodes = np.ascontiguousarray(node_xy, dtype=np.float64)
        x = np.empty(2)
        fun = power_law_refine(
            float(start[0]), float(start[1]), nodes, self.dz2, self.reach2, self.rates, self.range2,
            self.objective, float(mid[0]), float(mid[1]), spread, XATOL_M, FATOL, MAXITER, x,
        )  # fmt: skip
        return x, fun


def scipy_refine(
    average: Callable[[np.ndarray, np.ndarray], np.ndarray],
    start: np.ndarray,
    node_xy: np.ndarray,
    mid: np.ndarray,
    spread: float,
) -> tuple[np.ndarray, float]:
    """:func:`search_center`'s local search by scipy's Nelder-Mead from ``start``: (the
    minimiser, the loss there). The loss is -J plus a tie-breaker (J is piecewise constant):
    prefer the centre of a plateau, nearer ``mid`` (the mean of the nodes' positions), by at
    most 1e-6 of J's unit over the ``spread``, so never another plateau."""

    from scipy.optimize import minimize  # here: half a second to import, and only static-best needs it

    def loss(q: np.ndarray) -> float:
        value = average(q[None, :], node_xy)[0]
        return -value + 1e-6 * float(np.hypot(*(q - mid))) / spread

    options = {"xatol": XATOL_M, "fatol": FATOL, "maxiter": MAXITER}
    res = minimize(loss, start, method="Nelder-Mead", options=options)
    return res.x, float(res.fun)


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
    scored = node_xy if coarse_xy is None else coarse_xy
    spread = float(np.hypot(*(hi - lo))) or 1.0
    mid = node_xy.reshape(-1, 2).mean(axis=0)
    if hasattr(average, "refine"):  # compiled: every candidate in one call, Nelder-Mead compiled
        values, refine = average(cand, scored), average.refine
    else:  # J in numpy: bounded memory a call, scipy's Nelder-Mead
        per_chunk = max(1, MAX_CHUNK // (count * nodes))  # candidates a chunk (64 chunks at least)
        chunks = np.array_split(cand, max(64, -(-len(cand) // per_chunk)))
        values = np.concatenate([average(c, scored) for c in chunks])
        refine = partial(scipy_refine, average)
    best_q, best_loss = cand[int(np.argmax(values))], math.inf
    for start in cand[np.argsort(-values)[:starts]]:
        x, fun = refine(start, node_xy, mid, spread)
        if fun < best_loss:
            best_q, best_loss = x, fun
    value = float(average(best_q[None, :], node_xy)[0])
    top = cand[int(np.argmax(values))]
    on_top = float(values.max()) if coarse_xy is None else float(average(top[None, :], node_xy)[0])
    if value < on_top:  # never worse than the best grid point
        best_q, value = top, on_top
    return (float(best_q[0]), float(best_q[1])), value
