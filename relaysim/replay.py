"""Replays of finished runs for the live view's page (``relaysim view RESULTS``): the recorded
trace and links of one scenario and seed, one relay per strategy on one map (paired seeds: the
same mission UAVs, so strategies compare side by side), played at a pace the page can change.

The frames are those of a live run (relaysim.engine.frames), built from the recorded rows: the
relay where a recorded period starts, each node where the links table puts it (``node_x_m``,
``node_y_m``), each link's achieved rate, and psi, flow and fair of that period.
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.dataset as ds

from relaysim.engine.frames import FRAME_HZ, Clock, json_number
from relaysim.errors import ResultsError
from relaysim.layout import TraceBase, TraceEnergy, TraceWind
from relaysim.results import read_table, results_folder

#: A replay at its default pace lasts this many wall seconds; "as fast as possible", this many.
DEFAULT_WALL_S, FASTEST_WALL_S = 60.0, 5.0

#: Trace columns a frame reads, by the frame's name for them (those a run lacks are left out).
SERIES = {
    "psi": TraceBase.throughput_bps.name,
    "flow": TraceBase.flow_bps.name,
    "fair": TraceBase.fair_bps.name,
    "altitude_m": TraceEnergy.altitude_m.name,
    "soc": TraceEnergy.soc.name,
    "solar_w": TraceEnergy.solar_w.name,
}
WIND = (TraceWind.wind_east_mps.name, TraceWind.wind_north_mps.name)


@dataclass
class Replay:
    """The recorded runs of one scenario and seed, aligned on their common recorded ticks."""

    scenario: object  # relaysim.scenario.Scenario, as the runs resolved it
    strategies: list[str]  # one label a relay drawn: the strategy ("strategy:relay" with several)
    seed: int
    ticks: np.ndarray  # (T,)
    times: np.ndarray  # (T,) s
    relays: list[dict[str, np.ndarray]]  # per strategy: x, y, heading_deg, series columns, rates (T, n+1)
    nodes: np.ndarray | None  # (T, n+1, 2), or None if the links table has no positions

    def frame(self, i: int, clock: Clock, pace: float | None, done: bool, since: int = -1) -> dict:
        """The frame of recorded row ``i``; its series are means over the rows after ``since``
        up to ``i`` (as a live frame's are over the periods since the previous frame)."""
        lo = min(max(since + 1, 0), i)
        relays = []
        for r in self.relays:
            relay = {
                "x": float(r["x"][i]),
                "y": float(r["y"][i]),
                "heading_deg": float(r["heading_deg"][i]),
                "rates": [json_number(v) for v in r["rates"][i]],
                "target": None,
            }
            for name in (*SERIES, "wind_mps"):
                if name in r:
                    relay[name] = json_number(np.mean(r[name][lo : i + 1]))
            relays.append(relay)
        return {
            "type": "frame",
            "tick": int(self.ticks[i]),
            "t": float(self.times[i]),
            "pace": pace,
            "paused": clock.paused,
            "pace_set": clock.pace,
            "nodes": [] if self.nodes is None else self.nodes[i].tolist(),
            "relays": relays,
            "done": done,
        }


def runs_in(root: Path) -> pd.DataFrame:
    """(scenario, strategy, seed) of every run in the results folder ``root``."""
    summary = read_table(root, "summary", columns=["scenario", "strategy", "seed"])
    if summary.empty:
        raise ResultsError(f"{root}: no finished runs to replay (its summary table is empty)")
    return summary.drop_duplicates().sort_values(["scenario", "strategy", "seed"]).reset_index(drop=True)


def choose(runs: pd.DataFrame, scenario: str | None, strategies: list[str], seed: int | None):
    """(scenario, strategies, seed) to replay, defaulting what is not given, or a one-line
    :class:`ResultsError` saying what there is."""
    names = sorted(runs.scenario.unique())
    if scenario is None:
        if len(names) > 1:
            raise ResultsError(
                f"the results hold several scenarios; choose one with --scenario: {', '.join(names)}"
            )
        scenario = names[0]
    if scenario not in names:
        raise ResultsError(f"no runs of scenario '{scenario}' here; there are: {', '.join(names)}")
    of = runs[runs.scenario == scenario]
    unknown = [x for x in strategies if x not in set(of.strategy)]
    if unknown:
        have = ", ".join(sorted(of.strategy.unique()))
        raise ResultsError(f"no runs of {', '.join(unknown)} on '{scenario}'; there are: {have}")
    if seed is None:
        seed = int(of.seed.min()) if not strategies else int(of[of.strategy.isin(strategies)].seed.min())
    at = of[of.seed == seed]
    if at.empty:
        raise ResultsError(
            f"no runs of '{scenario}' with seed {seed}; seeds: {sorted(of.seed.unique().tolist())}"
        )
    have = sorted(at.strategy.unique())
    chosen = strategies or have
    missing = [s for s in chosen if s not in have]
    if missing:
        raise ResultsError(
            f"no run of {', '.join(missing)} on '{scenario}' with seed {seed}; there are: {', '.join(have)}"
        )
    return scenario, list(chosen), seed


def load_replay(path, scenario: str | None = None, strategies=(), seed: int | None = None) -> Replay:
    """The :class:`Replay` of the runs chosen by :func:`choose` in the results folder ``path``."""
    from relaysim.loading import scenario_from_dict
    from relaysim.recorder import partition

    root = results_folder(path)
    scenario, chosen, seed = choose(runs_in(root), scenario, list(strategies), seed)
    resolved = None
    relays, nodes, common = [], None, None
    frames = []
    for name in chosen:
        where = (
            (ds.field("scenario") == scenario) & (ds.field("strategy") == name) & (ds.field("seed") == seed)
        )
        trace = read_table(root, "trace", filter=where)
        links = read_table(root, "links", filter=where)
        if trace.empty:
            raise ResultsError(f"the run of {name} on '{scenario}' (seed {seed}) has no trace rows")
        if "relay" in trace.columns:  # several relays: each is drawn, as "strategy:relay"
            for rid in pd.unique(trace.relay):
                own = links[links.relay == rid] if "relay" in links.columns else links
                frames.append((f"{name}:{rid}", trace[trace.relay == rid].sort_values("tick"), own))
        else:
            frames.append((name, trace.sort_values("tick"), links))
        if resolved is None:
            part = root / "runs" / partition(scenario, name, seed)
            try:
                resolved = json.loads((part / "scenario.json").read_text())
            except (OSError, ValueError) as exc:
                raise ResultsError(f"cannot read the scenario of the run at {part}: {exc}") from None
    for _, trace, _ in frames:
        ticks = np.unique(trace.tick.to_numpy())
        common = ticks if common is None else np.intersect1d(common, ticks)
    assert common is not None and resolved is not None
    for _, trace, links in frames:
        t = trace.set_index("tick").loc[common]
        if "network_flow_bps" in t.columns:  # the network's end to end, not this relay's alone
            t = t.assign(flow_bps=t.network_flow_bps, fair_bps=t.network_fair_bps)
        r = {
            "x": t[TraceBase.relay_x_m.name].to_numpy(),
            "y": t[TraceBase.relay_y_m.name].to_numpy(),
            "heading_deg": t[TraceBase.heading_deg.name].to_numpy(),
        }
        for key, column in SERIES.items():
            if column in t.columns:
                r[key] = t[column].to_numpy()
        if all(c in t.columns for c in WIND):
            r["wind_mps"] = np.hypot(t[WIND[0]].to_numpy(), t[WIND[1]].to_numpy())
        n = int(links.link.max()) + 1 if not links.empty else 0
        if n:
            wide = links[links.tick.isin(common)].sort_values(["tick", "link"])
            r["rates"] = wide.rate_bps.to_numpy().reshape(len(common), n)
            if nodes is None and "node_x_m" in wide.columns and wide.node_x_m.notna().all():
                nodes = np.stack([wide.node_x_m.to_numpy(), wide.node_y_m.to_numpy()], axis=1).reshape(
                    len(common), n, 2
                )
        else:
            r["rates"] = np.zeros((len(common), 0))
        relays.append(r)
    s = scenario_from_dict({k: v for k, v in resolved.items() if k != "derived"})
    times = common * s.control_period_s
    return Replay(s, [label for label, _, _ in frames], seed, common, times, relays, nodes)


class Player:
    """Plays a :class:`Replay` into a sink (the live view) in a thread, at ``clock.pace``
    simulated seconds a wall second (None, "as fast as possible": the whole run in five
    seconds); before any pace is set, the whole run in about a minute."""

    def __init__(self, replay: Replay, sink, clock: Clock) -> None:
        self.replay, self.sink, self.clock = replay, sink, clock
        span = float(replay.times[-1] - replay.times[0]) if len(replay.times) else 0.0
        self.default_pace = max(span / DEFAULT_WALL_S, 1e-9)
        self.fastest_pace = max(span / FASTEST_WALL_S, 1e-9)
        self.finished = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._play, name="relaysim-replay", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5)

    def _play(self) -> None:
        r, clock = self.replay, self.clock
        times = r.times
        cursor = float(times[0])
        last = time.perf_counter()
        i_sent = -1
        first_pace = clock.pace
        while not self._stop.is_set():
            now = time.perf_counter()
            if clock.pace is None:
                pace = (
                    self.default_pace if first_pace is None and not clock.pace_changed else self.fastest_pace
                )
            else:
                pace = clock.pace
            if not clock.paused:
                cursor += (now - last) * pace
            last = now
            i = min(int(np.searchsorted(times, cursor, side="right")) - 1, len(times) - 1)
            done = i == len(times) - 1
            if i != i_sent or clock.paused:
                self.sink.publish(r.frame(max(i, 0), clock, None if clock.paused else pace, done, i_sent))
                i_sent = i
            if done:
                self.finished.set()
                return
            self._stop.wait(1.0 / FRAME_HZ)
