"""``check_strategy``: the conformance kit plugin authors run in their own test suites.

    from relaysim.testing import check_strategy

    def test_my_planner_honours_the_contract():
        check_strategy(MyPlanner, params={"gain": 2.0})

It builds the strategy, resets it on a small three-UAV scenario, feeds it observations in
varied geometries (including a node directly below the relay, and stale reports), and checks
what the engine relies on: a ``name``, a :class:`~relaysim.strategy.Decision` with a finite,
non-zero, two-component heading, info keys that stay fixed and values that are numbers,
observation arrays left untouched, the same decisions for the same seed, and a short real run.
A strategy with a compiled kernel (``fused()``) runs in both modes, which must give identical
traces, and its kernel must honour the fused contract.
It raises ``AssertionError`` listing every problem found.
"""

from __future__ import annotations

import copy
import math
import tempfile
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from relaysim.engine.run import make_context, simulate_with, wants_oracle, with_run_settings
from relaysim.engine.world import World
from relaysim.errors import RelaysimError
from relaysim.loading import scenario_from_dict
from relaysim.results import load_results
from relaysim.scenario import Scenario
from relaysim.strategy import Decision, Observation, info_number

CHECK_SCENARIO: dict[str, Any] = {
    "name": "check-strategy",
    "seed": 7,
    "duration": {"control_periods": 3000},
    "relay": {"start_xy_m": [150000.0, 0.0]},
    "record": {"every_periods": 50, "chunk_rows": 16},
    "mission_uavs": [
        {
            "id": "a",
            "altitude_m": 5000,
            "path": {
                "kind": "rectangle",
                "center_xy_m": [360000, 30000],
                "size_m": [40000, 30000],
                "speed_mps": 80,
                "clockwise": True,
            },
        },
        {
            "id": "b",
            "altitude_m": 8000,
            "path": {"kind": "circle", "center_xy_m": [340000, -60000], "radius_m": 20000, "speed_mps": 90},
        },
        {
            "id": "c",
            "altitude_m": 3000,
            "path": {
                "kind": "polyline",
                "speed_mps": 60,
                "vertices_m": [[300000, 0], [320000, 20000], [330000, -10000]],
            },
        },
    ],
}


def check_strategy(
    factory,
    params: Mapping[str, Any] | None = None,
    *,
    observations: int = 200,
    run: bool = True,
    scenario: Scenario | None = None,
) -> None:
    """Check that ``factory(**params)`` honours the strategy contract; raise AssertionError
    listing every problem."""
    params = dict(params or {})
    problems: list[str] = []
    s = scenario or scenario_from_dict(copy.deepcopy(CHECK_SCENARIO))
    name = getattr(factory, "name", None)
    if not isinstance(name, str) or not name:
        problems.append("the strategy class needs a non-empty string class attribute 'name'")
    first = _decisions(factory, params, s, observations, problems)
    if not problems:
        again = _decisions(factory, params, s, observations, [])
        if not _same(first, again):
            problems.append(
                "two fresh instances reset with the same seed decided differently "
                "(use ctx.rng, not global random state)"
            )
    if run and not problems:
        _short_run(factory, params, s, problems)
    if problems:
        raise AssertionError(
            f"{getattr(factory, '__name__', factory)!s} breaks the strategy "
            "contract:\n  - " + "\n  - ".join(problems)
        )


def observations_for(scenario: Scenario, count: int, seed: int = 0) -> list[Observation]:
    """Plausible observations: nodes on their paths, relay near the start, noisy CSI."""
    world = World(scenario)
    rng = np.random.default_rng(seed)
    n = world.n_links
    table = scenario.rate_table
    out = []
    for k in range(count):
        t = float(rng.uniform(0, 3000))
        xy = np.stack([p.positions(np.array([t]))[0] for p in world.paths])
        relay = np.array(scenario.relay.start_xy_m) + rng.normal(0, 20000, 2)
        if k == 1:
            relay = xy[1].copy()  # directly above a mission UAV
        angle = rng.uniform(-math.pi, math.pi)
        heading = np.array([math.cos(angle), math.sin(angle)])
        csi = world.channel.mean_csi(relay, xy) * rng.exponential(1.0, n)
        rates = table.rate(csi) * (world.channel.distances(relay, xy) <= world.channel.range_m)
        csi_time = t - rng.uniform(0, 1, n) * (k % 3)
        prev = math.nan if k == 0 else float(rates.sum() + rng.integers(-2, 3))
        out.append(Observation(k, t, relay, heading, xy, csi, csi_time, rates, float(rates.sum()), prev))
    return out


def _decisions(factory, params, s: Scenario, count: int, problems: list[str]) -> list:
    try:
        strategy = factory(**params)
    except Exception as exc:  # noqa: BLE001
        problems.append(f"cannot be built with {params}: {type(exc).__name__}: {exc}")
        return []
    for attr in ("reset", "decide"):
        if not callable(getattr(strategy, attr, None)):
            problems.append(f"has no {attr}() method")
    if problems:
        return []
    ctx = make_context(s, oracle=wants_oracle(factory))
    try:
        strategy.reset(ctx)
    except Exception as exc:  # noqa: BLE001
        problems.append(f"reset(ctx) raised {type(exc).__name__}: {exc}")
        return []
    decisions = []
    keys = None
    for obs in observations_for(s, count):
        before = [np.array(a, copy=True) for a in obs[2:8]]
        try:
            d = strategy.decide(obs)
        except Exception as exc:  # noqa: BLE001
            problems.append(f"decide() raised {type(exc).__name__}: {exc} (observation {obs.tick})")
            break
        problem = _decision_problem(d)
        if problem:
            problems.append(f"{problem} (observation {obs.tick})")
            break
        if any(not np.array_equal(b, a, equal_nan=True) for b, a in zip(before, obs[2:8], strict=True)):
            problems.append(f"decide() wrote into the observation's arrays (observation {obs.tick})")
            break
        if keys is None:
            keys = tuple(d.info)
        elif tuple(d.info) != keys:
            problems.append(f"info keys changed from {keys} to {tuple(d.info)}; they must stay fixed")
            break
        decisions.append((tuple(map(float, d.heading)), dict(d.info)))
    return decisions


def _decision_problem(d: Any) -> str | None:
    if not isinstance(d, Decision):
        return f"decide() returned {type(d).__name__}, not a relaysim.strategy.Decision"
    if np.shape(d.heading) != (2,):
        return f"Decision.heading has shape {np.shape(d.heading)}, not (2,)"
    hx, hy = map(float, d.heading)
    if not (math.isfinite(hx) and math.isfinite(hy)) or (hx == 0 and hy == 0):
        return f"Decision.heading ({hx}, {hy}) is not finite and non-zero"
    if not isinstance(d.info, Mapping):
        return f"Decision.info is a {type(d.info).__name__}, not a mapping"
    for key, value in d.info.items():
        if not isinstance(key, str):
            return f"Decision.info key {key!r} is not a string"
        try:
            info_number(key, value)
        except ValueError as exc:
            return str(exc)
    return None


def _same(a: list, b: list) -> bool:
    return len(a) == len(b) and all(
        np.allclose(x[0], y[0], rtol=0, atol=0, equal_nan=True) and x[1].keys() == y[1].keys()
        for x, y in zip(a, b, strict=True)
    )


def _short_run(factory, params, s: Scenario, problems: list[str]) -> None:
    """A short real run; for a strategy with a compiled kernel, one in each mode, which must
    give identical traces."""
    modes = ("event", "fused") if callable(getattr(factory(**params), "fused", None)) else ("auto",)
    traces = {}
    with tempfile.TemporaryDirectory() as out:
        for mode in modes:
            try:
                simulate_with(
                    factory(**params), with_run_settings(s, None, None, mode), out_dir=f"{out}/{mode}"
                )
            except RelaysimError as exc:
                problems.append(f"a short run in {mode} mode failed: {exc}")
                return
            traces[mode] = load_results(f"{out}/{mode}").trace.sort_values("tick").reset_index(drop=True)
    if len(modes) == 2:
        event, fused = traces["event"], traces["fused"]
        try:
            pd.testing.assert_frame_equal(event, fused, check_exact=True)
        except AssertionError:
            common = [c for c in event.columns if c in fused.columns and event[c].dtype.kind == "f"]
            n = min(len(event), len(fused))
            a, b = event[common].iloc[:n].to_numpy(), fused[common].iloc[:n].to_numpy()
            differs = ~((a == b) | (np.isnan(a) & np.isnan(b))).all(axis=1)
            tick = int(event.tick.iloc[:n][differs].iloc[0]) if differs.any() else -1
            problems.append(
                "fused() and decide() disagree: a short run gives "
                f"{event.throughput_bps.mean():.6g} bit/s in event mode and "
                f"{fused.throughput_bps.mean():.6g} in fused mode (first recorded difference at "
                f"control period {tick}); make decide() call the fused kernel (see KernelStrategy)"
            )
