"""learn-static and learn-track: the best static orbit, learned online from the reports alone.

Neither reads the oracle or the channel model. What they use is what a relay has: the CSI the
nodes report and the positions the reports carry (``Observation.csi``, ``node_xy``,
``csi_time_s``), the relay's own position, altitude, airspeed, heading and wind estimate, the
scenario's heights (``ctx.node_altitudes_m``, ``ctx.relay_altitude_m``), the range limit D
(``ctx.range_m``) and the rate table (``ctx.rate_table``). docs/planners.md says exactly what
they know and what they assume.

**Flying** is ``fixed``'s: the compiled kernel is :func:`learn_fused`, which calls ``fixed``'s
kernel (the orbit about ``params[CX], params[CY]``, wind-aware) and, every ``sample_every_s``,
stages one sample in ``params``: the time, the relay's position, altitude and ground velocity
(airspeed along the heading plus the wind estimate) and, per link, the reported node position,
CSI and measurement time. Before the first move the orbit is about the relay's start.

**Thinking** is :meth:`LearnStatic.replan`, called (relaysim.strategy.KernelStrategy) at the
first decision and then every ``replan_every_s``. It drains the staged samples (staging the
period's own first when one is due, so the first decision plans from its own reports) and

* fits the channel law ``10 log10 h = g - alpha 10 log10 d`` (gain ``g`` dB, exponent
  ``alpha``; ``d`` the 3-D distance from where the relay was when the CSI was measured, its
  position moved back along its ground velocity by the report's age, to the reported node
  position at the node's altitude) by least squares over every report staged so far: running
  means and co-moments (Chan et al.'s pairwise update), so the fit costs the same whatever the
  run's length, and fading averages out (a unit-power Rician |g|^2 biases ``g`` low by the
  mean of its log: 0.26 dB at K = 12 dB, 0.14 dB at 15 dB);
* keeps a bounded history of node positions: ``learn-static`` a uniform reservoir of
  ``history`` samples over the whole run (Vitter's algorithm R, drawn from ``ctx.rng``),
  ``learn-track`` the samples of the last ``window_s``;
* picks the orbit centre maximising the time average of the objective (``psi``, ``flow`` or
  ``fair``) over that history on the fitted law, with static-best's search
  (strategies/static_search.py: the same J and the same grid-then-Nelder-Mead), and moves the
  orbit there only when that beats the centre held by more than ``hysteresis`` (relative).

``learn-track`` predicts where the nodes are going: each node's velocity is the least-squares
slope of its positions over the window, and the history searched is the window's samples each
moved on by that velocity to ``horizon_s`` after the replan (a mission area that drifts keeps
its shape, moved to where it will be).
"""

from __future__ import annotations

import math
from enum import auto
from typing import ClassVar

import numpy as np

from relaysim.channel import ChannelModel
from relaysim.compiled import kernel
from relaysim.contract import PACKED, kernel_arrays
from relaysim.layout import Layout, LinkField, OwnField
from relaysim.strategy import Observation, StrategyContext

from .fixed import FixedCruise, Info, fixed_fused
from .fixed import Param as FixedParam
from .planning import OBJECTIVES, real, whole
from .static_search import PowerLawAverage, search_center

#: Bounds on what a run may hold (docs/planners.md, "learn-static"): the history's samples, and
#: the floats of the staged samples (80 MB) and of the history (node positions).
MAX_HISTORY = 100_000
MAX_FLOATS = 10_000_000
#: Replans and samples: at most 11.6 days apart, at least a millisecond.
MAX_INTERVAL_S = 1e6
MIN_SAMPLE_EVERY_S = 1e-3
#: The search's lattice is scored on at most this many of the history's samples (evenly
#: spaced in it); Nelder-Mead and the comparison with the centre held use all of them.
COARSE_SAMPLES = 64


class Param(Layout):
    """Slots of the kernel's ``params`` after ``fixed``'s (:class:`strategies.fixed.Param`: the
    orbit's centre, radius, sense, gain and station sums): the sampling interval and the next
    sample's time, the samples staged and the room for them, the number of links, then the
    staged samples from ``STAGE`` on, rows of :class:`Sample` followed by ``LINKS`` blocks of
    :class:`SampleLink`."""

    SAMPLE_EVERY_S = FixedParam.end()
    NEXT_SAMPLE_S = auto()
    STAGED = auto()
    CAPACITY = auto()
    LINKS = auto()
    STAGE = auto()


class Sample(Layout):
    """A staged sample's first slots: the time, the relay's position and altitude, its ground
    velocity (airspeed along the heading plus the wind estimate)."""

    T = auto()
    RX = auto()
    RY = auto()
    RZ = auto()
    VX = auto()
    VY = auto()


class SampleLink(Layout):
    """A staged sample's block per link, after :class:`Sample`: the reported node position,
    CSI and measurement time."""

    X = auto()
    Y = auto()
    CSI = auto()
    CSI_T = auto()


#: The slots of a staged sample before its links, and of each link's block (module constants:
#: the kernel reads them as compile-time constants).
SAMPLE_SLOTS = Sample.end()
LINK_SLOTS = SampleLink.end()


def sample_width(links: int) -> int:
    """Floats a staged sample takes for ``links`` links."""
    return SAMPLE_SLOTS + LINK_SLOTS * links


class LearnInfo(Layout):
    """The info slots after ``fixed``'s: the centre held, the objective predicted there over
    the history on the fitted law (nan before a fit), the fitted exponent and gain (dB; h = 10^(g/10)
    d^-alpha with d in metres), the history's samples, the moves made."""

    center_x_m = Info.end()
    center_y_m = auto()
    predicted_bps = auto()
    exponent = auto()
    gain_db = auto()
    samples = auto()
    moves = auto()


class TrackInfo(Layout):
    """learn-track's info slots after learn-static's: the mission UAVs' mean velocity
    estimated over the window (0 until the window is half full)."""

    drift_east_mps = LearnInfo.end()
    drift_north_mps = auto()


@kernel
def stage_sample(
    t_s: float,
    relay_xy: np.ndarray,
    heading: np.ndarray,
    node_xy: np.ndarray,
    links: np.ndarray,
    own: np.ndarray,
    p: np.ndarray,
) -> None:
    """Stage one sample in ``p`` (when there is room) and schedule the next."""
    every = p[Param.SAMPLE_EVERY_S]
    nxt = p[Param.NEXT_SAMPLE_S] + every
    p[Param.NEXT_SAMPLE_S] = nxt if nxt > t_s else t_s + every
    k = int(p[Param.STAGED])
    if k >= int(p[Param.CAPACITY]):
        return
    n = int(p[Param.LINKS])
    row = Param.STAGE + k * (SAMPLE_SLOTS + LINK_SLOTS * n)
    v = own[OwnField.speed_mps]
    we, wn = own[OwnField.wind_east_mps], own[OwnField.wind_north_mps]
    if not (math.isfinite(we) and math.isfinite(wn)):
        we = wn = 0.0
    p[row + Sample.T] = t_s
    p[row + Sample.RX], p[row + Sample.RY] = relay_xy[0], relay_xy[1]
    p[row + Sample.RZ] = own[OwnField.altitude_m]
    p[row + Sample.VX], p[row + Sample.VY] = v * heading[0] + we, v * heading[1] + wn
    for i in range(n):
        at = row + SAMPLE_SLOTS + i * LINK_SLOTS
        p[at + SampleLink.X], p[at + SampleLink.Y] = node_xy[i, 0], node_xy[i, 1]
        p[at + SampleLink.CSI] = links[LinkField.csi, i]
        p[at + SampleLink.CSI_T] = links[LinkField.csi_time_s, i]
    p[Param.STAGED] = k + 1


@kernel
def learn_fused(
    t_s: float,
    relay_xy: np.ndarray,
    heading: np.ndarray,
    node_xy: np.ndarray,
    links: np.ndarray,
    own: np.ndarray,
    params: np.ndarray,
    info: np.ndarray,
    command: np.ndarray,
) -> tuple[float, float]:
    """The decision kernel (relaysim.contract's packed contract): stage a sample when one is
    due, then fly ``fixed``'s orbit about the centre in ``params``."""
    if t_s >= params[Param.NEXT_SAMPLE_S]:
        stage_sample(t_s, relay_xy, heading, node_xy, links, own, params)
    return fixed_fused(t_s, relay_xy, heading, node_xy, links, own, params, info, command)


class LawFit:
    """Least squares of ``y = 10 log10 h`` on ``x = 10 log10 d``, by running means and
    co-moments (so adding a batch costs its size, whatever came before)."""

    __slots__ = ("count", "mean_x", "mean_y", "sxx", "sxy")

    def __init__(self) -> None:
        self.count = 0
        self.mean_x = self.mean_y = self.sxx = self.sxy = 0.0

    def add(self, x: np.ndarray, y: np.ndarray) -> None:
        """Add the points ``(x, y)`` (Chan, Golub and LeVeque's pairwise update)."""
        nb = int(x.size)
        if nb == 0:
            return
        mx, my = float(x.mean()), float(y.mean())
        sxx = float(((x - mx) ** 2).sum())
        sxy = float(((x - mx) * (y - my)).sum())
        na = self.count
        n = na + nb
        dx, dy = mx - self.mean_x, my - self.mean_y
        self.mean_x += dx * nb / n
        self.mean_y += dy * nb / n
        self.sxx += sxx + dx * dx * na * nb / n
        self.sxy += sxy + dx * dy * na * nb / n
        self.count = n

    @property
    def valid(self) -> bool:
        """At least two reports, spread over more than 0.01 dB of distance (standard deviation),
        and a positive exponent (the SNR falls with distance)."""
        return self.count >= 2 and self.sxx > 1e-4 * self.count and self.sxy < 0.0

    @property
    def exponent(self) -> float:
        return -self.sxy / self.sxx if self.count >= 2 and self.sxx > 0 else math.nan

    @property
    def gain_db(self) -> float:
        """``g`` of ``10 log10 h = g - alpha 10 log10 d`` (d in metres)."""
        return self.mean_y + self.exponent * self.mean_x

    def model(self, ctx: StrategyContext) -> ChannelModel:
        """The fitted law as a channel model (reference distance: the reports' geometric mean
        distance), with the scenario's heights and range limit D."""
        d_ref = 10.0 ** (self.mean_x / 10.0)
        return ChannelModel(
            snr_ref=10.0 ** (self.mean_y / 10.0),
            d_ref_m=d_ref,
            path_loss_exponent=self.exponent,
            range_m=ctx.range_m,
            relay_altitude_m=ctx.relay_altitude_m,
            node_altitudes_m=np.array(ctx.node_altitudes_m, dtype=np.float64),
        )


class Reservoir:
    """A uniform sample of fixed size of every node-position sample offered (algorithm R)."""

    def __init__(self, capacity: int, links: int, rng: np.random.Generator) -> None:
        self.xy = np.empty((capacity, links, 2))
        self.filled = 0
        self.seen = 0
        self._rng = rng

    def add(self, times: np.ndarray, xy: np.ndarray) -> None:
        cap = self.xy.shape[0]
        for k in range(xy.shape[0]):
            if self.filled < cap:
                self.xy[self.filled] = xy[k]
                self.filled += 1
            else:
                j = int(self._rng.integers(0, self.seen + 1))
                if j < cap:
                    self.xy[j] = xy[k]
            self.seen += 1

    def positions(self) -> np.ndarray:
        return self.xy[: self.filled]


class Window:
    """The most recent samples of node positions and their times (a ring of fixed size)."""

    def __init__(self, capacity: int, links: int) -> None:
        self.xy = np.empty((capacity, links, 2))
        self.t = np.empty(capacity)
        self.filled = 0
        self.seen = 0

    def add(self, times: np.ndarray, xy: np.ndarray) -> None:
        cap = self.xy.shape[0]
        for k in range(xy.shape[0]):
            j = self.seen % cap
            self.xy[j], self.t[j] = xy[k], times[k]
            self.seen += 1
        self.filled = min(self.seen, cap)

    def ordered(self) -> tuple[np.ndarray, np.ndarray]:
        """(times, positions), oldest first."""
        cap = self.xy.shape[0]
        if self.seen <= cap:
            return self.t[: self.filled], self.xy[: self.filled]
        start = self.seen % cap
        order = np.r_[start:cap, 0:start]
        return self.t[order], self.xy[order]

    def positions(self) -> np.ndarray:
        return self.ordered()[1]


class LearnStatic(FixedCruise):
    """Orbit the best static centre learned online (no oracle, no channel model).

    The centre is the best for the node positions seen, on a channel law fitted to the reports."""

    name: ClassVar[str] = "learn-static"
    kernel = learn_fused
    info_keys = Info.names() + LearnInfo.names()

    def __init__(
        self,
        objective: str = "psi",
        replan_every_s: float = 300.0,
        sample_every_s: float = 10.0,
        history: int = 1024,
        grid: int = 41,
        starts: int = 1,
        hysteresis: float = 0.005,
        radius_m: float = 5_000.0,
        clockwise: bool = False,
        convergence_gain: float = 4.0,
    ) -> None:
        if objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
        super().__init__(radius_m=radius_m, clockwise=clockwise, convergence_gain=convergence_gain)
        self.objective = objective
        self.replan_every_s = real(replan_every_s, "replan_every_s", 0.0, MAX_INTERVAL_S)
        self.sample_every_s = real(sample_every_s, "sample_every_s", MIN_SAMPLE_EVERY_S, MAX_INTERVAL_S,
                                   open_low=False)  # fmt: skip
        self.history = whole(history, "history", 2, MAX_HISTORY)
        self.grid = whole(grid, "grid", 3, 401)
        self.starts = whole(starts, "starts", 1, 10)
        self.hysteresis = real(hysteresis, "hysteresis", 0.0, 1.0, open_low=False)
        self.stage_capacity = math.ceil(self.replan_every_s / self.sample_every_s) + 2

    # -- setup --------------------------------------------------------------------------------

    def history_capacity(self) -> int:
        """How many node-position samples the history holds."""
        return self.history

    def new_history(self, links: int, rng: np.random.Generator):
        return Reservoir(self.history_capacity(), links, rng)

    def setup(self, ctx: StrategyContext) -> np.ndarray:
        links = len(ctx.node_ids)
        width = sample_width(links)
        if self.stage_capacity * width > MAX_FLOATS:
            raise ValueError(
                f"{self.name}: replan_every_s / sample_every_s = {self.stage_capacity - 2:,} samples "
                f"between replans of {width} floats each, more than {MAX_FLOATS:,} floats: sample less often"
            )
        if self.history_capacity() * links * 2 > MAX_FLOATS:
            raise ValueError(
                f"{self.name}: a history of {self.history_capacity():,} samples of {links} node positions "
                f"is more than {MAX_FLOATS:,} floats: keep fewer samples"
            )
        every = max(1, round(self.replan_every_s / ctx.control_period_s))
        self.replan_every_periods = int(every)
        self.ctx = ctx
        self.fit = LawFit()
        self.kept = self.new_history(links, ctx.rng)
        self.moves = 0
        self.predicted = math.nan
        #: The latest search's (centre, J there), whether or not the orbit moved to it.
        self.searched: tuple[tuple[float, float], float] = ((math.nan, math.nan), math.nan)
        base = super().setup(ctx)
        p = np.zeros(int(Param.STAGE) + self.stage_capacity * width)
        p[: len(base)] = base
        p[Param.SAMPLE_EVERY_S] = self.sample_every_s
        p[Param.NEXT_SAMPLE_S] = -math.inf  # the first decision samples
        p[Param.STAGED] = 0.0
        p[Param.CAPACITY] = self.stage_capacity
        p[Param.LINKS] = links
        return p

    def reset(self, ctx: StrategyContext) -> None:
        super().reset(ctx)
        a = self.info.array
        p = self.params
        a[LearnInfo.center_x_m], a[LearnInfo.center_y_m] = p[FixedParam.CX], p[FixedParam.CY]
        a[LearnInfo.samples] = a[LearnInfo.moves] = 0.0

    # -- thinking -----------------------------------------------------------------------------

    def drain(self) -> np.ndarray:
        """The staged samples (k, width), copied out of ``params``; the stage emptied."""
        p = self.params
        k, links = int(p[Param.STAGED]), int(p[Param.LINKS])
        width = sample_width(links)
        rows = p[Param.STAGE : Param.STAGE + k * width].reshape(k, width).copy()
        p[Param.STAGED] = 0.0
        return rows

    def learn(self, rows: np.ndarray) -> None:
        """Fold staged samples into the law's fit and the history."""
        if rows.shape[0] == 0:
            return
        links = int(self.params[Param.LINKS])
        per = rows[:, SAMPLE_SLOTS:].reshape(rows.shape[0], links, LINK_SLOTS)
        t = rows[:, Sample.T]
        node = per[:, :, [SampleLink.X, SampleLink.Y]]  # (k, links, 2)
        csi, csi_t = per[:, :, SampleLink.CSI], per[:, :, SampleLink.CSI_T]
        age = np.maximum(t[:, None] - csi_t, 0.0)
        velocity = rows[:, [Sample.VX, Sample.VY]]
        velocity = np.where(np.isfinite(velocity), velocity, 0.0)
        relay = rows[:, [Sample.RX, Sample.RY]][:, None, :] - velocity[:, None, :] * age[:, :, None]
        dz = rows[:, Sample.RZ][:, None] - np.asarray(self.ctx.node_altitudes_m)[None, :]
        d = np.sqrt(((relay - node) ** 2).sum(axis=-1) + dz * dz)
        ok = np.isfinite(csi) & (csi > 0) & np.isfinite(d) & (d > 0) & np.isfinite(age)
        self.fit.add(10.0 * np.log10(d[ok]), 10.0 * np.log10(csi[ok]))
        good = np.isfinite(node).all(axis=(1, 2))
        self.kept.add(t[good], node[good])

    def planning_positions(self, obs: Observation) -> np.ndarray:
        """The node positions (T, n+1, 2) whose time average is maximised: the history."""
        return self.kept.positions()

    def replan(self, obs: Observation) -> None:
        p = self.params
        if obs.time_s >= p[Param.NEXT_SAMPLE_S]:  # this period's sample, staged now (not by the kernel)
            stage_sample(obs.time_s, *kernel_arrays(PACKED, obs)[0], p)
        self.learn(self.drain())
        a, fit = self.info.array, self.fit
        a[LearnInfo.exponent], a[LearnInfo.gain_db] = fit.exponent, fit.gain_db
        a[LearnInfo.samples] = self.kept.filled
        positions = self.planning_positions(obs)
        if not fit.valid or positions.shape[0] == 0:
            return
        altitude = obs.altitude_m
        if not math.isfinite(altitude):
            altitude = self.ctx.relay_altitude_m
        average = PowerLawAverage(fit.model(self.ctx), self.ctx.rate_table, self.objective, altitude)
        held = np.array([[p[FixedParam.CX], p[FixedParam.CY]]])
        coarse = positions[:: max(1, -(-positions.shape[0] // COARSE_SAMPLES))]
        box = np.concatenate([np.asarray(self.ctx.relay_start_xy_m, dtype=np.float64)[None, :], held])
        best, value = search_center(average, positions, box, self.grid, coarse, self.starts)
        self.searched = (best, value)
        now = float(average(held, positions)[0])
        if value > now * (1.0 + self.hysteresis) and value > now:
            p[FixedParam.CX], p[FixedParam.CY] = best
            self.moves += 1
            now = value
        self.predicted = now
        a[LearnInfo.center_x_m], a[LearnInfo.center_y_m] = p[FixedParam.CX], p[FixedParam.CY]
        a[LearnInfo.predicted_bps], a[LearnInfo.moves] = now, self.moves

    def summary(self) -> dict[str, float]:
        p = getattr(self, "_params", None)
        fit = getattr(self, "fit", None)
        if p is None or fit is None:
            return super().summary()
        return {
            "center_x_m": float(p[FixedParam.CX]),
            "center_y_m": float(p[FixedParam.CY]),
            "predicted_bps": self.predicted,
            "exponent": fit.exponent,
            "gain_db": fit.gain_db,
            "reports": float(fit.count),
            "history_samples": float(self.kept.filled),
            "samples_seen": float(self.kept.seen),
            "moves": float(self.moves),
            **super().summary(),
        }


class LearnTrack(LearnStatic):
    """learn-static for a mission area that moves: the centre follows where the nodes go.

    Its history is a recent window, moved on by each node's velocity to ``horizon_s`` after the
    replan."""

    name: ClassVar[str] = "learn-track"
    info_keys = Info.names() + LearnInfo.names() + TrackInfo.names()

    def __init__(self, window_s: float = 7200.0, horizon_s: float = 300.0, **kwargs) -> None:
        super().__init__(**kwargs)
        self.window_s = real(window_s, "window_s", 0.0, MAX_INTERVAL_S)
        self.horizon_s = real(horizon_s, "horizon_s", 0.0, MAX_INTERVAL_S, open_low=False)
        if self.window_s / self.sample_every_s > MAX_HISTORY:
            raise ValueError(
                f"window_s / sample_every_s = {self.window_s / self.sample_every_s:,.0f} samples, more "
                f"than {MAX_HISTORY:,}: sample less often or keep a shorter window"
            )

    def history_capacity(self) -> int:
        return max(2, math.ceil(self.window_s / self.sample_every_s))

    def new_history(self, links: int, rng: np.random.Generator):
        return Window(self.history_capacity(), links)

    def velocities(self, times: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """Each node's velocity (n+1, 2): the least-squares slope of its positions ``xy``
        (T, n+1, 2) against ``times`` (T,); zero until the samples span half the window."""
        if times.size < 2 or times[-1] - times[0] < 0.5 * self.window_s:
            return np.zeros(xy.shape[1:])
        dt = times - times.mean()
        return np.einsum("t,tij->ij", dt, xy - xy.mean(axis=0)) / float(dt @ dt)

    def planning_positions(self, obs: Observation) -> np.ndarray:
        times, xy = self.kept.ordered()
        if times.size == 0:
            return xy
        v = self.velocities(times, xy)
        a = self.info.array
        drift = v[1:].mean(axis=0) if len(v) > 1 else (0.0, 0.0)
        a[TrackInfo.drift_east_mps], a[TrackInfo.drift_north_mps] = drift
        target = obs.time_s + self.horizon_s
        return xy + v[None, :, :] * (target - times)[:, None, None]
