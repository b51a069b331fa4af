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
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_serializer, model_validator

from relaysim.wind import Wind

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

    #: Options added after scenarios were written, left out of the document while at these
    #: defaults, so every document, and hash, without them stays what it was.
    left_out_at: ClassVar[dict[str, Any]] = {}

    @model_serializer(mode="wrap")
    def _defaults_left_out(self, handler: Any) -> dict[str, Any]:
        out = handler(self)
        for key, default in self.left_out_at.items():
            if getattr(self, key) == default:
                out.pop(key, None)
        return out


class _Path(_Model):
    """What every path kind has: the optional drift of its whole shape, a constant ground velocity
    (east, north; m/s) of at most MAX_SPEED_MPS (docs/model.md, "Mobility"). Absent (None) is
    left out of the scenario document, so every document, and hash, without it stays what it was."""

    drift_mps: XY | None = None
    left_out_at: ClassVar[dict[str, Any]] = {"drift_mps": None}

    @model_validator(mode="after")
    def _drift_bound(self) -> _Path:
        if self.drift_mps is not None:
            speed = math.hypot(*self.drift_mps)
            if not speed <= MAX_SPEED_MPS:
                raise ValueError(
                    f"drift_mps = {list(self.drift_mps)} is a drift of {speed:.6g} m/s, "
                    f"above {MAX_SPEED_MPS:g} m/s"
                )
        return self


class CirclePath(_Path):
    kind: Literal["circle"]
    center_xy_m: XY
    radius_m: Positive
    speed_mps: Speed
    clockwise: bool = False
    start_phase: Annotated[float, Field(ge=0, lt=1)] = 0.0


class RectanglePath(_Path):
    kind: Literal["rectangle"]
    center_xy_m: XY
    size_m: tuple[Positive, Positive]
    speed_mps: Speed
    clockwise: bool = False
    start_phase: Annotated[float, Field(ge=0, lt=1)] = 0.0


class PolylinePath(_Path):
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


#: Channel options added with the propagation models, and their defaults (left out of a
#: scenario's document when at them).
PROPAGATION_DEFAULTS: dict[str, Any] = {
    "model": "paper",
    "model_params": {},
    "earth": None,
    "variability_time_s": 300.0,
    "variability_step_s": 1.0,
}


class Channel(_Model):
    #: The mean SNR's law: the paper's (``paper``) or a registered channel model
    #: (``relaysim.channels``: ``p528``, or a plugin); relaysim/channel_models.py.
    model: Annotated[str, Field(min_length=1, max_length=200)] = "paper"
    #: The model's own parameters (its constructor's keyword arguments).
    model_params: dict[str, Any] = {}
    #: ``flat`` (the paper's) or ``sphere`` (great-circle ground range, the chord between the
    #: heights, the 4/3-Earth radio horizon); None: the model's default (paper: flat).
    earth: Literal["flat", "sphere"] | None = None
    #: Correlation time of a tabulated model's slow time variability (docs/model.md).
    variability_time_s: Seconds = 300.0
    #: How often that slow process takes a new value (held in between; docs/model.md).
    variability_step_s: Positive = 1.0
    snr_ref: Positive | None = None  # None: 7.84, or computed from link_budget when given
    link_budget: LinkBudget | None = None
    d_ref_m: Positive = 100_000.0
    path_loss_exponent: Positive = 2.0
    range_m: Positive | None = 300_000.0  # None: no range limit (a link carries what its SNR allows)
    k_factor_gs_db: KFactorDb = 12.0
    k_factor_air_db: KFactorDb = 15.0
    coherence_time_s: Seconds = 1.0
    left_out_at: ClassVar[dict[str, Any]] = PROPAGATION_DEFAULTS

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


#: A MODCOD set's name (relaysim.rates.DVBS2_SETS) or a list of MODCOD names.
ModcodName = Annotated[str, Field(min_length=1, max_length=40)]


class Dvbs2(_Model):
    """DVB-S2's MODCODs (ETSI EN 302 307-1 Table 13; relaysim.rates.dvbs2_table)."""

    #: None: the channel's noise bandwidth (the link budget's bandwidth_hz, 1 MHz by default),
    #: so that Es/N0 = SNR.
    symbol_rate_baud: Positive | None = None
    #: Implementation margin added to every threshold (0: the standard's ideal receiver).
    margin_db: Annotated[float, Field(ge=0, le=30)] = 0.0
    #: A list is checked (at least one, each known, none twice) by relaysim.rates.dvbs2_modcods.
    modcods: ModcodName | Annotated[list[ModcodName], Field(max_length=28)] = "all"

    @model_validator(mode="after")
    def _known(self) -> Dvbs2:
        from relaysim.rates import dvbs2_modcods  # lazy, like rate_table's import

        dvbs2_modcods(self.modcods)  # ValueError naming an unknown set or MODCOD
        return self


class Dvbs2Rates(_Model):
    dvbs2: Dvbs2 = Dvbs2()


class Shannon(_Model):
    """Shannon's rate with a gap, B log2(1 + SNR / gap), as a staircase of SNR steps
    (relaysim.rates.shannon_table)."""

    #: None: the channel's noise bandwidth (the link budget's bandwidth_hz, 1 MHz by default).
    bandwidth_hz: Positive | None = None
    gap_db: Annotated[float, Field(ge=0, le=30)] = 0.0
    step_db: Annotated[float, Field(gt=0, le=10)] = 0.05
    #: The staircase's SNR range (over bandwidth_hz): rate 0 below the floor, held above the ceiling.
    floor_db: Annotated[float, Field(ge=-100, le=100)] = -10.0
    ceiling_db: Annotated[float, Field(ge=-100, le=100)] = 40.0

    @model_validator(mode="after")
    def _range(self) -> Shannon:
        from relaysim.rates import MAX_SHANNON_THRESHOLDS, shannon_thresholds_db  # lazy

        if not self.floor_db < self.ceiling_db:
            raise ValueError(f"floor_db ({self.floor_db:g}) must be below ceiling_db ({self.ceiling_db:g})")
        count = shannon_thresholds_db(self.step_db, self.floor_db, self.ceiling_db).size
        if count > MAX_SHANNON_THRESHOLDS:
            raise ValueError(
                f"steps of {self.step_db:g} dB from {self.floor_db:g} to {self.ceiling_db:g} dB make "
                f"{count} thresholds, more than {MAX_SHANNON_THRESHOLDS}; take larger steps"
            )
        return self


class ShannonRates(_Model):
    shannon: Shannon = Shannon()


class Csi(_Model):
    #: None: every control period; else at least a microsecond (the clock's unit).
    period_s: Annotated[float, Field(ge=1e-6, le=MAX_PERIOD_S)] | None = None
    latency_s: Seconds = 0.0
    loss_probability: Annotated[float, Field(ge=0, lt=1)] = 0.0
    error_db: NonNegative = 0.0  # std. dev. of the log-normal estimation error
    allow_unaligned_period: bool = False


class Site(_Model):
    """Where the ground station is on Earth (x east, y north on its local tangent plane)."""

    latitude_deg: Annotated[float, Field(ge=-90, le=90)]
    longitude_deg: Annotated[float, Field(ge=-180, le=180)]


#: Conversion efficiencies (propeller, motor, controller, MPPT, camber): at least 5 %, far below
#: any real part (docs/model.md, "Energy": the ranges and why).
Efficiency = Annotated[float, Field(ge=0.05, le=1)]
#: The airframe's aspect ratio (span^2 / area) must be in this range: from a flying wing to
#: beyond the highest-aspect-ratio sailplanes (eta: 51).
ASPECT_RATIO_RANGE = (2.0, 60.0)
#: With energy on, the turn-rate limit may bank the relay at most this much at its maximum
#: speed (load factor 2: the model has no structural limit; solar HALE airframes turn gently).
MAX_ENERGY_BANK_DEG = 60.0


class Airframe(_Model):
    """A Zephyr-class solar HALE airframe. Published: span, mass; the rest assumed (docs/model.md,
    "Energy": every number, its source or why it was assumed, and the ranges allowed)."""

    mass_kg: Annotated[float, Field(ge=0.1, le=20_000)] = 75.0
    wingspan_m: Annotated[float, Field(ge=0.3, le=150)] = 25.0
    wing_area_m2: Annotated[float, Field(ge=0.01, le=2_000)] = 25.0
    cd0: Annotated[float, Field(ge=0.005, le=0.1)] = 0.015
    oswald_e: Annotated[float, Field(ge=0.3, le=1)] = 0.9
    cl_max: Annotated[float, Field(ge=0.3, le=3.5)] = 1.5
    #: At most 250 m/s: the drag polar is incompressible (Mach 0.85 at 20 km).
    max_speed_mps: Annotated[float, Field(ge=1, le=250)] = 40.0
    #: Most electrical power the motors can draw.
    motor_max_w: Annotated[float, Field(ge=1, le=1e6)] = 1500.0
    propeller_efficiency: Efficiency = 0.85
    motor_efficiency: Efficiency = 0.95
    controller_efficiency: Efficiency = 0.97
    avionics_w: Annotated[float, Field(ge=0, le=1e5)] = 20.0
    payload_w: Annotated[float, Field(ge=0, le=1e5)] = 50.0  # the relay radio
    min_altitude_m: Annotated[float, Field(ge=0, le=80_000)] = 15_000.0
    max_altitude_m: Annotated[float, Field(gt=0, le=80_000)] = 23_000.0
    #: Below this altitude the relay is lost and the run ends (default: min_altitude_m).
    floor_altitude_m: Annotated[float, Field(ge=0, le=80_000)] | None = None

    @model_validator(mode="after")
    def _aspect_ratio(self) -> Airframe:
        low, high = ASPECT_RATIO_RANGE
        if not low <= self.aspect_ratio <= high:
            raise ValueError(
                f"wingspan_m = {self.wingspan_m} and wing_area_m2 = {self.wing_area_m2} give an "
                f"aspect ratio (span^2 / area) of {self.aspect_ratio:.3g}, outside [{low:g}, {high:g}]: "
                "change one of them"
            )
        return self

    @property
    def aspect_ratio(self) -> float:
        return self.wingspan_m**2 / self.wing_area_m2

    @property
    def floor_m(self) -> float:
        return self.min_altitude_m if self.floor_altitude_m is None else self.floor_altitude_m

    @property
    def efficiency(self) -> float:
        """Shaft power per watt the motors draw (propeller x motor x controller)."""
        return self.propeller_efficiency * self.motor_efficiency * self.controller_efficiency


class Battery(_Model):
    #: 20 kg of cells at 400 Wh/kg (assumed mass; the specific energy is published).
    capacity_wh: Annotated[float, Field(gt=0, le=1e8)] = 8_000.0
    #: At least 50 %: the low end quoted for lead-acid; lithium cells do 90-99 %.
    charge_efficiency: Annotated[float, Field(ge=0.5, le=1)] = 0.95
    discharge_efficiency: Annotated[float, Field(ge=0.5, le=1)] = 0.95
    #: Above taper_soc the charge power it accepts falls exponentially, to taper_end_fraction
    #: of the offered power at full (AtlantikSolar's charge limiter).
    taper_soc: Annotated[float, Field(ge=0.5, le=0.99)] = 0.9
    taper_end_fraction: Annotated[float, Field(ge=0.001, le=1)] = 0.02
    initial_soc: Annotated[float, Field(ge=0, le=1)] = 1.0


class Panel(_Model):
    area_m2: Annotated[float, Field(ge=0, le=2_000)] = 20.0
    #: At most 50 %: above every solar cell made (the record, concentrated, is 47.6 %).
    cell_efficiency: Annotated[float, Field(ge=0.01, le=0.5)] = 0.223
    mppt_efficiency: Efficiency = 0.96
    #: Loss from the panels following the wing's camber (AtlantikSolar).
    camber_factor: Efficiency = 0.95


class Energy(_Model):
    """The solar-powered relay: airframe, battery and panels (``energy: {}`` for the defaults)."""

    airframe: Airframe = Airframe()
    battery: Battery = Battery()
    panel: Panel = Panel()

    @model_validator(mode="after")
    def _band(self) -> Energy:
        a = self.airframe
        if not a.min_altitude_m < a.max_altitude_m:
            raise ValueError(
                f"airframe.min_altitude_m ({a.min_altitude_m}) must be below "
                f"max_altitude_m ({a.max_altitude_m})"
            )
        if a.floor_m > a.min_altitude_m:
            raise ValueError(
                f"airframe.floor_altitude_m ({a.floor_m}) must not be above "
                f"min_altitude_m ({a.min_altitude_m})"
            )
        return self


class Duration(_Model):
    control_periods: Annotated[int, Field(ge=1, le=MAX_CONTROL_PERIODS)]


class Record(_Model):
    every_periods: Annotated[int, Field(ge=1, le=MAX_CONTROL_PERIODS)] = 100
    links: bool = True
    chunk_rows: Annotated[int, Field(ge=16, le=1_000_000)] = 16_384


#: The most relays a scenario may have.
MAX_RELAYS = 32


class FleetRelay(Relay):
    """One of several relays (``relays:``; docs/model.md, "Several relays"): a relay's fields,
    its id, and the strategy parameters it overrides (merged over ``strategy_params`` for it:
    a fixed orbit's centre, say)."""

    id: Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")]
    strategy_params: dict[str, dict[str, Any]] = {}

    def as_relay(self) -> Relay:
        """The relay's own fields, as ``relay:`` holds them."""
        return Relay.model_validate(
            self.model_dump(mode="json", exclude={"id", "strategy_params"}), strict=False
        )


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
    #: The relay; with ``relays``, the first of them (``relays`` replaces it: the loader fills
    #: it in from there, relaysim.loading.first_relay).
    relay: Relay
    #: Several relays (docs/model.md, "Several relays"); null: the one ``relay``.
    relays: Annotated[list[FleetRelay], Field(min_length=1, max_length=MAX_RELAYS)] | None = None
    mission_uavs: Annotated[list[MissionUav], Field(min_length=1, max_length=MAX_MISSION_UAVS)]
    channel: Channel = Channel()
    rates: Literal["table1", "table2"] | NamedRates | Rates | Dvbs2Rates | ShannonRates = "table1"
    csi: Csi = Csi()
    record: Record = Record()
    #: Where and when (needed by the sun when energy is on): the ground station's site and the
    #: UTC instant of t = 0 (ISO 8601, e.g. 2026-06-21T00:00:00Z).
    site: Site | None = None
    start_utc: Annotated[str, Field(max_length=64)] | None = None
    #: The solar-powered relay's energy model; null: a massless point at constant speed and
    #: altitude (the paper).
    energy: Energy | None = None
    #: The moving air (relaysim/wind.py); null: still air. The engine flies in it (docs/model.md, "Wind").
    wind: Wind | None = None

    left_out_at: ClassVar[dict[str, Any]] = {"relays": None}

    @property
    def fleet(self) -> list[FleetRelay]:
        """Every relay of the run: ``relays``, or the one ``relay`` as a fleet of one (id "relay")."""
        if self.relays is not None:
            return list(self.relays)
        return [FleetRelay(**self.relay.model_dump(), id="relay")]

    def for_relay(self, r: int) -> Scenario:
        """The scenario as relay ``r`` of the fleet flies it: ``relay`` is that relay, and
        ``strategy_params`` has its overrides merged in."""
        if self.relays is None:
            return self
        fr = self.relays[r]
        params = {k: dict(v) for k, v in self.strategy_params.items()}
        for name, over in fr.strategy_params.items():
            params[name] = {**params.get(name, {}), **over}
        return self.model_copy(update={"relay": fr.as_relay(), "strategy_params": params})

    def _fleet_limits(self) -> None:
        """ValueError for what several relays cannot do yet (docs/model.md, "Several relays")."""
        if len(self.relays or ()) < 2:
            return
        why = None
        if self.channel.model != "paper":
            why = f"channel model '{self.channel.model}' (the relay-to-relay links use the paper's law only)"
        elif self.csi.latency_s > 0:
            why = "CSI latency (csi.latency_s must be 0)"
        elif self.csi.period_s is not None and self.csi.allow_unaligned_period:
            why = "CSI instants between control ticks (csi.allow_unaligned_period)"
        if why is not None:
            raise ValueError(f"several relays do not run with {why} yet")

    @model_validator(mode="after")
    def _cross_checks(self) -> Scenario:
        if self.relays is not None:
            rids = [r.id for r in self.relays]
            if len(set(rids)) != len(rids):
                raise ValueError(f"relays ids must be unique, got {rids}")
            if self.relay != self.relays[0].as_relay():
                raise ValueError("with relays, relay is the first of them (relays replaces relay)")
            self._fleet_limits()
            for r in range(1, len(self.relays)):  # every relay-dependent check, for each relay
                try:
                    self.for_relay(r).model_copy(update={"relays": None})._cross_checks()
                except ValueError as exc:
                    raise ValueError(f"relays[{r}] ({self.relays[r].id}): {exc}") from None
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
        if self.start_utc is not None:
            self.start_datetime  # noqa: B018 - parses, or raises saying what is wrong
        if self.energy is not None:
            if self.site is None or self.start_utc is None:
                raise ValueError(
                    "energy needs site: {latitude_deg, longitude_deg} and start_utc (ISO 8601) "
                    "to place the sun"
                )
            if self.relay.max_turn_rate_deg_s is None:
                raise ValueError(
                    "energy needs a turn-rate limit: relay.max_turn_rate_deg_s: null turns at once, "
                    "which no aircraft can (use from_bank or a number)"
                )
            a = self.energy.airframe
            if not a.min_altitude_m <= self.relay.altitude_m <= a.max_altitude_m:
                raise ValueError(
                    f"relay.altitude_m = {self.relay.altitude_m} is outside the airframe's altitude band "
                    f"[{a.min_altitude_m}, {a.max_altitude_m}]"
                )
            if self.relay.speed_mps > a.max_speed_mps:
                raise ValueError(
                    f"relay.speed_mps = {self.relay.speed_mps} is above "
                    f"airframe.max_speed_mps = {a.max_speed_mps}"
                )
            top = self._energy_derived(at=a.max_altitude_m)["stall_speed_at_start_mps"]
            if top > a.max_speed_mps:
                raise ValueError(
                    f"the airframe cannot fly at its max_altitude_m = {a.max_altitude_m}: its stall speed "
                    f"there, {top:.1f} m/s, is above max_speed_mps = {a.max_speed_mps} (lower the ceiling, "
                    "or raise wing_area_m2, cl_max or max_speed_mps)"
                )
            self._check_flight_envelope()
        if self.wind is not None:
            self.wind.check_clock(self.control_period_s)
        return self

    def _check_flight_envelope(self) -> None:
        """ValueError naming the keys to change unless the airframe flies sanely everywhere in its
        band (docs/model.md, "Energy", "What an airframe must do"): the turn-rate limit banks it
        at most MAX_ENERGY_BANK_DEG at its maximum speed; the motors hold level flight at the
        least-power speed at the ceiling and at min_altitude_m; they cannot climb it faster than
        it flies; its glide, motors off, is never steeper than 1 in 1. With these every state is
        finite and one period moves it at most max_speed_mps x control_period_s up or down."""
        from relaysim import energy as E  # lazy: validation needs no numba
        from relaysim.atmosphere import density_kgm3

        assert self.energy is not None and self.relay.max_turn_rate_rad_s is not None
        a = self.energy.airframe
        c = E.pack(self, 0.0)
        ka, kb, kstall, weight = c[E.KA], c[E.KB], c[E.KSTALL], c[E.WEIGHT]
        v_max, omega = a.max_speed_mps, self.relay.max_turn_rate_rad_s
        g = 9.80665
        bank = math.degrees(math.atan(omega * v_max / g))
        if bank > MAX_ENERGY_BANK_DEG:
            raise ValueError(
                f"relay.max_turn_rate_deg_s: the turn-rate limit, {math.degrees(omega):.3g} deg/s, banks the "
                f"relay {bank:.1f} deg at energy.airframe.max_speed_mps = {v_max}; with energy on at most "
                f"{MAX_ENERGY_BANK_DEG:g} deg (load factor 2): lower relay.bank_angle_deg or "
                "max_turn_rate_deg_s, or raise relay.speed_mps (the turn rate is set at that speed)"
            )
        shaft = a.motor_max_w * a.efficiency
        for key, z in (("max_altitude_m", a.max_altitude_m), ("min_altitude_m", a.min_altitude_m)):
            rho = float(density_kgm3(z))
            v = min(float(E.min_power_speed(ka, kb, kstall, rho)), v_max)
            need = float(E.drag_power(v, 1.0, ka, kb, rho))
            if need > shaft:
                raise ValueError(
                    f"the airframe cannot fly level at its {key} = {z}: at its least-power speed there, "
                    f"{v:.1f} m/s, it needs {need:.4g} W of shaft power, more than its motors give "
                    f"(energy.airframe.motor_max_w x the propeller, motor and controller efficiencies = "
                    f"{shaft:.4g} W); raise motor_max_w or the efficiencies, or lower mass_kg, cd0 or {key}"
                )
        v_floor = float(E.stall_speed(kstall, float(density_kgm3(a.floor_m))))
        if shaft / weight >= v_floor:
            raise ValueError(
                f"energy.airframe.motor_max_w = {a.motor_max_w} could climb the relay at up to "
                f"{shaft / weight:.3g} m/s, faster than it flies (its stall speed at the floor altitude is "
                f"{v_floor:.3g} m/s): lower motor_max_w or raise mass_kg"
            )
        rho_top, rho_floor = float(density_kgm3(a.max_altitude_m)), float(density_kgm3(a.floor_m))
        v_top = float(E.stall_speed(kstall, rho_top))
        for v, z, rho in ((v_top, a.max_altitude_m, rho_top), (v_max, a.max_altitude_m, rho_top),
                          (v_max, a.floor_m, rho_floor)):  # fmt: skip
            n = math.sqrt(1.0 + (omega * v / g) ** 2)  # the turn at the limit: the steepest glide
            sink = float(E.drag_power(v, n, ka, kb, rho)) / weight
            if not sink < v:
                raise ValueError(
                    f"the airframe would glide steeper than 1 in 1 at {v:.1f} m/s and {z} m: it sinks "
                    f"{sink:.3g} m/s with the motors off (lift-to-drag ratio {v / sink:.2g}); lower "
                    "energy.airframe.max_speed_mps or cd0, or raise mass_kg, oswald_e or the aspect ratio"
                )

    # Derived values -------------------------------------------------------------------------

    @property
    def start_datetime(self) -> datetime:
        """``start_utc`` as an aware UTC datetime (ValueError saying what is wrong)."""
        if self.start_utc is None:
            raise ValueError("the scenario has no start_utc")
        try:
            when = datetime.fromisoformat(self.start_utc.replace("Z", "+00:00"))
        except ValueError:
            raise ValueError(
                f"start_utc = {self.start_utc!r} is not an ISO 8601 time (e.g. 2026-06-21T00:00:00Z)"
            ) from None
        if when.tzinfo is None:
            raise ValueError(f"start_utc = {self.start_utc!r} needs a time zone (Z for UTC)")
        try:
            return when.astimezone(UTC)
        except OverflowError:
            raise ValueError(
                f"start_utc = {self.start_utc!r} is out of range in UTC (years 1-9999)"
            ) from None

    @property
    def node_ids(self) -> tuple[str, ...]:
        return ("gs", *(u.id for u in self.mission_uavs))

    @property
    def rate_table(self) -> RateTable:
        from relaysim.rates import RateTable  # lazy: validation needs no numba

        if isinstance(self.rates, str):
            return RateTable.named(self.rates)
        if isinstance(self.rates, Dvbs2Rates | ShannonRates):
            from relaysim.rates import dvbs2_table, shannon_table

            # h is the SNR over the link budget's bandwidth (the default snr_ref's is 1 MHz too)
            noise_hz = (self.channel.link_budget or LinkBudget()).bandwidth_hz
            if isinstance(self.rates, Dvbs2Rates):
                d = self.rates.dvbs2
                return dvbs2_table(d.symbol_rate_baud or noise_hz, d.margin_db, d.modcods, noise_hz)
            sh = self.rates.shannon
            return shannon_table(
                sh.bandwidth_hz or noise_hz, sh.gap_db, sh.step_db, sh.floor_db, sh.ceiling_db, noise_hz
            )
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
    def document_hash(self) -> str:
        """The hash of the whole scenario document (name, strategy, seed and all)."""
        return hashlib.sha256(self.to_json().encode()).hexdigest()[:16]

    @property
    def config_hash(self) -> str:
        """The configuration of a run of this scenario's strategy (:mod:`relaysim.identity`)."""
        from relaysim.identity import config_hash

        return config_hash(self.model_dump(mode="json"), self.strategy)

    @property
    def model_hash(self) -> str:
        """The model, without any strategy's parameters (:mod:`relaysim.identity`)."""
        from relaysim.identity import model_hash

        return model_hash(self.model_dump(mode="json"))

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
                "model_hash": self.model_hash,
                **({"energy": self._energy_derived()} if self.energy is not None else {}),
                **({"wind": self._wind_derived()} if self.wind is not None else {}),
            },
        }

    def _wind_derived(self) -> dict[str, Any]:
        """What the wind section resolves to at the relay's start altitude at t = 0 (reads a
        wind file; ScenarioError in one line if it cannot)."""
        assert self.wind is not None
        start = self.start_datetime if self.start_utc is not None else None
        return self.wind.describe(self.relay.altitude_m, start)

    def _energy_derived(self, at: float | None = None) -> dict[str, float]:
        """What the energy model implies at the relay's start (docs/model.md, "Energy"), or at
        altitude ``at``."""
        from relaysim.atmosphere import density_kgm3  # lazy: validation needs no numba
        from relaysim.energy import EnergyModel, pack

        assert self.energy is not None
        a = self.energy.airframe
        model = EnergyModel(pack(self, 0.0), a, self.energy.battery, self.energy.panel)
        z, v = self.relay.altitude_m if at is None else at, self.relay.speed_mps
        return {
            "aspect_ratio": a.aspect_ratio,
            "air_density_at_start_kgm3": float(density_kgm3(z)),
            "stall_speed_at_start_mps": model.stall_speed(z),
            "min_power_speed_at_start_mps": model.min_power_speed(z),
            "level_flight_power_at_start_w": model.electrical_power(v, z),
            "battery_capacity_wh": self.energy.battery.capacity_wh,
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
