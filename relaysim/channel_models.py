"""Channel models chosen in the scenario (``channel.model``): the ``relaysim.channels``
entry-point group, the contract of a tabulated model, and the tables built from one (cached).

``paper`` is the paper's law, compiled in :mod:`relaysim.channel`. Every other model is
*tabulated*: a class (registered under ``relaysim.channels``, like a strategy) that gives the
basic transmission loss of a link over ground distance for the two terminals' heights, the
carrier frequency and the time percentage (:class:`TabulatedModel`). relaysim evaluates it once
per scenario on a grid (each link's heights, ``step_m`` apart up to ``max_distance_m``, at the
model's ``percentages``), turns loss into SNR with the scenario's link budget, caches the table
under the cache folder (``<cache root>/channels``, keyed on everything it depends on) and
interpolates it in compiled code (:func:`relaysim.channel.table_snr_db`), for the engine and
for every planner's prediction alike. So a model written in plain Python runs in fused mode at
compiled speed. docs/plugins.md has the contract and an example; ``relaysim.testing.
check_channel_model`` checks one.

The link budget: ``SNR_dB = K_dB - L_dB`` with ``K_dB = 10 log10(snr_ref) + FSPL(d_ref, f)``, so
a model that is free space gives the paper's SNR at every distance (``snr_ref`` at ``d_ref``,
the square law); ``f`` is ``channel.link_budget.carrier_hz`` (2.4 GHz when the scenario gives
``snr_ref`` instead).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from statistics import NormalDist
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from relaysim.channel import SPEED_OF_LIGHT_MPS, ChannelModel
from relaysim.errors import PLUGIN_ERRORS, ScenarioError

if TYPE_CHECKING:
    from relaysim.scenario import Scenario

#: The table file format; a change starts fresh cache files.
TABLE_FORMAT = 1


@dataclass(frozen=True, slots=True)
class Table:
    """A tabulated model's SNR (dB) for each link at ground distances ``0, step_m, ..., (n_d - 1)
    step_m`` and time percentages ``p`` (ascending; ``u`` their normal quantiles): ``snr_db``
    has shape (links, n_d, len(p))."""

    step_m: float
    p: np.ndarray
    snr_db: np.ndarray

    @property
    def n_d(self) -> int:
        return int(self.snr_db.shape[1])

    @property
    def u(self) -> np.ndarray:
        """The percentages' normal quantiles."""
        return np.array([NormalDist().inv_cdf(x / 100.0) for x in self.p])

    def position(self, u: np.ndarray) -> np.ndarray:
        """Where standard normals ``u`` fall among the percentages: ``j + b`` with ``b`` the
        fraction of the way from the j-th quantile to the next (clamped to the first and last),
        which the compiled lookup reads (:func:`relaysim.channel.table_snr_db`)."""
        return np.interp(u, self.u, np.arange(self.p.size, dtype=np.float64))


class TabulatedModel:
    """The contract of a tabulated channel model (subclass it, or provide the same attributes).

    Class attributes: ``name``; ``version`` (a change rebuilds cached tables); ``earth``, the
    geometry it is meant for by default (``"sphere"`` or ``"flat"``); ``percentages``, the time
    percentages tabulated (``(50.0,)``: the median only, no time variability); ``step_m`` and
    ``max_distance_m``, the distance grid (beyond its end a link has no signal). The scenario's
    ``channel.model_params`` are the constructor's keyword arguments.
    """

    name: ClassVar[str] = ""
    version: ClassVar[str] = "1"
    earth: ClassVar[str] = "sphere"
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
    try:
        model = factory(**c.model_params)
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"channel model '{c.model}': {exc}") from None
    except PLUGIN_ERRORS as exc:
        why = f"{type(exc).__name__}: {exc}"
        raise ScenarioError(f"channel model '{c.model}' failed to build: {why}") from None
    if isinstance(model, Paper):
        return None
    if not callable(getattr(model, "loss_db", None)):
        raise ScenarioError(f"channel model '{c.model}' has no loss_db() method")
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
        table = cached_table(s, model, alts, progress)
    return ChannelModel(
        snr_ref=c.resolved_snr_ref,
        d_ref_m=c.d_ref_m,
        path_loss_exponent=c.path_loss_exponent,
        range_m=math.inf if c.range_m is None else c.range_m,
        relay_altitude_m=s.relay.altitude_m,
        node_altitudes_m=alts,
        sphere=sphere_for(s, model),
        table=table,
    )


def link_constant_db(s: Scenario) -> float:
    """``K_dB``: the SNR (dB) a link would have with no loss (module docstring)."""
    c = s.channel
    return 10.0 * math.log10(c.resolved_snr_ref) + free_space_loss_db(c.d_ref_m, carrier_hz(s))


def table_key(s: Scenario, model: TabulatedModel, alts: np.ndarray) -> str:
    """The cache key of a scenario's table: a hash of the model's identity, the frequency, the
    link constant, the heights and the grids."""
    doc = {
        "format": TABLE_FORMAT,
        "identity": model.identity(),
        "f_hz": carrier_hz(s),
        "k_db": link_constant_db(s),
        "relay_m": s.relay.altitude_m,
        "nodes_m": [float(a) for a in alts],
        "step_m": float(model.step_m),
        "max_m": float(model.max_distance_m),
        "p": [float(x) for x in model.percentages],
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=repr).encode()).hexdigest()[:20]


def tables_folder() -> Path:
    """Where tables are cached (``relaysim cache`` lists it; ``relaysim cache clear`` empties it)."""
    from relaysim.compiled import cache_root

    return cache_root() / "channels"


def cached_table(
    s: Scenario, model: TabulatedModel, alts: np.ndarray, progress: Callable[[int, int], None] | None = None
) -> Table:
    """The scenario's table from the cache, or built (:func:`build_table`) and cached."""
    name = s.channel.model
    path = tables_folder() / f"{name.replace(':', '_')}-{table_key(s, model, alts)}.npz"
    if path.is_file():
        with np.load(path) as f:
            return Table(float(f["step_m"]), f["p"], f["snr_db"])
    table = build_table(s, model, alts, progress)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".npz.tmp")
    with os.fdopen(fd, "wb") as f:
        np.savez(f, step_m=table.step_m, p=table.p, snr_db=table.snr_db)
    os.replace(tmp, path)  # two processes building the same table: the last rename wins, same data
    return table


def build_table(
    s: Scenario, model: TabulatedModel, alts: np.ndarray, progress: Callable[[int, int], None] | None = None
) -> Table:
    """Evaluate ``model`` for every link of ``s`` (the relay at ``relay.altitude_m``, each node at
    its own altitude) on the model's grid; ``progress(done, links)`` after each link."""
    step, top = float(model.step_m), float(model.max_distance_m)
    if not (step > 0 and top > step):
        raise ScenarioError(f"channel model '{s.channel.model}': want 0 < step_m < max_distance_m")
    p = np.asarray(model.percentages, dtype=np.float64)
    if p.ndim != 1 or p.size == 0 or np.any(np.diff(p) <= 0) or p[0] <= 0 or p[-1] >= 100:
        raise ScenarioError(f"channel model '{s.channel.model}': percentages must ascend within (0, 100)")
    d_km = np.arange(int(top // step) + 1) * step / 1000.0
    f_mhz = carrier_hz(s) / 1e6
    k_db = link_constant_db(s)
    z = s.relay.altitude_m
    out = np.empty((alts.size, d_km.size, p.size))
    for i, h in enumerate(alts):
        try:
            loss = np.asarray(model.loss_db(d_km, min(h, z), max(h, z), f_mhz, p), dtype=np.float64)
        except ScenarioError:
            raise
        except PLUGIN_ERRORS as exc:
            why = f"{type(exc).__name__}: {exc}"
            raise ScenarioError(f"channel model '{s.channel.model}': loss_db raised {why}") from None
        if loss.shape != (d_km.size, p.size):
            raise ScenarioError(
                f"channel model '{s.channel.model}': loss_db returned shape {loss.shape}, "
                f"want {(d_km.size, p.size)}"
            )
        out[i] = k_db - np.where(np.isfinite(loss), loss, np.inf)
        if progress is not None:
            progress(i + 1, alts.size)
    return Table(step, p, out)
