"""The SimPy processes of a run and the order they keep within one instant.

The clock counts integer microseconds. Events carry a *phase* as their SimPy priority, so at any
instant they fire in this fixed order whatever order they were scheduled in:

    MOTION (1) < CSI (2) < DELIVERY (3) < CONTROL (4)

* motion: every block of control periods, advance mission UAVs along their paths and draw the
  fading of every link and the CSI error and loss for the block (vectorised);
* CSI between ticks: when the CSI period is not a whole number of control periods, each CSI
  instant that falls between two ticks is its own event (the relay part-way along a period);
* delivery: a CSI report measured earlier reaches the relay (CSI latency);
* control: the periods themselves, in *stretches*. Each stretch runs the steps of
  :mod:`relaysim.engine.period` for every period up to the next instant at which one of the
  events above needs Python (a new block, a delivery, a CSI instant between ticks): from Python
  around the strategy's ``decide`` (event mode, :class:`PythonDecisions`) or in one compiled
  call with the strategy's decision kernel (fused mode). Both modes share this planning, so
  they run the same steps in the same order and give identical results.

A stretch stops before a tick's CSI phase (a new block), right after it (a delivery due at that
tick, which must land before the period's control), or after the whole period before an event
that falls between ticks. On-tick CSI instants and recording happen inside the steps.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Mapping
from concurrent.futures import Executor

import numpy as np
from simpy import Environment
from simpy.events import Event

from relaysim.compiled import bind
from relaysim.engine import period
from relaysim.engine.frames import Frames, Sums
from relaysim.engine.state import (
    INVALID_HEADING,
    RELAY_LOST,
    observation_arrays,
    reset_stretch,
    set_recording,
    set_replan,
    stretch_result,
    totals,
)
from relaysim.engine.world import BLOCK_PERIODS, World
from relaysim.errors import PLUGIN_ERRORS, StrategyRuntimeError
from relaysim.layout import CmdField, Stretch
from relaysim.strategy import Decision, InfoBuffer, Observation, info_number

MOTION, CSI, DELIVERY, CONTROL = 1, 2, 3, 4
US = 1_000_000


class At(Event):
    """An event that fires ``delay`` microseconds from now in the given phase."""

    def __init__(self, env: Environment, delay: int, phase: int) -> None:
        # NOTE: inlined Event.__init__ + Timeout for speed.
        self.env = env
        self.callbacks = []
        self._value = None
        self._ok = True
        env.schedule(self, phase, delay)  # type: ignore[arg-type]  # any int orders the heap


def invalid_heading(strategy_name: str, tick: int, dx: float, dy: float) -> StrategyRuntimeError:
    return StrategyRuntimeError(
        strategy_name, tick, f"decided an invalid heading ({dx}, {dy}); it must be finite and non-zero"
    )


def motion(
    env: Environment,
    world: World,
    periods: int,
    progress: Callable[[int], None] | None,
    pool: Executor | None = None,
):
    """Install each block of control periods at its first tick; with a ``pool``, draw the next
    block in it while the current one runs."""
    yield At(env, 0, MOTION)
    k = 0
    ahead = None
    while k < periods:
        size = min(BLOCK_PERIODS, periods - k)
        world.install_block(ahead.result() if ahead is not None else world.draw_block(k, size))
        nxt = k + size
        ahead = None
        if pool is not None and nxt < periods:
            ahead = pool.submit(world.draw_block, nxt, min(BLOCK_PERIODS, periods - nxt))
        if progress is not None:
            progress(k)
        k = nxt
        yield At(env, size * world.dt_us, MOTION)


def next_off_tick(world: World, t_us: int, end_us: int) -> int | None:
    """The first CSI instant at or after ``t_us`` (µs, before ``end_us``) that falls between two
    control ticks, or None. Computed, not listed: memory stays flat in the run length."""
    p, dt = world.csi_period_us, world.dt_us
    if p % dt == 0:
        return None
    i = -(-t_us // p)
    while i * p < end_us:  # at most dt / gcd(p, dt) steps: instants on ticks recur with that period
        if (i * p) % dt:
            return i * p
        i += 1
    return None


class Deliveries:
    """CSI reports in flight: scheduled as SimPy delivery events; the earliest time is known."""

    def __init__(self, env: Environment, world: World) -> None:
        self.env, self.world = env, world
        self.due: deque[int] = deque()  # delivery times (µs), ascending

    def _arrive(self, event) -> None:
        self.due.popleft()
        period.deliver(self.world.state, *event.value)

    def send(self, t_meas_us: int, report: tuple) -> None:
        """Schedule ``report`` (measured at ``t_meas_us``) to arrive after the latency."""
        at = t_meas_us + self.world.latency_us
        ev = At(self.env, at - int(self.env.now), DELIVERY)
        ev._value = report
        ev.callbacks.append(self._arrive)
        self.due.append(at)


def csi_between_ticks(env: Environment, world: World, deliveries: Deliveries, end_us: int):
    """Measure and report at the CSI instants between ticks (the control process stops its
    stretches so that the relay has flown exactly the periods before each)."""
    t_us = next_off_tick(world, 0, end_us)
    while t_us is not None:
        yield At(env, t_us - int(env.now), CSI)
        tick = t_us // world.dt_us
        t_s = t_us / US
        h, d, xy = world.sense_between(t_s, tick)
        r = t_us // world.csi_period_us - world.block.csi_first
        csi = h * world.block.gain[r]
        received = world.block.received[r].copy()
        if world.latency_us == 0:
            period.deliver(world.state, t_s, csi, d, xy, received)
        else:
            deliveries.send(t_us, (t_s, csi, d, xy, received))
        t_us = next_off_tick(world, t_us + 1, end_us)


class Pause:
    """Where the control process waits for Python every ``every`` periods (the Gymnasium
    environment's steps): at tick ``next``, after its CSI phase and deliveries, before its
    control. ``reached`` succeeds (with the tick) when it waits there; :meth:`resume` goes on."""

    def __init__(self, env: Environment, every: int) -> None:
        self.env, self.every = env, every
        self.next = 0
        self.reached = env.event()
        self._resume: Event | None = None

    def wait(self, k: int) -> Event:
        self.next = k + self.every
        self._resume = self.env.event()
        self.reached.succeed(k)
        return self._resume

    def resume(self) -> None:
        assert self._resume is not None, "resume() before the control process waited"
        self.reached = self.env.event()
        self._resume.succeed()


class PythonDecisions:
    """Event mode's stretch: the period steps called from Python around ``strategy.decide``."""

    def __init__(self, world: World, strategy, name: str) -> None:
        self.world, self.strategy, self.name = world, strategy, name
        #: Called with the info keys of the first decision (set by the control process).
        self.on_first_decision: Callable[[tuple[str, ...]], None] = lambda keys: None
        st = world.state
        self._pre = bind(period.pre, st, 0, np.bool_(True))
        self._post_pre = bind(period.post_pre, st, 0, 0.0, 0.0, np.bool_(True), 0, 0.0, 0.0, 0.0)
        self._csi = bind(period.csi_phase, st, 0)
        self.first_info = None
        #: The info of the latest decision (kept across stretches for a lost relay's row).
        self.latest_info = None
        self.keys: tuple[str, ...] = ()

    def __call__(self, st, k: int, k_end: int, skip_csi: bool, csi_at_end: bool) -> int:
        if k == k_end:  # only the CSI phase of k_end is due
            if csi_at_end and not skip_csi:
                self._csi(st, k_end)
            return k_end
        world = self.world
        # Copies of the state, refreshed by the steps: what the strategy writes into them is lost.
        relay_xy, heading, node_rep, csi_rep, csi_time, rates_rep, energy, links = observation_arrays(st)
        decide, post_pre = self.strategy.decide, self._post_pre
        dt_us, every, name = world.dt_us, world.scenario.record.every_periods, self.name
        new_observation = tuple.__new__  # NOTE: skips NamedTuple.__new__'s Python frame
        last = k_end - 1
        end_then = period.NEXT_CSI if csi_at_end else period.NEXT_NONE
        ready, psi, prev = self._pre(st, k, not skip_csi)
        nan = math.nan
        info = self.latest_info
        for k_ in range(k, k_end):
            dx = dy = 0.0
            speed = climb = target = nan
            if ready:
                t_s = k_ * dt_us / US
                try:
                    decision = decide(
                        new_observation(
                            Observation,
                            (k_, t_s, relay_xy, heading, node_rep, csi_rep, csi_time, rates_rep, psi, prev,
                             energy, links),
                        )
                    )  # fmt: skip
                    if type(decision) is not Decision:
                        _direction(decision)  # raises, saying what it got
                    h, info, v_cmd, vz_cmd, z_cmd = decision  # NOTE: one unpack, not five look-ups
                    if type(h) is tuple and len(h) == 2:
                        dx, dy = h
                        if type(dx) is not float or type(dy) is not float:
                            dx, dy = float(dx), float(dy)
                    else:
                        dx, dy = _direction(decision)
                    if v_cmd is not None or vz_cmd is not None or z_cmd is not None:
                        speed, climb, target = _commands(v_cmd, vz_cmd, z_cmd)
                    if self.first_info is None:
                        self.first_info = info
                        self.on_first_decision(_info_keys(info))
                    if k_ % every == 0:
                        self._copy_info(info)
                except PLUGIN_ERRORS as exc:  # any plugin failure (or exit) stops the run
                    raise StrategyRuntimeError(name, k_, f"{type(exc).__name__}: {exc}") from exc
            status, ready, psi, prev = post_pre(
                st, k_, dx, dy, ready, period.NEXT_PERIOD if k_ != last else end_then, speed, climb, target
            )
            if status:
                self.latest_info = info
                if status == RELAY_LOST and k_ % every and info is not None:
                    self._lost_row(info, k_)
                return k_
        self.latest_info = info
        return k_end

    def _lost_row(self, info, tick: int) -> None:
        """The relay was lost in ``tick``, which is not a recorded period but is recorded all
        the same: its row gets the diagnostics of the latest decision (its own), as in fused
        mode, not those of the latest recorded period."""
        try:
            self._copy_info(info)
        except PLUGIN_ERRORS as exc:
            raise StrategyRuntimeError(self.name, tick, f"{type(exc).__name__}: {exc}") from exc
        period.rerecord_info(self.world.state)

    def _copy_info(self, info) -> None:
        """This period's diagnostics into the array recorded with its row."""
        out = self.world.info
        if type(info) is InfoBuffer and len(info.array) == len(out):
            out[:] = info.array
        elif isinstance(info, Mapping):
            for c, key in enumerate(self.keys):
                out[c] = info_number(key, info.get(key, math.nan))
        else:
            raise TypeError(f"Decision.info must be a mapping of numbers, got {type(info).__name__}")


def _info_keys(info) -> tuple[str, ...]:
    """The info keys of a first decision (ValueError / TypeError saying what is wrong)."""
    if not isinstance(info, Mapping):
        raise TypeError(f"Decision.info must be a mapping of numbers, got {type(info).__name__}")
    keys = tuple(info)
    for key in keys:
        if not isinstance(key, str):
            raise TypeError(f"Decision.info key {key!r} is not a string")
        info_number(key, info[key])
    return keys


def control(
    env: Environment,
    world: World,
    runner,
    periods: int,
    recorder,
    keys: tuple[str, ...] | None,
    strategy_name: str,
    pause: Pause | None = None,
    frames: Frames | None = None,
):
    """The control process: plan stretches around the events that need Python and run them
    with ``runner`` (:class:`PythonDecisions`, or the compiled ``run_stretch``). ``keys``: the
    strategy's info keys, or None until its first decision (event mode). Either way the trace's
    info columns start at the first decision (rows recorded before it get NaN there), so that a
    run in which the strategy never decides has none in either mode. With a ``pause``, it
    also stops every ``pause.every`` periods, where a decision would be taken (after the tick's
    CSI phase and deliveries, before its control), until :meth:`Pause.resume`. With
    ``frames`` (relaysim.engine.frames), it stops at the same place at each frame's tick and
    publishes the run's state there."""
    st = world.state
    dt_us = world.dt_us
    every = world.scenario.record.every_periods
    cap = world.rows_capacity
    end_us = periods * dt_us
    deliveries = Deliveries(env, world)
    if next_off_tick(world, 0, end_us) is not None:
        env.process(csi_between_ticks(env, world, deliveries, end_us))
    latency_us = world.latency_us
    # On-tick CSI instants repeat every lcm(CSI period, control period).
    on_tick_every = math.lcm(world.csi_period_us, dt_us) // dt_us
    held: list[tuple[np.ndarray, np.ndarray]] = []  # rows recorded before the first decision
    known, keys = keys, None  # fused mode knows the keys, but its columns wait for a decision too

    def flush(rows: int) -> None:
        if rows == 0:
            return
        trace, links = world.trace_out[:rows], world.links_out[:rows]
        if keys is None:
            held.append((trace.copy(), links.copy()))
            return
        recorder.append(trace, links, keys)

    def start_columns(new_keys: tuple[str, ...]) -> None:
        nonlocal keys
        keys = new_keys
        if frames is not None:
            frames.keys = new_keys
        recorder.start_columns(new_keys)
        for trace, links in held:
            recorder.append(trace, links, ())
        held.clear()

    def first_decision(new_keys: tuple[str, ...]) -> None:
        """Event mode: the keys are known now (the stretch's rows so far are held first)."""
        flush(stretch_result(st)[Stretch.rows])
        start_columns(new_keys)
        world.info = np.full(len(new_keys), np.nan)
        world.trace_out, world.links_out = world.trace_buffers(len(new_keys))
        set_recording(st, world.trace_out, world.links_out, world.info)
        if isinstance(runner, PythonDecisions):
            runner.keys = new_keys

    if isinstance(runner, PythonDecisions):
        runner.on_first_decision = first_decision

    yield At(env, 0, CSI)
    k, skip_csi = 0, False
    try:
        while k < periods:
            if pause is not None and k == pause.next and skip_csi:
                yield pause.wait(k)
            if frames is not None:
                frames.next = max(frames.next, k)
                if k == frames.next and skip_csi:
                    frames.publish(k, _sums(st))
            now = k * dt_us
            limit = min(periods, world.block_end, k + (cap - 1) * every)
            k_end, csi_at_end = limit, False
            candidates = [deliveries.due[0]] if deliveries.due else []
            if pause is not None:  # like a delivery due on that tick: its CSI phase, then stop
                candidates.append(pause.next * dt_us)
            if frames is not None:  # the same
                candidates.append(frames.next * dt_us)
            if latency_us:
                first = -(-(k + skip_csi) // on_tick_every) * on_tick_every
                candidates.append(first * dt_us + latency_us)
            off_tick = next_off_tick(world, now, end_us)
            if off_tick is not None:
                candidates.append(off_tick)
            if candidates:
                tick, rem = divmod(min(candidates), dt_us)
                if rem == 0 and tick < limit:
                    k_end, csi_at_end = tick, True
                elif rem and tick + 1 < limit:
                    k_end = tick + 1
            reset_stretch(st)
            try:
                k_stop = runner(st, k, k_end, skip_csi, csi_at_end)
            except BaseException:
                flush(stretch_result(st)[Stretch.rows])  # keep what was recorded before the failure
                raise
            rows, measured, status, fail_dx, fail_dy, decided, replanning = stretch_result(st)
            if keys is None and known is not None and (decided or status == INVALID_HEADING):
                start_columns(known)  # fused mode: the kernel decided (an invalid heading too)
            world.periods_done = k_stop
            flush(rows)
            if status == RELAY_LOST:  # the run ends here; what was recorded is kept
                world.periods_done = world.lost_after = k_stop + 1
                if frames is not None:
                    frames.publish(k_stop + 1, _sums(st), last=True)
                return
            if status:
                raise invalid_heading(strategy_name, k_stop, fail_dx, fail_dy)
            for m in range(measured):
                deliveries.send(*world.measured.report(m, dt_us))
            if replanning:  # stopped before period k_stop's control (its CSI phase has run)
                replan(world, k_stop, strategy_name)
                k, skip_csi = k_stop, True
                yield At(env, k * dt_us - now, CONTROL)
                continue
            k, skip_csi = k_stop, csi_at_end
            yield At(env, k * dt_us - now, CONTROL if csi_at_end else CSI)
        world.periods_done = periods
        if frames is not None:
            frames.publish(periods, _sums(st), last=True)
    finally:
        if pause is not None and not pause.reached.triggered:  # the end: nothing more to wait for
            pause.reached.succeed(world.periods_done)
        if keys is None and held:  # the strategy never decided
            keys = ()
            for trace, links in held:
                recorder.append(trace, links, ())


def _sums(st) -> Sums:
    """The run's psi, flow and fair sums so far (for a frame's means)."""
    achieved, _, flow, fair = totals(st)
    return Sums(achieved, flow, fair)


def replan(world: World, tick: int, strategy_name: str) -> None:
    """Fused mode: the strategy's replan step (relaysim.strategy.FusedDecide.replan) before the
    control of ``tick``, with the observation event mode's ``decide`` would see there; the next
    is due ``replan_every`` periods on."""
    assert world.replan is not None
    st = world.state
    ready, psi, prev = period.pre(st, tick, False)  # the period's link state (again: the same)
    assert ready, "a stretch stops for a replan only where the strategy decides"
    relay_xy, heading, node_rep, csi_rep, csi_time, rates_rep, energy, links = observation_arrays(st)
    obs = Observation(tick, tick * world.dt_us / US, relay_xy, heading, node_rep, csi_rep, csi_time,
                      rates_rep, psi, prev, energy, links)  # fmt: skip
    try:
        world.replan(obs)
    except PLUGIN_ERRORS as exc:
        raise StrategyRuntimeError(strategy_name, tick, f"replan: {type(exc).__name__}: {exc}") from exc
    set_replan(st, tick + world.replan_every)


def _commands(speed, climb, target) -> tuple[float, float, float]:
    """A decision's speed, climb and target altitude as the engine takes them, as a controls
    kernel's command (None or nan: hold; +-inf: as far as the limits allow), or TypeError saying
    what is wrong."""
    out = []
    for name, value in zip(CmdField.names(), (speed, climb, target), strict=True):
        if value is None:
            out.append(math.nan)
            continue
        if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
            raise TypeError(f"Decision.{name} = {value!r:.60} is not a number (or None)")
        try:
            out.append(float(value))
        except OverflowError:
            raise TypeError(f"Decision.{name} = {value!r:.60} is too large for a float") from None
    return out[CmdField.speed_mps], out[CmdField.climb_mps], out[CmdField.target_altitude_m]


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
