"""What makes two results the same: the configuration a run belongs to, and the code and options
that produced it.

Three hashes, each of canonical JSON (sorted keys) or of source files, 16 hex digits:

* ``model_hash``: the resolved model, everything but the scenario's name, the strategy, the
  seed, the mode (both modes give bit-identical results), the record settings and every
  strategy's parameters. Every run in one scenario name of one results folder has the same one:
  the folder refuses a run of another model under that name (:func:`check_folder`).
* ``config_hash``: the model and the parameters of the strategy that ran (not those given for
  other strategies). Two runs of one strategy in one scenario name have the same one.
* ``code_hash``: the sources a run executes (relaysim's, found from the engine's imports, and the
  strategy's whole top-level package) and numba's and Python's versions. The version numbers
  of a development build never change, so they cannot say that the code did.

A run's ``run_id`` hashes the exact scenario document, the strategy, its parameters, the seed,
the command-line-only options (with the content of a file or module they name) and the code
hash, so a resumed sweep re-runs what is stale and can say why (:func:`stale_reason`).
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import re
import sys
from functools import cache
from pathlib import Path
from typing import Any

#: Top-level scenario keys that are not part of the model.
NOT_MODEL = ("name", "description", "strategy", "seed", "mode", "record", "strategy_params")

_PACKAGE_DIR = Path(__file__).resolve().parent
_IMPORTS = re.compile(rb"^\s*(?:from|import)\s+relaysim((?:\.\w+)*)", re.MULTILINE)


def _digest(value: Any) -> str:
    text = json.dumps(value, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


#: Model sections added after model hashes were first stored: left out when absent (None), so
#: every model hash of a scenario without them stays what it was.
ADDED_SECTIONS = ("wind",)


def model_part(doc: dict[str, Any]) -> dict[str, Any]:
    """The model of a scenario document (``Scenario.model_dump(mode="json")``). A wind read from
    a file adds the file's SHA-256 (``wind_file_sha256``): the model is the file's content, not
    only its name."""
    part = {
        k: v
        for k, v in doc.items()
        if k not in NOT_MODEL and k != "derived" and not (k in ADDED_SECTIONS and v is None)
    }
    wind = part.get("wind")
    if isinstance(wind, dict):
        era5 = wind.get("era5")
        path = wind.get("file") or (era5.get("path") if isinstance(era5, dict) else None)
        if isinstance(path, str):
            part["wind_file_sha256"] = _file_sha256(path)
    return part


def model_hash(doc: dict[str, Any]) -> str:
    """The hash of the model (see the module docstring) of a scenario document."""
    return _digest(model_part(doc))


def config_hash(doc: dict[str, Any], strategy: str) -> str:
    """The hash of the model and of ``strategy``'s own parameters."""
    params = (doc.get("strategy_params") or {}).get(strategy, {})
    return _digest({"model": model_part(doc), "strategy": strategy, "params": params})


def differences(a: dict[str, Any], b: dict[str, Any], limit: int = 3) -> list[str]:
    """The first ``limit`` key paths where two scenario documents' models differ, as
    ``path: A there, B here`` texts (values shortened)."""
    out: list[str] = []

    def short(v: Any) -> str:
        text = json.dumps(v, sort_keys=True, default=str)
        return text if len(text) <= 40 else text[:37] + "..."

    def walk(x: Any, y: Any, path: str) -> None:
        if len(out) >= limit:
            return
        if isinstance(x, dict) and isinstance(y, dict):
            for key in sorted(set(x) | set(y), key=str):
                walk(x.get(key), y.get(key), f"{path}.{key}" if path else str(key))
        elif x != y:
            out.append(f"{path}: {short(x)} there, {short(y)} here")

    walk(a, b, "")
    return out


# The code ---------------------------------------------------------------------------------------


def run_sources() -> list[Path]:
    """The relaysim modules a run executes: the engine's package and every relaysim module its
    modules import, at module level or inside functions (transitively)."""
    from relaysim.compiled import _sources

    texts = {p: p.read_bytes() for p in _sources(_PACKAGE_DIR)}
    todo = [p for p in texts if p.parent.name == "engine"] + [_PACKAGE_DIR / "__init__.py"]
    seen: set[Path] = set()
    while todo:
        path = todo.pop()
        if path in seen or path not in texts:
            continue
        seen.add(path)
        for match in _IMPORTS.finditer(texts[path]):
            parts = match.group(1).decode().strip(".").split(".") if match.group(1) else []
            target = _PACKAGE_DIR.joinpath(*parts)
            todo += [target.with_suffix(".py"), target / "__init__.py"]
    return sorted(seen)


@cache
def _framework_hash() -> str:
    import numba

    from relaysim.compiled import _hash_sources

    return _hash_sources(run_sources(), f"relaysim|{numba.__version__}|{sys.version}")


def code_hash(strategy_module: str) -> str:
    """The hash of the code a run of a strategy defined in ``strategy_module`` executes."""
    top = strategy_module.split(".")[0]
    from relaysim.compiled import _package_digest  # the compiled cache's key of a package

    own = "" if top == "relaysim" else _package_digest(top) or ""
    return _digest([_framework_hash(), top, own])


# Command-line options ----------------------------------------------------------------------------


def _file_sha256(path: str) -> str:
    digest = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                digest.update(block)
    except OSError:
        return "unreadable"
    return digest.hexdigest()


def options_identity(options: dict[str, Any] | None) -> dict[str, Any]:
    """The command-line-only options of a run with what they name: a ``policy_model`` file's
    SHA-256 and the source file hash of a ``policy`` function's module."""
    out: dict[str, Any] = {}
    for key, value in sorted((options or {}).items()):
        out[key] = value
        if key == "policy_model" and isinstance(value, str):
            out["policy_model_sha256"] = _file_sha256(value)
        elif key == "policy" and isinstance(value, str) and ":" in value:
            module = value.partition(":")[0]
            try:
                spec = importlib.util.find_spec(module)
            except (ImportError, ValueError):
                spec = None
            origin = spec.origin if spec is not None else None
            out["policy_source_sha256"] = _file_sha256(origin) if origin else "unknown"
    return out


def options_hash(options: dict[str, Any] | None) -> str:
    return _digest(options_identity(options))


def run_id(scenario_json: str, strategy: str, seed: int, options: dict[str, Any] | None, code: str) -> str:
    """A run's identity: the exact scenario, strategy, its parameters, seed, options and code."""
    doc = json.loads(scenario_json)
    params = (doc.get("strategy_params") or {}).get(strategy, {})
    # The document's own strategy and seed are the defaults the run's replace.
    # (Both modes give bit-identical results: the mode is not part of a run's identity.)
    doc = {k: v for k, v in doc.items() if k not in ("strategy", "seed", "mode")}
    key = [doc, strategy, params, seed, options_identity(options), code]
    return _digest(key)


def stale_reason(manifest: dict[str, Any], planned: dict[str, str]) -> str:
    """Why a complete run (its manifest) is not the run planned (its hashes): the code, the
    options, the configuration, or the scenario's other settings."""
    for key, what in (
        ("code_hash", "the code changed"),
        ("options_hash", "the command-line options changed"),
        ("config_hash", "the configuration changed"),
    ):
        if manifest.get(key) != planned.get(key):
            return what if key in manifest else "written by an older relaysim"
    return "the scenario's other settings changed"


# One name, one configuration ---------------------------------------------------------------------


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        if path.stat().st_size > 16 * 2**20:
            return None
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def _stored_hashes(manifest: Path, doc: dict[str, Any]) -> tuple[str, str, dict[str, Any] | None]:
    """(model hash, config hash, the stored scenario) of a run's manifest; a run written before
    these hashes existed is hashed from the scenario stored beside its manifest."""
    stored = _read_json(manifest.parent / "scenario.json")
    if "model_hash" in doc:
        return str(doc["model_hash"]), str(doc.get("config_hash", "")), stored
    if stored is None:
        return "", "", None
    from relaysim.loading import scenario_from_dict

    try:
        s = scenario_from_dict({k: v for k, v in stored.items() if k != "derived"}, source=str(manifest))
    except Exception:  # noqa: BLE001 - a run this relaysim cannot read says nothing about the model
        return "", "", stored
    current = s.model_dump(mode="json")
    return model_hash(current), config_hash(current, str(doc.get("strategy", ""))), stored


def _manifests(out: Path, scenario: str):
    """Every run manifest of scenario ``scenario`` in ``out``: in place and being written."""
    from relaysim.recorder import HIDDEN

    yield from (out / "runs" / f"scenario={scenario}").glob("strategy=*/seed=*/manifest.json")
    for path in (out / HIDDEN / "staging").glob("*/runs/manifest.json"):
        doc = _read_json(path)
        if doc is not None and doc.get("scenario_name") == scenario:
            yield path


def check_folder(out: Path, part: str, doc: dict[str, Any], scenario: str, strategy: str) -> None:
    """Refuse (one line) a run of scenario document ``doc`` into ``out`` if runs of another
    model are stored under the same scenario name, or runs of the same strategy with other
    parameters. The run's own partition (about to be replaced) does not count.

    A claim file per scenario name (``OUT/.relaysim/models/<name>.json``) makes the usual case
    one read; when it disagrees, the manifests decide (runs may have been deleted since). The
    caller holds the scenario's lock."""
    from relaysim.errors import ResultsError
    from relaysim.recorder import HIDDEN, write_atomic

    mine_model, mine_config = model_hash(doc), config_hash(doc, strategy)
    claim_path = out / HIDDEN / "models" / f"{scenario}.json"
    claim = _read_json(claim_path) or {}
    configs = claim.get("configs") if isinstance(claim.get("configs"), dict) else {}
    if claim.get("model_hash") == mine_model and configs.get(strategy) in (None, mine_config):
        if strategy not in configs:
            _write_claim(claim_path, mine_model, {**configs, strategy: mine_config}, write_atomic)
        return
    found: dict[str, str] = {}
    for manifest in _manifests(out, scenario):
        other = _read_json(manifest)
        if other is None or other.get("partition") == part:
            continue
        model, config, stored = _stored_hashes(manifest, other)
        if not model:
            continue
        other_strategy = str(other.get("strategy", ""))
        clash = model != mine_model or (other_strategy == strategy and config != mine_config)
        if clash:
            what = "another model" if model != mine_model else f"strategy '{strategy}' with other parameters"
            diff = differences(_comparable(stored, strategy), _comparable(doc, strategy)) if stored else []
            detail = f" ({'; '.join(diff)})" if diff else ""
            raise ResultsError(
                f"{out}: scenario '{scenario}' there holds runs of {what}{detail}; one scenario name is "
                f"one configuration: give this one another name (--set name={scenario}-2) or another --out"
            )
        found[other_strategy] = config
    _write_claim(claim_path, mine_model, {**found, strategy: mine_config}, write_atomic)


def _comparable(doc: dict[str, Any], strategy: str) -> dict[str, Any]:
    params = (doc.get("strategy_params") or {}).get(strategy)
    part = model_part(doc)
    return {**part, "strategy_params": {strategy: params}} if params else part


def _write_claim(path: Path, model: str, configs: dict[str, str], write_atomic) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps({"model_hash": model, "configs": configs}, indent=2, sort_keys=True).encode()
    write_atomic(path, lambda f: f.write(text))


def overridden_name(scenario, base) -> str | None:
    """The scenario name for ``scenario``, ``base`` with command-line overrides applied, when the
    overrides change the model or any strategy's parameters: the base name and 8 digits of a
    hash of both (as sweeps name their points). None: keep the name."""

    def key(s) -> list:
        doc = s.model_dump(mode="json")
        return [model_hash(doc), doc.get("strategy_params") or {}]

    if key(scenario) == key(base):
        return None
    return f"{scenario.name}.{_digest(key(scenario))[:8]}"
