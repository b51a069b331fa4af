"""The numbers of docs/reproduction.md from the reproduction results folders.

Run after the sweeps in scenarios/reproduce/*.yaml (see docs/reproduction.md):
    python scenarios/reproduce/analyze.py
"""

import pandas as pd

from relaysim.experiment import compare_table
from relaysim.report import dominant_cycle_s
from relaysim.results import read_table

seeds = list(range(1, 11))
pd.set_option("display.width", 200)
for folder, scen, strats in [
    ("results/reproduce-s1", "paper-s1", ["fixed", "capf"]),
    ("results/reproduce-s2", "paper-s2", ["fixed", "capf"]),
    ("results/reproduce-s2", "paper-s2-weighted", ["fixed", "capf"]),
    ("results/reproduce-s3", "paper-s3", ["capf", "capf-game"]),
]:
    t = compare_table(folder, scen, strats, seeds)
    print(scen)
    print(t.to_string(index=False))
    tr = read_table(
        folder,
        "trace",
        columns=["scenario", "strategy", "seed", "tick", "time_s", "sum_csi", "throughput_bps"],
    )
    tr = tr[(tr.scenario == scen) & (tr.seed == 1)].sort_values("tick")
    for st in strats:
        g = tr[tr.strategy == st]
        w = g[(g.tick >= 560000) & (g.tick < 3360000)] if scen.startswith("paper-s2") else g
        cycle = dominant_cycle_s(w.time_s.to_numpy(), w.sum_csi.to_numpy())
        span = f"{w.time_s.min():.0f}-{w.time_s.max():.0f} s"
        print(f"  {st}: dominant cycle of sum CSI (window {span}): {cycle:.1f} s")
    # advantage over time: cumulative share at quarters
    wide = tr.pivot_table(index="time_s", columns="strategy", values="throughput_bps")
    adv = (wide[strats[1]] > wide[strats[0]]).astype(float).expanding().mean()
    q = [adv.iloc[int(len(adv) * f) - 1] for f in (0.1, 0.25, 0.5, 0.75, 1.0)]
    print("  cumulative advantage at 10/25/50/75/100 % of the run:", [round(float(x), 3) for x in q])
