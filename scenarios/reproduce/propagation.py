"""docs/reproduction.md, "Propagation: does the ranking survive ITU-R P.528?" (issue 19).

    python scenarios/reproduce/propagation.py figure      # docs/figures/propagation/rate-distance.png
    python scenarios/reproduce/propagation.py table [RESULTS_PREFIX]

``figure``: paper scenario 2's ground-station link (1.5 m for P.528, 0 m for the paper) and its
5 km UAV's link to the 20 km relay, against the ground distance: the mean SNR under the paper's
law (flat Earth, 3-D distance) and under P.528 (its median and its 10-90 % band), and the rate of
the scenario's table (table2) under each, with P.528's rate averaged over its time distribution
(fading left out). Needs matplotlib and the p528 extra.

``table``: the comparison tables `relaysim compare` wrote under RESULTS_PREFIX (default
results/prop5: folders -paper-, -outage- and -p528-, each -psi and -flow; run the commands in the
doc first), as Markdown: per scenario, metric and world, each strategy's mean over the paired
seeds and its gain over static-best with the gain's interval, the ranking, and where static-best
put its orbit.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd

STRATEGIES = ("static-best", "fixed", "capf", "capf-game", "learn-static")
OUT = Path("docs/figures/propagation")


def figure() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from relaysim.channel import horizon_m
    from relaysim.channel_models import build_channel
    from relaysim.loading import find_scenario, load_scenario

    base = load_scenario(find_scenario("paper-s2"))
    paper = build_channel(base)
    under = load_scenario(find_scenario("paper-s2-p528"))
    p528 = build_channel(under)
    table, rates, rates_p528 = p528.table, base.rate_table, under.rate_table  # the latter: outage below 1.8
    s_km = np.linspace(0.0, 700.0, 1401)
    relay = np.array([0.0, 0.0])
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), sharex=True)
    for col, (link, label) in enumerate(((0, "ground station (0 m; P.528: 1.5 m)"), (1, "UAV m1 at 5 km"))):
        nodes = np.zeros((s_km.size, 4, 2))
        nodes[:, link, 0] = s_km * 1000.0
        h_paper, _ = paper.predict(relay, nodes)
        snr_paper = 10 * np.log10(h_paper[:, link])
        per_p = np.stack(
            [np.interp(s_km * 1000.0, table.d_m, table.snr_db[link, :, j]) for j in range(table.p.size)]
        )
        median = np.array([np.interp(50.0, table.p, per_p[:, k]) for k in range(s_km.size)])
        p10 = per_p[int(np.searchsorted(table.p, 10.0))]  # 10 % of the time the loss is lower
        p90 = per_p[int(np.searchsorted(table.p, 90.0))]
        ax = axes[0, col]
        ax.plot(s_km, snr_paper, color="tab:blue", label="paper: snr_ref (d_ref/d)^2, flat Earth")
        ax.plot(s_km, median, color="tab:red", label="P.528 median (round Earth)")
        ax.fill_between(s_km, p90, p10, color="tab:red", alpha=0.2, label="P.528 10-90 % of the time")
        for thr in rates.thresholds:
            ax.axhline(10 * np.log10(thr), color="grey", lw=0.6, ls=":")
        horizon = (horizon_m(20_000.0) + horizon_m(float(p528.node_altitudes_m[link]))) / 1000.0
        ax.axvline(300, color="tab:blue", lw=0.8, ls="--", label="paper's range limit D = 300 km")
        ax.axvline(horizon, color="black", lw=0.8, ls="--", label=f"4/3-Earth radio horizon {horizon:.0f} km")
        ax.set_ylim(-30, 40)
        ax.set_xlim(0, 900)
        ax.set_ylabel("mean SNR (dB)")
        ax.set_title(label)
        ax.legend(fontsize=7, loc="upper right")
        # Rates: the table's mode at the mean SNR, and P.528's averaged over its percentages.
        carried_paper = rates.rate(10 ** (snr_paper / 10)) * (s_km <= 300.0)
        weights = np.gradient(table.p) / 100.0  # each percentage's share of the time
        weights /= weights.sum()
        p_rates = np.stack([rates_p528.rate(10 ** (row / 10)) * (row > -np.inf) for row in per_p])
        ax = axes[1, col]
        ax.step(
            s_km,
            carried_paper,
            where="post",
            color="tab:blue",
            label="paper (its first rate at any SNR, up to D)",
        )
        median_rate = rates_p528.rate(10 ** (median / 10))
        ax.step(
            s_km, median_rate, where="post", color="tab:red", label="P.528 median (outage below 1.8, no D)"
        )
        ax.plot(s_km, weights @ p_rates, color="tab:red", ls="--", label="P.528 averaged over time")
        ax.set_xlabel("ground distance (km)")
        ax.set_ylabel("rate (bit/s, table2)")
        ax.legend(fontsize=7, loc="upper right")
    fig.suptitle(
        "Paper scenario 2's links to the 20 km relay at 2.4 GHz: the paper's law and ITU-R P.528-5"
    )
    fig.tight_layout()
    OUT.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT / "rate-distance.png", dpi=110)
    print(OUT / "rate-distance.png")


def _compare(prefix: str, kind: str, scenario: str) -> pd.DataFrame | None:
    folder = Path(f"{prefix}-{kind}") / "compare"
    found = sorted(folder.glob(f"{scenario}.parquet")) + sorted(folder.glob(f"{scenario}.*.parquet"))
    return pd.read_parquet(found[0]) if found else None


def _centre(prefix: str, kind: str, scenario: str) -> str:
    """static-best's orbit centre (km, mean over the seeds) from the summaries."""
    from relaysim.results import load_results

    folder = Path(f"{prefix}-{kind}")
    if not folder.is_dir():
        return "-"
    s = load_results(folder, tables=("summary",)).summary
    s = s[(s.strategy == "static-best") & s.scenario.str.startswith(scenario)]
    if s.empty or "strategy_center_x_m" not in s:
        return "-"
    return f"({s.strategy_center_x_m.mean() / 1000:.0f}, {s.strategy_center_y_m.mean() / 1000:.0f})"


def table(prefix: str = "results/prop5") -> None:
    print(
        "| scenario, metric | model | " + " | ".join(STRATEGIES) + " | ranking | static-best's centre (km) |"
    )
    print("|---" * (len(STRATEGIES) + 4) + "|")
    for scenario, short in (("paper-s1", "S1"), ("paper-s2", "S2"), ("paper-s3", "S3")):
        for metric in ("psi", "flow"):
            for model in ("paper", "outage", "p528"):
                t = _compare(prefix, f"{model}-{metric}", scenario)
                if t is None:
                    continue
                rows = {r.strategy: r for r in t.itertuples()}
                cells = []
                for name in STRATEGIES:
                    if name not in rows:
                        cells.append("-")
                    elif name == "static-best":
                        cells.append(f"{rows[name].mean_throughput_bps:.3f}")
                    else:
                        r = rows[name]
                        gain = f"{r.gain_pct:+.1f} % [{r.gain_ci_low:+.1f}, {r.gain_ci_high:+.1f}]"
                        cells.append(f"{r.mean_throughput_bps:.3f}: {gain}")
                ranking = ", ".join(sorted(rows, key=lambda n: -rows[n].mean_throughput_bps))
                centre = _centre(prefix, f"{model}-{metric}", scenario)
                print(f"| {short}, {metric} | {model} | " + " | ".join(cells) + f" | {ranking} | {centre} |")


if __name__ == "__main__":
    what, *rest = sys.argv[1:] or ["table"]
    {"figure": figure, "table": table}[what](*rest)
