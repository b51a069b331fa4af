"""The SimPy processes of a run and the order they keep within one instant.

The clock counts integer microseconds. Events carry a *phase* as their SimPy priority, so at any
instant they fire in this fixed order whatever order they were scheduled in:

    MOTION (1) < CSI (2) < DELIVERY (3) < CONTROL (4) < RECORD (5)

* motion: every block of control periods, advance mission UAVs along their paths and draw the
  fading of every link for the block (vectorised);
* CSI feedback: every CSI period, each node measures its CSI (true CSI times the log-normal
  estimation error) and sends it with its position; the report arrives after the latency (a real
  delayed event; at once when the latency is 0) unless it is lost;
* control: every control period, the relay builds the observation, the strategy decides, the
  relay turns and advances; achieved rates are accumulated for the summary;
* record: every ``record.every_periods`` control periods, one trace row (and link rows).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from simpy import Environment
from simpy.events import Event

from relaysim._jit import bind
from relaysim.engine.kernels import (
    CSI_REP,
    CSI_TIME,
    D_TRUE,
    H_TRUE,
    HX,
    HY,
    LINK_COLUMNS,
    RATES_REP,
    TRACE_BASE,
    X,
    Y,
    fly,
    record_row,
    sense_and_receive,
)
from relaysim.engine.world import BLOCK_PERIODS, World
from relaysim.errors import StrategyRuntimeError
from relaysim.strategy import Decision, Observation

MOTION, CSI, DELIVERY, CONTROL, RECORD = 1, 2, 3, 4, 5
US = 1_000_000


def us(seconds: float) -> int:
    return round(seconds * US)


class At(Event):
    """An event that fires ``delay`` microseconds from now in the given phase."""

    def __init__(self, env: Environment, delay: int, phase: int) -> None:
        # NOTE: inlined Event.__init__ + Timeout for speed; one is created per control period.
        self.env = env
        self.callbacks = []
        self._value = None
        self._ok = True
        env.schedule(self, phase, delay)  # type: ignore[arg-type]  # any int orders the heap


def deliver_later(env: Environment, delay_us: int, report: tuple, arrive) -> None:
    """Schedule a CSI report's arrival at the relay as a SimPy event in the delivery phase."""
    ev = At(env, delay_us, DELIVERY)
    ev._value = report
    ev.callbacks.append(arrive)


def invalid_heading(strategy_name: str, tick: int, dx: float, dy: float) -> StrategyRuntimeError:
    return StrategyRuntimeError(
        strategy_name, tick, f"decided an invalid heading ({dx}, {dy}); it must be finite and non-zero"
    )


def motion(env: Environment, world: World, periods: int, dt_us: int, progress: Callable[[int], None] | None):
    yield At(env, 0, MOTION)
    k = 0
    while k < periods:
        block = min(BLOCK_PERIODS, periods - k)
        world.fill_block(k, block)
        if progress is not None:
            progress(k)
        k += block
        yield At(env, block * dt_us, MOTION)


def csi_feedback(env: Environment, world: World, period_us: int, dt_us: int, end_us: int):
    """Every CSI period each node measures and reports; reports arrive after the latency."""
    s = world.scenario
    n = world.n_links
    latency_us = us(s.csi.latency_s)
    perfect = latency_us == 0 and world.err_rngs is None and world.loss_rngs is None
    L, relay, dz2, chan = world.links, world.relay, world.dz2, world.chan_params
    all_received = np.ones(n, dtype=np.bool_)
    links_flat, node_rep_flat, table_flat = world.links_flat, world.node_rep_flat, world.table_flat
    sense_receive = bind(
        sense_and_receive,
        0,
        0.0,
        relay,
        links_flat,
        links_flat,
        dz2,
        chan,
        links_flat,
        node_rep_flat,
        table_flat,
        all_received,
    )

    def arrive(event):
        world.deliver(*event.value)

    yield At(env, 0, CSI)
    if perfect and period_us % dt_us == 0:
        # The paper's case, kept lean: measure at each tick and deliver at once.
        for tick in range(0, end_us // dt_us, period_us // dt_us):
            world.planned_psi, world.missing_reports = sense_receive(
                tick - world.block_start,
                tick * dt_us / US,
                relay,
                world.node_block_flat,
                world.fade_block_flat,
                dz2,
                chan,
                links_flat,
                node_rep_flat,
                table_flat,
                all_received,
            )
            world.true_tick = tick
            yield At(env, period_us, CSI)
        return
    while env.now < end_us:
        tick, rem = divmod(int(env.now), dt_us)
        now_s = env.now / US
        if rem == 0:
            world.true_link_state(tick)
            h, d = L[H_TRUE], L[D_TRUE]
            xy = world.node_xy_block[tick - world.block_start]
        else:
            h, d, xy = world.sense_between(now_s, tick)
        r = int(env.now) // period_us - world.csi_first
        csi = h * world.csi_gain_block[r]
        received = world.csi_recv_block[r]
        if latency_us == 0:
            world.deliver(now_s, csi, d, xy, received)
        else:
            deliver_later(env, latency_us, (now_s, csi.copy(), d.copy(), xy.copy(), received.copy()), arrive)
        yield At(env, period_us, CSI)


def control(
    env: Environment,
    world: World,
    strategy,
    strategy_name: str,
    periods: int,
    dt_us: int,
    max_turn_rad: float,
    speed_mps: float,
    on_first_decision,
):
    """The control loop: one observation, decision and kinematic step per control period.

    Until the relay holds a report from every node it keeps its heading (the strategy is not
    asked: it would have nothing to act on)."""
    dt_s = world.dt_s
    step_m = speed_mps * dt_s
    relay = world.relay
    relay_xy, heading = relay[X : Y + 1], relay[HX : HY + 1]
    L, range_m = world.links, world.range_m
    node_rep, csi_rep, csi_time, rates_rep = world.node_rep, L[CSI_REP], L[CSI_TIME], L[RATES_REP]
    decide = strategy.decide
    isfinite = math.isfinite
    links_flat, table_flat = world.links_flat, world.table_flat
    fly_ = bind(fly, relay, 0.0, 0.0, max_turn_rad, step_m, 0.0, links_flat, table_flat, range_m)
    new_observation = tuple.__new__  # NOTE: skips NamedTuple.__new__'s Python frame
    prev_psi = math.nan
    achieved_sum = planned_sum = 0.0
    first = True
    k = 0
    yield At(env, 0, CONTROL)
    try:
        for k in range(periods):  # noqa: B007 - k is read in finally
            t_s = k * dt_us / US  # the same float as the CSI process's env.now / US
            if world.true_tick != k:
                world.true_link_state(k)
            psi = world.planned_psi
            dx = dy = 0.0
            if world.missing_reports == 0:
                try:
                    decision = decide(
                        new_observation(
                            Observation,
                            (
                                k,
                                t_s,
                                relay_xy,
                                heading,
                                node_rep,
                                csi_rep,
                                csi_time,
                                rates_rep,
                                psi,
                                prev_psi,
                            ),
                        )
                    )
                    h = decision.heading if type(decision) is Decision else None
                    if type(h) is tuple and len(h) == 2:
                        dx, dy = float(h[0]), float(h[1])
                    else:
                        dx, dy = _direction(decision)
                except Exception as exc:  # noqa: BLE001 - any plugin failure stops the run
                    raise StrategyRuntimeError(strategy_name, k, f"{type(exc).__name__}: {exc}") from exc
                if not (isfinite(dx) and isfinite(dy)) or (dx == 0.0 and dy == 0.0):
                    raise invalid_heading(strategy_name, k, dx, dy)
                if first:
                    on_first_decision(tuple(decision.info))
                    first = False
                world.info = decision.info
            achieved_sum += fly_(relay, dx, dy, max_turn_rad, step_m, t_s, links_flat, table_flat, range_m)
            planned_sum += psi
            prev_psi = psi
            yield At(env, dt_us, CONTROL)
        k = periods
    finally:
        world.periods_done = k
        world.achieved_sum = achieved_sum
        world.planned_sum = planned_sum


def record(env: Environment, world: World, recorder, every: int, dt_us: int, end_us: int):
    """Every ``every`` control periods, append the period just decided to the recorder."""
    n = world.n_links
    link_rows = np.empty((1, n, len(LINK_COLUMNS)))
    yield At(env, 0, RECORD)
    while env.now < end_us:
        k = int(env.now) // dt_us
        keys = recorder.info_keys
        trace_row = np.empty((1, len(TRACE_BASE) + len(keys)))
        record_row(
            k, k * dt_us / US, world.relay, world.links_flat, world.planned_psi, trace_row[0], link_rows[0]
        )
        info = world.info
        for c, key in enumerate(keys):
            trace_row[0, len(TRACE_BASE) + c] = info.get(key, math.nan)
        recorder.append(trace_row, link_rows, keys)
        yield At(env, every * dt_us, RECORD)


def _direction(decision) -> tuple[float, float]:
    """The (dx, dy) of a decision, or TypeError / ValueError saying what is wrong with it."""
    if type(decision) is not Decision:
        raise TypeError(f"decide() must return a relaysim Decision, got {type(decision).__name__}")
    h = decision.heading
    if type(h) is not tuple and np.shape(h) != (2,):
        raise ValueError(f"Decision.heading must have shape (2,), got {np.shape(h)}")
    if len(h) != 2:
        raise ValueError(f"Decision.heading must have 2 components, got {len(h)}")
    return float(h[0]), float(h[1])
