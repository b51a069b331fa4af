"""The scenario model: a validated and frozen :class:`Scenario` (pydantic).

Keys carry SI units in their names (``speed_mps``, ``altitude_m``, ``period_s``). Unknown keys are
errors; numbers must be finite, of the right type (no ``true`` for a count, no ``2.7`` for an
integer, no strings for numbers) and within bounds that keep a run's memory and clock sane.
Reading files and ``--set`` overrides is :mod:`relaysim.loading`'s job. Every default and its
reason is listed in ``docs/model.md``.
"""

from __future__ import annotations

import hashlib
import json
import math
from typing import TYPE_CHECKING, Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

if TYPE_CHECKING:
    from relaysim.rates import RateTable

#: Bounds that keep a run's clock (integer microseconds, int64) and memory sane.
MAX_PERIOD_S = 3600.0
MAX_CONTROL_PERIODS = 10**12
MAX_MISSION_UAVS = 1000
MAX_SPEED_MPS = 10_000.0
MAX_K_FACTOR_DB = 60.0


Positive = Annotated[float, Field(gt=0)]
Speed = Annotated[float, Field(gt=0, le=MAX_SPEED_MPS)]
Seconds = Annotated[float, Field(ge=0, le=MAX_PERIOD_S)]
KFactorDb = Annotated[float, Field(ge=-MAX_K_FACTOR_DB, le=MAX_K_FACTOR_DB)]
NonNegative = Annotated[float, Field(ge=0)]
XY = tuple[float, float]


class _Model(BaseModel):
    # strict: a count is an integer (not true, not 2.7), a number is a number (not "25"). The
    # loader validates through JSON, where lists are accepted for tuples and ints for floats.
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)


class CirclePath(_Model):
    kind: Literal["circle"]
    center_xy_m: XY
    radius_m: Positive
    speed_mps: Speed
    clockwise: bool = False
    start_phase: Annotated[float, Field(ge=0, lt=1)] = 0.0


class RectanglePath(_Model):
    kind: Literal["rectangle"]
    center_xy_m: XY
    size_m: tuple[Positive, Positive]
    speed_mps: Speed
    clockwise: bool = False
    start_phase: Annotated[float, Field(ge=0, lt=1)] = 0.0


class PolylinePath(_Model):
    kind: Literal["polyline"]
    vertices_m: Annotated[list[XY], Field(min_length=2, max_length=10_000)]
    speed_mps: Speed
    start_phase: Annotated[float, Field(ge=0, lt=1)] = 0.0

    @model_validator(mode="after")
    def _no_zero_segments(self) -> PolylinePath:
        v = self.vertices_m
        for a, b in zip(v, v[1:] + v[:1], strict=True):
            if a == b:
                raise ValueError(f"polyline has a zero-length segment at {a}")
        return self


Path_ = Annotated[CirclePath | RectanglePath | PolylinePath, Field(discriminator="kind")]


class MissionUav(_Model):
    id: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9_.-]+$")]
    altitude_m: NonNegative
    weight: Positive = 1.0
    path: Path_


class GroundStation(_Model):
    xy_m: XY = (0.0, 0.0)
    altitude_m: NonNegative = 0.0
    weight: Positive = 1.0


class Relay(_Model):
    start_xy_m: XY
    altitude_m: Positive = 20_000.0
    speed_mps: Speed = 25.0
    start_heading_deg: float = 90.0
    bank_angle_deg: Annotated[float, Field(gt=0, lt=90)] = 5.0
    #: "from_bank": the coordinated-turn rate at bank_angle_deg; null: turn at once (the paper).
    max_turn_rate_deg_s: Positive | Literal["from_bank"] | None = "from_bank"

    @property
    def design_turn_rate_rad_s(self) -> float:
        """The turn-rate limit, or the bank-angle rate when turns are unlimited."""
        if isinstance(self.max_turn_rate_deg_s, float):
            return math.radians(self.max_turn_rate_deg_s)
        from relaysim.kinematics import turn_rate_from_bank  # lazy: validation needs no numba

        return turn_rate_from_bank(self.bank_angle_deg, self.speed_mps)

    @property
    def max_turn_rate_rad_s(self) -> float | None:
        return None if self.max_turn_rate_deg_s is None else self.design_turn_rate_rad_s


class LinkBudget(_Model):
    carrier_hz: Positive = 2.4e9
    tx_power_w: Positive = 1.0
    tx_gain_dbi: float = 4.0
    rx_gain_dbi: float = 4.0
    bandwidth_hz: Positive = 1e6
    noise_figure_db: NonNegative = 3.0


class Channel(_Model):
    snr_ref: Positive | None = None  # None: 7.84, or computed from link_budget when given
    link_budget: LinkBudget | None = None
    d_ref_m: Positive = 100_000.0
    path_loss_exponent: Positive = 2.0
    range_m: Positive = 300_000.0
    k_factor_gs_db: KFactorDb = 12.0
    k_factor_air_db: KFactorDb = 15.0
    coherence_time_s: Seconds = 1.0

    @model_validator(mode="after")
    def _one_source(self) -> Channel:
        if self.snr_ref is not None and self.link_budget is not None:
            raise ValueError("give either snr_ref or link_budget, not both")
        return self

    @property
    def resolved_snr_ref(self) -> float:
        from relaysim.channel import snr_ref_from_link_budget

        if self.link_budget is not None:
            return snr_ref_from_link_budget(**self.link_budget.model_dump(), d_ref_m=self.d_ref_m)
        return 7.84 if self.snr_ref is None else self.snr_ref


#: How the band below the first threshold is read: it carries the first rate (the paper's table
#: as printed, the default), or it is an outage (rate 0), the usual reading of adaptive modulation.
BelowFirst = Literal["first_rate", "outage"]


class NamedRates(_Model):
    """A named table with a reading of its lowest band."""

    table: Literal["table1", "table2"]
    below_first_threshold: BelowFirst = "first_rate"


class Rates(_Model):
    thresholds: Annotated[list[NonNegative], Field(max_length=64)]
    rates_bps: Annotated[list[NonNegative], Field(max_length=65)]
    below_first_threshold: BelowFirst = "first_rate"

    @model_validator(mode="after")
    def _table(self) -> Rates:
        t, r = self.thresholds, self.rates_bps
        if any(b <= a for a, b in zip(t, t[1:], strict=False)):
            raise ValueError(f"thresholds must be strictly ascending, got {t}")
        if len(r) != len(t) + 1:
            raise ValueError(f"need one more rate than thresholds ({len(t)} thresholds, {len(r)} rates)")
        if any(b < a for a, b in zip(r, r[1:], strict=False)):
            raise ValueError(f"rates_bps must be non-decreasing, got {r}")
        return self


class Csi(_Model):
    #: None: every control period; else at least a microsecond (the clock's unit).
    period_s: Annotated[float, Field(ge=1e-6, le=MAX_PERIOD_S)] | None = None
    latency_s: Seconds = 0.0
    loss_probability: Annotated[float, Field(ge=0, lt=1)] = 0.0
    error_db: NonNegative = 0.0  # std. dev. of the log-normal estimation error
    allow_unaligned_period: bool = False


class Duration(_Model):
    control_periods: Annotated[int, Field(ge=1, le=MAX_CONTROL_PERIODS)]


class Record(_Model):
    every_periods: Annotated[int, Field(ge=1, le=MAX_CONTROL_PERIODS)] = 100
    links: bool = True
    chunk_rows: Annotated[int, Field(ge=16, le=1_000_000)] = 16_384


class Scenario(_Model):
    """A complete, validated simulation scenario."""

    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9_.-]+$")]
    description: str = ""
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] = 0
    strategy: str = "capf"
    strategy_params: dict[str, dict[str, Any]] = {}
    #: auto: fused when the strategy and every model have compiled kernels, else event.
    mode: Literal["auto", "event", "fused"] = "auto"
    #: At least a microsecond: the clock counts integer microseconds.
    control_period_s: Annotated[float, Field(ge=1e-6, le=MAX_PERIOD_S)] = 0.01
    duration: Duration
    ground_station: GroundStation = GroundStation()
    relay: Relay
    mission_uavs: Annotated[list[MissionUav], Field(min_length=1, max_length=MAX_MISSION_UAVS)]
    channel: Channel = Channel()
    rates: Literal["table1", "table2"] | NamedRates | Rates = "table1"
    csi: Csi = Csi()
    record: Record = Record()

    @model_validator(mode="after")
    def _cross_checks(self) -> Scenario:
        ids = [u.id for u in self.mission_uavs]
        if len(set(ids)) != len(ids) or "gs" in ids:
            raise ValueError(f"mission_uavs ids must be unique and not 'gs', got {ids}")
        for key, value in (
            ("control_period_s", self.control_period_s),
            ("csi.period_s", self.csi.period_s),
            ("csi.latency_s", self.csi.latency_s),
        ):
            if value is not None and abs(value * 1e6 - round(value * 1e6)) > 1e-6:
                raise ValueError(f"{key} = {value} is not a whole number of microseconds")
            if value and round(value * 1e6) < 1:
                raise ValueError(f"{key} = {value} is less than a microsecond, the clock's unit")
        if self.csi.period_s is not None and not self.csi.allow_unaligned_period:
            ratio = self.csi.period_s / self.control_period_s
            if ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
                raise ValueError(
                    f"csi.period_s = {self.csi.period_s} is not a whole multiple of "
                    f"control_period_s = {self.control_period_s} "
                    "(set csi.allow_unaligned_period: true to allow it)"
                )
        return self

    # Derived values -------------------------------------------------------------------------

    @property
    def node_ids(self) -> tuple[str, ...]:
        return ("gs", *(u.id for u in self.mission_uavs))

    @property
    def rate_table(self) -> RateTable:
        from relaysim.rates import RateTable  # lazy: validation needs no numba

        if isinstance(self.rates, str):
            return RateTable.named(self.rates)
        if isinstance(self.rates, NamedRates):
            table = RateTable.named(self.rates.table)
            thresholds, rates = table.thresholds, table.rates_bps
        else:
            thresholds, rates = np.asarray(self.rates.thresholds), np.asarray(self.rates.rates_bps)
        if self.rates.below_first_threshold == "outage":
            rates = np.concatenate(([0.0], rates[1:]))
        return RateTable.from_values(thresholds, rates)

    @property
    def csi_period_s(self) -> float:
        return self.control_period_s if self.csi.period_s is None else self.csi.period_s

    def params_for(self, strategy: str) -> dict[str, Any]:
        return dict(self.strategy_params.get(strategy, {}))

    def to_json(self) -> str:
        """Canonical JSON of the scenario (sorted keys), stored with every result."""
        return json.dumps(self.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))

    @property
    def config_hash(self) -> str:
        return hashlib.sha256(self.to_json().encode()).hexdigest()[:16]

    def resolved(self) -> dict[str, Any]:
        """The scenario with every default filled in and the derived values it implies."""
        table = self.rate_table
        return {
            **self.model_dump(mode="json"),
            "derived": {
                "snr_ref": self.channel.resolved_snr_ref,
                "csi_period_s": self.csi_period_s,
                "max_turn_rate_deg_s": None
                if self.relay.max_turn_rate_rad_s is None
                else math.degrees(self.relay.max_turn_rate_rad_s),
                "rate_thresholds": table.thresholds.tolist(),
                "rates_bps": table.rates_bps.tolist(),
                "duration_s": self.duration.control_periods * self.control_period_s,
                "config_hash": self.config_hash,
            },
        }


# The loaders live in relaysim.loading; these names stay importable from here.
_LOADING = (
    "apply_override",
    "bundled_scenario_dirs",
    "bundled_scenarios",
    "check_strategy_names",
    "find_scenario",
    "load_scenario",
    "read_yaml",
    "resolve_extends",
    "scenario_from_dict",
)


def __getattr__(name: str):
    if name in _LOADING:
        from relaysim import loading

        return getattr(loading, name)
    raise AttributeError(f"module 'relaysim.scenario' has no attribute {name!r}")
