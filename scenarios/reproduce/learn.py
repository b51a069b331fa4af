"""The learners' table of docs/reproduction.md ("A fair reference", learn-static and learn-track),
from the comparison tables `relaysim compare` writes (run the commands in the doc first):

    python scenarios/reproduce/learn.py [RESULTS_PREFIX]

RESULTS_PREFIX defaults to results/fair10 (folders results/fair10-psi, -flow, -robust and
-migrating, each with compare/<scenario>.parquet). Prints Markdown: per scenario and metric, each
strategy's mean over the paired seeds with its 95 % interval, and its paired gain over
static-best with the gain's own interval (as `relaysim compare` computes them).
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

ROWS = (
    ("psi", "paper-s1", "S1, psi"),
    ("flow", "paper-s1", "S1, flow"),
    ("psi", "paper-s2", "S2, psi"),
    ("flow", "paper-s2", "S2, flow"),
    ("psi", "paper-s3", "S3, psi"),
    ("flow", "paper-s3", "S3, flow"),
    ("robust", "paper-s1", "S1, psi, CSI error 3 dB + latency 1 s"),
    ("robust", "paper-s2", "S2, psi, CSI error 3 dB + latency 1 s"),
    ("robust", "paper-s3", "S3, psi, CSI error 3 dB + latency 1 s"),
    ("migrating", "paper-s2-migrating", "S2 migrating, psi"),
)
COLUMNS = ("static-best", "capf", "capf-game", "learn-static", "learn-track")


def cell(r) -> str:
    if r.strategy == "static-best":
        return f"{r.mean_throughput_bps:.3f} [{r.ci_low:.3f}, {r.ci_high:.3f}]"
    return (
        f"{r.mean_throughput_bps:.3f}: **{r.gain_pct:+.2f} %** [{r.gain_ci_low:+.2f}, {r.gain_ci_high:+.2f}]"
    )


def main(prefix: str = "results/fair10") -> None:
    print("| scenario, metric | " + " | ".join(COLUMNS) + " |")
    print("|---" * (len(COLUMNS) + 1) + "|")
    for kind, scenario, label in ROWS:
        # A --set that changes the configuration stores it as <scenario>.<8 hex> (docs/results.md).
        folder = Path(f"{prefix}-{kind}") / "compare"
        found = sorted(folder.glob(f"{scenario}.parquet")) + sorted(folder.glob(f"{scenario}.*.parquet"))
        if not found:
            continue
        t = pd.read_parquet(found[0])
        rows = {r.strategy: r for r in t.itertuples()}
        cells = [cell(rows[s]) if s in rows else "-" for s in COLUMNS]
        print(f"| {label} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main(*sys.argv[1:])
