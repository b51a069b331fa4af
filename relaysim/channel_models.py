"""Channel models chosen in the scenario (``channel.model``): the ``relaysim.channels``
entry-point group, the contract of a tabulated model, and the table built from one for a run.

``paper`` is the paper's law, compiled in :mod:`relaysim.channel`. Every other model is
*tabulated*: a class (registered under ``relaysim.channels``, like a strategy) that gives the
basic transmission loss of a link over ground distance for the two terminals' heights, the
carrier frequency and the time percentage (:class:`TabulatedModel`). relaysim evaluates it for
each link's heights on the model's distance nodes (an even grid, ``step_m`` apart up to
``max_distance_m``, unless the model chooses its own) at its ``percentages``, turns loss into SNR
with the scenario's link budget, and interpolates the table in compiled code
(:func:`relaysim.channel.table_snr_db`), for the engine and for every planner's prediction alike.
So a model written in plain Python runs in fused mode at compiled speed. A model whose law is
expensive caches its own table (``p528``: :mod:`relaysim.p528_tables`, under the cache folder);
a numpy law is evaluated at each run's start, in milliseconds. docs/plugins.md has the contract
and an example; ``relaysim.testing.check_channel_model`` checks one.

The link budget: ``SNR_dB = K_dB - L_dB`` with ``K_dB = 10 log10(snr_ref) + FSPL(d_ref, f)``, so
a model that is free space gives the paper's SNR at every distance (``snr_ref`` at ``d_ref``,
the square law); ``f`` is ``channel.link_budget.carrier_hz`` (2.4 GHz when the scenario gives
``snr_ref`` instead).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from relaysim.channel import SPEED_OF_LIGHT_MPS, ChannelModel
from relaysim.errors import PLUGIN_ERRORS, ScenarioError

if TYPE_CHECKING:
    from relaysim.scenario import Scenario

#: ``progress(done, total)``: how far a table's building has come.
Progress = Callable[[int, int], None]


@dataclass(frozen=True, slots=True)
class Table:
    """A tabulated model's SNR (dB) for each link at the ground distances ``d_m`` (ascending from
    0; not necessarily evenly spaced) and time percentages ``p`` (ascending): ``snr_db`` has shape
    (links, len(d_m), len(p))."""

    d_m: np.ndarray
    p: np.ndarray
    snr_db: np.ndarray

    def position_of(self, p: np.ndarray) -> np.ndarray:
        """Where percentages ``p`` fall among the table's: ``j + b`` with ``b`` the fraction of
        the way from the j-th percentage to the next, linearly in p (clamped to the first and
        last), which the compiled lookup reads (:func:`relaysim.channel.table_snr_db`)."""
        return np.interp(p, self.p, np.arange(self.p.size, dtype=np.float64))

    def position(self, u: np.ndarray) -> np.ndarray:
        """:meth:`position_of` the percentages ``100 Phi(u)`` of standard normals ``u`` (the slow
        variability's)."""
        from scipy.special import ndtr  # here: only a model with time variability needs it

        return self.position_of(100.0 * ndtr(u))


class TabulatedModel:
    """The contract of a tabulated channel model (subclass it, or provide the same attributes).

    Class attributes: ``name``; ``version`` (part of :meth:`identity`); ``earth``, the geometry
    it is meant for by default (``"sphere"`` or ``"flat"``); ``horizon_cut``, whether on a round
    Earth relaysim gives a link beyond the 4/3-Earth radio horizons no signal (true), or the
    model's loss says what gets through there (false: a model of diffraction, as P.528);
    ``percentages``, the time percentages tabulated (``(50.0,)``: the median only, no time
    variability); ``step_m`` and ``max_distance_m``, the distance grid (beyond its end a link has
    no signal). The scenario's ``channel.model_params`` are the constructor's keyword arguments.

    :meth:`loss_db` is the law. A model may also define :meth:`loss_table` to choose its own
    distance nodes (refined where its loss bends or jumps) or to build, and cache, an expensive
    table its own way; by default it is :meth:`loss_db` on the even grid, a link at a time.
    """

    name: ClassVar[str] = ""
    version: ClassVar[str] = "1"
    earth: ClassVar[str] = "sphere"
    horizon_cut: ClassVar[bool] = True
    percentages: tuple[float, ...] = (50.0,)
    step_m: float = 1_000.0
    max_distance_m: float = 1_000_000.0

    def loss_db(
        self, d_km: np.ndarray, h_1_m: float, h_2_m: float, f_mhz: float, p: np.ndarray
    ) -> np.ndarray:
        """Basic transmission loss (dB), shape (len(d_km), len(p)), at ground distances ``d_km``
        between terminals at heights ``h_1_m <= h_2_m``, frequency ``f_mhz``, time percentages
        ``p`` (the loss not exceeded for p % of the time)."""
        raise NotImplementedError

    def loss_table(
        self, pairs: list[tuple[float, float]], f_mhz: float, progress: Progress | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(distance nodes in km, percentages, loss in dB of shape (pairs, nodes, percentages)) for
        the height pairs ``pairs`` (lower first); ``progress(done, total)`` as it goes."""
        step, top = float(self.step_m), float(self.max_distance_m)
        if not (step > 0 and top > step):
            raise ValueError("want 0 < step_m < max_distance_m")
        p = np.asarray(self.percentages, dtype=np.float64)
        d_km = np.arange(int(top // step) + 1) * step / 1000.0
        out = np.empty((len(pairs), d_km.size, p.size))
        for i, (h_1, h_2) in enumerate(pairs):
            loss = _real_array(self.loss_db(d_km, h_1, h_2, f_mhz, p))
            if loss.shape != (d_km.size, p.size):
                raise ValueError(f"loss_db returned shape {loss.shape}, want {(d_km.size, p.size)}")
            out[i] = loss
            if progress is not None:
                progress(i + 1, len(pairs))
        return d_km, p, out

    def identity(self) -> dict[str, Any]:
        """Everything the table depends on besides the scenario's geometry and frequency
        (default: the class, its version and the instance's attributes)."""
        return {"model": f"{type(self).__module__}.{type(self).__qualname__}", "version": self.version,
                "params": {k: v for k, v in sorted(vars(self).items()) if not k.startswith("_")}}  # fmt: skip


class Paper:
    """The paper's law (the default): mean SNR snr_ref (d_ref / d)^alpha in the 3-D distance.

    Compiled in :mod:`relaysim.channel`, not tabulated; registered as ``paper`` so that it is
    listed with the others, and a scenario naming it gets the law itself."""

    name: ClassVar[str] = "paper"
    earth: ClassVar[str] = "flat"


def free_space_loss_db(d_m: float, f_hz: float) -> float:
    """Free-space basic transmission loss (dB) at distance ``d_m`` and frequency ``f_hz``."""
    return 20.0 * math.log10(4.0 * math.pi * d_m * f_hz / SPEED_OF_LIGHT_MPS)


def carrier_hz(s: Scenario) -> float:
    """The carrier frequency of the scenario's links."""
    from relaysim.scenario import LinkBudget

    budget = s.channel.link_budget
    return (budget if budget is not None else LinkBudget()).carrier_hz


def create(s: Scenario) -> TabulatedModel | None:
    """The scenario's tabulated model (None for ``paper``), built from ``channel.model_params``;
    errors in one line."""
    from relaysim import registry

    c = s.channel
    if c.model == "paper":
        if c.model_params:
            raise ScenarioError(
                f"channel.model_params: the paper's law takes none, got {sorted(c.model_params)}"
            )
        return None
    factory = registry.CHANNELS.load(c.model)
    if isinstance(factory, type) and issubclass(factory, Paper):
        return create(s.model_copy(update={"channel": c.model_copy(update={"model": "paper"})}))
    if not (isinstance(factory, type) and callable(getattr(factory, "loss_db", None))):
        # checked before the call: the name may come from a file, and calling any callable
        # (subprocess:run) with the file's model_params would run what the file asks for
        raise ScenarioError(f"channel model '{c.model}' is not a channel model class (one with loss_db())")
    try:
        model = factory(**c.model_params)
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"channel model '{c.model}': {exc}") from None
    except PLUGIN_ERRORS as exc:
        why = f"{type(exc).__name__}: {exc}"
        raise ScenarioError(f"channel model '{c.model}' failed to build: {why}") from None
    if not callable(getattr(model, "loss_db", None)):
        raise ScenarioError(f"channel model '{c.model}' has no loss_db() method")
    if getattr(model, "earth", "sphere") not in ("flat", "sphere"):
        raise ScenarioError(
            f"channel model '{c.model}': earth must be 'flat' or 'sphere', got {model.earth!r:.60}"
        )
    if not isinstance(getattr(model, "horizon_cut", True), bool | np.bool_):
        cut = model.horizon_cut
        raise ScenarioError(f"channel model '{c.model}': horizon_cut must be true or false, got {cut!r:.60}")
    return model


def sphere_for(s: Scenario, model: TabulatedModel | None) -> bool:
    """Whether the scenario's links are on a round Earth: ``channel.earth``, else the model's
    default (the paper's flat Earth)."""
    if s.channel.earth is not None:
        return s.channel.earth == "sphere"
    return model is not None and getattr(model, "earth", "sphere") == "sphere"


def build_channel(s: Scenario, progress: Callable[[int, int], None] | None = None) -> ChannelModel:
    """The scenario's channel: the paper's law or a tabulated model's table (built once, then
    read from the cache), on a flat or a round Earth."""
    alts = np.array([s.ground_station.altitude_m] + [u.altitude_m for u in s.mission_uavs], dtype=np.float64)
    c = s.channel
    model = create(s)
    table = None
    if model is not None:
        if s.energy is not None:
            raise ScenarioError(
                f"channel model '{c.model}' needs a constant relay altitude for now: its table is built "
                f"for relay.altitude_m; turn the energy model off (energy: null) or use model: paper"
            )
        table = build_table(s, model, alts, progress)
    return ChannelModel(
        snr_ref=c.resolved_snr_ref,
        d_ref_m=c.d_ref_m,
        path_loss_exponent=c.path_loss_exponent,
        range_m=math.inf if c.range_m is None else c.range_m,
        relay_altitude_m=s.relay.altitude_m,
        node_altitudes_m=alts,
        sphere=sphere_for(s, model),
        table=table,
        horizon_cut=bool(getattr(model, "horizon_cut", True)),
    )


def link_constant_db(s: Scenario) -> float:
    """``K_dB``: the SNR (dB) a link would have with no loss (module docstring)."""
    c = s.channel
    return 10.0 * math.log10(c.resolved_snr_ref) + free_space_loss_db(c.d_ref_m, carrier_hz(s))


def build_table(
    s: Scenario, model: TabulatedModel, alts: np.ndarray, progress: Callable[[int, int], None] | None = None
) -> Table:
    """The model's table for every link of ``s`` (the relay at ``relay.altitude_m``, each node at
    its own altitude; :meth:`TabulatedModel.loss_table`), as SNR in dB."""
    name = s.channel.model
    z = s.relay.altitude_m
    pairs = [(float(min(h, z)), float(max(h, z))) for h in alts]
    try:
        d_km, p, loss = model.loss_table(pairs, carrier_hz(s) / 1e6, progress)
        d_km, p, loss = (_real_array(a) for a in (d_km, p, loss))
    except ScenarioError:
        raise
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"channel model '{name}': {exc}") from None
    except PLUGIN_ERRORS as exc:
        why = f"{type(exc).__name__}: {exc}"
        raise ScenarioError(f"channel model '{name}': its table failed: {why}") from None
    ascending = d_km.ndim == 1 and d_km.size >= 2 and d_km[0] == 0 and bool(np.all(np.diff(d_km) > 0))
    if not (ascending and np.isfinite(d_km[-1])):
        raise ScenarioError(
            f"channel model '{name}': its distances must ascend from 0 (at least two, finite)"
        )
    if not percentages_ok(p):
        raise ScenarioError(f"channel model '{name}': percentages must ascend within (0, 100)")
    if loss.shape != (len(pairs), d_km.size, p.size):
        want = (len(pairs), d_km.size, p.size)
        raise ScenarioError(f"channel model '{name}': its table must have shape {want}, got {loss.shape}")
    if np.isnan(loss).any() or np.isneginf(loss).any():
        raise ScenarioError(
            f"channel model '{name}': its loss must be numbers or +inf (no signal), never NaN or -inf"
        )
    return Table(d_km * 1000.0, p, link_constant_db(s) - loss)  # +inf loss: -inf SNR, no signal


def percentages_ok(p: np.ndarray) -> bool:
    """Whether ``p`` is a table's time percentages: a non-empty 1-D array ascending within (0, 100)."""
    p = np.asarray(p, dtype=np.float64)
    return p.ndim == 1 and p.size > 0 and bool(np.all(np.diff(p) > 0)) and bool(p[0] > 0 and p[-1] < 100)


def _real_array(a: Any) -> np.ndarray:
    """``a`` as float64, refusing what is not real numbers (strings, objects, complex) in one line."""
    out = np.asarray(a)
    if out.dtype.kind not in "biuf":
        raise ValueError(f"its table must be real numbers, got {out.dtype.name} values")
    return out.astype(np.float64)
