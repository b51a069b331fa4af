"""Frames: the run's latest state, published to sinks at a bounded rate, and the run's pace.

The Parquet recorder is the run's one sink of record; a :class:`Sink` here (the live view,
:mod:`relaysim.live`) is another, fed a :class:`dict` frame of the latest state now and then. The
control process (:func:`relaysim.engine.processes.control`) stops its stretches at
:attr:`Frames.next`, as it does for a Gymnasium step (after that tick's CSI phase, before its
control) and calls :meth:`Frames.publish` there. Stopping a stretch changes nothing in the
results: a stretch may end at any tick (a CSI delivery ends them too), so a run gives the same
trace with frames as without.

Frames are spaced in simulated time: every ``pace / FRAME_HZ`` simulated seconds when paced
(``--pace``: simulated seconds per wall second), else as far apart as lets about
:data:`FRAME_HZ` of them happen each wall second (measured as the run goes). At a frame the run
sleeps as long as its pace asks, and waits while a sink has paused it (:class:`Clock`).
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any, NamedTuple, Protocol

from relaysim.layout import LinkRow, OwnField, RelaySlot

#: Frames a wall second, at most (the page draws at the screen's rate, so more would be lost).
FRAME_HZ = 20.0

#: The first frames' spacing (control periods), before the run's speed is known, and the most.
FIRST_SPACING, MAX_SPACING = 200, 2**40


class Sums(NamedTuple):
    """The run's sums so far of the metrics a frame shows (means since the previous frame)."""

    psi: float
    flow: float
    fair: float


class _Mark(NamedTuple):
    """Where a pace started (wall and simulated seconds, and the pace), or the previous frame
    (its wall time and tick, in ``sim``)."""

    wall: float
    sim: float
    pace: float | None = None


class Sink(Protocol):
    """Something that takes the run's frames (the live view). ``publish`` must not block: keep
    the latest frame and return."""

    def publish(self, frame: dict[str, Any]) -> None: ...


#: The paces a clock takes (simulated seconds a wall second): from a millisecond of flight a
#: second to a billion seconds a second (faster than any run goes anyway).
PACE_RANGE = (1e-3, 1e9)


def check_pace(pace: float | None) -> float | None:
    """``pace`` if it is None or a number within :data:`PACE_RANGE`, else ValueError saying so."""
    if pace is None:
        return None
    lo, hi = PACE_RANGE
    if isinstance(pace, bool) or not isinstance(pace, int | float) or not (lo <= pace <= hi):
        raise ValueError(
            f"pace must be a number of simulated seconds a wall second from {lo:g} to {hi:g}, "
            f"got {pace!r:.40}"
        )
    return float(pace)


class Clock:
    """The run's pace and pause, shared between the run (which reads them at each frame) and a
    sink's controls (which set them from another thread). ``pace``: simulated seconds per wall
    second (:data:`PACE_RANGE`), None: as fast as possible."""

    def __init__(self, pace: float | None = None) -> None:
        self._pace = check_pace(pace)
        self.pace_changed = False  # set once: a replay's default pace holds until then
        self._running = threading.Event()
        self._running.set()
        self._changed = threading.Event()

    @property
    def pace(self) -> float | None:
        return self._pace

    @pace.setter
    def pace(self, value: float | None) -> None:
        self._pace = check_pace(value)
        self.pace_changed = True
        self._changed.set()

    @property
    def paused(self) -> bool:
        return not self._running.is_set()

    def pause(self) -> None:
        self._running.clear()
        self._changed.set()

    def resume(self) -> None:
        self._running.set()
        self._changed.set()

    def wait_running(self) -> float:
        """Block while paused; the wall seconds spent waiting."""
        if self._running.is_set():
            return 0.0
        started = time.perf_counter()
        self._running.wait()
        return time.perf_counter() - started

    def sleep(self, seconds: float) -> None:
        """Sleep ``seconds`` of wall time (at most an hour at a time), or less if the pace or
        pause changes meanwhile."""
        self._changed.clear()
        if seconds > 0:
            self._changed.wait(min(seconds, 3600.0))


class Frames:
    """Where and how often the control process publishes frames (see the module docstring)."""

    def __init__(self, world, sinks: list[Sink], clock: Clock, strategy=None) -> None:
        self.world, self.sinks, self.clock = world, list(sinks), clock
        self.strategy = strategy
        #: The strategy's info keys, once known (the control process sets them).
        self.keys: tuple[str, ...] | None = None
        self.next = 0
        self.dt_s = world.dt_s
        self._spacing = FIRST_SPACING
        self._anchor: _Mark | None = None  # where the current pace started
        self._last: _Mark | None = None  # the previous frame (its tick in sim)
        self._sums, self._sums_at = Sums(0.0, 0.0, 0.0), 0  # at the previous frame, and its tick

    def publish(self, k: int, sums: Sums, last: bool = False) -> None:
        """The pace's sleep, then the frame at tick ``k`` (``sums``: the run's psi, flow and fair
        sums so far) to every sink, then the pause's wait (``last``: the run's last frame, after
        its last period: no pause), and the next frame's tick. A pause asked for meanwhile is
        shown: the frame says so, and a fresh one follows the resume."""
        clock = self.clock
        pace = clock.pace
        t = k * self.dt_s
        now = time.perf_counter()
        if self._anchor is None or self._anchor.pace != pace:
            self._anchor = _Mark(now, t, pace)
        if pace is not None:  # the run's end comes at its pace too
            a = self._anchor
            clock.sleep(a.wall + (t - a.sim) / pace - time.perf_counter())
        now = time.perf_counter()
        frame = self.frame(k, sums, now)
        frame["done"] = last
        for sink in self.sinks:
            sink.publish(frame)
        if not last and clock.paused:
            if not frame["paused"]:  # paused since the frame was made: say so before waiting
                frame = {**frame, "paused": True}
                for sink in self.sinks:
                    sink.publish(frame)
            clock.wait_running()
            self._anchor = None  # the pace starts again from here
            frame = {**frame, "paused": False, "pace": None}
            for sink in self.sinks:
                sink.publish(frame)
            now = time.perf_counter()
        if clock.pace != pace:
            self._anchor = None
        if not last:
            self.next = k + self.spacing(k, now)
        self._last = _Mark(now, k)

    def spacing(self, k: int, now: float) -> int:
        """Control periods to the next frame."""
        pace = self.clock.pace
        if pace is not None:
            return max(1, min(round(pace / FRAME_HZ / self.dt_s), MAX_SPACING))
        if self._last is not None:
            wall, tick, _ = self._last
            if now > wall and k > tick:  # aim at FRAME_HZ frames a wall second at the speed just seen
                want = (k - tick) / (now - wall) / FRAME_HZ
                self._spacing = max(1, min(round(want), 4 * self._spacing, MAX_SPACING))
        return self._spacing

    def frame(self, k: int, sums: Sums, now: float) -> dict[str, Any]:
        """The run's state at tick ``k`` as plain numbers (JSON-ready): the relay, the nodes
        where they are, each link's rate, and psi, flow and fair averaged since the last frame."""
        w = self.world
        r, links, veh = w.relay, w.links, w.veh
        b = w.block
        j = min(max(k - b.start, 0), len(b.node_xy) - 1)
        nodes = b.node_xy[j].tolist() if len(b.node_xy) else []
        before, n = self._sums, max(1, k - self._sums_at)
        means = Sums(*((now_sum - was) / n for now_sum, was in zip(sums, before, strict=True)))
        self._sums, self._sums_at = sums, k
        relay: dict[str, Any] = {
            "x": float(r[RelaySlot.X]),
            "y": float(r[RelaySlot.Y]),
            "heading_deg": math.degrees(math.atan2(r[RelaySlot.HY], r[RelaySlot.HX])),
            "rates": [json_number(v) for v in links[LinkRow.RATE_TRUE]],
            "psi": json_number(means.psi),
            "flow": json_number(means.flow),
            "fair": json_number(means.fair),
            "altitude_m": json_number(veh[OwnField.altitude_m]),
            "target": self.target_now(),
        }
        if w.energy_on:
            relay["soc"] = json_number(veh[OwnField.soc])
            relay["solar_w"] = json_number(veh[OwnField.solar_w])
        if w.wind_on:
            relay["wind_mps"] = json_number(
                math.hypot(veh[OwnField.wind_east_mps], veh[OwnField.wind_north_mps])
            )
        pace = None
        if self._last is not None and now > self._last.wall and k > self._last.sim:
            pace = (k - self._last.sim) * self.dt_s / (now - self._last.wall)
        return {
            "type": "frame",
            "tick": k,
            "t": k * self.dt_s,
            "pace": pace,
            "paused": self.clock.paused,
            "pace_set": self.clock.pace,
            "nodes": nodes,
            "relays": [relay],
        }

    def target_now(self) -> list[float] | None:
        """The strategy's target or orbit centre, if it says (:data:`TARGET_KEYS`)."""
        t = target_of(self.strategy, self.keys, self.world.info)
        if t is None:
            return None
        try:
            x, y = map(float, t)
        except (TypeError, ValueError, OverflowError):  # not a pair of floats: nothing to draw
            return None
        return [x, y] if math.isfinite(x) and math.isfinite(y) else None


def json_number(v) -> float | None:
    """A float for JSON: None for nan and infinities."""
    v = float(v)
    return v if math.isfinite(v) else None


#: Info keys a strategy names its target or orbit centre with, in order of preference.
TARGET_KEYS = (("target_x_m", "target_y_m"), ("center_x_m", "center_y_m"))


def target_of(strategy, keys, info) -> tuple[float, float] | None:
    """What the view draws as the strategy's target or orbit centre: the strategy's
    ``view_target()`` when it has one (docs/plugins.md), else its latest info values
    ``target_x_m``/``target_y_m`` (or ``center_x_m``/``center_y_m``), else None."""
    method = getattr(strategy, "view_target", None)
    if callable(method):
        try:
            return method()
        except Exception:  # a drawing aid must never stop a run
            return None
    if keys is None:
        return None
    for kx, ky in TARGET_KEYS:
        if kx in keys and ky in keys and len(info) == len(keys):
            return info[keys.index(kx)], info[keys.index(ky)]
    return None
