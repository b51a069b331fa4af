"""``relaysim report``: PNG figures and a self-contained HTML page from a results folder.

The figures are the analogues of the paper's Figs. 10-15: relay trajectories in top view with the
mission paths, instantaneous throughput, mean throughput with 95 % intervals across seeds, the
advantage ratio over time against the first strategy, the sum of CSI over time with its FFT and
dominant cycle length, and mean throughput per scenario (for scenarios that differ, e.g., in their
weights). matplotlib is an optional extra (``pip install -e '.[report]'``).
"""

from __future__ import annotations

import contextlib
import html
import json
import os
import warnings
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.dataset as ds

from relaysim.errors import RelaysimError, ResultsError
from relaysim.experiment import ORACLE_NOTE, metric_columns, one_configuration, paired_table, paired_ticks
from relaysim.recorder import TABLES, partition_value
from relaysim.results import ResultsWarning, TableRuns, read_table, results_folder, warn_incomplete

#: At most this many points per line of a figure: a long run is sampled (docs/results.md).
MAX_POINTS = 2000
#: The trace columns of the energy figure (recorded with the energy model on).
ENERGY_COLUMNS = ("soc", "solar_w", "electrical_w", "altitude_m", "sun_elevation_deg")


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise RelaysimError("relaysim report needs matplotlib: pip install -e '.[report]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def spectrum(t_s: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(frequencies in Hz, power) of a uniformly sampled series, mean removed."""
    return _spectrum(_step(t_s), np.array(values, dtype=float))


def _step(t_s: np.ndarray) -> float:
    """The sampling interval of a uniformly sampled series: the median step."""
    return float(np.median(np.diff(t_s))) if len(t_s) > 1 else 1.0


def _spectrum(dt: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`spectrum` of ``x`` sampled every ``dt`` s; ``x`` is centred in place (a long
    run's series is big: no copy of it is made)."""
    x -= x.mean()
    power = np.abs(np.fft.rfft(x))
    power **= 2
    return np.fft.rfftfreq(len(x), dt), power


def dominant_cycle_s(t_s: np.ndarray, values: np.ndarray) -> float:
    """Period (s) of the strongest non-zero frequency of a uniformly sampled series."""
    if len(values) < 4:
        return float("nan")
    return _dominant(*spectrum(t_s, values))


def _dominant(freqs: np.ndarray, power: np.ndarray) -> float:
    return 1.0 / freqs[int(np.argmax(power[1:]) + 1)]


def _report_folder(results: str | Path, out_dir: str | Path) -> Path:
    """``out_dir`` checked before any work: a name, not a file, not inside the results' tables
    (where the figures would be read back as data)."""
    if not str(out_dir).strip():
        raise ResultsError("the report folder is empty (--out ''); give a folder, e.g. --out report")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ResultsError(f"--out {out} is a file, not a folder; give a folder for the report")
    try:
        inside = out.resolve()
        tables = {t: (Path(results) / t).resolve() for t in (*TABLES, "runs")}
    except (OSError, RuntimeError):  # a symlink loop: mkdir below says what is wrong
        tables = {}
    for table, folder in tables.items():
        if inside.is_relative_to(folder):
            raise ResultsError(
                f"--out {out} is inside {table}/ of the results folder, where figures would be read as "
                "data; write the report elsewhere"
            )
    return out


@contextlib.contextmanager
def _writing(out: Path):
    """An OSError while writing (a read-only folder, a full disk) is one line."""
    try:
        yield
    except OSError as exc:
        raise ResultsError(f"cannot write the report to {out}: {exc.strerror or exc}") from None


def sample_rows(n: int, max_points: int | None = None) -> np.ndarray:
    """At most ``max_points`` (default ``MAX_POINTS``) row indices spread evenly over ``n``
    rows, the first and the last included (every row if there are no more)."""
    max_points = MAX_POINTS if max_points is None else max_points
    if n <= max_points:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, max_points).round().astype(np.int64))


def sampled(batches: Iterable[pd.DataFrame], rows: np.ndarray, columns: list[str]) -> pd.DataFrame:
    """The ``columns`` of the rows at the (sorted) positions ``rows`` of a stream of batches,
    a batch at a time."""
    kept, offset = [], 0
    for batch in batches:
        lo, hi = np.searchsorted(rows, [offset, offset + len(batch)])
        if hi > lo:
            kept.append(batch.iloc[rows[lo:hi] - offset][columns])
        offset += len(batch)
    return pd.concat(kept, ignore_index=True) if kept else pd.DataFrame({c: [] for c in columns})


def rolling_mean(chunks: Iterable[np.ndarray], window: int, rows: np.ndarray) -> np.ndarray:
    """``pd.Series(values).rolling(window, min_periods=1).mean()`` at ``rows`` only (NaN
    skipped; NaN where a window holds no value), with ``values`` given as consecutive
    ``chunks``: from running sums, a chunk at a time. Drawing a long run needs the smoothed
    value at a few thousand rows, not at every one, nor the run in memory."""
    hi = np.asarray(rows, dtype=np.int64) + 1  # the window of row r: values [r + 1 - window, r + 1)
    lo = np.maximum(hi - window, 0)
    at = np.unique(np.concatenate([[0], hi, lo]))  # where the running sums are needed
    sums, counts = np.zeros(len(at)), np.zeros(len(at), dtype=np.int64)
    total, count, offset = 0.0, 0, 0
    for chunk in chunks:
        x = np.asarray(chunk, dtype=float)
        ok = ~np.isnan(x)
        running = total + np.cumsum(np.where(ok, x, 0.0))
        running_n = count + np.cumsum(ok)
        first, last = np.searchsorted(at, [offset + 1, offset + len(x) + 1])
        sums[first:last] = running[at[first:last] - offset - 1]
        counts[first:last] = running_n[at[first:last] - offset - 1]
        if len(x):
            total, count, offset = running[-1], int(running_n[-1]), offset + len(x)
    i, j = np.searchsorted(at, hi), np.searchsorted(at, lo)
    n = counts[i] - counts[j]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, (sums[i] - sums[j]) / n, np.nan)


def spectrum_points(
    freqs: np.ndarray, power: np.ndarray, max_points: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """A spectrum for a log-log plot in at most ``max_points`` (default ``MAX_POINTS``)
    points: the strongest power of each of as many log-spaced bins, at the bin's lowest
    frequency (peaks stay drawn)."""
    max_points = MAX_POINTS if max_points is None else max_points
    if len(freqs) <= max_points:
        return freqs, power
    starts = np.unique(np.geomspace(1, len(freqs), max_points).astype(np.int64)) - 1
    return freqs[starts], np.maximum.reduceat(power, starts)


def _warn_fleets(names: list[str]) -> None:
    """Say which scenarios of several relays the report leaves out."""
    import warnings

    from relaysim.results import ResultsWarning

    warnings.warn(
        f"the report does not draw several relays yet, so it leaves out {', '.join(names)} "
        "(relaysim view replays them; relaysim compare and query read them)",
        ResultsWarning,
        stacklevel=3,
    )


def build_report(
    results: str | Path, out_dir: str | Path, baseline: str | None = None, metric: str = "psi"
) -> Path:
    """Write the figures and ``index.html`` into ``out_dir``; returns the HTML path. Gains and
    advantage ratios are against ``baseline`` (default: ``fixed`` if it ran, else the first
    strategy by name); throughput means ``metric`` (psi, flow or fair: docs/model.md).

    The trace is never read whole: the tables read it a run at a time (two runs' tick and
    metric), each figure the columns it draws of the one seed drawn, at most ``MAX_POINTS``
    points per line (docs/results.md, "Report")."""
    mean_col, trace_col = metric_columns(metric)
    plt = _pyplot()
    out = _report_folder(results, out_dir)
    root = results_folder(results)
    summary = read_table(root, "summary")
    trace = TableRuns(root, "trace")
    runs = trace.runs()
    if not runs or summary.empty:
        raise ResultsError(f"{results}: no complete runs to report on")
    with _writing(out):
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".relaysim-write-test-{os.getpid()}"  # fail before drawing, not after
        probe.write_bytes(b"")
        probe.unlink()
    # Only scenarios with both a summary and a trace can be drawn (a foreign or skipped file
    # can leave one without the other).
    scenarios = sorted(set(summary.scenario) & {scenario for scenario, _, _ in runs})
    if "n_relays" in summary.columns:  # several relays: not drawn yet (relaysim view replays them)
        fleets = set(summary.scenario[summary.n_relays.fillna(1) > 1])
        if fleets:
            _warn_fleets(sorted(fleets))
        scenarios = [sc for sc in scenarios if sc not in fleets]
    if not scenarios:
        raise ResultsError(f"{results}: no scenario has both a summary and a trace to report on")
    summary = summary[summary.scenario.isin(scenarios)]
    one_configuration(summary, str(results))
    warn_incomplete(root, "trace", trace.dataset)
    strategies = list(dict.fromkeys(summary.sort_values("strategy").strategy))
    if baseline is not None and partition_value(baseline) not in strategies:
        raise ResultsError(f"--baseline {baseline!r} did not run in {results} (ran: {', '.join(strategies)})")
    first = partition_value(baseline) if baseline is not None else "fixed"
    if first in strategies:
        strategies.remove(first)
        strategies.insert(0, first)
    main = scenarios[0]
    seed = min(s for scenario, _, s in runs if scenario == main)
    # The runs drawn: the first scenario's lowest seed, each strategy that has a trace there.
    drawn = {st: (main, st, seed) for st in strategies if (main, st, seed) in set(runs)}

    def stream(st: str, columns: list[str]):
        """Some columns of a drawn run, in tick order, a batch at a time."""
        return trace.batches(drawn[st], columns)

    def points(st: str, columns: list[str]) -> pd.DataFrame:
        """The drawn run's rows at :func:`sample_rows`."""
        return sampled(stream(st, columns), sample_rows(trace.count(drawn[st])), columns)

    figures: list[tuple[str, str]] = []

    def save(fig, name, caption):
        fig.tight_layout()
        try:
            with _writing(out):
                fig.savefig(out / name, dpi=110)
        finally:
            plt.close(fig)
        figures.append((name, caption))

    # Fig. 10: trajectories in top view, with the mission-UAV paths from the stored scenario.
    fig, ax = plt.subplots(figsize=(10, 4.5))
    for st in drawn:
        g = points(st, ["relay_x_m", "relay_y_m"])
        ax.plot(g.relay_x_m / 1e3, g.relay_y_m / 1e3, label=f"relay: {st}")
    paths = _mission_paths(results, main)
    for name, xy in paths.items():
        ax.plot(xy[:, 0] / 1e3, xy[:, 1] / 1e3, "--", lw=0.8, color="grey")
        ax.annotate(name, xy[0] / 1e3, fontsize=7, color="grey")
    ax.plot([0], [0], "k^", label="ground station")
    ax.set(
        xlabel="x (km)", ylabel="y (km)", title=f"{main}: relay trajectories (seed {seed})", aspect="equal"
    )
    _legend(ax)
    save(fig, "trajectories.png", "Relay trajectories in top view, mission paths dashed (cf. Fig. 10)")

    # Fig. 11a / 13b / 15a: instantaneous throughput, a rolling mean over 1/200 of the run.
    fig, ax = plt.subplots(figsize=(9, 4))
    for st in drawn:
        n = trace.count(drawn[st])
        rows = sample_rows(n)
        values = (b[trace_col].to_numpy() for b in stream(st, [trace_col]))
        smooth = rolling_mean(values, max(1, n // 200), rows)
        ax.plot(sampled(stream(st, ["time_s"]), rows, ["time_s"]).time_s, smooth, lw=0.8, label=st)
    ax.set(
        xlabel="time (s)",
        ylabel=f"{metric} (bit/s)",
        title=f"{main}: instantaneous throughput (rolling mean)",
    )
    _legend(ax)
    save(fig, "throughput.png", "Instantaneous throughput of each strategy (cf. Figs. 11a, 13b, 15a)")

    # Fig. 11b / 15b: mean throughput with intervals across seeds (the comparison table's).
    tables = {
        scenario: paired_table(
            s,
            trace.narrowed(ds.field("scenario") == scenario),
            [x for x in strategies if x in set(s.strategy)],
            metric,
        )
        for scenario, s in summary.groupby("scenario")
    }
    t = tables[main]
    fig, ax = plt.subplots(figsize=(6, 4))
    errs = (t.mean_throughput_bps - t.ci_low).fillna(0.0)
    ax.bar(t.strategy, t.mean_throughput_bps, yerr=errs, capsize=6, color="tab:blue")
    ax.set(ylabel=f"mean {metric} (bit/s)", title=f"{main}: mean {metric}, 95% CI over seeds")
    save(fig, "mean_throughput.png", "Mean throughput with 95 % intervals across seeds (cf. Figs. 11b, 15b)")

    # Fig. 12: advantage ratio over time against the first strategy, over the periods both
    # recorded (as in the table: its last value is the table's ratio for this seed).
    base = strategies[0]
    fig, ax = plt.subplots(figsize=(9, 4))
    if base in drawn:
        for st in [x for x in strategies[1:] if x in drawn]:
            time_s, share = _advantage_curve(
                stream(st, ["tick", "time_s", trace_col]),
                stream(base, ["tick", trace_col]),
                trace_col,
                sample_rows(trace.count(drawn[st])),
            )
            ax.plot(time_s, share, label=f"{st} over {base}")
    ax.set(
        xlabel="time (s)",
        ylabel="advantage ratio",
        ylim=(0, 1),
        title=f"{main}: share of periods beating {base} (cumulative)",
    )
    _legend(ax)
    save(fig, "advantage_ratio.png", f"Advantage ratio over time against {base} (cf. Fig. 12)")

    # Fig. 13c-d: sum of CSI and its FFT, over the run after its first tenth (the transient).
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    cycles = {}
    for c, st in enumerate(strategies):
        if st not in drawn:
            continue
        drawn_rows, dt, csi = _steady_csi(
            lambda st=st: stream(st, ["time_s", "sum_csi"]), trace.count(drawn[st])
        )
        a1.plot(drawn_rows.time_s, drawn_rows.sum_csi, lw=0.6, label=st)
        color = f"C{c}"
        if len(csi) >= 4:  # as dominant_cycle_s, from the one spectrum
            freqs, power = _spectrum(dt, csi)  # csi is not needed after
            a2.loglog(*spectrum_points(freqs[1:], power[1:]), lw=0.6, label=st, color=color)
            cycles[st] = _dominant(freqs, power)
            a2.axvline(1.0 / cycles[st], color=color, ls=":", lw=1)
            del freqs, power
        else:
            cycles[st] = float("nan")
        del csi
    a1.set(xlabel="time (s)", ylabel="sum of CSI", title="sum of CSI")
    a2.set(xlabel="frequency (Hz)", ylabel="power", title="FFT of the sum of CSI (after the first tenth)")
    _legend(a1)
    _legend(a2)
    caption = "; ".join(f"{st}: dominant cycle {c:,.1f} s" for st, c in cycles.items())
    save(
        fig,
        "sum_csi_fft.png",
        f"Sum of CSI over time and its FFT, dotted: dominant cycle (cf. Fig. 13c-d). {caption}",
    )

    # Fig. 14: mean throughput per scenario (e.g. different weights).
    table = summary.groupby(["scenario", "strategy"])[mean_col].mean().unstack("strategy")
    fig, ax = plt.subplots(figsize=(7, 4))
    table.reindex(columns=[s for s in strategies if s in table.columns]).plot.bar(ax=ax, rot=0)
    ax.set(ylabel=f"mean {metric} (bit/s)", title="mean throughput per scenario (cf. Fig. 14)")
    save(
        fig,
        "scenarios.png",
        "Mean throughput per scenario and strategy, e.g. equal vs unequal weights (cf. Fig. 14)",
    )

    # The solar-powered relay's day (energy on): state of charge, power in and out, altitude.
    if set(ENERGY_COLUMNS) <= set(trace.columns):
        day = {st: points(st, ["time_s", *ENERGY_COLUMNS]) for st in drawn}
        day = {st: g for st, g in day.items() if g.soc.notna().any()}
        if day:
            # Night from the longest trace (a lost relay's trace ends early).
            longest = max(day, key=lambda st: trace.count(drawn[st]))
            fig, caption = _energy_day(plt, day, longest, summary[summary.scenario == main], main, seed)
            save(fig, "energy_day.png", caption)

    comparison = _comparison(tables)
    page = out / "index.html"
    with _writing(out):
        page.write_text(_html(results, figures, comparison, cycles))
    return page


def _advantage_curve(side, base, column: str, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(time, share of the periods so far beating ``base``) over the ticks both recorded, at
    the paired rows that are ``side``'s rows ``rows`` and at the last pair (the seed's ratio)."""

    def numbered(batches):
        offset = 0
        for b in batches:
            yield b.assign(_row=np.arange(offset, offset + len(b)))
            offset += len(b)

    times, shares, wins, count, last = [], [], 0, 0, None
    for both in paired_ticks(numbered(side), base, column):
        beat = (both[column] > both[f"{column}_base"]).to_numpy()
        share = (wins + np.cumsum(beat)) / (count + np.arange(1, len(beat) + 1))
        keep = np.isin(both._row.to_numpy(), rows)
        times.append(both.time_s.to_numpy()[keep])
        shares.append(share[keep])
        wins, count = wins + int(beat.sum()), count + len(beat)
        last = (both.time_s.iat[-1], share[-1])
    if last is not None and (not len(times[-1]) or times[-1][-1] != last[0]):
        times.append(np.array([last[0]]))
        shares.append(np.array([last[1]]))
    return (np.concatenate(times), np.concatenate(shares)) if times else (np.array([]), np.array([]))


def _steady_csi(batches, n: int) -> tuple[pd.DataFrame, float, np.ndarray]:
    """From a run's ``time_s`` and ``sum_csi`` (``batches()``: a fresh stream of them, in tick
    order, of ``n`` rows): the rows at :func:`sample_rows` (to draw), and the series after the
    run's first tenth (for the FFT): its sampling interval and its values, the one series held
    whole."""
    start = end = None
    for b in batches():  # the time span: time_s grows with tick
        start = b.time_s.iat[0] if start is None else start
        end = b.time_s.iat[-1]
    if start is None:
        return pd.DataFrame({"time_s": [], "sum_csi": []}), 1.0, np.array([])
    cut = start + 0.1 * (end - start)
    time_s, csi, held = np.empty(n), np.empty(n), 0

    def steady_part(stream):
        nonlocal held
        for b in stream:
            steady = b[b.time_s >= cut]
            time_s[held : held + len(steady)] = steady.time_s.to_numpy()
            csi[held : held + len(steady)] = steady.sum_csi.to_numpy()
            held += len(steady)
            yield b

    drawn = sampled(steady_part(batches()), sample_rows(n), ["time_s", "sum_csi"])
    return drawn, _step(time_s[:held]), csi[:held]


def _legend(ax, fontsize: int = 8, **kw) -> None:
    """A legend, if anything drawn has a label (one strategy's advantage figure has none)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=fontsize, **kw)


def _energy_day(plt, day: dict[str, pd.DataFrame], longest: str, summary, scenario: str, seed: int):
    """The figure of a day with the energy model on (night shaded: the sun below the horizon)
    from each strategy's sampled rows (``day``), and its caption with each strategy's least
    state of charge and whether it was energy-neutral."""
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    first = day[longest]
    hours = first.time_s.to_numpy() / 3600.0
    night = (first.sun_elevation_deg < 0).to_numpy()
    for ax in axes:
        ax.fill_between(hours, 0, 1, where=night, transform=ax.get_xaxis_transform(), color="0.85", lw=0)
    for c, (st, g) in enumerate(day.items()):
        h = g.time_s / 3600.0
        color = f"C{c}"
        axes[0].plot(h, g.soc, color=color, label=st)
        axes[1].plot(h, g.solar_w, color=color, lw=0.8, label=f"{st}: solar in")
        axes[1].plot(h, g.electrical_w, color=color, lw=0.8, ls="--", label=f"{st}: electrical out")
        axes[2].plot(h, g.altitude_m / 1e3, color=color, label=st)
    axes[0].set(
        ylabel="state of charge", ylim=(-0.02, 1.02), title=f"{scenario}: the relay's day (seed {seed})"
    )
    axes[1].set(ylabel="power (W)")
    axes[2].set(ylabel="altitude (km)", xlabel="hours since the start (night shaded)")
    for ax in axes:
        _legend(ax, fontsize=7, loc="upper right")
    parts = []
    for st in day:
        row = summary[(summary.strategy == st) & (summary.seed == seed)]
        if row.empty or "soc_min" not in row:
            continue
        r = row.iloc[0]
        lost = " relay lost" if bool(r.get("relay_lost", False)) else ""
        neutral = "energy-neutral" if bool(r.get("energy_neutral", False)) else "not energy-neutral"
        parts.append(f"{st}: least state of charge {r.soc_min:.2f}, {neutral}{lost}")
    caption = "State of charge, solar and electrical power, altitude over the run. " + "; ".join(parts)
    return fig, caption


def _mission_paths(results, scenario: str) -> dict[str, np.ndarray]:
    """The mission-UAV paths of the first stored scenario file of ``scenario`` that can be read
    (they only decorate the trajectory figure: one that cannot is skipped with a warning)."""
    from relaysim.engine.world import build_paths
    from relaysim.loading import scenario_from_dict

    for found in sorted(Path(results).glob(f"runs/scenario={scenario}/strategy=*/seed=*/scenario.json")):
        try:
            doc = json.loads(found.read_text())
            if not isinstance(doc, dict):
                raise ValueError(f"not a JSON object but {type(doc).__name__}")
            doc.pop("derived", None)
            s = scenario_from_dict(doc, str(found))
            paths = build_paths(s)[1:]
        except (OSError, ValueError, RecursionError, RelaysimError) as exc:  # ScenarioError is a ValueError
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc).splitlines()[0]
            warnings.warn(f"skipped {found}: {reason}", ResultsWarning, stacklevel=3)
            continue
        out = {}
        for uav, path in zip(s.mission_uavs, paths, strict=True):
            t = np.linspace(0, path.loop_period_s, 400)
            out[uav.id] = path.positions(t)
        return out
    return {}


def _comparison(tables: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """The per-scenario :func:`relaysim.experiment.paired_table` results, formatted for the page."""
    out = []
    for scenario, t in tables.items():
        base = t.strategy.iloc[0]
        out.append(
            pd.DataFrame(
                {
                    "scenario": scenario,
                    "strategy": [f"{st} *" if o else st for st, o in zip(t.strategy, t.oracle, strict=True)],
                    "oracle": t.oracle.map({True: "yes", False: "no"}),
                    "seeds": t.replications,
                    "metric": t.metric,
                    "mean (bit/s)": t.mean_throughput_bps.map("{:.4f}".format),
                    "95% CI": [f"[{lo:.4f}, {hi:.4f}]" for lo, hi in zip(t.ci_low, t.ci_high, strict=True)],
                    f"gain over {base} %": [
                        f"{g:+.2f} [{lo:+.2f}, {hi:+.2f}]"
                        for g, lo, hi in zip(t.gain_pct, t.gain_ci_low, t.gain_ci_high, strict=True)
                    ],
                    "advantage ratio": t.advantage_ratio.map("{:.3f}".format),
                    "periods compared": t.advantage_ticks,
                }
            )
        )
    return pd.concat(out, ignore_index=True)


def _html(results, figures, comparison: pd.DataFrame, cycles: dict) -> str:
    items = "\n".join(
        f'<figure><img src="{html.escape(name)}" alt="{html.escape(caption)}">'
        f"<figcaption>{html.escape(caption)}</figcaption></figure>"
        for name, caption in figures
    )
    return f"""<!doctype html>
<html><head><meta charset="utf-8"><title>relaysim report: {html.escape(str(results))}</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto}} img{{max-width:100%}}
table{{border-collapse:collapse}} td,th{{border:1px solid #ccc;padding:4px 8px;text-align:right}}</style>
</head><body>
<h1>relaysim report</h1><p>Results folder: <code>{html.escape(str(results))}</code></p>
<h2>Comparison</h2>{comparison.to_html(index=False, escape=True)}
<p><small>* {html.escape(ORACLE_NOTE)}. The advantage ratio is over the periods both strategies
recorded (periods compared).</small></p>
<h2>Figures</h2>{items}
</body></html>
"""
