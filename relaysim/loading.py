"""Reading scenario files: YAML in (with size, node and depth limits), ``extends``, ``--set``
overrides, strategy names checked, then validation into a :class:`~relaysim.scenario.Scenario`
with errors that name the file, the key path and what to fix.

Only regular files are read, and never more than ``MAX_FILE_BYTES`` of them, so a device, a FIFO
or a huge file cannot hang or exhaust memory; YAML aliases and nesting are bounded the same way
for files and ``--set`` values; duplicate keys are errors.
"""

from __future__ import annotations

import difflib
import json
import re
import stat
import types
import typing
from pathlib import Path
from typing import Annotated, Any

import yaml
from pydantic import BaseModel, ValidationError

from relaysim.errors import ScenarioError
from relaysim.scenario import Scenario

MAX_FILE_BYTES = 1_000_000
MAX_NODES = 200_000  # expanded YAML nodes (defeats alias bombs)
MAX_DEPTH = 64  # nesting of mappings and lists


def load_scenario(
    path: str | Path,
    overrides: typing.Sequence[str] = (),
    *,
    imports: typing.Collection[str] = (),
    values: typing.Mapping[str, Any] | None = None,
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
    set_values(raw, values or {})
    check_strategy_names(raw, str(path), imports)
    given = [item.partition("=")[0].strip() for item in overrides] + [str(k) for k in (values or {})]
    return scenario_from_dict(raw, source=str(path), overridden=given)


def check_strategy_names(raw: dict[str, Any], source: str, imports: typing.Collection[str] = ()) -> None:
    """Refuse ``module:attr`` strategy names (``strategy`` and ``strategy_params`` keys) and
    channel models (``channel.model``) in a file: importing a module runs its code, which a data
    file must never be able to ask for. Names in ``imports`` (asked for on the command line:
    ``--strategy``, ``--channel-model``) and registered names pass."""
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
    channel = raw.get("channel")
    model = channel.get("model") if isinstance(channel, dict) else None
    if isinstance(model, str) and ":" in model and model not in imports:
        from relaysim import registry

        if model not in registry.CHANNELS.available():
            raise ScenarioError(
                f"{source}: channel.model: '{model[:200]}' would import code; files name channel models "
                f"only by their registered name (see `relaysim channels`); to use a class from a module, "
                f"ask for it on the command line: --channel-model {model[:200]}"
            )


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader, refusing duplicate keys (the last would silently win), with merge
    keys (``<<: *base``) and YAML 1.2 numbers (below)."""


_MERGE = "tag:yaml.org,2002:merge"
_STR = "tag:yaml.org,2002:str"


def _duplicate(key: Any, first_line: int, mark: Any) -> yaml.constructor.ConstructorError:
    return yaml.constructor.ConstructorError(
        None, None, f"duplicate key {key!r} (first at line {first_line + 1})", mark
    )


def _flatten(loader: _Loader, node: yaml.MappingNode, deep: bool = False) -> None:
    """Resolve the merge keys of ``node`` in place, as YAML's merge type says (a key written in
    the mapping wins over a merged one; of ``<<: [*a, *b]``, ``a`` wins over ``b``), refusing
    duplicate written keys. Each mapping keeps one entry per key, so merges of merges stay as
    small as the text that wrote them (no exponential growth, whatever the aliases)."""
    seen: dict = {}
    merged: list = []
    written: list = []
    for key_node, value_node in node.value:
        if key_node.tag == _MERGE:
            if "<<" in seen:
                raise _duplicate("<<", seen["<<"], key_node.start_mark)
            seen["<<"] = key_node.start_mark.line
            sources = value_node.value if isinstance(value_node, yaml.SequenceNode) else [value_node]
            for source in sources:
                if not isinstance(source, yaml.MappingNode):
                    raise yaml.constructor.ConstructorError(
                        "while merging a mapping", node.start_mark,
                        f"<< needs a mapping or a list of mappings, not a {source.id}", source.start_mark,
                    )  # fmt: skip
                _flatten(loader, source, deep)
            for source in reversed(sources):  # the first source wins: merged last
                merged.extend(source.value)
            continue
        if key_node.tag == "tag:yaml.org,2002:value":  # a bare '=' key is the string '=' (PyYAML)
            key_node.tag = _STR
        key = loader.construct_object(key_node, deep=deep)
        try:
            duplicate = key in seen
        except TypeError:  # an unhashable key: let the constructor say so
            return
        if duplicate:
            raise _duplicate(key, seen[key], key_node.start_mark)
        seen[key] = key_node.start_mark.line
        written.append((key_node, value_node))
    if merged:
        unique: dict = {}
        for key_node, value_node in merged + written:  # later entries win
            try:
                unique[loader.construct_object(key_node, deep=deep)] = (key_node, value_node)
            except TypeError:  # an unhashable key: let the constructor say so
                return
        node.value = list(unique.values())


def _mapping(loader: _Loader, node: yaml.MappingNode, deep: bool = False) -> dict:
    _flatten(loader, node, deep)
    return loader.construct_mapping(node, deep=deep)


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping)
# Times stay the text they were written as (start_utc: 2026-06-21T00:00:00Z): the scenario
# model parses them, with one-line errors, and they stay JSON for the stored scenario.
_Loader.add_constructor("tag:yaml.org,2002:timestamp", lambda loader, node: loader.construct_scalar(node))

# Numbers as YAML 1.2 (its core schema, as JSON writes them), not PyYAML's YAML 1.1: no base-60
# numbers (30:00 stays the text "30:00", not 1800), 017 is seventeen (0o17 is octal, 0x1f hex;
# no 0b binary), and an exponent needs no dot or sign (1e-9, 1.5e5). Digits may be grouped with
# underscores (1_000), as in YAML 1.1.
_INT = "tag:yaml.org,2002:int"
_FLOAT = "tag:yaml.org,2002:float"
_Loader.yaml_implicit_resolvers = {
    first: [(tag, rx) for tag, rx in resolvers if tag not in (_INT, _FLOAT)]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_Loader.add_implicit_resolver(
    _INT,
    re.compile(r"^[-+]?(?:[0-9][0-9_]*|0o[0-7][0-7_]*|0x[0-9a-fA-F][0-9a-fA-F_]*)$"),
    list("-+0123456789"),
)
_Loader.add_implicit_resolver(
    _FLOAT,
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*\.[0-9_]*|\.[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)?
        |[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def _int(loader: _Loader, node: yaml.ScalarNode) -> int:
    text = loader.construct_scalar(node).replace("_", "")
    sign, digits = (-1, text[1:]) if text[0] == "-" else (1, text.lstrip("+"))
    base = {"0o": 8, "0x": 16}.get(digits[:2], 10)
    return sign * int(digits[2:] if base != 10 else digits, base)


_Loader.add_constructor(_INT, _int)
_Loader.add_constructor("tag:yaml.org,2002:value", lambda loader, node: loader.construct_scalar(node))  # '='


def parse_yaml(text: str, source: str) -> Any:
    """``text`` as YAML data (safe constructors, no duplicate keys, bounded nesting); errors
    are one-line ScenarioErrors naming ``source``."""
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 - _Loader is a SafeLoader
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        context = ""
        if exc.context and exc.context_mark and exc.context_mark is not mark:
            context = f" ({exc.context} started at line {exc.context_mark.line + 1})"
        raise ScenarioError(f"{source}: YAML syntax error at {where}{exc.problem}{context}") from None
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{source}: YAML error: {exc}") from None
    except RecursionError:
        raise ScenarioError(f"{source}: YAML nested too deeply (more than {MAX_DEPTH} levels)") from None


def read_text_file(path: Path, what: str = "scenario") -> str:
    """The text of a regular file of at most MAX_FILE_BYTES (a device, a FIFO or a folder is
    refused before it is opened; the limit is enforced on what is read, not on what stat says)."""
    try:
        info = path.stat()
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such {what} file") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read ({exc.strerror})") from None
    if not stat.S_ISREG(info.st_mode):
        raise ScenarioError(f"{path}: not a regular file; a {what} must be a YAML file")
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read ({exc.strerror})") from None
    if len(data) > MAX_FILE_BYTES:
        raise ScenarioError(f"{path}: more than {MAX_FILE_BYTES} bytes is too large for a {what}")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None


def read_yaml(path: Path, what: str = "scenario") -> dict[str, Any]:
    """A YAML mapping from a file, within the limits of the module docstring."""
    data = parse_yaml(read_text_file(path, what), str(path))
    if not isinstance(data, dict):
        raise ScenarioError(f"{path}: a {what} must be a YAML mapping, got {type(data).__name__}")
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
    if not isinstance(base_name, str) or not base_name or "\0" in base_name:
        raise ScenarioError(f"{path}: extends must be a file name, got {base_name!r}")
    try:
        base_path = (path.parent / base_name).resolve()
    except (OSError, ValueError) as exc:
        raise ScenarioError(f"{path}: extends {base_name!r}: {exc}") from None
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
    if "\0" in name:
        raise ScenarioError(f"{name!r}: not a file name")
    path = Path(name)
    try:
        exists = path.exists()
    except OSError as exc:  # e.g. a name too long for the file system
        raise ScenarioError(f"{name[:80]}: cannot read ({exc.strerror})") from None
    if path.suffix in (".yaml", ".yml", ".json") or exists:
        return path
    if not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.-]*", name):
        # Not a bundled name: never look for it (``../x`` must not reach outside the folder).
        raise ScenarioError(f"{name}: no such scenario file")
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
    """Refuse documents that expand (through aliases) into more than MAX_NODES nodes or nest
    deeper than MAX_DEPTH."""
    budget = MAX_NODES
    stack = [(data, 0)]
    while stack:
        node, depth = stack.pop()
        budget -= 1
        if budget < 0:
            raise ScenarioError(
                f"{source}: document expands to more than {MAX_NODES} nodes (YAML aliases?); refusing it"
            )
        if depth > MAX_DEPTH:
            raise ScenarioError(f"{source}: nested more than {MAX_DEPTH} levels deep; refusing it")
        if isinstance(node, dict):
            stack.extend((v, depth + 1) for v in node.values())
        elif isinstance(node, list):
            stack.extend((v, depth + 1) for v in node)


def apply_override(raw: dict[str, Any], item: str) -> None:
    """Apply one ``a.b.c=value`` override in place; ``value`` is parsed as YAML."""
    key, sep, text = item.partition("=")
    if not sep or not key.strip():
        raise ScenarioError(f"--set {item[:80]!r}: expected KEY.PATH=VALUE")
    if len(item) > MAX_FILE_BYTES:
        raise ScenarioError(f"--set {key[:80]}: more than {MAX_FILE_BYTES} characters; use a file")
    value = parse_yaml(text, f"--set {key}")
    set_value(raw, key, value)


def set_values(raw: dict[str, Any], values: typing.Mapping[str, Any]) -> None:
    """Overrides given as Python values (``{"duration.control_periods": 2000}``), set as they are
    (no YAML in between: ``1e-06`` stays a float); numpy scalars become Python numbers."""
    for key, value in values.items():
        if not isinstance(key, str):
            raise ScenarioError(f"overrides: key {key!r} is not a string (e.g. 'duration.control_periods')")
        # A numpy scalar (np.int64(2000)) as the plain number it stands for.
        plain = (
            value.item() if type(value).__module__ == "numpy" and getattr(value, "ndim", None) == 0 else value
        )
        set_value(raw, key, plain)


def set_value(raw: dict[str, Any], key: str, value: Any) -> None:
    """Set ``a.b.c`` of a raw scenario document to ``value`` (plain data) in place, as ``--set``
    does after parsing (the Gymnasium environment's overrides come here as Python values)."""
    _check_size(value, f"--set {key}")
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


def first_relay(raw: dict[str, Any]) -> dict[str, Any]:
    """With ``relays``: the first relay's own fields as the ``relay`` (what a one-relay part of
    the code reads). ``relays`` replaces ``relay``, so a file that extends a one-relay scenario
    (whose ``relay`` it inherits) needs only its ``relays``."""
    relays = raw.get("relays") if isinstance(raw, dict) else None
    if not isinstance(relays, list) or not relays or not isinstance(relays[0], dict):
        return raw
    return {**raw, "relay": {k: v for k, v in relays[0].items() if k not in ("id", "strategy_params")}}


def scenario_from_dict(
    raw: dict[str, Any], source: str = "<scenario>", overridden: typing.Collection[str] = ()
) -> Scenario:
    """Validate a raw scenario document (through JSON: see ``relaysim.scenario._Model``). An
    error inside a key path of ``overridden`` (``--set`` keys) is reported as that override's,
    not ``source``'s."""
    if isinstance(raw, dict) and isinstance(raw.get("relays"), list):
        for key in overridden:
            if key == "relay" or key.startswith("relay."):
                rest = key.partition(".")[2] or "..."
                raise ScenarioError(
                    f"--set {key}: this scenario has relays, which replace relay: set relays.N.{rest} "
                    "(N from 0) instead"
                )
    try:
        text = json.dumps(first_relay(raw), allow_nan=True)
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"{source}: {exc} (use numbers, strings, lists and mappings only)") from None
    try:
        return Scenario.model_validate_json(text)
    except ValidationError as exc:
        message = _first_error(exc, source, overridden)
        if isinstance(raw, dict) and isinstance(raw.get("relays"), list):
            # With relays, the relay is the first of them (first_relay): name that.
            message = re.sub(r"\brelay\.", "relays[0].", message)
        raise ScenarioError(message) from None


def _branch(err: Any) -> str | None:
    """The model-union member an error comes from (pydantic names it by class, or as
    ``function-after[validator(), Class]``), if any."""
    for part in err["loc"]:
        if isinstance(part, str) and part[:1].isupper():
            return part
        if isinstance(part, str) and part.startswith("function-after[") and part.endswith("]"):
            return part.rsplit(",", 1)[-1].strip(" ]")
    return None


#: Error types that say the input is not shaped like that union member at all.
_MISFIT = {"extra_forbidden", "model_type", "model_attributes_type", "dict_type"}


def _first_error(exc: ValidationError, source: str, overridden: typing.Collection[str] = ()) -> str:
    errors = exc.errors(include_url=False)
    # A union of models reports errors per member: take a member the input is shaped like (no
    # unknown key, not a wrong kind of value), so a wrong value is not reported as an unknown
    # key of another member. If none fits, a union with a literal member says what is allowed.
    tagged: dict[str, list] = {}
    for e in errors:
        if (b := _branch(e)) is not None:
            tagged.setdefault(b, []).append(e)
    fitting = [b for b, es in tagged.items() if all(e["type"] not in _MISFIT for e in es)]
    if len(tagged) > 1 and fitting:
        pool = tagged[fitting[0]]
        err = next((e for e in pool if e["type"] != "literal_error"), pool[0])
    elif len(tagged) > 1 and any(
        e["type"] == "literal_error" and not isinstance(e.get("input"), dict) for e in errors
    ):
        err = next(e for e in errors if e["type"] == "literal_error" and not isinstance(e.get("input"), dict))
    elif len(tagged) > 1 and any(e["type"] == "extra_forbidden" for e in errors):
        # No member fits a mapping: an unknown key (a typo) says most, whatever order pydantic
        # uses; that of the member with the fewest unknown keys, then the closest valid key (the
        # typo's member), then the deepest (the member the input got furthest into).
        unknown = {b: sum(e["type"] == "extra_forbidden" for e in es) for b, es in tagged.items()}
        err = max(
            (e for e in errors if e["type"] == "extra_forbidden"),
            key=lambda e: (-unknown.get(_branch(e), 0), _closeness(e["loc"]), len(e["loc"])),
        )
    else:
        err = next((e for e in errors if e["type"] != "literal_error"), errors[0])
    loc = err["loc"]
    where = _format_loc(loc)
    if err["type"] == "extra_forbidden":
        valid = _valid_keys(loc[:-1])
        hint = _close_key(loc)
        msg = f"unknown key '{loc[-1]}'"
        msg += f"; did you mean '{hint[0]}'?" if hint else f"; valid keys: {', '.join(valid)}"
    else:
        msg = err["msg"]
        if "input" in err and not isinstance(err["input"], (dict, list)):
            msg += f" (got {err['input']!r})"
    more = f" (and {len(errors) - 1} more problems)" if len(errors) > 1 else ""
    dotted = where.replace("[", ".").replace("]", "")
    for key in overridden:  # the bad value came from --set: say so
        if dotted == key or dotted.startswith(key + "."):
            inside = "" if dotted == key else f"{where}: "
            return f"--set {key}: {inside}{msg}{more}"
    return f"{source}: {where}: {msg}{more}" if where else f"{source}: {msg}{more}"


def _close_key(loc: tuple) -> list[str]:
    """The valid key closest to the unknown key at ``loc`` (none, or one)."""
    return difflib.get_close_matches(str(loc[-1]), _valid_keys(loc[:-1]), n=1, cutoff=0.5)


def _closeness(loc: tuple) -> float:
    """How close the unknown key at ``loc`` is to its closest valid key (0: none is close)."""
    return max((difflib.SequenceMatcher(None, str(loc[-1]), k).ratio() for k in _close_key(loc)), default=0.0)


def _format_loc(loc: tuple) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif (
            part
            in (
                "circle",
                "rectangle",
                "polyline",
                "function-after[_table(), Rates]",
            )
            or part.startswith(("function-", "literal[", "float", "constrained"))
            or part[:1].isupper()
        ):
            continue  # a union member's tag, not a key
        else:
            out += f".{part}" if out else str(part)
    return out


def _valid_keys(loc: tuple) -> list[str]:
    """Field names of the model found at ``loc`` inside :class:`Scenario` (a union member is
    picked by the tag pydantic puts after its field, e.g. ``path.polyline``)."""
    model: Any = Scenario
    for i, part in enumerate(loc):
        if isinstance(part, int):
            continue
        fields = getattr(model, "model_fields", {}) if model is not None else {}
        if isinstance(part, str) and part in fields:
            following = loc[i + 1] if i + 1 < len(loc) and isinstance(loc[i + 1], str) else None
            model = _model_of(fields[part].annotation, following)
        elif model is None:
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
        # a plain union's member is tagged by its class name (function-after[v(), Class] with a validator)
        name = tag.rsplit(",", 1)[-1].strip(" ]") if tag is not None and tag.startswith("function-") else tag
        if name is not None and (named := [m for m in models if m.__name__ == name]):
            return named[0]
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
