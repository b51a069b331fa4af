"""Plugin discovery through entry-point groups: strategies (``relaysim.strategies``) and
channel models (``relaysim.channels``).

Entry points are read on first use and cached; nothing is imported until a strategy is asked
for. Two distributions registering the same name produce a warning and the first one wins. A
scenario may also name a class directly as ``package.module:Class``.
"""

from __future__ import annotations

import difflib
import importlib
import warnings
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from typing import Any

from relaysim.errors import PLUGIN_ERRORS, ScenarioError, StrategyLoadError, StrategyNotFoundError

GROUP = "relaysim.strategies"
#: The channel models' group (relaysim.channel_models).
CHANNEL_GROUP = "relaysim.channels"


@dataclass(frozen=True, slots=True)
class StrategyInfo:
    """Where a strategy (or a channel model) comes from."""

    name: str
    target: str  # "module:attr"
    distribution: str
    version: str


class Plugins:
    """The plugins of one entry-point group: ``kind`` names them in messages, ``missing`` and
    ``broken`` are the errors raised for an unknown name and for one that fails to load."""

    def __init__(self, group: str, kind: str, missing: type[Exception], broken: type[Exception]) -> None:
        self.group, self.kind, self.missing, self.broken = group, kind, missing, broken
        self._found: dict[str, EntryPoint] | None = None

    def entry_points(self) -> dict[str, EntryPoint]:
        if self._found is None:
            found: dict[str, EntryPoint] = {}
            for ep in entry_points(group=self.group):
                if ep.name in found and found[ep.name].value != ep.value:
                    warnings.warn(
                        f"{self.kind} '{ep.name}' is registered twice ({found[ep.name].value} and "
                        f"{ep.value}); using {found[ep.name].value}",
                        RuntimeWarning,
                        stacklevel=4,
                    )
                    continue
                found.setdefault(ep.name, ep)
            self._found = found
        return self._found

    def refresh(self) -> None:
        self._found = None

    def available(self) -> list[str]:
        return sorted(self.entry_points())

    def info(self, name: str) -> StrategyInfo:
        if ":" in name and name not in self.entry_points():
            module = name.partition(":")[0]
            return StrategyInfo(name, name, module.split(".")[0], "")
        ep = self.lookup(name)
        dist = ep.dist
        return StrategyInfo(name, ep.value, dist.name if dist else "?", dist.version if dist else "?")

    def lookup(self, name: str) -> EntryPoint:
        eps = self.entry_points()
        if name not in eps:
            near = difflib.get_close_matches(name, list(eps), n=1)
            hint = f"did you mean '{near[0]}'? " if near else ""
            installed = ", ".join(sorted(eps)) or "none"
            raise self.missing(f"unknown {self.kind} '{name}'; {hint}installed: {installed}")
        return eps[name]

    def load(self, name: str) -> Any:
        """The class or factory registered as ``name`` (or named ``module:attr``)."""
        if ":" in name and name not in self.entry_points():
            module, _, attr = name.partition(":")
            try:
                return getattr(importlib.import_module(module), attr)
            except PLUGIN_ERRORS as exc:  # report any import failure (or exit) in one line
                raise self.broken(f"cannot load {self.kind} '{name}': {type(exc).__name__}: {exc}") from None
        ep = self.lookup(name)
        try:
            return ep.load()
        except PLUGIN_ERRORS as exc:
            raise self.broken(
                f"{self.kind} '{name}' (entry point {ep.value}) failed to load: {type(exc).__name__}: {exc}"
            ) from None

    def describe(self, name: str) -> str:
        """First line of the plugin's docstring, or why it could not be loaded."""
        try:
            obj = self.load(name)
        except self.broken as exc:
            return f"(failed to load: {exc})"
        doc = (obj.__doc__ or "").strip().splitlines()
        return doc[0] if doc else ""


STRATEGIES = Plugins(GROUP, "strategy", StrategyNotFoundError, StrategyLoadError)
CHANNELS = Plugins(CHANNEL_GROUP, "channel model", ScenarioError, ScenarioError)


def refresh() -> None:
    """Forget cached entry points (after installing a plugin in the same process)."""
    STRATEGIES.refresh()
    CHANNELS.refresh()


def available() -> list[str]:
    return STRATEGIES.available()


def info(name: str) -> StrategyInfo:
    return STRATEGIES.info(name)


def load(name: str) -> Any:
    """The strategy class or factory registered as ``name`` (or named ``module:attr``)."""
    return STRATEGIES.load(name)


def create(name: str, params: dict[str, Any] | None = None, options: dict[str, Any] | None = None) -> Any:
    """Instantiate strategy ``name`` with keyword parameters; errors name what to fix.

    ``params`` come from files (scenario, sweep, ``--set``); ``options`` from the command line
    (``--policy``). A strategy class may list in ``command_line_only`` the parameters that load
    code: those are refused in ``params``, since a data file must never ask for code to run."""
    factory = load(name)
    refuse_code_params(name, factory, params)
    kwargs = {**(params or {}), **(options or {})}
    try:
        strategy = factory(**kwargs)
    except TypeError as exc:
        raise StrategyLoadError(f"strategy '{name}' rejected its parameters {params or {}}: {exc}") from None
    except ValueError as exc:
        raise StrategyLoadError(f"strategy '{name}': {exc}") from None
    except PLUGIN_ERRORS as exc:
        raise StrategyLoadError(f"strategy '{name}' failed to build: {type(exc).__name__}: {exc}") from None
    for attr in ("reset", "decide"):
        if not callable(getattr(strategy, attr, None)):
            raise StrategyLoadError(f"strategy '{name}' has no {attr}() method")
    return strategy


def refuse_code_params(name: str, factory, params: dict[str, Any] | None) -> None:
    """StrategyLoadError if file ``params`` name one of the factory's ``command_line_only``."""
    code = set(getattr(factory, "command_line_only", ()) or ())
    from_file = sorted(code & set(params or {}))
    if from_file:
        flag = "--" + from_file[0].replace("_", "-")
        raise StrategyLoadError(
            f"strategy '{name}': '{from_file[0]}' loads code, so a file cannot give it; "
            f"give it on the command line ({flag})"
        )


def describe(name: str) -> str:
    """First line of the strategy's docstring, or why it could not be loaded."""
    return STRATEGIES.describe(name)
