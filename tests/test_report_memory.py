"""relaysim report on a long trace (issue 16): its memory grows far less than the trace's size in
memory, because it never holds the trace (it read every row of every table before: 3.2 GB for
3e6 rows)."""

import subprocess
import sys

import pytest

from relaysim.engine import simulate

pytest.importorskip("matplotlib")

# In one fresh process, a report on a shorter trace (it pays for the imports, numba, matplotlib
# and pyarrow's buffers), then on a longer one: the growth of the peak resident memory, and the
# peak of what the longer report held (numpy and Python objects as tracemalloc counts them, plus
# pyarrow's pool). Then, the peaks taken, each trace's size as a DataFrame: what the report used
# to hold, and several times over.
PEAKS = """
import resource, sys, tracemalloc
import pyarrow as pa
from relaysim.report import build_report
from relaysim.results import read_table

short, long, out = sys.argv[1:]
build_report(short, out + "/rep-short")
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
tracemalloc.start()
build_report(long, out + "/rep-long")
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
held = tracemalloc.get_traced_memory()[1] + pa.default_memory_pool().max_memory()
tracemalloc.stop()
sizes = [int(read_table(f, "trace").memory_usage(deep=True).sum()) for f in (short, long)]
print(before, after, held, *sizes)
"""


def _folder(out, periods: int, seeds) -> None:
    from relaysim.scenario import scenario_from_dict

    from .conftest import TINY

    doc = {**TINY, "duration": {"control_periods": periods}, "record": {"every_periods": 1, "links": False}}
    s = scenario_from_dict(doc)
    for strategy in ("fixed", "capf"):
        for seed in seeds:
            simulate(s, strategy=strategy, seed=seed, out_dir=out)


@pytest.mark.skipif(sys.platform != "linux", reason="ru_maxrss is in KiB on Linux")
def test_the_report_of_a_long_trace_needs_far_less_memory_than_the_trace(tmp_path):
    _folder(tmp_path / "short", 50_000, (1,))
    _folder(tmp_path / "long", 600_000, (1, 2))  # 2.4 million recorded rows
    done = subprocess.run(
        [sys.executable, "-c", PEAKS, str(tmp_path / "short"), str(tmp_path / "long"), str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    before, after, held, short, long = (int(x) for x in done.stdout.split())
    assert long - short > 250e6  # 2.3 million rows more, of 16 columns
    # Reading every row, the report held 3.5 times the trace and its peak memory grew by 3.4 times
    # the trace's growth; now it holds a run's sum of CSI (for its FFT) and a few batches of rows
    # (about 1/13 of the trace), and with the allocators' slack its peak grows by about a quarter
    # of the trace's growth.
    assert held < long / 8, (held, long)
    assert after - before < (long - short) / 2, (after - before, long - short)
    page = (tmp_path / "rep-long" / "index.html").read_text()
    assert "<td>1200000</td>" in page  # periods compared: 2 seeds x 600,000 ticks
