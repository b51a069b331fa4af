"""``relaysim bench``: time the control loop and measure peak memory.

Timings are wall-clock medians over repeated runs in this process, after a warm-up run that
compiles (or loads from the on-disk cache) every kernel. Memory is the peak RSS of a separate
``relaysim run`` process, so it is not mixed with this process's own allocations; two run lengths
show whether memory is flat in the run length.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
from dataclasses import dataclass

from relaysim.engine.run import simulate
from relaysim.scenario import find_scenario, load_scenario

BUILTIN = ("fixed", "capf", "capf-game")


@dataclass(frozen=True, slots=True)
class Timing:
    strategy: str
    periods: int
    us_per_period: list[float]

    @property
    def median_us(self) -> float:
        return statistics.median(self.us_per_period)


def time_strategies(
    scenario: str, strategies: tuple[str, ...], periods: int, repeat: int, every: int, progress=None
) -> list[Timing]:
    """Median microseconds per control period of each strategy (recording every ``every``)."""
    overrides = [f"duration.control_periods={periods}", f"record.every_periods={every}"]
    s = load_scenario(find_scenario(scenario), overrides)
    warm = load_scenario(find_scenario(scenario), ["duration.control_periods=5000"])
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in strategies:
            simulate(warm, strategy=name, out_dir=tmp)
            samples = []
            for _ in range(repeat):
                r = simulate(s, strategy=name, out_dir=tmp)
                samples.append(r.wall_s / r.periods * 1e6)
                if progress is not None:
                    progress()
            out.append(Timing(name, periods, samples))
    return out


_CHILD = """
import resource, sys
from relaysim.engine.run import simulate
from relaysim.scenario import find_scenario, load_scenario
s = load_scenario(find_scenario(sys.argv[1]), ["duration.control_periods=" + sys.argv[3]])
simulate(s, strategy=sys.argv[2], out_dir=sys.argv[4])
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def peak_rss_mb(scenario: str, strategy: str, periods: int) -> float:
    """Peak resident memory (MB) of a fresh process running ``periods`` periods."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-c", _CHILD, scenario, strategy, str(periods), tmp]
        done = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return int(done.stdout.split()[-1]) / 1024.0  # ru_maxrss is in KiB on Linux
