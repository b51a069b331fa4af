"""``simulate()``: one run of one strategy on one scenario, streamed to a results folder."""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import simpy

from relaysim import __version__, energy, identity, registry
from relaysim.channel_models import build_channel
from relaysim.compiled import bind
from relaysim.energy import EnergyModel
from relaysim.engine import processes as P
from relaysim.engine.decision import bind_decision
from relaysim.engine.frames import Clock, Frames, Sink
from relaysim.engine.period import run_stretch
from relaysim.engine.state import set_recording, set_replan, totals
from relaysim.engine.world import (
    BLOCK_PERIODS,
    STREAM_STRATEGY,
    World,
    build_paths,
    energy_constants,
    stream,
)
from relaysim.errors import (
    PLUGIN_ERRORS,
    ScenarioError,
    StrategyLoadError,
    StrategyNotFoundError,
    StrategyRuntimeError,
)
from relaysim.layout import LinkRow, OwnField, VehSlot, WindSlot, trace_columns
from relaysim.loading import scenario_from_dict
from relaysim.recorder import Recorder
from relaysim.scenario import Scenario
from relaysim.strategy import FusedDecide, InfoBuffer, Oracle, StrategyContext, info_number
from relaysim.wind import WindField


@dataclass(frozen=True, slots=True)
class RunResult:
    """What a finished run reports; the full record is in ``out_dir``."""

    scenario: str
    strategy: str
    seed: int
    periods: int
    mean_throughput_bps: float
    mean_planned_throughput_bps: float
    link_mean_rate_bps: dict[str, float]
    wall_s: float
    out_dir: Path
    summary: dict = field(default_factory=dict)


def with_run_settings(
    scenario: Scenario, strategy: str | None, seed: int | None, mode: str | None = None
) -> Scenario:
    """The scenario with the strategy, seed and mode a run actually uses."""
    update: dict[str, object] = {}
    if mode is not None:
        update["mode"] = mode
    if strategy is not None:
        update["strategy"] = strategy
    if seed is not None:
        update["seed"] = seed
    if not update:
        return scenario
    # Python mode, not JSON: a nan in strategy_params must reach the strategy (which refuses it),
    # not become null.
    return scenario_from_dict({**scenario.model_dump(), **update})


def wants_oracle(strategy) -> bool:
    """Whether a strategy (class or instance) declares ``wants_oracle = True``."""
    cls = strategy if isinstance(strategy, type) else type(strategy)
    return getattr(cls, "wants_oracle", False) is True


def make_context(scenario: Scenario, world: World | None = None, *, oracle: bool = False) -> StrategyContext:
    """What the strategy may know about a run of ``scenario`` (``oracle``: and the knowledge of
    :class:`~relaysim.strategy.Oracle`, for a strategy that asks for it)."""
    r = scenario.relay
    channel = build_channel(scenario) if world is None else world.channel
    known = None
    if oracle:
        paths = build_paths(scenario)

        def positions(t: np.ndarray) -> np.ndarray:
            return np.stack([p.positions(np.asarray(t, dtype=np.float64)) for p in paths], axis=1)

        known = Oracle(positions, scenario.duration.control_periods * scenario.control_period_s)
    weights = [scenario.ground_station.weight] + [u.weight for u in scenario.mission_uavs]
    return StrategyContext(
        control_period_s=scenario.control_period_s,
        relay_speed_mps=r.speed_mps,
        relay_altitude_m=r.altitude_m,
        max_turn_rate_rad_s=r.max_turn_rate_rad_s,
        node_ids=scenario.node_ids,
        node_altitudes_m=channel.node_altitudes_m.copy(),
        weights=np.array(weights),
        rate_table=scenario.rate_table,
        channel=channel,
        rng=stream(scenario.seed, STREAM_STRATEGY),
        relay_start_xy_m=np.array(r.start_xy_m),
        design_turn_rate_rad_s=r.design_turn_rate_rad_s,
        oracle=known,
        energy=energy_model(scenario),
        wind_forecast=wind_forecast(scenario),
        range_m=channel.range_m,
    )


def wind_forecast(scenario: Scenario) -> WindField | None:
    """The scenario's mean wind as a strategy may know it (``ctx.wind_forecast``, read-only):
    no gusts, no estimate error; None in still air (no ``wind:`` section)."""
    w = scenario.wind
    if w is None:
        return None
    f = w.field(scenario.start_datetime if scenario.start_utc is not None else None)
    times, levels = np.array(f.times, dtype=np.float64), np.array(f.levels, dtype=np.float64)
    times.flags.writeable = levels.flags.writeable = False
    return WindField(times, levels)


def energy_model(scenario: Scenario) -> EnergyModel | None:
    """The scenario's airframe, battery and panels as a strategy sees them (None: energy off)."""
    en = scenario.energy
    if en is None:
        return None
    constants = energy_constants(scenario)
    constants.flags.writeable = False
    return EnergyModel(constants, en.airframe, en.battery, en.panel)


def check_strategy_params(s: Scenario) -> None:
    """Build every strategy the scenario gives parameters for, so a bad parameter of a strategy
    that is not the one being run is reported too (one line naming the key). Names that would
    import a module are skipped: only the command line may ask for those."""
    places = [("strategy_params", s.strategy_params, lambda name: s.params_for(name))]
    for r, fr in enumerate(s.relays or ()):  # several relays: each relay's own, merged
        places.append((f"relays[{r}].strategy_params", fr.strategy_params, s.for_relay(r).params_for))
    for where, given, merged in places:
        for name in given:
            if ":" in name and name != s.strategy:
                continue
            params = merged(name)
            try:
                factory = registry.load(name)
                if getattr(factory, "command_line_only", ()):
                    # Built only with code the command line gives (a policy): check what files may.
                    registry.refuse_code_params(name, factory, params)
                    continue
                registry.create(name, params)
            except (StrategyLoadError, StrategyNotFoundError) as exc:
                raise type(exc)(f"{where}.{name}: {exc}") from None


def simulate(
    scenario: Scenario,
    *,
    strategy: str | None = None,
    seed: int | None = None,
    mode: str | None = None,
    out_dir: str | Path = "results",
    progress: Callable[[int], None] | None = None,
    run_id: str | None = None,
    options: dict[str, Any] | None = None,
    sinks: Sequence[Sink] = (),
    clock: Clock | None = None,
) -> RunResult:
    """Run ``strategy`` (default: the scenario's) on ``scenario`` and write the results.
    ``options``: the strategy's command-line-only parameters (``--policy``), recorded in the
    summary as ``strategy_options``. ``sinks`` take frames of the run as it goes (the live view,
    relaysim.live) and ``clock`` paces and pauses it (relaysim.engine.frames); neither changes
    the results.

    Raises a :class:`~relaysim.errors.RelaysimError` subclass for anything the user can fix;
    a run that fails part-way leaves its recorded chunks readable and its manifest ``failed``.
    """
    s = with_run_settings(scenario, strategy, seed, mode)
    check_strategy_params(s)
    if s.relays is not None and len(s.relays) == 1:
        s = s.for_relay(0)  # a fleet of one: its relay's own strategy parameters, today's run
    if len(s.fleet) > 1:
        from relaysim.engine.fleet import simulate_fleet

        if sinks or clock is not None:
            raise ScenarioError("the live view and --pace do not show several relays yet")
        return simulate_fleet(s, out_dir=out_dir, progress=progress, run_id=run_id, options=options)
    origin = registry.info(s.strategy)
    instance = registry.create(s.strategy, s.params_for(s.strategy), options)
    return simulate_with(
        instance,
        s,
        out_dir=out_dir,
        progress=progress,
        origin=origin,
        run_id=run_id,
        options=options,
        sinks=sinks,
        clock=clock,
    )


def simulate_with(
    strat,
    s: Scenario,
    *,
    out_dir: str | Path = "results",
    progress: Callable[[int], None] | None = None,
    origin: registry.StrategyInfo | None = None,
    run_id: str | None = None,
    options: dict[str, Any] | None = None,
    sinks: Sequence[Sink] = (),
    clock: Clock | None = None,
) -> RunResult:
    """Run an already built strategy object on ``s`` (the scenario's strategy name is only
    used when ``origin`` is given); ``sinks`` and ``clock`` as :func:`simulate`'s."""
    if origin is None:
        cls = type(strat)
        name = str(getattr(strat, "name", cls.__name__))
        origin = registry.StrategyInfo(
            name, f"{cls.__module__}:{cls.__qualname__}", cls.__module__.split(".")[0], ""
        )
        s = with_run_settings(s, name, None)
    name = origin.name
    where = origin
    oracle = wants_oracle(strat)
    ctx = make_context(s, oracle=oracle)
    hashes, provenance = run_identity(s, where, type(strat).__module__, options, run_id)
    rec = Recorder(
        out_dir,
        scenario_name=s.name,
        strategy=name,
        seed=s.seed,
        node_ids=s.node_ids,
        provenance=provenance,
        resolved_scenario=s.resolved(),
        chunk_rows=s.record.chunk_rows,
        links=s.record.links,
        trace_columns=trace_columns(s.energy is not None, s.wind is not None),
    )
    rec.open()
    started = time.perf_counter()
    try:
        try:
            strat.reset(ctx)
        except ValueError as exc:  # a configuration this scenario cannot take: say what, not where
            raise StrategyLoadError(f"strategy '{name}' cannot run this scenario: {exc}") from exc
        except PLUGIN_ERRORS as exc:
            raise StrategyRuntimeError(name, 0, f"reset() raised {type(exc).__name__}: {exc}") from exc
        mode, reason = choose_mode(s, strat, name)
        world, keys = build_world(s, strat, name, mode)
        if mode == "fused":
            runner = bind(run_stretch, world.state, 0, 0, False, False)
        else:
            runner = P.PythonDecisions(world, strat, name)
        frames = None
        if sinks or clock is not None:
            frames = Frames(world, list(sinks), clock or Clock(), strat)
        _run_events(s, world, runner, keys, name, rec, progress, frames)
    except BaseException as exc:
        rec.fail(exc)
        raise
    wall = time.perf_counter() - started
    flown = world.periods_done
    # Means are over the scenario's whole duration: a lost relay carries nothing after it.
    periods = s.duration.control_periods
    achieved_sum, planned_sum, flow_sum, fair_sum = totals(world.state)
    mean = achieved_sum / periods
    link_mean = world.links[LinkRow.RATE_SUM] / periods
    summary = {
        "periods": flown,
        "duration_s": periods * s.control_period_s,
        "mean_throughput_bps": mean,
        "mean_planned_throughput_bps": planned_sum / periods,
        "mean_flow_bps": flow_sum / periods,
        "mean_fair_bps": fair_sum / periods,
        "wall_s": wall,
        "us_per_period": wall / flown * 1e6,
        **run_facts(s, hashes, where, mode, reason, oracle, options),
        **energy_summary(world),
        **wind_summary(world),
    }
    try:
        summary.update(_strategy_summary(strat, name))
    except BaseException as exc:
        rec.fail(exc)
        raise
    rec.close(summary, {"mean_rate_bps": link_mean})
    return RunResult(
        scenario=s.name,
        strategy=name,
        seed=s.seed,
        periods=periods,
        mean_throughput_bps=mean,
        mean_planned_throughput_bps=planned_sum / periods,
        link_mean_rate_bps=dict(zip(s.node_ids, link_mean.tolist(), strict=True)),
        wall_s=wall,
        out_dir=Path(out_dir),
        summary=summary,
    )


def run_identity(
    s: Scenario, where: registry.StrategyInfo, module: str, options: dict[str, Any] | None, run_id: str | None
) -> tuple[dict[str, str], dict[str, Any]]:
    """(hashes, provenance) of a run of ``s`` with the strategy ``where`` (relaysim.identity):
    what the summary and the manifest carry."""
    name = where.name
    doc = s.model_dump(mode="json")
    code = identity.code_hash(where.target.partition(":")[0] or module)
    hashes = {
        "model_hash": identity.model_hash(doc),
        "config_hash": identity.config_hash(doc, name),
        "code_hash": code,
        "options_hash": identity.options_hash(options),
        "run_id": run_id or identity.run_id(s.to_json(), name, s.seed, options, code),
    }
    provenance = {
        "package_version": __version__,
        "strategy": name,
        "strategy_target": where.target,
        "strategy_distribution": where.distribution,
        "strategy_version": where.version,
        "seed": s.seed,
        "scenario_name": s.name,
        "scenario_hash": s.document_hash,
        **hashes,
        "strategy_options": identity.options_identity(options),
    }
    return hashes, provenance


def run_facts(
    s: Scenario,
    hashes: dict[str, str],
    where: registry.StrategyInfo,
    mode: str,
    reason: str,
    oracle: bool,
    options: dict[str, Any] | None,
) -> dict[str, Any]:
    """What a run's summary says of its identity and its making, after its means."""
    return {
        **hashes,  # the run's identity (relaysim.identity); join with sweeps/*.parquet on run_id
        "package_version": __version__,
        "strategy_target": where.target,
        "strategy_distribution": where.distribution,
        "strategy_version": where.version,
        "n_mission_uavs": len(s.mission_uavs),
        "mode": mode,
        "mode_reason": reason,
        "oracle": oracle,
        # e.g. the --policy given, with the hash of what it names
        "strategy_options": json.dumps(identity.options_identity(options), sort_keys=True),
    }


def energy_summary(world: World) -> dict[str, float | bool]:
    """The run's energy figures (docs/model.md, "Energy"): nothing when the energy model is off."""
    en = world.scenario.energy
    if en is None:
        return {}
    v, c = world.veh, world.econst
    e_max = c[energy.E_MAX]
    initial = en.battery.initial_soc
    final = v[VehSlot.E] / e_max
    empty_s = float(v[VehSlot.T_EMPTY])
    return {
        "energy_harvested_wh": v[VehSlot.HARVEST] / 3600.0,
        "energy_used_wh": v[VehSlot.USED] / 3600.0,
        "energy_curtailed_wh": v[VehSlot.CURTAILED] / 3600.0,
        "energy_unserved_wh": v[VehSlot.UNSERVED] / 3600.0,
        "soc_initial": initial,
        "soc_min": v[VehSlot.E_MIN] / e_max,
        "soc_final": final,
        # Energy-neutral: the battery never emptied, the relay was not lost and it ends with at
        # least the charge it started with.
        "energy_neutral": bool(math.isnan(empty_s) and world.lost_after is None and final >= initial),
        "battery_empty_s": empty_s,
        "relay_lost": world.lost_after is not None,
        "relay_lost_s": float(v[VehSlot.T_LOST]),
        "final_altitude_m": float(v[OwnField.altitude_m]),
    }


def wind_summary(world: World) -> dict[str, float | bool]:
    """The run's wind figures (docs/model.md, "Wind"): nothing in still air (no ``wind:``)."""
    if not world.wind_on:
        return {}
    w = world.wind
    over = float(w[WindSlot.T_OVER])
    return {
        # Time with the wind at least the airspeed: the relay cannot hold its ground then.
        "wind_over_airspeed_s": over,
        "relay_blown_away": over > 0.0,
        "mean_ground_speed_mps": float(w[WindSlot.GROUND_SUM]) / (max(1, world.periods_done) * world.dt_s),
    }


def _strategy_summary(strat, name: str) -> dict[str, float]:
    """The strategy's own summary values (optional ``summary()``), as ``strategy_<key>``."""
    report = getattr(strat, "summary", None)
    if not callable(report):
        return {}
    try:
        items = dict(report())
        return {f"strategy_{key}": info_number(str(key), value) for key, value in items.items()}
    except PLUGIN_ERRORS as exc:
        raise StrategyRuntimeError(name, 0, f"summary() raised {type(exc).__name__}: {exc}") from exc


def choose_mode(s: Scenario, strat, name: str) -> tuple[str, str]:
    """(mode, why) for a run: fused needs a strategy with a compiled kernel (``fused()``);
    ``auto`` falls back to event mode without one, ``fused`` says what is missing."""
    has_kernel = callable(getattr(strat, "fused", None))
    if s.mode == "event":
        return "event", "event mode was asked for"
    if has_kernel:
        why = "fused mode was asked for" if s.mode == "fused" else "the strategy has a compiled kernel"
        return "fused", why
    missing = f"strategy '{name}' has no compiled kernel (no fused() method)"
    if s.mode == "fused":
        raise ScenarioError(f"fused mode is not possible: {missing}; use mode: auto or event")
    return "event", missing


def build_world(
    s: Scenario, strat, name: str, mode: str, **world_options
) -> tuple[World, tuple[str, ...] | None]:
    """The run's world (``world_options``: :class:`World`'s, for one of several relays); in
    fused mode bound to the strategy's checked decision kernel. Returns it with the strategy's
    info keys (None in event mode: known at the first decision)."""
    if mode != "fused":
        return World(s, **world_options), None
    try:
        fused = strat.fused()
    except PLUGIN_ERRORS as exc:
        raise StrategyLoadError(f"strategy '{name}': fused() raised {type(exc).__name__}: {exc}") from None
    if not isinstance(fused, FusedDecide):
        raise StrategyLoadError(
            f"strategy '{name}': fused() must return a relaysim FusedDecide, got {type(fused).__name__}"
        )
    if not isinstance(fused.info, InfoBuffer):
        raise StrategyLoadError(f"strategy '{name}': FusedDecide.info must be an InfoBuffer")
    try:
        params = np.ascontiguousarray(fused.params, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise StrategyLoadError(f"strategy '{name}': FusedDecide.params must be numbers: {exc}") from None
    if params.ndim != 1:
        raise StrategyLoadError(
            f"strategy '{name}': FusedDecide.params must be a 1-D array, got {params.shape}"
        )
    bound = bind_decision(fused.kernel, name)
    info = fused.info.array
    world = World(s, decide=bound, params=params, info_size=len(info), **world_options)
    set_recording(world.state, world.trace_out, world.links_out, info)
    world.info = info
    if fused.replan is not None:
        if params is not fused.params:
            raise StrategyLoadError(
                f"strategy '{name}': with a replan step, FusedDecide.params must be a 1-D float64 "
                "C-contiguous array (the one replan changes in place)"
            )
        every = fused.replan_every
        if not callable(fused.replan) or isinstance(every, bool) or not isinstance(every, int) or every < 1:
            raise StrategyLoadError(
                f"strategy '{name}': FusedDecide.replan must be callable and replan_every a whole "
                f"number of periods >= 1, got {every!r:.60}"
            )
        world.replan, world.replan_every = fused.replan, every
        set_replan(world.state, 0)  # at the first decision
    return world, tuple(fused.info)


def _run_events(
    s: Scenario, world: World, runner, keys, name: str, rec: Recorder, progress, frames: Frames | None = None
) -> None:
    env = simpy.Environment()
    periods = s.duration.control_periods
    # One helper thread draws the next block of positions and fading while a block runs.
    with ThreadPoolExecutor(1, thread_name_prefix="relaysim-motion") as pool:
        env.process(P.motion(env, world, periods, progress, pool if periods > BLOCK_PERIODS else None))
        ctrl = env.process(P.control(env, world, runner, periods, rec, keys, name, frames=frames))
        env.run(until=ctrl)
    if progress is not None:
        progress(periods)
