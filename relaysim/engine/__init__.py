"""The simulation engine: SimPy processes over a shared world, and ``simulate()``."""

from relaysim.engine.run import RunResult, simulate

__all__ = ["RunResult", "simulate"]
