"""The placement-sensitivity table and figure of docs/reproduction.md, from the results of
scenarios/reproduce/baseline-placement.yaml (run that sweep first):
    python scenarios/reproduce/placement.py
"""

import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from relaysim.experiment import t_interval  # noqa: E402
from relaysim.results import load_results  # noqa: E402

folder = "results/reproduce-placement"
sweep = pd.read_parquet(f"{folder}/sweeps/baseline-placement.parquet")
summary = load_results(folder).summary
rows = []
for _, g in summary.groupby("scenario"):
    per_seed = g.pivot_table(index="seed", columns="strategy", values="mean_throughput_bps")
    gain = t_interval(100 * (per_seed["capf"] - per_seed["fixed"]) / per_seed["fixed"])
    point = sweep[sweep.run_id.isin(g.run_id)]  # the summary carries each run's sweep run id
    start = json.loads(point["param.relay.start_xy_m"].iloc[0])
    rows.append(
        {
            "start_km": start[0] / 1e3,
            "fixed_bps": per_seed["fixed"].mean(),
            "capf_bps": per_seed["capf"].mean(),
            "gain_pct": gain.mean,
            "ci_low": gain.low,
            "ci_high": gain.high,
        }
    )
table = pd.DataFrame(rows).sort_values("start_km")
print(table.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
fig, ax = plt.subplots(figsize=(6, 4))
ax.errorbar(
    table.start_km, table.gain_pct, yerr=[table.gain_pct - table.ci_low, table.ci_high - table.gain_pct],
    marker="o", capsize=4,
)  # fmt: skip
ax.axhline(0, color="grey", lw=0.8)
ax.set(
    xlabel="common start and fixed-orbit centre, x (km)",
    ylabel="CAPF over fixed (%), 95% CI",
    title="Scenario 1: the gain depends on where the orbit is parked",
)
fig.tight_layout()
fig.savefig("docs/figures/placement.png", dpi=110)
