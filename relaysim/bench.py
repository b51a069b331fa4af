"""``relaysim bench``: time the control loop in event and fused mode against a bare floor,
measure start-up and peak memory, and (``--complexity``) time per decision against the number
of mission UAVs.

Timings are wall-clock medians over repeated runs in this process, after a warm-up run that
compiles (or loads from the on-disk cache) every kernel, all measured in one process so ratios
compare like with like. The floor is fused mode's compiled stretch (the same period steps and
decision kernel) over one block drawn beforehand: no SimPy, no blocks, no recording. Since the
floor is the engine's own code, it slows down with the engine's shared steps; the independent
reference (:mod:`relaysim.reference`, the same physics as a bare loop written apart from the
engine) does not, and fused capf is timed against it too (:func:`time_reference`). Start-up
and memory are measured in fresh processes, so they are not mixed with this process's state.
"""

from __future__ import annotations

import functools
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass

import numpy as np

from relaysim import registry
from relaysim.compiled import bind
from relaysim.engine.period import run_stretch
from relaysim.engine.run import build_world, make_context, simulate, wants_oracle
from relaysim.loading import find_scenario, load_scenario


@dataclass(frozen=True, slots=True)
class Timing:
    strategy: str
    mode: str
    periods: int
    ns_per_period: list[float]

    @property
    def median_ns(self) -> float:
        return statistics.median(self.ns_per_period)


def time_runs(
    scenario: str,
    strategy: str,
    mode: str,
    periods: int,
    repeat: int,
    every: int,
    progress=None,
    overrides: tuple[str, ...] = (),
) -> Timing:
    """Median nanoseconds per control period of whole runs (recording every ``every``), with
    ``overrides`` (``--set`` style) applied to the scenario."""
    s = load_scenario(
        find_scenario(scenario),
        [f"duration.control_periods={periods}", f"record.every_periods={every}", *overrides],
    )
    warm = load_scenario(find_scenario(scenario), ["duration.control_periods=5000", *overrides])
    samples = []
    with tempfile.TemporaryDirectory() as tmp:
        simulate(warm, strategy=strategy, mode=mode, out_dir=tmp)
        for _ in range(repeat):
            r = simulate(s, strategy=strategy, mode=mode, out_dir=tmp)
            samples.append(r.wall_s / r.periods * 1e9)
            if progress is not None:
                progress()
    return Timing(strategy, mode, periods, samples)


def time_floor(
    scenario: str, strategy: str, periods: int, repeat: int, overrides: tuple[str, ...] = ()
) -> Timing | None:
    """Median nanoseconds per period of the floor: the compiled stretch of fused mode
    (``relaysim.engine.period.run_stretch``, the same steps) over one block drawn beforehand,
    with perfect CSI and no recording, and nothing around it: no SimPy, no blocks, no Parquet.
    None for a strategy with a replan step (relaysim.strategy.KernelStrategy.replan): its fused
    runs stop for Python on schedule, so it has no such stretch to time."""
    s = load_scenario(
        find_scenario(scenario),
        [
            f"duration.control_periods={periods}",
            "csi.latency_s=0",
            f"record.every_periods={periods}",
            *overrides,
        ],
    )
    samples = []
    for _ in range(repeat + 1):
        strat = registry.create(strategy, s.params_for(strategy))
        strat.reset(make_context(s, oracle=wants_oracle(strat)))
        world, _ = build_world(s, strat, strategy, "fused")
        if world.replan is not None:
            return None  # it stops for Python every few periods: there is no stretch without it
        world.fill_block(0, periods)
        run = bind(run_stretch, world.state, 0, 0, False, False)
        started = time.perf_counter()
        run(world.state, 0, periods, False, False)
        samples.append((time.perf_counter() - started) / periods * 1e9)
    return Timing(strategy, "floor", periods, samples[1:])  # the first call may compile


def time_reference(
    scenario: str,
    periods: int,
    rounds: int,
    every: int,
    progress=None,
    overrides: tuple[str, ...] = (),
) -> dict[str, list[float]]:
    """Nanoseconds per period of fused capf (whole runs, as :func:`time_runs`), its floor (as
    :func:`time_floor`) and the independent reference (:func:`relaysim.reference.run_reference`:
    ``reference``, its ``world`` part, positions and fading, and its ``periods`` part, the
    periods' arithmetic), ``rounds`` times each, alternating (fused, floor, reference, fused,
    ...) so that the machine's drift falls on all three alike. Raises
    :class:`relaysim.reference.ReferenceUnsupported` before timing anything if the reference
    does not model the scenario."""
    from relaysim.reference import inputs_from, run_reference

    s = load_scenario(find_scenario(scenario), [f"duration.control_periods={periods}", *overrides])
    inputs_from(s)  # refuse before any timing
    out: dict[str, list[float]] = {k: [] for k in ("fused", "floor", "reference", "world", "periods")}
    for _ in range(rounds):
        out["fused"] += time_runs(scenario, "capf", "fused", periods, 1, every, None, overrides).ns_per_period
        out["floor"] += time_floor(scenario, "capf", periods, 1, overrides).ns_per_period
        r = run_reference(s, every=every)
        out["reference"].append(r.wall_s / periods * 1e9)
        out["world"].append(r.world_s / periods * 1e9)
        out["periods"].append(r.periods_s / periods * 1e9)
        if progress is not None:
            progress()
    return out


#: The wind bench's cases (``--set`` overrides on paper-s2): still air, the mid-latitude winter
#: median (19 m/s, constant) and that with Loon's gusts (the defaults of ``wind.gusts``), as
#: paper-s2-wind flies.
WIND_CASES = (
    ("wind off", ()),
    ("constant wind", ("wind={preset: midlat-winter-median}",)),
    ("constant wind + gusts", ("wind={preset: midlat-winter-median, gusts: {}}",)),
)


#: The propagation models' costs (issue 19): the paper's law, its round Earth, and P.528's
#: table (its slow variability on, no range limit).
PROPAGATION_CASES = (
    ("paper", ()),
    ("paper, round Earth", ("channel.earth=sphere",)),
    ("p528", ("channel.model=p528", "channel.range_m=null")),
)


def time_cases(
    scenario: str, cases, periods: int, rounds: int, every: int, progress=None
) -> dict[str, list[float]]:
    """Nanoseconds per period of fused capf (whole runs, as :func:`time_runs`) in each of
    ``cases`` ((label, overrides) pairs), ``rounds`` times each, alternating (first, second, ...,
    first, ...) so that the machine's drift falls on all of them alike."""
    out: dict[str, list[float]] = {label: [] for label, _ in cases}
    for _ in range(rounds):
        for label, overrides in cases:
            out[label] += time_runs(
                scenario, "capf", "fused", periods, 1, every, None, overrides
            ).ns_per_period
        if progress is not None:
            progress()
    return out


def time_wind(scenario: str, periods: int, rounds: int, every: int, progress=None) -> dict[str, list[float]]:
    """:func:`time_cases` over :data:`WIND_CASES`."""
    return time_cases(scenario, WIND_CASES, periods, rounds, every, progress)


_CHILD = """
import resource, sys, time
started = time.perf_counter()
from relaysim.engine.run import simulate
from relaysim.loading import find_scenario, load_scenario
if sys.argv[6] == "warm":  # load every kernel first, as the in-process timings do
    w = load_scenario(find_scenario(sys.argv[1]), ["duration.control_periods=2000"])
    simulate(w, strategy=sys.argv[2], mode=sys.argv[5], out_dir=sys.argv[4])
s = load_scenario(find_scenario(sys.argv[1]), ["duration.control_periods=" + sys.argv[3]])
r = simulate(s, strategy=sys.argv[2], mode=sys.argv[5], out_dir=sys.argv[4])
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, time.perf_counter() - started, r.wall_s)
"""


def child_run(
    scenario: str,
    strategy: str,
    periods: int,
    mode: str = "auto",
    cache_dir: str | None = None,
    warm_up: bool = False,
) -> tuple[float, float, float]:
    """(peak RSS in MB, process wall s, run wall s) of a fresh process running ``periods``
    (after a 2000-period warm-up run that loads every kernel, if ``warm_up``)."""
    env = dict(os.environ)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [
            sys.executable,
            "-c",
            _CHILD,
            scenario,
            strategy,
            str(periods),
            tmp,
            mode,
            "warm" if warm_up else "cold",
        ]
        done = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env)
    rss_kib, total, wall = done.stdout.split()[-3:]
    return int(rss_kib) / 1024.0, float(total), float(wall)  # ru_maxrss is in KiB on Linux


def time_full(
    scenario: str, strategies: tuple[str, ...], repeat: int, progress=None
) -> dict[str, list[float]]:
    """Wall seconds of full-length fused runs with Parquet, each in a fresh process after a
    warm-up run there, ``repeat`` rounds over ``strategies`` in turn (so a slow spell of the
    machine falls on all of them): strategy -> run wall s per round."""
    n = load_scenario(find_scenario(scenario)).duration.control_periods
    walls: dict[str, list[float]] = {name: [] for name in strategies}
    for _ in range(repeat):
        for name in strategies:
            walls[name].append(child_run(scenario, name, n, "fused", warm_up=True)[2])
            if progress is not None:
                progress()
    return walls


def start_times(scenario: str, strategy: str) -> tuple[float, float]:
    """(cold, warm) wall seconds of a fresh process running 1000 periods: with an empty numba
    cache (everything compiles) and with the cache that run left."""
    with tempfile.TemporaryDirectory() as cache:
        cold = child_run(scenario, strategy, 1000, "auto", cache)[1]
        warm = child_run(scenario, strategy, 1000, "auto", cache)[1]
    return cold, warm


def complexity_scenario(n: int, seed: int = 0, energy: bool = False):
    """A generated scenario with ``n`` mission UAVs on circles 320-420 km from the GS (with the
    energy model on, at noon of a summer day at 40 N, for strategies that need it)."""
    from relaysim.loading import scenario_from_dict

    rng = np.random.default_rng(seed)
    uavs = []
    for i in range(n):
        r, a = rng.uniform(340_000, 400_000), rng.uniform(-0.6, 0.6)
        uavs.append(
            {
                "id": f"m{i + 1}",
                "altitude_m": float(rng.uniform(3000, 9000)),
                "path": {
                    "kind": "circle",
                    "center_xy_m": [r * np.cos(a), r * np.sin(a)],
                    "radius_m": float(rng.uniform(10_000, 20_000)),
                    "speed_mps": float(rng.uniform(60, 100)),
                    "clockwise": bool(rng.random() < 0.5),
                    "start_phase": float(rng.random()),
                },
            }
        )
    doc: dict = {
        "name": f"complexity-n{n}",
        "seed": seed,
        "duration": {"control_periods": 1000},
        "relay": {"start_xy_m": [150_000.0, 0.0]},
        "mission_uavs": uavs,
    }
    if energy:
        doc.update(
            energy={},
            site={"latitude_deg": 40.0, "longitude_deg": 0.0},
            start_utc="2026-06-21T12:00:00Z",
        )
    return scenario_from_dict(doc)


def time_decisions(strategy: str, n: int, decisions: int) -> tuple[float, float]:
    """(median wall seconds, median objective evaluations) per decision of ``strategy`` with
    ``n`` mission UAVs. Planners are built with ``replan_every_periods=1`` so every call decides;
    evaluations are NaN for strategies that do not report them."""
    from relaysim.testing import observations_for

    factory = registry.load(strategy)
    s = complexity_scenario(n, energy=getattr(factory, "needs_energy", False) is True)
    try:
        strat = factory(replan_every_periods=1)
    except (TypeError, ValueError):  # not a periodic planner: it decides every call anyway
        strat = factory()
    obs = observations_for(s, decisions + 1, seed=n)
    strat.reset(make_context(s, oracle=wants_oracle(strat)))
    strat.decide(obs[0])  # compiles or loads kernels
    times, evals = [], []
    for o in obs[1:]:
        started = time.perf_counter()
        d = strat.decide(o)
        times.append(time.perf_counter() - started)
        evals.append(float(d.info["evals"]) if "evals" in d.info else np.nan)
    return statistics.median(times), float(np.median(evals))


def slope(ns, values) -> float:
    """Fitted log-log slope of ``values`` against ``ns`` (the empirical complexity exponent)."""
    x, y = np.log(np.asarray(ns, dtype=float)), np.log(np.asarray(values, dtype=float))
    ok = np.isfinite(y)
    return float(np.polyfit(x[ok], y[ok], 1)[0]) if ok.sum() >= 2 else float("nan")


def complexity_report(ns: tuple[int, ...], decisions: int, out_dir: str, out, err) -> None:
    """Run the complexity benchmark for every installed strategy; print tables to ``out``
    (progress on ``err``) and write ``complexity.parquet`` and, with matplotlib, a PNG."""
    from pathlib import Path

    import pandas as pd
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn
    from rich.table import Table

    from relaysim import registry
    from relaysim.errors import ResultsError

    rows = []
    # A strategy that must be given code on the command line (a trained policy) is left out.
    names = [n for n in registry.available() if not getattr(registry.load(n), "command_line_only", ())]
    with Progress(
        TextColumn("complexity"), BarColumn(), MofNCompleteColumn(), console=err, transient=True
    ) as bar:
        task = bar.add_task("", total=len(names) * len(ns))
        for name in names:
            for n in ns:
                wall, evals = time_decisions(name, n, decisions)
                rows.append({"strategy": name, "n_mission_uavs": n, "decision_s": wall, "evals": evals})
                bar.advance(task)
    df = pd.DataFrame(rows)
    for column, title, fmt in (
        ("decision_s", "wall time per decision (µs)", lambda v: f"{v * 1e6:,.0f}"),
        ("evals", "objective evaluations per decision", lambda v: f"{v:,.0f}"),
    ):
        t = Table(title=f"relaysim bench --complexity: {title}, median of {decisions}")
        t.add_column("strategy")
        for n in ns:
            t.add_column(f"n={n}", justify="right")
        t.add_column("slope", justify="right")
        for name, g in df.groupby("strategy", sort=False):
            g = g.sort_values("n_mission_uavs")
            if g[column].isna().all():
                continue
            t.add_row(name, *(fmt(v) for v in g[column]), f"{slope(g.n_mission_uavs, g[column]):.2f}")
        out.print(t)
    out.print("slope: fitted log-log slope against n (0 = O(1), 1 = O(n), 2 = O(n^2))")
    folder = Path(out_dir) / "complexity"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        df.to_parquet(folder / "complexity.parquet", index=False)
    except OSError as exc:
        raise ResultsError(f"cannot write {folder}: {exc}") from None
    out.print(f"written: {folder / 'complexity.parquet'}", soft_wrap=True)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        out.print("no PNG: matplotlib is not installed (pip install -e '.[report]')")
        return
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for c, (name, g) in enumerate(df.groupby("strategy", sort=False)):
        g = g.sort_values("n_mission_uavs")
        style = {"marker": "o", "label": name, "color": colors[c % len(colors)]}
        axes[0].loglog(g.n_mission_uavs, g.decision_s * 1e6, **style)
        if g.evals.notna().any():
            axes[1].loglog(g.n_mission_uavs, g.evals, **style)
    axes[0].set(xlabel="mission UAVs n", ylabel="wall time per decision (µs)", title="decision time")
    axes[1].set(xlabel="mission UAVs n", ylabel="objective evaluations", title="evaluations per decision")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(folder / "complexity.png", dpi=120)
    plt.close(fig)
    out.print(f"written: {folder / 'complexity.png'}", soft_wrap=True)


def _gym_env(scenario: str, every: int, steps: int):
    """``relaysim/Relay-v0`` on ``scenario`` at ``every`` periods a step, long enough that no
    episode ends within ``steps`` timed steps."""
    import gymnasium

    import relaysim.gym  # noqa: F401 - registers the environment

    return gymnasium.make(
        "relaysim/Relay-v0",
        scenario=scenario,
        decision_every_periods=every,
        overrides={"duration.control_periods": every * steps + every},
    )


def _steps_per_second(env, n_envs: int, steps: int, repeat: int) -> list[float]:
    """Steps per second of ``env`` (one environment or a vector of ``n_envs``) under a constant
    action, ``repeat`` times after a warm-up episode (which may compile)."""
    action = np.zeros(env.action_space.shape or (1,), dtype=np.float32)
    rates = []
    for _ in range(repeat + 1):
        env.reset(seed=1)
        started = time.perf_counter()
        for _ in range(steps):
            env.step(action)
        rates.append(n_envs * steps / (time.perf_counter() - started))
    return rates[1:]


def time_gym(scenario: str, every: int, steps: int, repeat: int) -> list[float]:
    """Environment steps per second of ``relaysim/Relay-v0`` with ``decision_every_periods =
    every`` (a constant action, the engine's work and the Python of a step; no agent),
    ``repeat`` times, after a warm-up episode start."""
    env = _gym_env(scenario, every, steps).unwrapped  # the bare environment: what wrappers call
    return _steps_per_second(env, 1, steps, repeat)


def time_gym_vector(
    scenario: str, every: int, steps: int, repeat: int, n_envs: int, asynchronous: bool
) -> list[float]:
    """Environment steps per second, all environments together, of ``n_envs`` copies of
    ``relaysim/Relay-v0`` in Gymnasium's ``SyncVectorEnv`` (one process, one after the other) or
    ``AsyncVectorEnv`` (one subprocess each), ``repeat`` times after a warm-up: what an agent's
    rollouts get (a constant action, no agent)."""
    import gymnasium

    cls = gymnasium.vector.AsyncVectorEnv if asynchronous else gymnasium.vector.SyncVectorEnv
    envs = cls([functools.partial(_gym_env, scenario, every, steps)] * n_envs)
    try:
        return _steps_per_second(envs, n_envs, steps, repeat)
    finally:
        envs.close()


def time_live(scenario: str, periods: int, rounds: int, every: int, progress=None) -> dict[str, list[float]]:
    """Nanoseconds per period of fused capf (whole runs) without the live view and with it
    (its server started, a websocket client reading every frame, no pacing), ``rounds`` times
    each, alternating (issue 21's overhead)."""
    import asyncio
    import threading

    import websockets

    from relaysim.channel_models import build_channel
    from relaysim.engine.frames import Clock
    from relaysim.live import LiveView, hello_for

    s = load_scenario(
        find_scenario(scenario), [f"duration.control_periods={periods}", f"record.every_periods={every}"]
    )
    out: dict[str, list[float]] = {"without --live": [], "with --live (a tab reading)": []}
    with tempfile.TemporaryDirectory() as tmp:
        simulate(s, strategy="capf", mode="fused", out_dir=tmp)  # warm
        for _ in range(rounds):
            r = simulate(s, strategy="capf", mode="fused", out_dir=tmp)
            out["without --live"].append(r.wall_s / r.periods * 1e9)
            clock = Clock()
            view = LiveView(hello_for(s, build_channel(s), ["capf"], "bench"), clock)
            url = view.start()
            stop = threading.Event()

            async def tab(url=url, stop=stop):
                async with websockets.connect(
                    url.replace("http://", "ws://") + "stream", max_size=None
                ) as ws:
                    while not stop.is_set():
                        try:
                            await asyncio.wait_for(ws.recv(), 0.2)
                        except TimeoutError:
                            continue

            reader = threading.Thread(target=lambda tab=tab: asyncio.run(tab()))
            reader.start()
            try:
                r = simulate(s, strategy="capf", mode="fused", out_dir=tmp, sinks=[view], clock=clock)
            finally:
                stop.set()
                reader.join(10)
                view.close()
            out["with --live (a tab reading)"].append(r.wall_s / r.periods * 1e9)
            if progress is not None:
                progress()
    return out
