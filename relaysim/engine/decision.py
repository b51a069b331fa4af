"""Binding a strategy's decision kernel to the compiled loop, after checking its contract.

The compiled loop calls the kernel through a first-class function pointer of one fixed
signature per contract (``relaysim.contract``), stored in the run's state. So one
compiled loop serves every strategy, nothing is generated per strategy, and the loop's cached
machine code depends on relaysim's sources only; the kernel's own machine code is cached in its
package's folder (:mod:`relaysim.compiled`).

Before a run, :func:`bind_decision` checks what the contract needs and says in one line what to
fix: a function compiled with ``relaysim.kernel``, defined at module level of an importable
module, taking one contract's arguments (``relaysim.contract``: nine for a packed kernel, the older
eleven or thirteen), and compiling for their types.
"""

from __future__ import annotations

import importlib
import inspect
from functools import cache
from pathlib import Path

from numba.core.dispatcher import Dispatcher
from numba.core.types.function_type import WrapperAddressProtocol
from numba.experimental.function_type import _get_wrapper_address

from relaysim.compiled import kernel_folder
from relaysim.contract import CONTROLS, PACKED, STEER, Contract, contract_of, describe, hold_steer
from relaysim.errors import StrategyLoadError

#: The steer kernel's arguments, in order (relaysim.contract.STEER).
DECIDE_ARGS = STEER.args
#: A controls kernel's two more arguments (relaysim.contract.CONTROLS).
CONTROLS_ARGS = CONTROLS.args[len(STEER.args) :]
#: The first contract's hold kernel, under its earlier name.
hold_heading = hold_steer


class BoundDecision(WrapperAddressProtocol):
    """A decision kernel compiled for its contract, as numba's first-class function protocol
    wants it (the address is looked up once, not at every call)."""

    def __init__(self, dispatcher, address: int, contract: Contract = STEER) -> None:
        self.dispatcher = dispatcher
        self._address = address
        self.contract = contract

    def __wrapper_address__(self) -> int:
        return self._address

    def signature(self):
        return self.contract.signature

    @property
    def controls(self) -> bool:
        """Whether it takes the controls contract (energy, command)."""
        return self.contract is CONTROLS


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
    if contract_of(fn) is None:
        params = inspect.signature(py).parameters
        raise _fail(strategy, f"{where} takes {len(params)} arguments; {describe()}")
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
    """The kernel ``fn`` checked and compiled for its contract (one-line errors)."""
    check_kernel(fn, strategy)
    contract = contract_of(fn)
    assert contract is not None  # check_kernel
    sig = contract.signature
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
    return BoundDecision(fn, address, contract)


@cache
def held(contract: Contract) -> BoundDecision:
    """``contract``'s hold kernel, bound: it fills the run state's slot of a contract the
    strategy does not use (and the steer slot when the strategy decides from Python)."""
    return bind_decision(contract.hold, f"hold-{contract.name}")


def held_heading() -> BoundDecision:
    """The steer contract's hold kernel, bound (for states whose strategy decides from Python)."""
    return held(STEER)


def held_controls() -> BoundDecision:
    """The controls contract's hold kernel, bound."""
    return held(CONTROLS)


def held_packed() -> BoundDecision:
    """The packed contract's hold kernel, bound."""
    return held(PACKED)
