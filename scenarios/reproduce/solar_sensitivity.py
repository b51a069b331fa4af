"""The solar day's sensitivity table of docs/reproduction.md, from the results of
scenarios/reproduce/solar-sensitivity.yaml (run that sweep first):
    relaysim sweep scenarios/reproduce/solar-sensitivity.yaml --out results/reproduce-solar
    python scenarios/reproduce/solar_sensitivity.py [RESULTS]

One row per season and variant: each strategy's mean psi over the paired seeds, the paired gain
of capf-solar over capf with its 95 % interval (relaysim compare's own paired_table), when each
relay was lost (hours from the start, or how many seeds lost it) and its state of charge at the
end (at the loss for a lost relay).
"""

import sys

import pandas as pd

from relaysim.experiment import paired_table
from relaysim.results import load_results, read_table

folder = sys.argv[1] if len(sys.argv) > 1 else "results/reproduce-solar"
STRATEGIES = ["capf", "capf-solar"]
VARIANTS = {  # (capacity Wh, initial soc, lowest altitude m, hours) -> the row's name
    (8000, 0.5, 15000, 24): "baseline (8 kWh, 0.5, 15 km, 24 h)",
    (12000, 0.5, 15000, 24): "12 kWh battery",
    (8000, 0.75, 15000, 24): "start at 0.75",
    (8000, 0.5, 18000, 24): "18 km night floor",
    (8000, 0.5, 15000, 72): "72 h",
}

sweep = pd.read_parquet(f"{folder}/sweeps/solar-sensitivity.parquet")
summary = load_results(folder).summary.merge(sweep.drop(columns=["strategy", "seed"]), on="run_id")
trace = read_table(folder, "trace", columns=["scenario", "strategy", "seed", "tick", "throughput_bps"])


def lost(g: pd.DataFrame) -> str:
    """'no', 'at H h' (every seed lost it; the range when the seeds differ) or 'k of n seeds'."""
    n, k = len(g), int(g.relay_lost.sum())
    if k == 0:
        return "no"
    if k < n:
        return f"{k} of {n} seeds"
    h = g.relay_lost_s / 3600.0
    return f"at {h.min():.1f} h" if h.max() - h.min() < 0.05 else f"at {h.min():.1f}-{h.max():.1f} h"


rows = []
for scenario, g in summary.groupby("scenario"):
    if set(g.strategy) != set(STRATEGIES):  # the sweep has not finished this point
        print(f"{scenario}: incomplete ({', '.join(sorted(set(g.strategy)))}); skipped", file=sys.stderr)
        continue
    first = g.iloc[0]
    key = (
        int(first["param.energy.battery.capacity_wh"]),
        float(first["param.energy.battery.initial_soc"]),
        int(first["param.energy.airframe.min_altitude_m"]),
        round(first["param.duration.control_periods"] * 0.01 / 3600),
    )
    table = paired_table(g, trace[trace.scenario == scenario], STRATEGIES).set_index("strategy")
    solar = table.loc["capf-solar"]
    row = {
        "season": "summer" if first["param.start_utc"].startswith("2026-06") else "winter",
        "variant": VARIANTS[key],
        "seeds": int(solar.replications),
        "capf psi": f"{table.loc['capf', 'mean_throughput_bps']:.3f}",
        "capf-solar psi": f"{solar.mean_throughput_bps:.3f}",
        "gain % [95% CI]": f"{solar.gain_pct:+.2f} [{solar.gain_ci_low:+.2f}, {solar.gain_ci_high:+.2f}]",
    }
    for st in STRATEGIES:
        s = g[g.strategy == st]
        row[f"{st} lost"] = lost(s)
        row[f"{st} end soc"] = f"{s.soc_final.mean():.2f}"
    row["order"] = list(VARIANTS).index(key)
    rows.append(row)

out = pd.DataFrame(rows).sort_values(["season", "order"]).drop(columns="order")
print("| " + " | ".join(out.columns) + " |")
print("|" + "---|" * len(out.columns))
for _, r in out.iterrows():
    print("| " + " | ".join(str(v) for v in r) + " |")
