"""The simulation engine: SimPy processes over a shared world, and ``simulate()``."""

from __future__ import annotations

__all__ = ["RunResult", "simulate"]


def __getattr__(name: str):
    # Lazy, so that importing a submodule (e.g. the kernels) does not import the whole engine.
    if name in __all__:
        from relaysim.engine import run

        return getattr(run, name)
    raise AttributeError(f"module 'relaysim.engine' has no attribute {name!r}")
