"""Several relays (docs/model.md, "Several relays"): one world per relay, flown in lockstep, and
the network between them.

Each relay is a one-relay :class:`~relaysim.engine.world.World` of its own (its scenario view
:meth:`~relaysim.scenario.Scenario.for_relay`, its links to every node, its energy, its random
streams, its strategy and its trace rows): every period's steps are the one relay's, unchanged.
What couples them is the **network step** (:func:`net_period`), after every relay has flown the
period: the relay-to-relay links (the channel's law between two relays, with their own fading),
then :func:`relaysim.network.network_rates` over the graph, summed for the run and written into
each relay's recorded row (:class:`~relaysim.layout.TraceNetwork`).

A run of one relay never comes here: it is today's code path. In fused mode the compiled
stretch :func:`run_fleet` runs each relay's period (``run_stretch`` for one period) and then
the network step, period by period; in event mode :class:`EventFleet` does the same from
Python, with each strategy's ``decide``: the same steps, so the same results.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from relaysim.channel import EARTH_RADIUS_M, horizon_m, law_link_mean_snr, law_of
from relaysim.compiled import kernel, step
from relaysim.engine.period import run_stretch
from relaysim.engine.state import _borrowed
from relaysim.layout import (
    GS_NODE,
    ChannelParam,
    LinkGeo,
    LinkRow,
    NetConst,
    NetSum,
    RateRow,
    RelaySlot,
    Stretch,
    Sum,
    TraceBase,
    TraceNetwork,
    VehSlot,
    network_at,
)
from relaysim.network import Scratch, associate, routed_rates
from relaysim.rates import mode_of


class Net(NamedTuple):
    """The network's arrays, shared by the compiled steps (made by :class:`Fleet`)."""

    fade: np.ndarray  # (B, P) the relay pairs' |g|^2 in the current block (pairs a < b in order)
    ints: np.ndarray  # NetConst slots
    chan: np.ndarray  # the channel's packed parameters (the relays')
    table: np.ndarray  # the rate table (RateRow rows)
    range_m: float
    csi: np.ndarray  # (K, N) the period's true CSI, relay by node
    node_rates: np.ndarray  # (K, N) the period's rates carried, relay by node
    relay_rates: np.ndarray  # (K, K) relay to relay
    ground: np.ndarray  # (N,) bool: the node is a ground station
    serving: np.ndarray  # (N,) int: each node's relay
    node_out: np.ndarray  # (N,) each mission UAV's end-to-end rate
    sums: np.ndarray  # NetSum slots
    geo: np.ndarray  # (3,) scratch: a relay pair's geometry (LinkGeo, one link)
    work: Scratch
    # The previous period's graph and its metrics (NetSum order): an unchanged graph has them.
    prev_rates: np.ndarray  # (K, N)
    prev_relay: np.ndarray  # (K, K)
    prev_serving: np.ndarray  # (N,) int
    last: np.ndarray  # NetSum slots


@kernel
def net_period(states, net, tick, net_at):
    """The network step of ``tick``, after every relay flew it (see the module docstring)."""
    k_relays = len(states)
    chan, table, range_m = net.chan, net.table, net.range_m
    law = law_of(chan)
    median = chan[ChannelParam.P_MEDIAN]
    for r in range(k_relays):
        links = states[r].links
        for i in range(links.shape[1]):
            net.csi[r, i] = links[LinkRow.H_TRUE, i]
            net.node_rates[r, i] = links[LinkRow.RATE_TRUE, i]
    j = tick - net.ints[NetConst.BLOCK_START]
    geo = net.geo
    p = 0
    for a in range(k_relays):
        ra, za = states[a].relay, states[a].veh[VehSlot.Z0]
        for b in range(a + 1, k_relays):
            rb, zb = states[b].relay, states[b].veh[VehSlot.Z0]
            dz = za - zb
            geo[LinkGeo.DZ2] = dz * dz  # one link's LinkGeo blocks
            if law.sphere:
                geo[LinkGeo.CHORD] = 4.0 * (EARTH_RADIUS_M + za) * (EARTH_RADIUS_M + zb)
                reach = horizon_m(za) + horizon_m(zb)
                geo[LinkGeo.HORIZON2] = reach * reach
            dx, dy = rb[RelaySlot.X0] - ra[RelaySlot.X0], rb[RelaySlot.Y0] - ra[RelaySlot.Y0]
            h, d = (
                (math.inf, 0.0)
                if dx == dy == 0.0 and dz == 0.0
                else law_link_mean_snr(dx, dy, 0, median, geo, law, chan)
            )  # two relays in one place: no path loss at all (the law's 1 / d^2 has no value)
            h *= net.fade[j, p]
            rate = 0.0
            m = mode_of(h, table)
            if d <= range_m and h > 0.0 and h >= table[RateRow.LOWER, m]:
                rate = table[RateRow.RATE, m]
            net.relay_rates[a, b] = rate
            net.relay_rates[b, a] = rate
            p += 1
    # NOTE: the metrics depend on the rates and on who serves whom only; the graph seldom changes
    # from one period to the next (rates are a table's few values), and then they are the last.
    associate(net.csi, net.node_rates, net.serving)
    if not same_graph(net):
        flow, fair, available = routed_rates(
            net.node_rates, net.relay_rates, net.ground, net.serving, net.node_out, net.work
        )  # (serving filled just above)
        net.last[NetSum.flow], net.last[NetSum.fair] = flow, fair
        net.last[NetSum.available] = 1.0 if available else 0.0
    flow, fair = net.last[NetSum.flow], net.last[NetSum.fair]
    available = net.last[NetSum.available] == 1.0
    net.sums[NetSum.flow] += flow
    net.sums[NetSum.fair] += fair
    net.sums[NetSum.available] += 1.0 if available else 0.0
    if tick % net.ints[NetConst.EVERY] == 0:
        for r in range(k_relays):
            st = states[r]
            if st.rows > 0:
                row = st.trace_out[st.rows - 1]
                row[net_at + TraceNetwork.network_flow_bps] = flow
                row[net_at + TraceNetwork.network_fair_bps] = fair
                row[net_at + TraceNetwork.network_available] = 1.0 if available else 0.0


@kernel
def same_graph(net) -> bool:
    """Whether this period's rates and serving relays are the previous period's (then made the
    previous for the next)."""
    same = net.ints[NetConst.HAVE_LAST] == 1
    net.ints[NetConst.HAVE_LAST] = 1
    k_relays, n = net.node_rates.shape
    for i in range(n):
        if net.serving[i] != net.prev_serving[i]:
            same = False
        net.prev_serving[i] = net.serving[i]
        for r in range(k_relays):
            if net.node_rates[r, i] != net.prev_rates[r, i]:
                same = False
            net.prev_rates[r, i] = net.node_rates[r, i]
    for a in range(k_relays):
        for b in range(k_relays):
            if net.relay_rates[a, b] != net.prev_relay[a, b]:
                same = False
            net.prev_relay[a, b] = net.relay_rates[a, b]
    return same


@kernel
def unflown_network(st, tick, net_at):
    """The period ``tick`` stopped at relay ``st`` (lost, or an invalid decision) before the
    network step: its row of that period, if it recorded one, has no network values (NaN)."""
    if st.rows > 0:
        row = st.trace_out[st.rows - 1]
        if row[TraceBase.tick] == tick:
            row[net_at + TraceNetwork.network_flow_bps] = math.nan
            row[net_at + TraceNetwork.network_fair_bps] = math.nan
            row[net_at + TraceNetwork.network_available] = math.nan


@step
def borrowed_net(net):
    """``net`` with borrowed views of its arrays (relaysim.engine.state._borrowed): passed from
    step to step every period, owned arrays would cost two atomic reference counts each."""
    b, w = _borrowed, net.work
    work = Scratch(
        b(w.width),
        b(w.hops),
        b(w.toward),
        b(w.done),
        b(w.room),
        b(w.users),
        b(w.full),
        b(w.route),
        b(w.active),
    )
    return Net(
        b(net.fade), b(net.ints), b(net.chan), b(net.table), net.range_m, b(net.csi), b(net.node_rates),
        b(net.relay_rates), b(net.ground), b(net.serving), b(net.node_out), b(net.sums), b(net.geo), work,
        b(net.prev_rates), b(net.prev_relay), b(net.prev_serving), b(net.last),
    )  # fmt: skip


@step
def run_fleet(states, net, k, k_end, skip_csi, net_at):
    """Periods ``k .. k_end-1`` of every relay (each relay's period, then the network step);
    ``skip_csi``: the CSI phase of ``k`` has run (each relay's period runs its own CSI phase
    first, as a one-relay stretch does). Stops after a period in which a relay's
    decision was invalid or a relay was lost. Returns the first period not run."""
    net = borrowed_net(net)  # the caller's arrays stay alive for the call
    tick = k
    while tick < k_end:
        for r in range(len(states)):
            st = states[r]
            if run_stretch(st, tick, tick + 1, skip_csi and tick == k, False) != tick + 1:
                unflown_network(st, tick, net_at)
                return tick
        net_period(states, net, tick, net_at)
        tick += 1
    return tick


class Fleet:
    """The worlds of a run of several relays, their strategies' kernels, and the network."""

    def __init__(self, s, worlds: list, relay_ids: list[str]) -> None:
        from relaysim.channel import FadingStream
        from relaysim.engine.world import STREAM_RELAY_FADING, stream
        from relaysim.network import scratch

        self.scenario, self.worlds, self.relay_ids = s, worlds, relay_ids
        lead, *_ = worlds
        k, n = len(worlds), lead.n_links
        coherence = s.channel.coherence_time_s
        rho = 0.0 if coherence == 0 else math.exp(-s.control_period_s / coherence)
        pairs = k * (k - 1) // 2
        k_air = s.channel.k_factor_air_db
        self.pair_fading = [
            FadingStream(stream(s.seed, STREAM_RELAY_FADING, p), k_air, rho) for p in range(pairs)
        ]
        ground = np.zeros(n, dtype=np.bool_)
        ground[GS_NODE] = True  # the one ground station
        ints = np.zeros(len(NetConst), dtype=np.int64)
        ints[NetConst.EVERY] = s.record.every_periods
        self.net = Net(
            np.ones((0, max(pairs, 1))), ints, lead.channel.params, lead.table, float(lead.channel.range_m),
            np.zeros((k, n)), np.zeros((k, n)), np.zeros((k, k)), ground, np.zeros(n, dtype=np.int64),
            np.zeros(n), np.zeros(len(NetSum)), np.zeros(len(LinkGeo)), scratch(k, n),
            np.zeros((k, n)), np.zeros((k, k)), np.zeros(n, dtype=np.int64), np.zeros(len(NetSum)),
        )  # fmt: skip
        self.states = tuple(w.state for w in worlds)
        self.net_at = network_at(lead.energy_on, lead.wind_on)
        self.dt_us, self.dt_s = lead.dt_us, lead.dt_s

    def draw_block(self, k0: int, periods: int):
        """Every world's block and the relay pairs' fading for periods ``k0 ..``."""
        blocks = [w.draw_block(k0, periods) for w in self.worlds]
        fade = np.ones((periods, max(len(self.pair_fading), 1)))
        for p, f in enumerate(self.pair_fading):
            f.next_block(periods, fade[:, p])
        return k0, blocks, fade

    def install_block(self, drawn) -> None:
        k0, blocks, fade = drawn
        for w, b in zip(self.worlds, blocks, strict=True):
            w.install_block(b)
        self.net = self.net._replace(fade=fade)
        self.net.ints[NetConst.BLOCK_START] = k0

    @property
    def block_end(self) -> int:
        lead, *_ = self.worlds
        return lead.block_end


class FusedFleet:
    """Fused mode's stretch of a fleet: :func:`run_fleet`; the info keys known from the start."""

    def __init__(self, fleet: Fleet, keys: tuple[str, ...]) -> None:
        self.fleet, self.keys = fleet, keys

    def __call__(self, k: int, k_end: int) -> int:
        f = self.fleet
        return run_fleet(f.states, f.net, k, k_end, False, f.net_at)


class EventFleet:
    """Event mode's stretch of a fleet: period by period, each relay's period with its strategy's
    ``decide`` called from Python (the one relay's :class:`~relaysim.engine.processes.PythonDecisions`
    for that period), then the same network step as fused mode. The info keys are known at the
    strategies' first decisions (``keys``: None until then)."""

    def __init__(self, fleet: Fleet, strategies: list, name: str) -> None:
        from functools import partial

        from relaysim.engine.processes import PythonDecisions

        self.fleet, self.keys = fleet, None
        self.runners = []
        for r, (w, strat) in enumerate(zip(fleet.worlds, strategies, strict=True)):
            run = PythonDecisions(w, strat, name)
            run.on_first_decision = partial(self._first_decision, r)
            self.runners.append(run)

    def _first_decision(self, r: int, keys: tuple[str, ...]) -> None:
        """Relay ``r``'s strategy decided for the first time: its rows get the info columns
        (those recorded before keep NaN there), and every relay must report the same keys."""
        from relaysim.engine.state import set_recording, set_rows, stretch_result

        if self.keys is None:
            self.keys = keys
        elif keys != self.keys:
            raise TypeError(f"the relays' strategies report different info keys: {self.keys} and {keys}")
        w = self.fleet.worlds[r]
        rows = stretch_result(w.state)[Stretch.rows]
        trace, links = w.trace_buffers(len(keys))
        trace[:rows] = np.nan
        trace[:rows, : w.trace_out.shape[1]] = w.trace_out[:rows]
        links[:rows] = w.links_out[:rows]
        w.info = np.full(len(keys), np.nan)
        w.trace_out, w.links_out = trace, links
        set_recording(w.state, trace, links, w.info)
        set_rows(w.state, rows)  # the rows recorded before it, kept
        self.runners[r].keys = keys

    def __call__(self, k: int, k_end: int) -> int:
        f = self.fleet
        states, net, at = f.states, f.net, f.net_at
        for tick in range(k, k_end):
            for st, run in zip(states, self.runners, strict=True):
                if run(st, tick, tick + 1, False, False) != tick + 1:
                    unflown_network(st, tick, at)
                    return tick
            net_period(states, net, tick, at)
        return k_end


def fleet_control(env, fleet: Fleet, periods: int, recorder, runner, strategy_name: str):
    """The control process of several relays: stretches of every relay in lockstep (``runner``:
    :class:`FusedFleet` or :class:`EventFleet`) up to each block's end or the recording buffers'
    capacity, each relay's rows to the recorder."""
    from relaysim.engine.processes import CONTROL, CSI, At, invalid_heading
    from relaysim.engine.state import INVALID_HEADING, RELAY_LOST, reset_stretch, stretch_result

    worlds, states = fleet.worlds, fleet.states
    lead, *_ = worlds
    every, cap, dt_us = lead.scenario.record.every_periods, lead.rows_capacity, lead.dt_us
    started = False
    yield At(env, 0, CSI)
    k = 0
    while k < periods:
        k_end = min(periods, fleet.block_end, k + (cap - 1) * every)
        for st in states:
            reset_stretch(st)
        try:
            k_stop = runner(k, k_end)
        finally:
            keys = runner.keys or ()
            if not started:
                recorder.start_columns(keys)
                started = True
            elif keys:
                recorder.start_columns(keys)  # (adds the info columns if none were written yet)
            for r, w in enumerate(worlds):  # what was recorded, kept even when the stretch failed
                rows = stretch_result(w.state)[Stretch.rows]
                if rows:
                    recorder.append(w.trace_out[:rows], w.links_out[:rows], keys, relay=r)
        for w in worlds:
            w.periods_done = k_stop
        for r, w in enumerate(worlds):
            _, _, status, fail_dx, fail_dy, _, _ = stretch_result(w.state)
            if status == RELAY_LOST:  # the run ends here: one relay of the network is lost
                for v in worlds:
                    v.periods_done = k_stop + 1
                w.lost_after = k_stop + 1
                return
            if status == INVALID_HEADING:
                who = f"{strategy_name} (relay {fleet.relay_ids[r]})"
                raise invalid_heading(who, k_stop, fail_dx, fail_dy)
        yield At(env, (k_stop - k) * dt_us, CONTROL)
        k = k_stop
    for w in worlds:
        w.periods_done = periods


def simulate_fleet(s, *, out_dir, progress, run_id, options):
    """A run of several relays (see the module docstring); what :func:`~relaysim.engine.run.simulate`
    returns."""
    import time
    from concurrent.futures import ThreadPoolExecutor
    from pathlib import Path

    import simpy

    from relaysim import registry
    from relaysim.engine import processes as P
    from relaysim.engine import run as R
    from relaysim.engine.world import BLOCK_PERIODS
    from relaysim.errors import PLUGIN_ERRORS, StrategyLoadError, StrategyRuntimeError
    from relaysim.layout import trace_columns
    from relaysim.recorder import Recorder

    name = s.strategy
    origin = registry.info(name)
    fleet_ids = [r.id for r in s.fleet]
    views = [s.for_relay(r) for r in range(len(fleet_ids))]
    strats = [registry.create(name, v.params_for(name), options) for v in views]
    lead, *_ = strats
    hashes, provenance = R.run_identity(s, origin, type(lead).__module__, options, run_id)
    energy_on, wind_on = s.energy is not None, s.wind is not None
    rec = Recorder(
        out_dir, scenario_name=s.name, strategy=name, seed=s.seed, node_ids=s.node_ids, provenance=provenance,
        resolved_scenario=s.resolved(), chunk_rows=s.record.chunk_rows, links=s.record.links,
        trace_columns=trace_columns(energy_on, wind_on, True), relays=tuple(fleet_ids),
    )  # fmt: skip
    rec.open()
    started = time.perf_counter()
    try:
        for view, strat in zip(views, strats, strict=True):
            try:
                strat.reset(R.make_context(view, oracle=R.wants_oracle(strat)))
            except ValueError as exc:
                raise StrategyLoadError(f"strategy '{name}' cannot run this scenario: {exc}") from exc
            except PLUGIN_ERRORS as exc:
                raise StrategyRuntimeError(name, 0, f"reset() raised {type(exc).__name__}: {exc}") from exc
        mode, reason = R.choose_mode(s, lead, name)
        worlds, keys = [], ()
        for r, (view, strat) in enumerate(zip(views, strats, strict=True)):
            world, keys = R.build_world(view, strat, name, mode, relay_index=r, network=True)
            if world.replan is not None:
                if s.mode == "fused":
                    raise StrategyLoadError(
                        f"strategy '{name}' replans in Python: in fused mode not with several relays yet "
                        "(mode: auto or event runs it)"
                    )
                mode, reason = "event", "several relays: a strategy that replans in Python runs in event mode"
                worlds = []
                for q, (v, st) in enumerate(zip(views, strats, strict=True)):
                    world, _ = R.build_world(v, st, name, mode, relay_index=q, network=True)
                    worlds.append(world)
                keys = None
                break
            worlds.append(world)
        fleet = Fleet(s, worlds, fleet_ids)
        runner = FusedFleet(fleet, tuple(keys or ())) if mode == "fused" else EventFleet(fleet, strats, name)
        periods = s.duration.control_periods
        env = simpy.Environment()
        with ThreadPoolExecutor(1, thread_name_prefix="relaysim-motion") as pool:
            env.process(P.motion(env, fleet, periods, progress, pool if periods > BLOCK_PERIODS else None))
            ctrl = env.process(fleet_control(env, fleet, periods, rec, runner, name))
            env.run(until=ctrl)
        if progress is not None:
            progress(periods)
    except BaseException as exc:
        rec.fail(exc)
        raise
    wall = time.perf_counter() - started
    periods = s.duration.control_periods
    flown = min(w.periods_done for w in worlds)
    from relaysim.engine.state import totals
    from relaysim.layout import LinkRow

    psi = sum(totals(w.state)[Sum.achieved] for w in worlds) / periods
    planned = sum(totals(w.state)[Sum.planned] for w in worlds) / periods
    sums = fleet.net.sums
    summary = {
        "periods": flown,
        "duration_s": periods * s.control_period_s,
        "mean_throughput_bps": psi,
        "mean_planned_throughput_bps": planned,
        "mean_flow_bps": float(sums[NetSum.flow]) / periods,
        "mean_fair_bps": float(sums[NetSum.fair]) / periods,
        "availability": float(sums[NetSum.available]) / periods,
        "n_relays": len(worlds),
        "wall_s": wall,
        "us_per_period": wall / max(flown, 1) * 1e6,
        **R.run_facts(s, hashes, origin, mode, reason, R.wants_oracle(lead), options),
    }
    # Each relay's energy and wind figures, as relay_<index>_<figure> (index in relays order).
    for r, w in enumerate(worlds):
        for key, value in {**R.energy_summary(w), **R.wind_summary(w)}.items():
            summary[f"relay_{r}_{key}"] = value
    if energy_on:
        summary["relay_lost"] = any(w.lost_after is not None for w in worlds)
    link_mean = np.stack([w.links[LinkRow.RATE_SUM] / periods for w in worlds])
    rec.close(summary, {"mean_rate_bps": link_mean})
    return R.RunResult(
        scenario=s.name,
        strategy=name,
        seed=s.seed,
        periods=periods,
        mean_throughput_bps=psi,
        mean_planned_throughput_bps=planned,
        link_mean_rate_bps={
            f"{rid}:{node}": float(link_mean[r, i])
            for r, rid in enumerate(fleet_ids)
            for i, node in enumerate(s.node_ids)
        },
        wall_s=wall,
        out_dir=Path(out_dir),
        summary=summary,
    )
