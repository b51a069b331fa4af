"""The wind table and figure of docs/reproduction.md ("Wind"), from the results of
scenarios/reproduce/wind.yaml (run that sweep first):
    relaysim sweep scenarios/reproduce/wind.yaml --out results/reproduce-wind --jobs 2
    python scenarios/reproduce/wind.py [RESULTS] [FIGURE]

RESULTS defaults to results/reproduce-wind, FIGURE to docs/figures/wind/ranking.png. Only the
sweep's own runs are read (the summary joined with results/sweeps/wind.parquet by run id).

Printed, as Markdown:
1. the ranking: per wind (direction, speed), each strategy's mean psi over the paired seeds,
   best first;
2. the detail, one row per wind and strategy: psi and flow (mean and 95 % t-interval over the
   seeds), the paired gain over `fixed` at the same wind and seed (per-seed percentage, its own
   t-interval, as `relaysim compare` computes it), the time with the wind at or above the
   airspeed (summary `wind_over_airspeed_s`), the mean ground speed and the station-keeping
   error where the strategy reports it (summary `strategy_station_error_m`, or the mean of the
   trace's `info_station_error_m`, over the whole run and over its last quarter, when a relay
   that had to fly to its orbit first is there; "-" where it does not).

The figure: psi against the wind speed, one line per strategy (error bars: the 95 % interval),
one panel per direction; 0 m/s (still air) is the same point in both panels; the strategies'
markers are set 0.25 m/s apart so that equal points stay visible.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from relaysim.experiment import t_interval  # noqa: E402
from relaysim.results import load_results, open_table, read_table  # noqa: E402

STRATEGIES = ["fixed", "capf", "capf-game", "static-best"]
BASELINE = "fixed"
#: The two directions: the ground station is at the origin and the mission UAVs at x = 330-380 km,
#: so a wind towards +x (east) blows from the GS towards the UAVs.
TOWARD_UAVS, TOWARD_GS = "towards the UAVs (+x)", "towards the GS (-x)"
#: paper-s2's relay airspeed (relay.speed_mps), drawn on the figure.
AIRSPEED_MPS = 25.0
STATION_KEYS = ("strategy_station_error_m", "station_error_m")


def wind_of(text: str) -> tuple[float, float]:
    """The swept ``wind.mean_mps`` (stored as JSON text, ``[east, north]``)."""
    east, north = json.loads(text)
    return float(east), float(north)


def directions(east: float, north: float) -> list[str]:
    """The panels a wind belongs to: still air is in both; otherwise by the sign of east (the
    sweep's winds are along the x axis)."""
    if east == 0 and north == 0:
        return [TOWARD_UAVS, TOWARD_GS]
    if north != 0:
        raise ValueError(f"wind {[east, north]}: the sweep's winds are along x")
    return [TOWARD_UAVS] if east > 0 else [TOWARD_GS]


def load(folder: str) -> pd.DataFrame:
    """The sweep's runs: the summary with ``east``, ``north``, ``speed`` and, where the strategy
    reports one, ``station_error_m``."""
    sweep = pd.read_parquet(Path(folder) / "sweeps" / "wind.parquet")
    summary = load_results(folder, tables=("summary",)).summary
    runs = summary.merge(sweep[["run_id", "param.wind.mean_mps"]], on="run_id")
    if runs.empty:
        sys.exit(f"{folder}: none of the sweep's runs is there (run the sweep first)")
    winds = runs["param.wind.mean_mps"].map(wind_of)
    runs["east"] = [w[0] for w in winds]
    runs["north"] = [w[1] for w in winds]
    runs["speed"] = [math.hypot(*w) for w in winds]
    runs["station_error_m"] = math.nan
    for key in STATION_KEYS:
        if key in runs.columns:
            runs["station_error_m"] = runs["station_error_m"].fillna(runs[key])
    if "info_station_error_m" in open_table(folder, "trace").schema.names:
        keys = ["scenario", "strategy", "seed"]
        t = read_table(folder, "trace", columns=[*keys, "time_s", "info_station_error_m"])
        g = t.groupby(keys, observed=True)
        mean = g["info_station_error_m"].mean().rename("_station")
        late = t[t.time_s >= 0.75 * g["time_s"].transform("max")]
        last = late.groupby(keys, observed=True)["info_station_error_m"].mean().rename("station_late_m")
        runs = runs.merge(pd.concat([mean, last], axis=1).reset_index(), on=keys, how="left")
        runs["station_error_m"] = runs["station_error_m"].fillna(runs.pop("_station"))
    if "station_late_m" not in runs.columns:
        runs["station_late_m"] = math.nan
    return runs


def interval(values) -> str:
    """``mean [low, high]`` (the mean alone for one value)."""
    i = t_interval(values)
    if math.isnan(i.low):
        return f"{i.mean:.3f}"
    return f"{i.mean:.3f} [{i.low:.3f}, {i.high:.3f}]"


def gain(per_seed: pd.DataFrame, st: str) -> str:
    """The paired gain of ``st`` over the baseline, % with its 95 % interval."""
    if st == BASELINE:
        return ""
    i = t_interval((100.0 * (per_seed[st] - per_seed[BASELINE]) / per_seed[BASELINE]).dropna())
    if math.isnan(i.low):
        return f"{i.mean:+.1f}"
    return f"{i.mean:+.1f} [{i.low:+.1f}, {i.high:+.1f}]"


def tables(runs: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """(ranking, detail, points): the two printed tables and the figure's points (direction,
    speed, strategy, mean, low, high)."""
    ranking, detail, points = [], [], []
    for (east, north), g in runs.groupby(["east", "north"]):
        psi = g.pivot_table(index="seed", columns="strategy", values="mean_throughput_bps")
        flow = g.pivot_table(index="seed", columns="strategy", values="mean_flow_bps")
        present = [st for st in STRATEGIES if st in psi.columns]
        speed = math.hypot(east, north)
        where = directions(east, north)
        label = "still air" if speed == 0 else where[0]
        order = sorted(present, key=lambda st: -psi[st].mean())
        ranking.append(
            {
                "wind": label,
                "m/s": f"{speed:g}",
                "ranking by psi (bit/s)": ", ".join(f"{st} {psi[st].mean():.3f}" for st in order),
            }
        )
        for st in present:
            s = g[g.strategy == st]
            station, late = s.station_error_m.mean(), s.station_late_m.mean()
            detail.append(
                {
                    "wind": label,
                    "m/s": f"{speed:g}",
                    "strategy": st,
                    "seeds": int(psi[st].count()),
                    "psi [95% CI]": interval(psi[st].dropna()),
                    "psi vs fixed %": gain(psi, st) if BASELINE in present else "",
                    "flow [95% CI]": interval(flow[st].dropna()),
                    "flow vs fixed %": gain(flow, st) if BASELINE in present else "",
                    "above airspeed (s)": f"{s.get('wind_over_airspeed_s', pd.Series(0.0)).mean():,.0f}",
                    "ground speed (m/s)": f"{s.get('mean_ground_speed_mps', pd.Series(math.nan)).mean():.1f}",
                    "station error (km)": "-" if math.isnan(station) else f"{station / 1e3:.2f}",
                    "last quarter (km)": "-" if math.isnan(late) else f"{late / 1e3:.2f}",
                }
            )
            i = t_interval(psi[st].dropna())
            for d in where:
                points.append(
                    {
                        "direction": d,
                        "speed": speed,
                        "strategy": st,
                        "mean": i.mean,
                        "low": i.low,
                        "high": i.high,
                    }
                )
    key = {TOWARD_UAVS: 0, TOWARD_GS: 1, "still air": -1}

    def order(df: pd.DataFrame, *extra: str) -> pd.DataFrame:
        rank = df.wind.map(key) * 1000 + df["m/s"].astype(float)
        return df.assign(_rank=rank).sort_values(["_rank", *extra], kind="stable").drop(columns="_rank")

    ranking_df = order(pd.DataFrame(ranking))
    detail_df = pd.DataFrame(detail)
    detail_df["_st"] = detail_df.strategy.map(STRATEGIES.index)
    detail_df = order(detail_df, "_st").drop(columns="_st")
    return ranking_df, detail_df, pd.DataFrame(points)


def markdown(df: pd.DataFrame) -> str:
    lines = ["| " + " | ".join(df.columns) + " |", "|" + "---|" * len(df.columns)]
    lines += ["| " + " | ".join(str(v) for v in r) + " |" for r in df.itertuples(index=False)]
    return "\n".join(lines)


def figure(points: pd.DataFrame, path: str, note: str = "") -> None:
    """psi against the wind speed, one line per strategy, one panel per direction."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharey=True)
    for ax, d in zip(axes, (TOWARD_UAVS, TOWARD_GS), strict=True):
        for n, (st, style) in enumerate(zip(STRATEGIES, ("-", "--", "-.", ":"), strict=True)):
            p = points[(points.direction == d) & (points.strategy == st)].sort_values("speed")
            if p.empty:
                continue
            low = (p["mean"] - p["low"]).fillna(0.0)
            high = (p["high"] - p["mean"]).fillna(0.0)
            x = p.speed + 0.25 * (n - 1.5)  # side by side, so that equal points stay visible
            ax.errorbar(x, p["mean"], yerr=[low, high], marker="os^D"[n], ms=4, capsize=2, ls=style, label=st)
        ax.axvline(AIRSPEED_MPS, color="0.6", lw=5, alpha=0.3)
        ax.set_title(f"wind {d}")
        ax.set_xlabel(f"wind speed (m/s); grey: the relay's airspeed, {AIRSPEED_MPS:g} m/s")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("mean psi (bit/s)")
    axes[0].legend(fontsize=8)
    if note:
        fig.suptitle(note, fontsize=9)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str]) -> None:
    folder = argv[1] if len(argv) > 1 else "results/reproduce-wind"
    out = argv[2] if len(argv) > 2 else "docs/figures/wind/ranking.png"
    runs = load(folder)
    ranking, detail, points = tables(runs)
    seeds = sorted(runs.seed.unique())
    hours = runs.duration_s.max() / 3600.0
    print(markdown(ranking))
    print()
    print(markdown(detail))
    figure(points, out, f"paper-s2, steady wind along x, {len(seeds)} paired seeds, {hours:.1f} h runs")
    print(f"\nfigure: {out}", file=sys.stderr)


if __name__ == "__main__":
    main(sys.argv)
