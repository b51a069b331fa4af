"""Binding a strategy's decision kernel to the compiled loop, after checking its contract.

The compiled loop calls the kernel through a first-class function pointer of one fixed
signature (``relaysim.engine.state.DECIDE_SIGNATURE``), stored in the run's state. So one
compiled loop serves every strategy, nothing is generated per strategy, and the loop's cached
machine code depends on relaysim's sources only; the kernel's own machine code is cached in its
package's folder (:mod:`relaysim.compiled`).

Before a run, :func:`bind_decision` checks what the contract needs and says in one line what to
fix: a function compiled with ``relaysim.kernel``, defined at module level of an importable
module, taking the eleven arguments (thirteen for a controls kernel), and compiling for their types.
"""

from __future__ import annotations

import importlib
import inspect
from functools import cache
from pathlib import Path

from numba.core.dispatcher import Dispatcher
from numba.core.types.function_type import WrapperAddressProtocol
from numba.experimental.function_type import _get_wrapper_address

from relaysim.compiled import kernel, kernel_folder
from relaysim.engine.state import DECIDE_CONTROLS_SIGNATURE, DECIDE_SIGNATURE
from relaysim.errors import StrategyLoadError
from relaysim.strategy import takes_controls

#: The decision kernel's arguments, in order.
DECIDE_ARGS = (
    "time_s",
    "relay_xy",
    "heading",
    "node_xy",
    "csi",
    "csi_time_s",
    "rates_bps",
    "throughput_bps",
    "prev_throughput_bps",
    "params",
    "info",
)
#: A controls kernel's two more arguments (relaysim.strategy.FusedDecide).
CONTROLS_ARGS = ("energy", "command")


class BoundDecision(WrapperAddressProtocol):
    """A decision kernel compiled for the contract, as numba's first-class function protocol
    wants it (the address is looked up once, not at every call)."""

    def __init__(self, dispatcher, address: int, sig=DECIDE_SIGNATURE) -> None:
        self.dispatcher = dispatcher
        self._address = address
        self._sig = sig

    def __wrapper_address__(self) -> int:
        return self._address

    def signature(self):
        return self._sig

    @property
    def controls(self) -> bool:
        """Whether it takes the controls contract (energy, command) too."""
        return self._sig is DECIDE_CONTROLS_SIGNATURE


@kernel
def hold_heading(t_s, relay_xy, heading, node_xy, csi, csi_time, rates, psi, prev, params, info):
    """The decision kernel of a state whose strategy decides from Python: keep the heading."""
    return heading[0], heading[1]


def _fail(strategy: str, what: str) -> StrategyLoadError:
    return StrategyLoadError(f"strategy '{strategy}': its fused() kernel {what}")


def check_kernel(fn, strategy: str) -> None:
    """Raise :class:`StrategyLoadError` (one line: what to fix) unless ``fn`` honours the
    decision-kernel contract (without compiling it)."""
    if not isinstance(fn, Dispatcher):
        raise _fail(strategy, f"is a {type(fn).__name__}, not a function decorated with @relaysim.kernel")
    py = fn.py_func
    where = f"{py.__module__}.{py.__qualname__}"
    if "<locals>" in py.__qualname__:
        raise _fail(strategy, f"{where} is defined inside a function; define it at module level")
    try:
        found = getattr(importlib.import_module(py.__module__), py.__qualname__, None)
    except Exception as exc:  # noqa: BLE001 - any import problem is the same fix
        raise _fail(strategy, f"{where} is not importable ({type(exc).__name__}: {exc})") from None
    if found is not fn:
        raise _fail(strategy, f"{where} is not importable as {py.__module__}:{py.__qualname__}")
    params = list(inspect.signature(py).parameters.values())
    positional = [p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    arity = (len(DECIDE_ARGS), len(DECIDE_ARGS) + len(CONTROLS_ARGS))
    if len(positional) not in arity or len(params) != len(positional):
        raise _fail(
            strategy,
            f"{where} takes {len(params)} arguments; the contract is 11 positional arguments "
            f"({', '.join(DECIDE_ARGS)}) returning (dx, dy), or 13 with ({', '.join(CONTROLS_ARGS)})",
        )
    cache = getattr(fn, "_cache", None)
    path = getattr(cache, "cache_path", None)
    folder = kernel_folder(fn)  # None unless relaysim.kernel compiled it
    if path is not None and (folder is None or Path(path).resolve().parent != folder.resolve()):
        # numba.njit(cache=True) keys its cache on the kernel's own file only: a change to a
        # helper in another module would go unseen.
        raise _fail(
            strategy, f"{where} is cached by numba.njit(cache=True); decorate it with @relaysim.kernel"
        )


def bind_decision(fn, strategy: str) -> BoundDecision:
    """The kernel ``fn`` checked and compiled for the contract (one-line errors)."""
    check_kernel(fn, strategy)
    sig = DECIDE_CONTROLS_SIGNATURE if takes_controls(fn) else DECIDE_SIGNATURE
    try:
        fn.compile(sig)
        address = _get_wrapper_address(fn, sig)
    except Exception as exc:  # noqa: BLE001 - numba's typing errors are many lines long
        first = next((line for line in str(exc).splitlines() if line.strip()), type(exc).__name__)
        where = f"{fn.py_func.__module__}.{fn.py_func.__qualname__}"
        raise _fail(
            strategy,
            f"{where} does not compile for the contract's argument types "
            f"(floats and float64 arrays, returning two floats): {first}",
        ) from None
    return BoundDecision(fn, address, sig)


@cache
def held_heading() -> BoundDecision:
    """:func:`hold_heading`, bound (for states whose strategy decides from Python)."""
    return bind_decision(hold_heading, "hold-heading")


@kernel
def hold_controls(t_s, relay_xy, heading, node_xy, csi, csi_time, rates, psi, prev, params, info, energy,
                  command):  # fmt: skip
    """The controls kernel of a state whose strategy has none: keep the heading (never called)."""
    return heading[0], heading[1]


@cache
def held_controls() -> BoundDecision:
    """:func:`hold_controls`, bound (fills the state's controls slot when it is unused)."""
    return bind_decision(hold_controls, "hold-controls")
