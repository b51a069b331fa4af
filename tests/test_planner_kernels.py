"""The model-based planners' compiled hot path: the objective by hand, numpy's sums and CPython's
hypot reproduced, and each compiled search against the numpy search it replaced (5d5cd9f)."""

import math

import numpy as np
import pytest

from relaysim import registry
from relaysim.bench import complexity_scenario
from relaysim.engine.run import make_context
from relaysim.engine.world import World
from relaysim.scenario import scenario_from_dict
from relaysim.testing import observations_for
from relaysim_strategies import planning
from relaysim_strategies.ia import py_hypot
from relaysim_strategies.planning import (
    Objective,
    clip_point,
    clip_to_disk,
    pairwise_sum,
    prediction_altitude,
)
from relaysim_strategies.rusa import linspace_into

PLANNERS = ["pso", "tabu", "rusa", "ia"]

#: The C library's log2 (CPython's math.log2 calls it), which the compiled objective uses; numpy
#: may use its own SIMD log2, which can differ in the last bit (docs/planners.md).
LOG2 = np.vectorize(math.log2, otypes=[float])


def three_node_context():
    """GS at the origin (0 m), UAVs at (200, 0) km and (0, 200) km at 5 km, the relay at 20 km;
    snr_ref 7.84 at 100 km, D = 300 km, table1 (thresholds 1.8, 3.6, 7.2; rates 1, 2, 3, 4)."""
    uav = {"altitude_m": 5000, "path": {"kind": "circle", "radius_m": 1.0, "speed_mps": 1.0}}
    s = scenario_from_dict(
        {
            "name": "three",
            "duration": {"control_periods": 10},
            "rates": "table1",
            "relay": {"start_xy_m": [100_000.0, 0.0]},
            "mission_uavs": [
                {**uav, "id": "m1", "path": {**uav["path"], "center_xy_m": [200_000.0, 0.0]}},
                {**uav, "id": "m2", "path": {**uav["path"], "center_xy_m": [0.0, 200_000.0]}},
            ],
        }
    )
    ctx = make_context(s, World(s))
    assert (
        ctx.channel.snr_ref == 7.84 and ctx.channel.d_ref_m == 100_000.0 and ctx.channel.range_m == 300_000.0
    )
    return ctx, np.array([[0.0, 0.0], [200_000.0, 0.0], [0.0, 200_000.0]])


# Squared 3-D distances by hand, in km^2 (relay at 20 km: dz^2 = 400 to the GS, 225 to a UAV),
# and h = 7.84 * 100^2 / d^2:
#   P = (100, 0):  GS 100^2 + 400 = 10400 -> h 7.54 (mode 3, 4 bit/s); m1 100^2 + 225 = 10225
#                  -> 7.67 (4 bit/s); m2 100^2 + 200^2 + 225 = 50225 -> 1.56 (mode 0, 1 bit/s)
#   Q = (80, 40):  GS 80^2 + 40^2 + 400 = 8400 -> 9.33 (4); m1 120^2 + 40^2 + 225 = 16225 -> 4.83
#                  (mode 2, 3 bit/s); m2 80^2 + 160^2 + 225 = 32225 -> 2.43 (mode 1, 2 bit/s)
#   R = (380, 40): GS 380^2 + 40^2 + 400 = 146400 (382.6 km > D: 0 bit/s, though h = 0.54 is
#                  mode 0); m1 180^2 + 40^2 + 225 = 34225 -> 2.29 (2 bit/s); m2 380^2 + 160^2 +
#                  225 = 170225 (412.6 km > D: 0)
POINTS_KM = [(100.0, 0.0), (80.0, 40.0), (380.0, 40.0)]
D2_KM2 = [(10400, 10225, 50225), (8400, 16225, 32225), (146400, 34225, 170225)]
RATES = [(4, 4, 1), (4, 3, 2), (0, 2, 0)]
WEIGHTS = np.array([1.0, 0.5, 2.0])
# psi = sum w_i C_i; flow = min(C_0, C_1 + C_2); fair = 2 min(C_0 / 2, min(C_1, C_2))
BY_HAND = {
    "psi": [4 + 2 + 2, 4 + 1.5 + 4, 0 + 1 + 0],
    "flow": [4, 4, 0],
    "fair": [2 * min(2, 1), 2 * min(2, 2), 0],
}


@pytest.mark.parametrize("kind", ["psi", "flow", "fair"])
def test_the_compiled_objective_is_the_formula_worked_out_by_hand(kind):
    ctx, xy = three_node_context()
    q = np.array(POINTS_KM) * 1000.0
    for d2s, rates in zip(D2_KM2, RATES, strict=True):  # the modes the hand-worked h values fall in
        modes = [sum(7.84e4 / d2 >= t for t in (1.8, 3.6, 7.2)) for d2 in d2s]
        in_range = [d2 <= 300**2 for d2 in d2s]
        assert [(1, 2, 3, 4)[m] * r for m, r in zip(modes, in_range, strict=True)] == list(rates)
    plain = Objective(ctx, xy, WEIGHTS, 0.0, kind)
    np.testing.assert_array_equal(plain(q), BY_HAND[kind])  # no tie-breaker: exact
    assert plain.evals == 3
    eps = 0.01
    with_tie = Objective(ctx, xy, WEIGHTS, eps, kind)(q)
    for i in range(3):
        tie = sum(math.log2(1.0 + 7.84 * 1e4 / d2) for d2 in D2_KM2[i])
        assert with_tie[i] == pytest.approx(BY_HAND[kind][i] + eps * tie, rel=1e-14, abs=0)


def test_the_compiled_objective_takes_the_objectives_altitude():
    # The relay at 15 km instead of 20: dz^2 = 225 to the GS, 100 to a UAV. At P the GS's h
    # becomes 7.84e4 / 10225 = 7.67 and m1's 7.84e4 / 10100 = 7.76; m2's 7.84e4 / 50100 = 1.565.
    ctx, xy = three_node_context()
    value = Objective(ctx, xy, np.ones(3), 1.0, "psi", altitude_m=15_000.0)(np.array([100_000.0, 0.0]))
    tie = sum(math.log2(1.0 + 7.84e4 / d2) for d2 in (10225, 10100, 50100))
    assert value[0] == pytest.approx(9.0 + tie, rel=1e-14)


def test_pairwise_sum_adds_in_numpys_order():
    # numpy sums a contiguous float64 row pairwise (8 running sums, blocks of 128): the compiled
    # objective must add its terms in that order to give numpy's numbers.
    rng = np.random.default_rng(4)
    for n in [*range(0, 140), 255, 256, 257, 1001, 5000]:
        a = rng.standard_normal(n + 3) * np.exp(rng.uniform(-30, 30, n + 3))
        assert pairwise_sum(a, 3, n) == np.add.reduce(a[3:]), n
        rows = a[: (n + 3) // 3 * 3].reshape(3, -1)
        for row, total in zip(rows, rows.sum(axis=1), strict=True):
            assert pairwise_sum(np.ascontiguousarray(row), 0, row.size) == total
    assert math.copysign(1.0, pairwise_sum(np.array([-0.0, -0.0]), 0, 2)) == 1.0  # numpy: 0.0 + ...


def test_py_hypot_is_cpythons_math_hypot():
    # IA's projection measured its hops with math.hypot (CPython's own algorithm, not the C
    # library's, and they differ in the last bit for about 0.6 % of pairs).
    rng = np.random.default_rng(5)
    pairs = rng.uniform(-3e5, 3e5, (20000, 2)).tolist()
    pairs += (rng.standard_normal((5000, 2)) * np.exp(rng.uniform(-700, 700, (5000, 2)))).tolist()
    tiny = 5e-324
    pairs += [(0.0, 0.0), (-0.0, 3.0), (3.0, 4.0), (tiny, tiny), (tiny, 3 * tiny), (1e-310, 2e-309),
              (1e308, 1e308), (math.inf, math.nan), (math.nan, 1.0), (-math.inf, 2.0)]  # fmt: skip
    for x, y in pairs:
        expected, got = math.hypot(x, y), py_hypot(x, y)
        assert got == expected or (math.isnan(got) and math.isnan(expected)), (x, y, got, expected)


def test_the_compiled_clip_and_linspace_are_numpys():
    rng = np.random.default_rng(6)
    center, radius = np.array([1.5e5, -2e4]), 1.5e5
    q = center + rng.uniform(-3e5, 3e5, (5000, 2))
    expected = clip_to_disk(q, center, radius)
    got = np.array([clip_point(x, y, center[0], center[1], radius) for x, y in q])
    assert np.array_equal(got, expected) and (np.hypot(*(q - center).T) > radius).mean() > 0.3
    for half, num in [(1.5e5, 9), (37.5, 9), (1e-320, 5), (0.0, 3), (1234.5678, 2), (9e3, 100)]:
        out = np.empty(num)
        linspace_into(-half, half, out)
        assert np.array_equal(out, np.linspace(-half, half, num)), (half, num)


# The numpy searches of 5d5cd9f, with the C library's log2 in the tie-breaker ------------------


class NumpyObjective:
    """5d5cd9f's Objective: numpy over the batch, counting evaluations."""

    def __init__(self, strat, obs):
        ctx = strat.ctx
        self.channel, self.table, self.kind, self.eps = (
            ctx.channel,
            ctx.rate_table,
            strat.objective,
            strat.eps,
        )
        self.node_xy, self.weights = np.array(obs.node_xy, dtype=float), np.asarray(ctx.weights, dtype=float)
        self.altitude_m = prediction_altitude(ctx, obs)
        self.evals = 0

    def predict(self, q):
        return self.channel.predict(np.atleast_2d(q), self.node_xy, self.altitude_m)

    def __call__(self, q):
        q = np.atleast_2d(q)
        h, d = self.predict(q)
        rates = self.table.rate(h) * (d <= self.channel.range_m)
        self.evals += len(q)
        c0, uavs = rates[:, 0], rates[:, 1:]
        value = {
            "psi": lambda: (rates * self.weights).sum(axis=1),
            "flow": lambda: np.minimum(c0, uavs.sum(axis=-1)),
            "fair": lambda: uavs.shape[-1] * np.minimum(c0 / uavs.shape[-1], uavs.min(axis=-1)),
        }[self.kind]()
        return value + self.eps * LOG2(1.0 + h).sum(axis=1)


def numpy_pso(s, objective, center, radius, obs):
    rng, m = s.rng, s.particles
    r = radius * np.sqrt(rng.random(m))
    a = rng.uniform(0.0, 2.0 * np.pi, m)
    x = center + np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    if s._target is not None:
        x[0] = clip_to_disk(s._target, center, radius)
    vmax = s.vmax_fraction * 2.0 * radius
    v = rng.uniform(-vmax, vmax, (m, 2))
    f = objective(x)
    best_x, best_f = x.copy(), f.copy()
    g = int(np.argmax(f))
    for _ in range(s.iterations):
        r1, r2 = rng.random((m, 1)), rng.random((m, 1))
        v = s.inertia * v + s.c1 * r1 * (best_x - x) + s.c2 * r2 * (best_x[g] - x)
        v = np.clip(v, -vmax, vmax)
        x = clip_to_disk(x + v, center, radius)
        f = objective(x)
        better = f > best_f
        best_x[better], best_f[better] = x[better], f[better]
        g = int(np.argmax(best_f))
    return best_x[g]


DIRS = np.array([(np.cos(a), np.sin(a)) for a in np.arange(8) * np.pi / 4])


def numpy_tabu(s, objective, center, radius, obs):
    def score(q):
        f = objective(q)
        if s.require_range:
            f = np.where((objective.predict(q)[1] <= objective.channel.range_m).all(axis=1), f, -np.inf)
        return f

    def cell(q, step):
        return int(np.floor(q[0] / step + 0.5)), int(np.floor(q[1] / step + 0.5))

    step, x = s.step_m, center.copy()
    best, best_f = x.copy(), float(score(x[None])[0])
    tabu = [cell(x, step)]
    stale = 0
    for _ in range(s.iterations):
        cand = clip_to_disk(x + step * DIRS, center, radius)
        f = score(cand)
        moved = False
        for i in np.argsort(-f, kind="stable"):
            c = cell(cand[i], step)
            if c not in tabu[-s.tabu_size :] or f[i] > best_f:
                x = cand[i]
                tabu.append(c)
                moved = True
                break
        if moved and f[i] > best_f:
            best, best_f, stale = x.copy(), float(f[i]), 0
        else:
            stale += 1
        if stale >= s.patience:
            if step / 2 < s.min_step_m:
                break
            step /= 2
            stale = 0
            x = best.copy()
    return best


def numpy_rusa(s, objective, center, radius, obs):
    best, half = center.copy(), radius
    best_f = float(objective(best)[0])
    for _ in range(s.rounds):
        ticks = np.linspace(-half, half, s.grid)
        gx, gy = np.meshgrid(best[0] + ticks, best[1] + ticks)
        q = clip_to_disk(np.stack([gx.ravel(), gy.ravel()], axis=1), center, radius)
        f = objective(q)
        i = int(np.argmax(f))
        if f[i] > best_f:
            best, best_f = q[i], float(f[i])
        half *= s.shrink
        if 2 * half < s.min_size_m:
            break
    return best


def numpy_ia(s, objective, center, radius, obs):
    def surrogate(q):
        h, dh = s.ctx.channel.mean_csi_grad(q, nodes, objective.altitude_m)
        w = objective.weights
        objective.evals += len(q)
        return float((w * LOG2(1.0 + h)).sum()), ((w / (math.log(2.0) * (1.0 + h)))[..., None] * dh).sum(
            axis=1
        )

    def project(q):
        out, prev = q.copy(), center
        for k in range(len(out)):
            delta = out[k] - prev
            norm = math.hypot(delta[0], delta[1])
            if norm > step:
                out[k] = prev + delta * (step / norm)
            prev = out[k]
        return out

    def predict():
        xy, t = np.array(obs.node_xy, dtype=float), np.array(obs.csi_time_s, dtype=float)
        vel = np.zeros_like(xy)
        if s._prev is not None:
            pxy, pt = s._prev
            dt = t - pt
            moving = dt > 0
            vel[moving] = (xy[moving] - pxy[moving]) / dt[moving, None]
        s._prev = (xy, t)
        k = np.arange(1, s.waypoints + 1)[:, None, None] * s.waypoint_dt_s
        return xy[None] + vel[None] * (k + (obs.time_s - t)[None, :, None])

    step = s.ctx.relay_speed_mps * s.waypoint_dt_s
    nodes = predict()
    if s.trajectory is None:
        q = center + step * np.arange(1, s.waypoints + 1)[:, None] * np.asarray(obs.heading, dtype=float)
    else:
        q = np.vstack([s.trajectory[1:], s.trajectory[-1:]])
    q = project(q)
    value, grad = surrogate(q)
    lr = step
    for _ in range(s.max_iterations):
        norms = np.maximum(np.hypot(grad[:, 0], grad[:, 1]), 1e-300)[:, None]
        trial = project(q + lr * grad / norms)
        t_value, t_grad = surrogate(trial)
        if t_value > value:
            gain = (t_value - value) / max(abs(value), 1e-12)
            q, value, grad = trial, t_value, t_grad
            if gain < s.tol:
                break
        else:
            lr /= 2.0
            if lr < 1e-3:
                break
    s.trajectory = q
    return q[0]


NUMPY_SEARCH = {"pso": numpy_pso, "tabu": numpy_tabu, "rusa": numpy_rusa, "ia": numpy_ia}


def numpy_plan(s, obs):
    objective = NumpyObjective(s, obs)
    center = np.array(obs.relay_xy, dtype=np.float64)
    target = np.asarray(NUMPY_SEARCH[s.name](s, objective, center, s.radius_m, obs), dtype=np.float64)
    evals = objective.evals
    return target, evals, float(objective(target)[0])


CASES = [
    (2, False, {}),
    (12, False, {"objective": "flow"}),  # 13 links: numpy's eight running sums
    (5, True, {"objective": "fair"}),  # energy on: predicted at the relay's current altitude
]


@pytest.mark.parametrize("name", PLANNERS)
@pytest.mark.parametrize("n, energy, params", CASES)
def test_each_compiled_search_is_the_numpy_search_it_replaced(name, n, energy, params):
    # Same plans bit for bit, same evaluation counts, the generator left in the same state, over
    # a sequence of decisions (warm starts from the previous plan).
    if name == "tabu" and n == 12:
        params = {**params, "require_range": True}
    s = complexity_scenario(n, energy=energy)
    compiled, numpy_ = registry.create(name, params), registry.create(name, params)
    compiled.reset(make_context(s))
    numpy_.reset(make_context(s))
    for obs in observations_for(s, 4, seed=n):
        a, b = compiled.plan(obs), numpy_plan(numpy_, obs)
        assert a[0].tobytes() == b[0].tobytes() and a[1:] == b[1:], (a, b)
        assert compiled.rng.bit_generator.state == numpy_.rng.bit_generator.state
        compiled._target, numpy_._target = a[0], b[0]
    if name == "ia":
        assert compiled.trajectory.tobytes() == numpy_.trajectory.tobytes()


@pytest.mark.parametrize("name, calls", [("pso", 2), ("tabu", 1), ("rusa", 1), ("ia", 1)])
def test_the_searches_loops_do_not_call_the_objective_from_python(name, calls, monkeypatch):
    # The numpy searches called Objective once a batch (PSO: 62 times a plan); compiled, only
    # the swarm's start (PSO) and the plan's own value at the target are left in Python.
    seen = []
    original = planning.Objective.__call__
    monkeypatch.setattr(planning.Objective, "__call__", lambda self, q: seen.append(1) or original(self, q))
    s = complexity_scenario(3)
    strat = registry.create(name)
    strat.reset(make_context(s))
    _, evals, _ = strat.plan(observations_for(s, 1)[0])
    assert len(seen) == calls and evals > 50
