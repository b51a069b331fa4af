"""The plugin contract between the engine and a trajectory-planning strategy.

A strategy is any object with a ``name``, ``reset(ctx)`` and ``decide(obs)``; no base class is
needed. The engine hands it a :class:`StrategyContext` once per run and an :class:`Observation`
every control period, and it answers with a :class:`Decision`: the direction ``f_cal,k`` it
wants to fly. Strategies never see SimPy or the true channel, only what the nodes reported.

The arrays in an ``Observation`` are the engine's own buffers, reused between periods: read
them during ``decide``, copy anything you want to keep, and never write to them
(``relaysim.testing.check_strategy`` checks that). They are not made read-only because numba
dispatch on read-only arrays is an order of magnitude slower.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, ClassVar, NamedTuple, Protocol, runtime_checkable

import numpy as np

from relaysim.channel import ChannelModel
from relaysim.contract import CONTROLS, PACKED, STEER, call_kernel, contract_of, entry_point, kernel_arrays
from relaysim.energy import EnergyModel
from relaysim.layout import CmdField, LinkField, OwnField
from relaysim.rates import RateTable
from relaysim.wind import WindField

#: What a strategy sees of the relay's energy state, the first fields of ``Observation.energy``
#: (and a controls kernel's whole ``energy`` argument). Without the energy model the altitude and
#: speed are the scenario's and the rest is nan.
#: Declared in ``relaysim.layout.OwnField`` (append-only): these six names and their offsets are
#: published and never change; ``Observation.energy`` holds every ``OwnField`` field after them.
ENERGY_FIELDS = OwnField.names()[:6]
ALTITUDE, SPEED, SOC, SOLAR_W, ELECTRICAL_W, SUN_ELEVATION = tuple(OwnField)[:6]


@dataclass(frozen=True, slots=True)
class StrategyContext:
    """What a strategy may know about the run, given once before the first period."""

    control_period_s: float
    relay_speed_mps: float
    relay_altitude_m: float
    max_turn_rate_rad_s: float | None  # None: the relay turns at once
    node_ids: tuple[str, ...]  # index 0 is the ground station, 1..n the mission UAVs
    node_altitudes_m: np.ndarray  # (n+1,)
    weights: np.ndarray  # (n+1,) initial w_i from the scenario
    rate_table: RateTable
    channel: ChannelModel  # mean_csi(relay_xy, node_xy) -> predicted h, no fading
    rng: np.random.Generator
    relay_start_xy_m: np.ndarray  # (2,)
    design_turn_rate_rad_s: float  # the turn-rate limit, or the bank-angle rate when unlimited
    #: Knowledge no deployable planner has (see :class:`Oracle`): given only to a strategy whose
    #: class sets ``wants_oracle = True``; None for every other strategy.
    oracle: Oracle | None = None
    #: The airframe, battery and panels and their equations (relaysim.energy.EnergyModel) when
    #: the scenario's energy model is on; None for the paper's massless point.
    energy: EnergyModel | None = None
    #: The forecast: the scenario's mean wind (the ``wind:`` section's mean, ``times`` (T,) and
    #: ``levels`` (T, L, 3) [altitude_m, east, north], read-only; evaluate it with
    #: ``relaysim.wind.table_wind``), what a relay's operator would have from a weather model:
    #: no gusts, no estimate error. None in still air (no ``wind:`` section).
    wind_forecast: WindField | None = None
    #: The range limit D (m, paper eq. 1): beyond this 3-D distance a link carries nothing (the
    #: scenario's ``channel.range_m``, known without the channel model; inf: no limit given).
    range_m: float = math.inf


@dataclass(frozen=True, slots=True)
class Oracle:
    """What an *oracle* reference strategy may know in advance: where every node will be at
    any time of the run, and how long the run is. A strategy gets it only by declaring
    ``wants_oracle = True``; its runs are then marked ``oracle`` in the summary."""

    positions: Callable[[np.ndarray], np.ndarray]  # times (s) -> (len, n+1, 2) node positions
    duration_s: float


class _ObservationFields(NamedTuple):
    tick: int  # k
    time_s: float
    relay_xy: np.ndarray  # (2,) m
    heading: np.ndarray  # (2,) unit vector, current flight direction f_k
    node_xy: np.ndarray  # (n+1, 2) m, as last reported
    csi: np.ndarray  # (n+1,) h_i as last reported
    csi_time_s: np.ndarray  # (n+1,) when each report was measured
    rates_bps: np.ndarray  # (n+1,) C_i from the reported csi (0 beyond range)
    throughput_bps: float  # psi_k
    prev_throughput_bps: float  # psi_{k-1}, nan at k = 0
    #: (N_OWN,) the relay's own state, fields relaysim.layout.OwnField (ENERGY_FIELDS first);
    #: None, or fewer fields, when built by hand (the missing ones read nan by name)
    energy: np.ndarray | None = None
    #: (LinkField rows, n+1) the per-link block: csi, csi_time_s and rates_bps are its rows
    #: (None when built by hand; per-link fields by name then are those three)
    links: np.ndarray | None = None


class Observation(_ObservationFields):
    """What the relay knows at control period k.

    A NamedTuple rather than a frozen dataclass: one is built every control period, and on
    CPython a NamedTuple is several times cheaper to construct (see docs/design.md). The age of
    each report is derived on demand from its measurement time. Every field of the relaysim.layout
    layouts reads by name: ``obs.soc``, ``obs.wind_east_mps`` (a float from ``energy``, fields
    ``OwnField``; nan if ``energy`` lacks it) and a per-link row (an array from ``links``, rows
    ``LinkField``). Fields may be appended to the tuple too: read them by name, not by position.
    """

    __slots__ = ()

    def __getattr__(self, name: str):
        # Only for names the tuple and its properties lack: every other OwnField / LinkField name.
        if name in _OWN_NAMES:
            return self._energy(OwnField[name])
        if name in _LINK_NAMES:
            links = self.links
            if links is None or links.shape[0] <= LinkField[name]:
                return np.full(np.shape(self.csi), math.nan)
            return links[LinkField[name]]
        raise AttributeError(f"'Observation' object has no attribute {name!r}")

    @property
    def csi_age_s(self) -> np.ndarray:
        """(n+1,) seconds since each report was measured."""
        return self.time_s - self.csi_time_s

    def _energy(self, i: int) -> float:
        e = self.energy
        return math.nan if e is None or len(e) <= i else float(e[i])

    @property
    def altitude_m(self) -> float:
        return self._energy(ALTITUDE)

    @property
    def speed_mps(self) -> float:
        return self._energy(SPEED)

    @property
    def soc(self) -> float:
        """Battery state of charge in [0, 1] (nan without the energy model)."""
        return self._energy(SOC)

    @property
    def solar_w(self) -> float:
        return self._energy(SOLAR_W)

    @property
    def electrical_w(self) -> float:
        return self._energy(ELECTRICAL_W)

    @property
    def sun_elevation_deg(self) -> float:
        return self._energy(SUN_ELEVATION)


_OWN_NAMES = frozenset(OwnField.names())
_LINK_NAMES = frozenset(LinkField.names())
_NO_INFO: Mapping[str, float] = MappingProxyType({})


class Decision(NamedTuple):
    """The direction to fly (any finite, non-zero length) and diagnostics to record; with the
    energy model on, optionally an airspeed and a climb rate or a target altitude (None: hold
    the current speed, hold the altitude). The engine keeps them within the airframe's limits
    and records what was asked and what was flown; without the energy model they are ignored.

    ``info`` keys are fixed by the first decision of a run (they become trace columns
    ``info_<key>``); values must be numbers.
    """

    heading: np.ndarray | tuple[float, float]
    info: Mapping[str, float] = _NO_INFO
    speed_mps: float | None = None
    climb_mps: float | None = None  # ignored when target_altitude_m is given
    target_altitude_m: float | None = None


def info_number(key: str, value) -> float:
    """An info value as the float that is recorded, or ValueError naming the key: a bool, int
    or float (numpy's too) that fits a float; not a string, None, a container or a complex."""
    if isinstance(value, bool | int | float | np.floating | np.integer):
        try:
            return float(value)
        except OverflowError:
            pass
    raise ValueError(f"Decision.info[{key!r}] = {value!r:.60} is not a number (a float is recorded)")


class InfoBuffer(Mapping[str, float]):
    """Fixed-key diagnostics backed by a float array the strategy updates in place.

    Building a fresh dict for ``Decision.info`` every period costs about a microsecond. A
    strategy may instead return the same ``InfoBuffer`` every period and write this period's
    values into ``array`` (from compiled code too) before returning: the engine reads it in the
    record phase of the same period, before the next decision.
    """

    __slots__ = ("_index", "_keys", "array")

    def __init__(self, keys) -> None:
        self._keys = tuple(keys)
        self._index = {k: i for i, k in enumerate(self._keys)}
        self.array = np.full(len(self._keys), np.nan)

    def __getitem__(self, key: str) -> float:
        return float(self.array[self._index[key]])

    def __iter__(self):
        return iter(self._keys)

    def __len__(self) -> int:
        return len(self._keys)


class FusedDecide(NamedTuple):
    """What a strategy offers for fused mode (optional): a compiled decision kernel.

    ``kernel`` is a module-level function decorated with :func:`relaysim.kernel` honouring one
    of the contracts of :mod:`relaysim.contract`; use the *packed* one::

        kernel(time_s, relay_xy, heading, node_xy, links, own, params, info, command) -> (dx, dy)

    ``links`` is the per-link block (rows ``relaysim.layout.LinkField``: ``links[LinkField.csi]``,
    ``csi_time_s``, ``rates_bps`` ...), ``own`` the relay's own block (``OwnField``: altitude,
    speed, energy, ``throughput_bps``, ``prev_throughput_bps`` ...), both append-only, so a kernel
    keeps working when fields are added; ``params`` the strategy's constants (a float64 array),
    ``info`` the array of its :class:`InfoBuffer`, which the kernel fills, and ``command`` three
    floats it may set (``CmdField``): speed (m/s), climb rate (m/s), target altitude (m); nan (as
    the engine fills it every period) means hold, as ``None`` does in a :class:`Decision`. The
    older contracts still work unchanged: *steer*, ``kernel(time_s, relay_xy, heading, node_xy,
    csi, csi_time_s, rates_bps, throughput_bps, prev_throughput_bps, params, info)``, and
    *controls*, the same then ``energy`` (the first six ``OwnField`` fields) and ``command``.
    It must compute
    exactly what ``decide`` computes; :class:`KernelStrategy` makes that so by construction, and
    ``relaysim.testing.check_strategy`` runs both modes and compares. A kernel that breaks the
    contract is rejected when a run starts, with one line saying what to fix.
    """

    kernel: object
    params: np.ndarray
    info: InfoBuffer
    #: Optional: a Python step the engine calls at the strategy's first decision and then every
    #: ``replan_every`` control periods (at the first period at or after the one due at which it
    #: decides), before the kernel decides that period, with that period's :class:`Observation`.
    #: It may change ``params`` and ``info`` in place, nothing else the kernel sees: a planner
    #: that thinks slowly in Python and flies fast in compiled code (docs/plugins.md).
    replan: Callable[[Observation], None] | None = None
    replan_every: int = 0


class KernelStrategy:
    """Base class for a strategy whose decision is one compiled kernel.

    ``decide`` calls the kernel with the observation and ``fused`` hands the same kernel to the
    compiled loop, so event and fused mode cannot disagree. A subclass sets ``name``, ``kernel``
    (see :class:`FusedDecide`) and ``info_keys``, and implements ``setup(ctx)`` returning the
    kernel's ``params`` (override ``keys(ctx)`` when the info keys depend on the run)::

        class Eastward(KernelStrategy):
            name = "eastward"
            kernel = fly_east          # a module-level @relaysim.kernel function
            info_keys = ("gain",)

            def setup(self, ctx):
                return np.array([1.0])
    """

    name: ClassVar[str]
    kernel: ClassVar[Any]
    info_keys: ClassVar[tuple[str, ...]] = ()
    #: Replan in Python (:meth:`replan`) at the first decision and then every this many control
    #: periods; None (the default): never. Set it on the instance (in ``__init__`` or ``setup``)
    #: when it depends on the parameters or the run.
    replan_every_periods: int | None = None

    def setup(self, ctx: StrategyContext) -> np.ndarray:
        """The kernel's ``params`` for this run (default: none)."""
        return np.zeros(0)

    def replan(self, obs: Observation) -> None:
        """Think slowly (optional; see ``replan_every_periods``): change :attr:`params` (and the
        info array, ``self.info``) in place from ``obs``. Called, in both modes, at the first
        period the strategy decides and then at the first decision at or after every
        ``replan_every_periods`` periods since the previous replan, before the kernel decides
        that period; never in between, so the kernel flies with what the latest replan left."""

    @property
    def params(self) -> np.ndarray:
        """The kernel's ``params`` array for this run (what :meth:`setup` returned, as float64):
        change it in place, never rebind it."""
        return self._params

    @property
    def info(self) -> InfoBuffer:
        """The info buffer the kernel (and :meth:`replan`) fill."""
        return self._info

    def keys(self, ctx: StrategyContext) -> tuple[str, ...]:
        """The info keys the kernel fills, in order (default: ``info_keys``)."""
        return tuple(self.info_keys)

    def reset(self, ctx: StrategyContext) -> None:
        self._params = np.ascontiguousarray(self.setup(ctx), dtype=np.float64)
        self._info = InfoBuffer(self.keys(ctx))
        self._kernel = type(self).kernel
        self._contract = contract_of(self._kernel) or STEER  # another arity fails when called
        self._command = np.full(len(CmdField), np.nan)
        self._entry: Any = None  # the kernel compiled for the contract's types, without dispatch
        self._seen: tuple = ()  # the observation's arrays the entry point was checked for
        self._arrays: tuple = ()  # the kernel's array arguments made from them (the same arrays)
        self._commanded = True  # the latest call may have left commands in self._command
        every = self.replan_every_periods
        if every is not None and (isinstance(every, bool) or not isinstance(every, int) or every < 1):
            raise ValueError(
                f"replan_every_periods must be a whole number of periods >= 1 or None, got {every!r:.60}"
            )
        #: The first tick at which the next replan is due (None: never).
        self._replan_at: int | None = None if every is None else 0

    def _replan_if_due(self, obs: Observation) -> None:
        """Event mode's half of the replan schedule (the engine's fused loop keeps the other)."""
        if self._replan_at is not None and obs.tick >= self._replan_at:
            self._replan_checked(obs)
            self._replan_at = obs.tick + self.replan_every_periods

    def decide(self, obs: Observation) -> Decision:
        if self._replan_at is not None:
            self._replan_if_due(obs)
        # NOTE: the engine passes the same buffers every period; calling the compiled entry point
        # for their (checked) types skips about a microsecond of numba's dispatch. Other
        # observations go through relaysim.contract.call_kernel, which makes what is missing.
        c, seen, cmd = self._contract, self._seen, self._command
        if c is PACKED:
            # NOTE: by position when it is exactly an Observation (an itemgetter is about 60 ns
            # cheaper than the attrgetter a subclass or a look-alike goes through).
            get = _PACKED_ITEMS if type(obs) is Observation else _PACKED_FIELDS
            t, xy, h, node, own, links = get(obs)
            if (
                seen
                and xy is seen[0]
                and h is seen[1]
                and node is seen[2]
                and links is seen[3]
                and own is seen[4]
            ):
                if self._commanded:  # NOTE: else the commands are nan already (saves 0.1 µs)
                    cmd[0] = cmd[1] = cmd[2] = math.nan
                dx, dy = self._entry(t, xy, h, node, links, own, self._params, self._info.array, cmd)
            else:
                dx, dy = self._slow(obs, (xy, h, node, links, own))
            v, vz, z = cmd.tolist()
            if v != v and vz != vz and z != z:  # nan: hold (the common case, no commands)
                self._commanded = False
                return _new(Decision, ((dx, dy), self._info, None, None, None))  # NOTE: no __new__ frame
            self._commanded = True
            return Decision(
                (dx, dy), self._info, None if v != v else v, None if vz != vz else vz, None if z != z else z
            )
        xy, h, node = obs.relay_xy, obs.heading, obs.node_xy
        if (
            seen
            and xy is seen[0]
            and h is seen[1]
            and node is seen[2]
            and obs.csi is seen[3]
            and (obs.csi_time_s is seen[4] and obs.rates_bps is seen[5])
            and (c is STEER or obs.energy is seen[6])
        ):
            a = self._arrays
            if c is STEER:
                dx, dy = self._entry(obs.time_s, xy, h, node, a[3], a[4], a[5], obs.throughput_bps,
                                     obs.prev_throughput_bps, self._params, self._info.array)  # fmt: skip
                return _new(Decision, ((dx, dy), self._info, None, None, None))
            cmd[0] = cmd[1] = cmd[2] = math.nan
            dx, dy = self._entry(obs.time_s, xy, h, node, a[3], a[4], a[5], obs.throughput_bps,
                                 obs.prev_throughput_bps, self._params, self._info.array, a[6],
                                 cmd)  # fmt: skip
        else:
            seen = (xy, h, node, obs.csi, obs.csi_time_s, obs.rates_bps)
            dx, dy = self._slow(obs, seen if c is STEER else (*seen, obs.energy))
            if c is STEER:
                return Decision((dx, dy), self._info)
        v, vz, z = float(cmd[0]), float(cmd[1]), float(cmd[2])
        # NOTE: x != x is nan; spelled out rather than a generator (microseconds a period).
        return Decision(
            (dx, dy), self._info, None if v != v else v, None if vz != vz else vz, None if z != z else z
        )

    def _slow(self, obs: Observation, seen: tuple) -> tuple[float, float]:
        """The decision through relaysim.contract.call_kernel; remembers ``seen`` (the
        observation's arrays) for the fast path when the kernel takes them as they are."""
        arrays, as_they_are = kernel_arrays(self._contract, obs)
        self._commanded = True  # call_kernel sets them to nan first
        out = call_kernel(
            self._contract, self._kernel, obs, self._params, self._info.array, self._command, arrays
        )
        entry = entry_point(self._contract, self._kernel) if as_they_are else None
        self._seen, self._arrays, self._entry = (seen, arrays, entry) if entry is not None else ((), (), None)
        return out

    def fused(self) -> FusedDecide:
        if self.replan_every_periods is None:
            return FusedDecide(type(self).kernel, self._params, self._info)
        return FusedDecide(type(self).kernel, self._params, self._info, self._replan_checked,
                           self.replan_every_periods)  # fmt: skip

    def _replan_checked(self, obs: Observation) -> None:
        """:meth:`replan`, refusing one that rebound params (both modes: event mode's
        :meth:`_replan_if_due`, and fused mode's engine, which calls it when due)."""
        params = self._params
        self.replan(obs)
        if self._params is not params:
            raise TypeError(f"strategy '{self.name}': replan() rebound params; change it in place")


#: (time_s, relay_xy, heading, node_xy, energy, links) of an Observation, in one call: by name,
#: and by position for exactly an Observation (positions from its fields, so they cannot drift).
_PACKED_NAMES = ("time_s", "relay_xy", "heading", "node_xy", "energy", "links")
_PACKED_FIELDS = operator.attrgetter(*_PACKED_NAMES)
_PACKED_ITEMS = operator.itemgetter(*(Observation._fields.index(n) for n in _PACKED_NAMES))
#: tuple.__new__: a Decision without NamedTuple.__new__'s Python frame (about 100 ns).
_new = tuple.__new__


def takes_controls(kernel) -> bool:
    """Whether a decision kernel takes the controls contract's 13 arguments
    (``relaysim.contract.contract_of(kernel) is CONTROLS``)."""
    return contract_of(kernel) is CONTROLS


@runtime_checkable
class Strategy(Protocol):
    """What a strategy plugin provides. The entry point names a class or factory that is called
    with the scenario's ``strategy_params`` for it as keyword arguments."""

    name: ClassVar[str]

    def reset(self, ctx: StrategyContext) -> None: ...

    def decide(self, obs: Observation) -> Decision: ...

    # Optional, for fused mode: ``def fused(self) -> FusedDecide``, called after ``reset``.
    # Optional: ``def summary(self) -> Mapping[str, float]``, called after the run; its items go
    # into the run summary as ``strategy_<key>`` columns.
    # Optional: ``wants_oracle: ClassVar[bool] = True`` to receive ``ctx.oracle``.
