"""``check_strategy``: the conformance kit plugin authors run in their own test suites.

    from relaysim.testing import check_strategy

    def test_my_planner_honours_the_contract():
        check_strategy(MyPlanner, params={"gain": 2.0})

It builds the strategy and checks it on a small three-UAV scenario twice: with the energy model
off (the paper's massless point) and on (the solar-powered relay; only this variant for a
strategy that declares ``needs_energy = True``). In each, it resets the strategy and feeds it
observations in varied geometries (including a node directly below the relay, and stale
reports) that carry the relay's energy state (varied altitudes, speeds, states of charge, sun
and power when the model is on), and checks what the engine relies on: a ``name``, a
:class:`~relaysim.strategy.Decision` with a finite, non-zero, two-component heading, speed,
climb and target-altitude commands that are numbers or None, info keys that stay fixed and
values that are numbers, observation arrays left untouched, and a short real run.

Two paths must give the *whole* decision alike, bit for bit (NaN equal to NaN): the heading,
the three commands (None counted as NaN, as the engine takes it) and every info value, not only
the keys. They are two fresh instances reset with the same seed (so the strategy is
reproducible), and, for a strategy with a compiled kernel (``fused()``), ``decide()`` against
the kernel called as fused mode calls it (commands filled with NaN before every call) on a
second instance. Such a strategy's short run is made in both modes too, which must give
identical traces. Info values that time the machine, not the decision (wall time), cannot
repeat: a strategy names those keys in a class attribute ``wall_clock_info`` (a tuple of keys)
and they are checked to be numbers but never compared. It raises ``AssertionError`` listing
every problem found.
"""

from __future__ import annotations

import copy
import math
import tempfile
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from relaysim import energy as E
from relaysim.atmosphere import pressure_pa
from relaysim.contract import N_LINK_FIELDS, STEER, call_kernel, contract_of
from relaysim.engine.processes import _commands
from relaysim.engine.run import (
    build_world,
    energy_model,
    make_context,
    simulate_with,
    wants_oracle,
    with_run_settings,
)
from relaysim.engine.world import World
from relaysim.errors import RelaysimError
from relaysim.layout import CmdField, LinkField
from relaysim.loading import scenario_from_dict
from relaysim.results import load_results
from relaysim.scenario import Scenario
from relaysim.strategy import ENERGY_FIELDS, Decision, Observation, info_number
from relaysim.sun import beam_wm2, extraterrestrial_wm2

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
#: What the energy-on variant adds to CHECK_SCENARIO: the energy model's defaults, at noon of
#: the summer solstice at 40 N (with the default full battery, so a solar policy has a surplus).
CHECK_ENERGY: dict[str, Any] = {
    "energy": {},
    "site": {"latitude_deg": 40.0, "longitude_deg": 0.0},
    "start_utc": "2026-06-21T12:00:00Z",
}

#: The fields of a decision compared between two paths, before the info values.
DECISION_FIELDS = ("heading[0]", "heading[1]", "speed_mps", "climb_mps", "target_altitude_m")


def check_strategy(
    factory,
    params: Mapping[str, Any] | None = None,
    *,
    observations: int = 200,
    run: bool = True,
    scenario: Scenario | None = None,
    energy: bool | None = None,
) -> None:
    """Check that ``factory(**params)`` honours the strategy contract; raise AssertionError
    listing every problem.

    ``energy``: None checks with the energy model off and on (on only for a strategy with
    ``needs_energy = True``); True or False checks that variant only. ``scenario``: check on
    that scenario only, instead of the built-in ones (then ``energy`` must be None).
    """
    params = dict(params or {})
    problems: list[str] = []
    name = getattr(factory, "name", None)
    if not isinstance(name, str) or not name:
        problems.append("the strategy class needs a non-empty string class attribute 'name'")
    needs = getattr(factory, "needs_energy", False) is True
    if scenario is not None and energy is not None:
        raise ValueError("check_strategy: give scenario= or energy=, not both")
    if problems:
        variants = []
    elif scenario is not None:
        variants = [scenario]
    elif energy is False and needs:
        variants = []
        problems.append("it declares needs_energy = True, so it cannot be checked with energy=False")
    else:
        wanted = (True,) if needs or energy else (False, True) if energy is None else (False,)
        variants = [check_scenario(on) for on in wanted]
    for s in variants:
        label = f"with the energy model {'off' if s.energy is None else 'on'}: "
        if needs and s.energy is None:
            problems.append(label + "it declares needs_energy = True but the scenario has no energy model")
            continue
        problems += [label + p for p in _check_on(factory, params, s, observations, run)]
    if problems:
        raise AssertionError(
            f"{getattr(factory, '__name__', factory)!s} breaks the strategy "
            "contract:\n  - " + "\n  - ".join(problems)
        )


def check_scenario(energy: bool) -> Scenario:
    """The kit's scenario: CHECK_SCENARIO, with CHECK_ENERGY when ``energy``."""
    doc = copy.deepcopy(CHECK_SCENARIO)
    if energy:
        doc.update(copy.deepcopy(CHECK_ENERGY))
    return scenario_from_dict(doc)


def _check_on(factory, params, s: Scenario, count: int, run: bool) -> list[str]:
    """Every problem found on one scenario."""
    problems: list[str] = []
    obs = observations_for(s, count)
    first = _decisions(factory, params, s, obs, problems)
    if problems:
        return problems
    again = _decisions(factory, params, s, obs, [])
    unrepeatable = {f"info[{key!r}]" for key in _wall_clock_info(factory)}
    differs = _difference(first, again, "the first instance", "the second", unrepeatable)
    if differs:
        problems.append(
            f"two fresh instances reset with the same seed decided differently ({differs}; "
            "use ctx.rng, not global random state)"
        )
    if not problems and callable(getattr(factory(**params), "fused", None)):
        fused = _kernel_decisions(factory, params, s, obs, problems)
        differs = (
            None if fused is None else _difference(first, fused, "decide()", "the fused kernel", unrepeatable)
        )
        if differs:
            problems.append(
                f"fused() and decide() disagree ({differs}); make decide() call the fused kernel "
                "(see KernelStrategy)"
            )
    if run and not problems:
        _short_run(factory, params, s, problems)
    return problems


def observations_for(scenario: Scenario, count: int, seed: int = 0) -> list[Observation]:
    """Plausible observations: nodes on their paths, relay near the start, noisy CSI, and the
    relay's energy state (:func:`energy_states`: its six ``ENERGY_FIELDS``; the throughputs are
    the observation's own fields, and a packed kernel's ``own`` gets them from there). ``csi``,
    ``csi_time_s`` and ``rates_bps`` are rows of ``links`` as in the engine; a ``LinkField`` row
    without a sampler here is nan."""
    world = World(scenario)
    rng = np.random.default_rng(seed)
    n = world.n_links
    table = scenario.rate_table
    states = energy_states(scenario, count, seed)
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
        rates = table.rate(csi) * ((world.channel.distances(relay, xy) <= world.channel.range_m) & (csi > 0))
        csi_time = t - rng.uniform(0, 1, n) * (k % 3)
        prev = math.nan if k == 0 else float(rates.sum() + rng.integers(-2, 3))
        links = np.full((N_LINK_FIELDS, n), np.nan)
        links[LinkField.csi], links[LinkField.csi_time_s], links[LinkField.rates_bps] = csi, csi_time, rates
        csi, csi_time, rates = links[LinkField.csi], links[LinkField.csi_time_s], links[LinkField.rates_bps]
        out.append(
            Observation(
                k, t, relay, heading, xy, csi, csi_time, rates, float(rates.sum()), prev, states[k], links
            )
        )
    return out


def energy_states(scenario: Scenario, count: int, seed: int = 0) -> np.ndarray:
    """(count, 6) plausible values of ``Observation.energy`` (fields ENERGY_FIELDS).

    Without the energy model, as the engine gives them: the scenario's altitude and speed, the
    rest NaN. With it (assumed, not flown): altitudes across the airframe's band (its bottom and
    top included), airspeeds from the stall speed there to the maximum, states of charge in
    [0, 1] (every fourth one full), the sun from 20 degrees below the horizon to 75 above, the
    panels' power as clear-sky beam on a panel tilted up to about 30 degrees off the sun's
    horizontal share (none below the horizon), and the electrical power of flying that speed
    with a climb rate of -1..1 m/s in a bank of up to 20 degrees.
    """
    r = scenario.relay
    out = np.full((count, len(ENERGY_FIELDS)), np.nan)
    out[:, 0], out[:, 1] = r.altitude_m, r.speed_mps
    model = energy_model(scenario)
    if model is None:
        return out
    c, a = model.constants, model.airframe
    rng = np.random.default_rng([seed, 1])  # not the geometry's stream: those stay as they were
    for k in range(count):
        z = rng.uniform(a.min_altitude_m, a.max_altitude_m)
        if k % 7 in (2, 3):  # the bottom and the top of the band
            z = a.min_altitude_m if k % 7 == 2 else a.max_altitude_m
        v = rng.uniform(model.stall_speed(z), a.max_speed_mps)
        soc = 1.0 if k % 4 == 0 else rng.uniform(0.0, 1.0)
        elevation = rng.uniform(-20.0, 75.0)
        up = math.sin(math.radians(elevation))
        beam = beam_wm2(up, pressure_pa(z), extraterrestrial_wm2(c[E.S0]))
        solar = c[E.K_PANEL] * beam * max(0.0, up) * rng.uniform(0.85, 1.0)
        electrical = model.electrical_power(v, z, rng.uniform(-1.0, 1.0), rng.uniform(-20.0, 20.0))
        out[k] = z, v, soc, solar, electrical, elevation
    return out


def _decisions(factory, params, s: Scenario, observations: list[Observation], problems: list[str]) -> list:
    """decide()'s decisions on ``observations`` (records, :func:`_record`) from a fresh instance."""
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
    for obs in observations:
        before = _copies(obs)
        try:
            d = strategy.decide(obs)
        except Exception as exc:  # noqa: BLE001
            problems.append(f"decide() raised {type(exc).__name__}: {exc} (observation {obs.tick})")
            break
        problem = _decision_problem(d)
        if problem:
            problems.append(f"{problem} (observation {obs.tick})")
            break
        if _written(before, obs):
            problems.append(f"decide() wrote into the observation's arrays (observation {obs.tick})")
            break
        if keys is None:
            keys = tuple(d.info)
        elif tuple(d.info) != keys:
            problems.append(f"info keys changed from {keys} to {tuple(d.info)}; they must stay fixed")
            break
        decisions.append(_record(d))
    return decisions


def _arrays(obs: Observation) -> list:
    """An observation's arrays: relay_xy .. rates_bps, energy, links."""
    return [
        obs.relay_xy,
        obs.heading,
        obs.node_xy,
        obs.csi,
        obs.csi_time_s,
        obs.rates_bps,
        obs.energy,
        obs.links,
    ]


def _copies(obs: Observation) -> list[np.ndarray]:
    return [np.array(a, copy=True) for a in _arrays(obs)]


def _written(before: list[np.ndarray], obs: Observation) -> bool:
    """Whether an observation's arrays differ from their copies ``before`` (:func:`_copies`)."""
    after = _arrays(obs)
    return any(not np.array_equal(b, a, equal_nan=True) for b, a in zip(before, after, strict=True))


def _decision_problem(d: Any) -> str | None:
    if not isinstance(d, Decision):
        return f"decide() returned {type(d).__name__}, not a relaysim.strategy.Decision"
    if np.shape(d.heading) != (2,):
        return f"Decision.heading has shape {np.shape(d.heading)}, not (2,)"
    hx, hy = map(float, d.heading)
    if not (math.isfinite(hx) and math.isfinite(hy)) or (hx == 0 and hy == 0):
        return f"Decision.heading ({hx}, {hy}) is not finite and non-zero"
    try:
        _commands(d.speed_mps, d.climb_mps, d.target_altitude_m)
    except TypeError as exc:
        return str(exc)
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


def _record(d: Decision) -> dict[str, float]:
    """A (checked) decision as the floats the engine takes: heading, commands (None: NaN, hold)
    and info values, named as in DECISION_FIELDS and ``info['key']``."""
    values = (*map(float, d.heading), *_commands(d.speed_mps, d.climb_mps, d.target_altitude_m))
    record = dict(zip(DECISION_FIELDS, values, strict=True))
    record.update({f"info[{key!r}]": info_number(key, value) for key, value in d.info.items()})
    return record


def _kernel_decisions(factory, params, s: Scenario, observations: list[Observation], problems: list[str]):
    """The decisions of a fresh instance's fused() kernel on ``observations``, called as fused
    mode calls it (the kernel's state, params and info, kept between calls; the commands NaN
    before every call), as records (:func:`_record`); None after a problem."""
    strategy = factory(**params)
    name = str(getattr(factory, "name", "") or getattr(factory, "__name__", "strategy"))
    try:
        strategy.reset(make_context(s, oracle=wants_oracle(factory)))
    except Exception as exc:  # noqa: BLE001
        problems.append(f"reset(ctx) raised {type(exc).__name__}: {exc}")
        return None
    try:
        build_world(s, strategy, name, "fused")  # what a run checks of fused() (one line each)
        fused = strategy.fused()
    except RelaysimError as exc:
        problems.append(str(exc))
        return None
    except Exception as exc:  # noqa: BLE001
        problems.append(f"fused() raised {type(exc).__name__}: {exc}")
        return None
    kernel, info, keys = fused.kernel, fused.info.array, tuple(fused.info)
    kparams = np.ascontiguousarray(fused.params, dtype=np.float64)
    contract = contract_of(kernel) or STEER  # build_world refused any other
    command = np.full(len(CmdField), np.nan)
    decisions = []
    due = 0  # a replan step is called as fused mode calls it: at the first decision, then on schedule
    for obs in observations:
        before = _copies(obs)
        command[:] = np.nan  # a steer kernel's: never set
        if fused.replan is not None and obs.tick >= due:
            try:
                fused.replan(obs)
            except Exception as exc:  # noqa: BLE001
                problems.append(f"replan raised {type(exc).__name__}: {exc} (observation {obs.tick})")
                return None
            if _written(before, obs):
                problems.append(f"replan wrote into the observation's arrays (observation {obs.tick})")
                return None
            due = obs.tick + fused.replan_every
        try:
            dx, dy = call_kernel(contract, kernel, obs, kparams, info, command)
        except Exception as exc:  # noqa: BLE001
            problems.append(f"the fused kernel raised {type(exc).__name__}: {exc} (observation {obs.tick})")
            return None
        if _written(before, obs):
            problems.append(f"the fused kernel wrote into the observation's arrays (observation {obs.tick})")
            return None
        record = dict(zip(DECISION_FIELDS, (float(dx), float(dy), *map(float, command)), strict=True))
        record.update({f"info[{key!r}]": float(x) for key, x in zip(keys, info, strict=True)})
        decisions.append(record)
    return decisions


def _identical(a: float, b: float) -> bool:
    """Bit for bit, except that every NaN is the same (so 0.0 and -0.0 differ)."""
    if a != a:
        return b != b
    return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)


def _wall_clock_info(factory) -> tuple[str, ...]:
    """The info keys a strategy declares as wall-clock measurements (``wall_clock_info``)."""
    cls = factory if isinstance(factory, type) else type(factory)
    keys = getattr(cls, "wall_clock_info", ())
    return tuple(keys) if isinstance(keys, tuple | list) and all(isinstance(k, str) for k in keys) else ()


def _difference(a: list[dict], b: list[dict], first: str, second: str, skip=frozenset()) -> str | None:
    """Where two paths' decision records first differ (``first`` and ``second`` naming them;
    fields in ``skip`` not compared), or None when they are identical."""
    for k, (x, y) in enumerate(zip(a, b, strict=False)):  # lengths: below
        if list(x) != list(y):
            return (
                f"at observation {k} {first} gives the fields {list(x)[len(DECISION_FIELDS) :]} "
                f"and {second} {list(y)[len(DECISION_FIELDS) :]}"
            )
        for key, value in x.items():
            if key not in skip and not _identical(value, y[key]):
                return f"at observation {k} {key} is {value!r} from {first} and {y[key]!r} from {second}"
    if len(a) != len(b):
        return f"{first} made {len(a)} decisions and {second} {len(b)}"
    return None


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
            trace = load_results(f"{out}/{mode}", tables=("trace",)).trace
            clock = [f"info_{key}" for key in _wall_clock_info(factory) if f"info_{key}" in trace.columns]
            traces[mode] = trace.drop(columns=clock).sort_values("tick").reset_index(drop=True)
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


def check_channel_model(factory, params: Mapping[str, Any] | None = None) -> None:
    """The conformance check of a tabulated channel model (relaysim/channel_models.py): the
    attributes the table builder reads, ``loss_db`` on the kit's heights (its shape, numbers or
    +inf, never NaN, and never less loss at a higher time percentage), an ``identity()`` that is
    JSON and the same for the same parameters, and a short run of the kit's scenario under the
    model in both modes (a compiled strategy), which must give identical traces and carry
    something. Raises ``AssertionError`` listing every problem found."""
    import json

    from relaysim.channel_models import TabulatedModel, percentages_ok
    from relaysim.engine.run import simulate

    params = dict(params or {})
    problems: list[str] = []
    model = factory(**params)
    p = np.asarray(getattr(model, "percentages", ()), dtype=np.float64)
    if not percentages_ok(p):
        problems.append(
            f"percentages must ascend within (0, 100), got {getattr(model, 'percentages', None)!r}"
        )
    step, top = getattr(model, "step_m", None), getattr(model, "max_distance_m", None)
    if not (isinstance(step, int | float) and isinstance(top, int | float) and 0 < step < top):
        problems.append(f"want numbers 0 < step_m < max_distance_m, got {step!r} and {top!r}")
    if getattr(model, "earth", "sphere") not in ("flat", "sphere"):
        problems.append(f"earth must be 'flat' or 'sphere', got {model.earth!r}")
    if not callable(getattr(model, "loss_db", None)):
        problems.append("no loss_db() method")
    if problems:
        raise AssertionError(
            f"{factory!r} breaks the channel-model contract:\n  - " + "\n  - ".join(problems)
        )
    d_km = np.linspace(0.0, top / 1000.0, 41)
    for h_1, h_2 in ((0.0, 20_000.0), (5_000.0, 20_000.0)):
        loss = np.asarray(model.loss_db(d_km, h_1, h_2, 2400.0, p), dtype=np.float64)
        if loss.shape != (d_km.size, p.size):
            problems.append(
                f"loss_db returned shape {loss.shape} for heights {h_1:g}/{h_2:g} m, "
                f"want {(d_km.size, p.size)}"
            )
            continue
        if np.isnan(loss).any() or np.isneginf(loss).any():
            problems.append(f"loss_db returned NaN or -inf for heights {h_1:g}/{h_2:g} m")
        elif p.size > 1 and np.any(np.diff(loss, axis=1) < 0):
            problems.append(
                "loss_db must not fall as the time percentage rises "
                "(it is the loss not exceeded for p % of the time)"
            )
    identity = getattr(model, "identity", None) or (lambda: TabulatedModel.identity(model))
    try:
        if json.dumps(identity(), sort_keys=True) != json.dumps(factory(**params).identity(), sort_keys=True):
            problems.append("identity() differs between two instances with the same parameters")
    except (TypeError, ValueError) as exc:
        problems.append(f"identity() must be JSON (numbers, strings, lists, dicts): {exc}")
    if not problems:
        target = f"{factory.__module__}:{factory.__qualname__}"
        traces = {}
        with tempfile.TemporaryDirectory() as out:
            for mode in ("event", "fused"):
                doc = copy.deepcopy(CHECK_SCENARIO)
                doc["channel"] = {**doc.get("channel", {}), "model": target, "model_params": params,
                                  "range_m": None}  # fmt: skip
                doc.update(mode=mode, name=f"channel-check-{mode}")
                try:
                    simulate(scenario_from_dict(doc), strategy="capf", out_dir=out)
                except RelaysimError as exc:
                    problems.append(f"a short run in {mode} mode failed: {exc}")
                    break
                trace = load_results(out, tables=("trace",)).trace
                traces[mode] = trace[trace.scenario == f"channel-check-{mode}"].drop(columns=["scenario"])
        if len(traces) == 2:
            event, fused = (t.sort_values("tick").reset_index(drop=True) for t in traces.values())
            if not event.equals(fused):
                problems.append("event and fused mode give different traces under the model")
            if not event.throughput_bps.sum() > 0:
                problems.append("nothing was carried in a short run of the kit's scenario under the model")
    if problems:
        raise AssertionError(
            f"{factory!r} breaks the channel-model contract:\n  - " + "\n  - ".join(problems)
        )
