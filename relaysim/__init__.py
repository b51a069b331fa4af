"""relaysim: simulate and compare trajectory-planning strategies for a high-altitude relay UAV.

Importing relaysim loads no strategy plugin; they are discovered through the
``relaysim.strategies`` entry-point group when first asked for.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("relaysim")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"

__all__ = ["KernelStrategy", "__version__", "kernel", "load_results", "load_scenario", "simulate"]


def __getattr__(name: str):
    # Lazy: keep `import relaysim` light (no numba, simpy or pyarrow until used).
    if name == "simulate":
        from relaysim.engine import simulate

        return simulate
    if name == "load_results":
        from relaysim.results import load_results

        return load_results
    if name == "kernel":
        from relaysim.compiled import kernel

        return kernel
    if name == "KernelStrategy":
        from relaysim.strategy import KernelStrategy

        return KernelStrategy
    if name == "load_scenario":
        from relaysim.loading import load_scenario

        return load_scenario
    raise AttributeError(f"module 'relaysim' has no attribute {name!r}")
