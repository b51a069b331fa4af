"""Scenario files: YAML in, a validated and frozen :class:`Scenario` out.

Keys carry SI units in their names (``speed_mps``, ``altitude_m``, ``period_s``). Unknown keys are
errors, with the nearest valid key suggested; numbers must be finite. ``--set a.b=c`` overrides
are applied to the raw document before validation, so they are checked like the file itself.
Every default and its reason is listed in ``docs/model.md``.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
import types
import typing
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from relaysim.errors import ScenarioError
from relaysim.kinematics import turn_rate_from_bank
from relaysim.rates import RateTable

MAX_FILE_BYTES = 1_000_000
MAX_NODES = 200_000  # expanded YAML nodes (defeats alias bombs)

Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]
XY = tuple[float, float]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class CirclePath(_Model):
    kind: Literal["circle"]
    center_xy_m: XY
    radius_m: Positive
    speed_mps: Positive
    clockwise: bool = False
    start_phase: Annotated[float, Field(ge=0, lt=1)] = 0.0


class RectanglePath(_Model):
    kind: Literal["rectangle"]
    center_xy_m: XY
    size_m: tuple[Positive, Positive]
    speed_mps: Positive
    clockwise: bool = False
    start_phase: Annotated[float, Field(ge=0, lt=1)] = 0.0


class PolylinePath(_Model):
    kind: Literal["polyline"]
    vertices_m: Annotated[list[XY], Field(min_length=2)]
    speed_mps: Positive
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
    speed_mps: Positive = 25.0
    start_heading_deg: float = 90.0
    bank_angle_deg: Annotated[float, Field(gt=0, lt=90)] = 5.0
    #: "from_bank": the coordinated-turn rate at bank_angle_deg; null: turn at once (the paper).
    max_turn_rate_deg_s: Positive | Literal["from_bank"] | None = "from_bank"

    @property
    def design_turn_rate_rad_s(self) -> float:
        """The turn-rate limit, or the bank-angle rate when turns are unlimited."""
        if isinstance(self.max_turn_rate_deg_s, float):
            return math.radians(self.max_turn_rate_deg_s)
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
    k_factor_gs_db: float = 12.0
    k_factor_air_db: float = 15.0
    coherence_time_s: NonNegative = 1.0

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


class Rates(_Model):
    thresholds: list[NonNegative]
    rates_bps: list[NonNegative]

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
    period_s: Positive | None = None  # None: every control period (the paper)
    latency_s: NonNegative = 0.0
    loss_probability: Annotated[float, Field(ge=0, lt=1)] = 0.0
    error_db: NonNegative = 0.0  # std. dev. of the log-normal estimation error
    allow_unaligned_period: bool = False


class Duration(_Model):
    control_periods: Annotated[int, Field(ge=1)]


class Record(_Model):
    every_periods: Annotated[int, Field(ge=1)] = 100
    links: bool = True
    chunk_rows: Annotated[int, Field(ge=16)] = 16_384


class Scenario(_Model):
    """A complete, validated simulation scenario."""

    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9_.-]+$")]
    description: str = ""
    seed: Annotated[int, Field(ge=0)] = 0
    strategy: str = "capf"
    strategy_params: dict[str, dict[str, Any]] = {}
    #: auto: fused when the strategy and every model have compiled kernels, else event.
    mode: Literal["auto", "event", "fused"] = "auto"
    control_period_s: Positive = 0.01
    duration: Duration
    ground_station: GroundStation = GroundStation()
    relay: Relay
    mission_uavs: Annotated[list[MissionUav], Field(min_length=1)]
    channel: Channel = Channel()
    rates: Literal["table1", "table2"] | Rates = "table1"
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
        if isinstance(self.rates, str):
            return RateTable.named(self.rates)
        return RateTable.from_values(self.rates.thresholds, self.rates.rates_bps)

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


# Loading ------------------------------------------------------------------------------------


def load_scenario(
    path: str | Path, overrides: typing.Sequence[str] = (), *, imports: typing.Collection[str] = ()
) -> Scenario:
    """Read, override and validate a scenario file. Raises :class:`ScenarioError`.

    A file (and ``--set``) names strategies by registered name only: a ``module:attr`` name
    would import code, and is accepted only if it is in ``imports``, the names the person asked
    for on the command line (see :func:`check_strategy_names`)."""
    path = Path(path)
    raw = resolve_extends(read_yaml(path), path)
    if path.suffix == ".json":
        raw.pop("derived", None)  # a run's stored scenario.json: re-run it exactly
    for item in overrides:
        apply_override(raw, item)
    check_strategy_names(raw, str(path), imports)
    return scenario_from_dict(raw, source=str(path))


def check_strategy_names(raw: dict[str, Any], source: str, imports: typing.Collection[str] = ()) -> None:
    """Refuse ``module:attr`` strategy names (``strategy`` and ``strategy_params`` keys) in a
    file: importing a module runs its code, which a data file must never be able to ask for.
    Names in ``imports`` (asked for on the command line) and registered names pass."""
    names = []
    if isinstance(raw.get("strategy"), str):
        names.append(("strategy", raw["strategy"]))
    params = raw.get("strategy_params")
    if isinstance(params, dict):
        names += [(f"strategy_params.{key}", key) for key in params if isinstance(key, str)]
    for where, name in names:
        if ":" in name and name not in imports:
            from relaysim import registry

            if name in registry.available():
                continue
            raise ScenarioError(
                f"{source}: {where}: '{name}' would import code; files name strategies only by their "
                f"registered name (see `relaysim strategies`); to run a class from a module, ask for "
                f"it on the command line: --strategy {name}"
            )


def read_yaml(path: Path) -> dict[str, Any]:
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such scenario file") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read ({exc.strerror})") from None
    if size > MAX_FILE_BYTES:
        raise ScenarioError(f"{path}: {size} bytes is too large for a scenario (limit {MAX_FILE_BYTES})")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{path}: cannot read ({exc})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        context = ""
        if exc.context and exc.context_mark and exc.context_mark is not mark:
            context = f" ({exc.context} started at line {exc.context_mark.line + 1})"
        raise ScenarioError(f"{path}: YAML syntax error at {where}{exc.problem}{context}") from None
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{path}: YAML error: {exc}") from None
    if not isinstance(data, dict):
        raise ScenarioError(f"{path}: a scenario must be a YAML mapping, got {type(data).__name__}")
    _check_size(data, str(path))
    return data


def resolve_extends(raw: dict[str, Any], path: Path, seen: frozenset[Path] = frozenset()) -> dict:
    """Merge a scenario onto the file its ``extends`` key names (relative to its own folder).

    Mappings merge key by key; lists of mappings with ``id`` keys merge item by item on ``id``
    (new ids are appended); any other value replaces the base's.
    """
    base_name = raw.pop("extends", None)
    if base_name is None:
        return raw
    if not isinstance(base_name, str):
        raise ScenarioError(f"{path}: extends must be a file name, got {base_name!r}")
    base_path = (path.parent / base_name).resolve()
    if base_path in seen or base_path == path.resolve():
        raise ScenarioError(f"{path}: extends {base_name} makes a cycle")
    base = resolve_extends(read_yaml(base_path), base_path, seen | {path.resolve()})
    return _merge(base, raw)


def _merge(base: Any, over: Any) -> Any:
    if isinstance(base, dict) and isinstance(over, dict):
        out = dict(base)
        for key, value in over.items():
            out[key] = _merge(base[key], value) if key in base else value
        return out
    if _is_id_list(base) and _is_id_list(over):
        items = list(base)
        index = {item["id"]: i for i, item in enumerate(items)}
        for item in over:
            if item["id"] in index:
                items[index[item["id"]]] = _merge(items[index[item["id"]]], item)
            else:
                items.append(item)
        return items
    return over


def _is_id_list(value: Any) -> bool:
    return isinstance(value, list) and all(isinstance(v, dict) and "id" in v for v in value)


def find_scenario(name_or_path: str | None) -> Path:
    """A scenario file path: the bundled default, a bundled name (``paper-s2``) or a path."""
    name = name_or_path or "default"
    path = Path(name)
    if path.suffix in (".yaml", ".yml") or path.exists():
        return path
    for folder in bundled_scenario_dirs():
        candidate = folder / f"{name}.yaml"
        if candidate.exists():
            return candidate
    names = ", ".join(bundled_scenarios()) or "none"
    raise ScenarioError(f"{name}: no such scenario file, and not a bundled scenario ({names})")


def bundled_scenario_dirs() -> list[Path]:
    """Where bundled scenarios live: inside the wheel, or the source tree's scenarios/."""
    here = Path(__file__).resolve().parent
    return [d for d in (here / "_scenarios", here.parent / "scenarios") if d.is_dir()]


def bundled_scenarios() -> list[str]:
    return sorted({p.stem for d in bundled_scenario_dirs() for p in d.glob("*.yaml")})


def _check_size(data: Any, source: str) -> None:
    """Refuse documents that expand (through aliases) into more than MAX_NODES nodes."""
    budget = MAX_NODES
    stack = [data]
    while stack:
        node = stack.pop()
        budget -= 1
        if budget < 0:
            raise ScenarioError(
                f"{source}: document expands to more than {MAX_NODES} nodes (YAML aliases?); refusing it"
            )
        if isinstance(node, dict):
            stack.extend(node.values())
        elif isinstance(node, list):
            stack.extend(node)


def apply_override(raw: dict[str, Any], item: str) -> None:
    """Apply one ``a.b.c=value`` override in place; ``value`` is parsed as YAML."""
    key, sep, text = item.partition("=")
    if not sep or not key.strip():
        raise ScenarioError(f"--set {item!r}: expected KEY.PATH=VALUE")
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        raise ScenarioError(f"--set {item!r}: value is not valid YAML") from None
    parts = key.strip().split(".")
    node: Any = raw
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ScenarioError(f"--set {key}: '{part}' is not an index of a list of {len(node)}")
            if last:
                node[int(part)] = value
            else:
                node = node[int(part)]
        elif isinstance(node, dict):
            if last:
                node[part] = value
            else:
                if not isinstance(node.get(part), (dict, list)):
                    node[part] = {} if node.get(part) is None else node[part]
                    if not isinstance(node[part], (dict, list)):
                        raise ScenarioError(f"--set {key}: '{part}' is a value, not a section")
                node = node[part]
        else:
            raise ScenarioError(f"--set {key}: cannot descend into a value at '{part}'")


def scenario_from_dict(raw: dict[str, Any], source: str = "<scenario>") -> Scenario:
    try:
        return Scenario.model_validate(raw)
    except ValidationError as exc:
        raise ScenarioError(_first_error(exc, source)) from None


def _first_error(exc: ValidationError, source: str) -> str:
    errors = exc.errors(include_url=False)
    # A union reports one error per member; the literal member's is rarely the useful one.
    err = next((e for e in errors if e["type"] != "literal_error"), errors[0])
    loc = err["loc"]
    where = _format_loc(loc)
    if err["type"] == "extra_forbidden":
        valid = _valid_keys(loc[:-1])
        hint = difflib.get_close_matches(str(loc[-1]), valid, n=1, cutoff=0.5)
        msg = f"unknown key '{loc[-1]}'"
        msg += f"; did you mean '{hint[0]}'?" if hint else f"; valid keys: {', '.join(valid)}"
    else:
        msg = err["msg"]
        if "input" in err and not isinstance(err["input"], (dict, list)):
            msg += f" (got {err['input']!r})"
    more = f" (and {len(errors) - 1} more problems)" if len(errors) > 1 else ""
    return f"{source}: {where}: {msg}{more}" if where else f"{source}: {msg}{more}"


def _format_loc(loc: tuple) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in (
            "circle",
            "rectangle",
            "polyline",
            "function-after[_table(), Rates]",
        ) or part.startswith(("function-", "literal[", "float", "constrained")):
            continue
        else:
            out += f".{part}" if out else str(part)
    return out


def _valid_keys(loc: tuple) -> list[str]:
    """Field names of the model found at ``loc`` inside :class:`Scenario`."""
    model: Any = Scenario
    for part in loc:
        if isinstance(part, int):
            continue
        if isinstance(part, str) and model is not None and part in getattr(model, "model_fields", {}):
            model = _model_of(model.model_fields[part].annotation, None)
        else:
            model = _model_of(model, part)
        if model is None:
            return []
    return sorted(getattr(model, "model_fields", {}))


def _model_of(annotation: Any, tag: str | None) -> Any:
    """The BaseModel inside an annotation (through Optional, list, Union, Annotated)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    args = typing.get_args(annotation)
    origin = typing.get_origin(annotation)
    if origin is Annotated:
        return _model_of(args[0], tag)
    if origin in (typing.Union, types.UnionType, list, tuple):
        models = [m for a in args if (m := _model_of(a, tag)) is not None]
        if tag is not None:
            tagged = (
                [m for m in models if typing.get_args(m.model_fields.get("kind").annotation) == (tag,)]
                if all("kind" in m.model_fields for m in models)
                else []
            )
            if tagged:
                return tagged[0]
        return models[0] if models else None
    return None
