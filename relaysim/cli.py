"""The ``relaysim`` command line: run, compare, sweep, query, report, validate, strategies,
bench, cache, schema.

Every user mistake is a :class:`~relaysim.errors.RelaysimError`; it is printed as one line
(``error: ...``) with exit status 1, never as a traceback.
"""

from __future__ import annotations

import json
import os
import statistics
import sys
import time
from pathlib import Path

import click
import yaml
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table
from rich.text import Text

from relaysim import __version__
from relaysim.display import escaped, one_line
from relaysim.errors import RelaysimError

out = Console()
err = Console(stderr=True)

MAX_JOBS = 256  # parallel runs; beyond this a machine only thrashes
MAX_REPLICATIONS = 10_000


class _Cli(click.Group):
    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except RelaysimError as exc:
            click.echo(f"error: {one_line(exc)}", err=True)
            ctx.exit(1)
        except KeyboardInterrupt:
            click.echo("interrupted", err=True)
            ctx.exit(130)  # the shell's convention for SIGINT


@click.group(cls=_Cli, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="relaysim")
def cli() -> None:
    """Simulate trajectory-planning strategies for a high-altitude relay UAV.

    Start with `relaysim run` (the bundled default scenario), then try
    `relaysim run paper-s2 --strategy fixed`, and read results/ with pandas or DuckDB.
    """


def _SCHEDULER(f):
    f = click.option(
        "--executor",
        type=click.Choice(["local", "dask"]),
        default=None,
        help="local: a process pool of --jobs workers (default); dask: a Dask cluster (--scheduler, or a "
        "LocalCluster of --jobs workers).",
    )(f)
    f = click.option(
        "--connect-timeout",
        type=click.FloatRange(min=0.1, max=600),
        default=10.0,
        show_default=True,
        metavar="SECONDS",
        help="How long to try reaching the --scheduler.",
    )(f)
    return click.option(
        "--scheduler",
        metavar="ADDRESS",
        help="Run on the Dask distributed cluster at ADDRESS ('local': a LocalCluster of --jobs workers); "
        "needs the dask extra.",
    )(f)


def _scheduler(executor: str | None, scheduler: str | None) -> str | None:
    """The Dask scheduler to use, if any, from --executor and --scheduler."""
    if executor == "local" and scheduler:
        raise click.UsageError("--scheduler runs on Dask; it does not go with --executor local")
    return scheduler or ("local" if executor == "dask" else None)


def _folder(ctx, param, value: str) -> str:
    """An output folder option: never empty (that would write into the working folder)."""
    if not value.strip():
        raise click.BadParameter("is empty; give a folder, e.g. --out results")
    return value


#: Options shared by the commands that run: the results folder and the local worker count.
_OUT = click.option(
    "--out",
    "out_dir",
    default="results",
    show_default=True,
    metavar="DIR",
    callback=_folder,
    help="Results folder (a Parquet dataset).",
)
_METRIC = click.option(
    "--metric",
    type=click.Choice(["psi", "flow", "fair"]),
    default="psi",
    show_default=True,
    help="psi: the sum of hop rates (eq. 10); flow, fair: end-to-end (docs/model.md).",
)
_JOBS = click.option(
    "--jobs",
    "-j",
    type=click.IntRange(min=1, max=MAX_JOBS),
    default=None,
    help="Parallel runs in local processes (default: all cores).",
)


def _policy_options(f):
    """--policy, --policy-model and --trust-policy-model: the trained policy of the ``policy``
    strategy. A policy function is code and a model file may ask to be unpickled, so only the
    command line can give them (docs/security.md). The flag is kept in the context for
    :func:`_options` (so the commands' signatures do not change)."""
    f = click.option(
        "--trust-policy-model",
        is_flag=True,
        expose_value=False,
        callback=lambda ctx, param, value: ctx.meta.__setitem__("trust_policy_model", value),
        help="Load --policy-model with stable-baselines3 itself, which unpickles it and so can run "
        "any code in it: only for a file you trust (docs/security.md).",
    )(f)
    f = click.option(
        "--policy-model",
        metavar="PATH",
        help="For the policy strategy: a stable-baselines3 model file, read as data (docs/rl.md).",
    )(f)
    f = click.option(
        "--policy",
        "policy_fn",
        metavar="MODULE:FUNCTION",
        help="For the policy strategy: a function from the observation array to an action (docs/rl.md).",
    )(f)
    return f


def _options(strategies: list[str], policy_fn: str | None, policy_model: str | None) -> dict[str, dict]:
    """The command-line-only parameters of each strategy (``--policy``), checked."""
    if policy_fn and policy_model:
        raise click.UsageError("give --policy or --policy-model, not both")
    trust = click.get_current_context().meta.get("trust_policy_model", False)
    if trust and not policy_model:
        raise click.UsageError("--trust-policy-model is for --policy-model")
    given = {"policy": policy_fn} if policy_fn else {"policy_model": policy_model} if policy_model else {}
    if trust:
        given["trust_policy_model"] = True
    if given and "policy" not in strategies:
        raise click.UsageError(
            "--policy and --policy-model are for the policy strategy: add --strategy policy"
        )
    if "policy" in strategies and not given:
        raise click.UsageError("the policy strategy needs --policy MODULE:FUNCTION or --policy-model PATH")
    return {"policy": given} if given else {}


def _load_named(path, overrides, imports):
    """The scenario with its ``--set`` overrides and a note to print once it has run: when the
    overrides change the configuration (and do not name it), it is stored under a name of its
    own (relaysim.identity)."""
    from relaysim.identity import overridden_name
    from relaysim.loading import load_scenario, scenario_from_dict

    s = load_scenario(path, overrides, imports=imports)
    if not overrides or any(item.partition("=")[0].strip() == "name" for item in overrides):
        return s, ""  # nothing overridden, or the name chosen
    name = overridden_name(s, load_scenario(path, (), imports=imports))
    if name is None:
        return s, ""
    note = (
        f"note: the --set values change the configuration, so its results are stored as scenario "
        f"'{name}' (one scenario name, one configuration; --set name=NAME names it)"
    )
    return scenario_from_dict({**s.model_dump(), "name": name}), note


def _scenario_options(f):
    f = click.option(
        "--channel-model",
        metavar="MODULE:CLASS",
        help="Use a channel model that is a class in a module, not an installed plugin: this imports "
        "the module (runs its code), so only the command line can ask for it (docs/security.md).",
    )(f)
    f = click.option(
        "--set",
        "overrides",
        multiple=True,
        metavar="KEY.PATH=VALUE",
        help="Override a scenario value, e.g. duration.control_periods=20000 (repeatable; VALUE is YAML).",
    )(f)
    return f


def _channel_model(overrides, channel_model) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(overrides, imports) with ``--channel-model``: set as ``channel.model`` and allowed to
    import (relaysim.loading.check_strategy_names)."""
    if channel_model is None:
        return tuple(overrides), ()
    return (*overrides, f"channel.model={json.dumps(channel_model)}"), (channel_model,)


def _pace(ctx, param, value):
    """``--pace``: a number of simulated seconds a wall second within the clock's range."""
    from relaysim.engine.frames import check_pace

    try:
        return check_pace(value)
    except ValueError as exc:
        raise click.BadParameter(str(exc)) from None


def _live_server_options(f):
    f = click.option(
        "--port", type=click.IntRange(0, 65535), default=0, show_default=True,
        help="Port of the live view's page (0: any free one).",
    )(f)  # fmt: skip
    f = click.option(
        "--host", default="127.0.0.1", show_default=True, metavar="ADDRESS",
        help="Address the live view listens on; anything but 127.0.0.1 shows the run to the network "
        "(docs/security.md).",
    )(f)  # fmt: skip
    return f


@cli.command()
@click.argument("scenario", required=False, metavar="[SCENARIO]")
@click.option("--strategy", "-s", metavar="NAME", help="Strategy to run (default: the scenario's).")
@click.option("--seed", type=click.IntRange(min=0), help="Root random seed (default: the scenario's).")
@_scenario_options
@_OUT
@click.option(
    "--mode",
    type=click.Choice(["auto", "event", "fused"]),
    help="auto (default): fused when the strategy has a compiled kernel; event: SimPy every period.",
)
@click.option("--quiet", "-q", is_flag=True, help="No progress bar and no summary table.")
@click.option(
    "--live",
    is_flag=True,
    help="Watch the run in a browser: serves a local page (its URL is printed) that draws it as it "
    "happens, with pause and pace controls; the page stays until Ctrl-C. Needs relaysim[live].",
)
@click.option(
    "--pace",
    type=float,
    callback=_pace,
    metavar="X",
    help="Run at X simulated seconds a wall second (with or without --live); default: as fast as possible.",
)
@_live_server_options
@_policy_options
def run(
    scenario, strategy, seed, overrides, channel_model, out_dir, mode, quiet, live, pace, host, port,
    policy_fn, policy_model,
):  # fmt: skip
    """Run one strategy on a scenario and write the results.

    SCENARIO is a YAML file or the name of a bundled scenario; without it the bundled default
    runs. The bundled ones:

    \b
    default, mesh-s2, paper-s1, paper-s2, paper-s2-migrating, paper-s2-p528,
    paper-s2-weighted, paper-s2-wind, paper-s3, solar-24h-summer, solar-24h-winter,
    solar-24h-winter-wind
    """
    from relaysim.loading import find_scenario

    path = find_scenario(scenario)
    overrides, imports = _channel_model(overrides, channel_model)
    s, note = _load_named(path, overrides, ((strategy,) if strategy else ()) + imports)
    options = _options([strategy or s.strategy], policy_fn, policy_model).get(strategy or s.strategy)
    total = s.duration.control_periods
    sinks, clock, view = _live_view(s, strategy or s.strategy, live, pace, host, port)
    started = time.perf_counter()
    try:
        result = _run_one(s, strategy, seed, mode, out_dir, options, quiet, total, started, sinks, clock)
    except BaseException:
        if view is not None:
            view.close()
        raise
    if not quiet:
        _print_summary(result, path)
        if note:
            err.print(note, highlight=False, markup=False, soft_wrap=True)
    if view is not None:
        _linger(view)


def _live_view(s, strategy: str, live: bool, pace, host: str, port: int):
    """(sinks, clock, view) for a run: the live view's server started when ``--live``, a clock
    when ``--pace`` or ``--live``, nothing otherwise."""
    from relaysim.engine.frames import Clock

    if (live or pace is not None) and len(s.fleet) > 1:
        raise RelaysimError("--live and --pace do not show several relays yet (relaysim view replays them)")
    if not live:
        return [], (None if pace is None else Clock(pace)), None
    from relaysim.channel_models import build_channel
    from relaysim.live import LiveView, hello_for

    clock = Clock(pace)
    hello = hello_for(s, build_channel(s), [strategy], f"{s.name} / {strategy} / seed {s.seed}")
    view = LiveView(hello, clock, host=host, port=port)
    url = view.start()
    err.print(f"live view: {url}", highlight=False, markup=False, soft_wrap=True)
    return [view], clock, view


def _linger(view) -> None:
    """Keep the live view's page until Ctrl-C, once the run is over (said inside the ``try``, so
    a Ctrl-C the moment it is read is caught too)."""
    try:
        err.print(
            f"live view: the run is over; its page stays at {view.url} until Ctrl-C",
            highlight=False,
            markup=False,
            soft_wrap=True,
        )
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        view.close()


def _run_one(s, strategy, seed, mode, out_dir, options, quiet, total, started, sinks, clock):
    """One run, with the progress bar unless ``quiet``."""
    from relaysim.engine import simulate

    live = {"sinks": sinks, "clock": clock}
    if quiet:
        return simulate(s, strategy=strategy, seed=seed, mode=mode, out_dir=out_dir, options=options, **live)
    else:
        columns = (
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("periods"),
            TextColumn("{task.fields[rate]}"),
            TimeRemainingColumn(),
        )
        with Progress(*columns, console=err, transient=True, disable=not err.is_terminal) as bar:
            task = bar.add_task(f"{s.name} / {strategy or s.strategy}", total=total, rate="")

            def progress(done: int) -> None:
                elapsed = time.perf_counter() - started
                rate = f"{done / elapsed / 1e3:,.0f} k/s" if elapsed > 0 and done else ""
                bar.update(task, completed=done, rate=rate)

            return simulate(
                s,
                strategy=strategy,
                seed=seed,
                mode=mode,
                out_dir=out_dir,
                progress=progress,
                options=options,
                **live,
            )


def _counted(reasons) -> str:
    """``reason (count), ...`` in order of first appearance."""
    counts: dict[str, int] = {}
    for reason in reasons:
        counts[reason] = counts.get(reason, 0) + 1
    return ", ".join(f"{reason} ({n})" for reason, n in counts.items())


def _clock(seconds: float) -> str:
    """Seconds since the start as h:mm."""
    minutes = int(seconds // 60)
    return f"{minutes // 60}:{minutes % 60:02d}"


def _energy_rows(t: Table, summary: dict) -> None:
    """The energy figures of a run with the energy model on (docs/model.md, "Energy")."""
    if "soc_min" not in summary:
        return
    t.add_row(
        "battery state of charge",
        f"start {summary['soc_initial']:.2f}, least {summary['soc_min']:.2f}, end {summary['soc_final']:.2f}",
    )
    t.add_row(
        "energy harvested, used",
        f"{summary['energy_harvested_wh']:,.0f}, {summary['energy_used_wh']:,.0f} Wh "
        f"({summary['energy_curtailed_wh']:,.0f} curtailed)",
    )
    t.add_row("energy-neutral", "yes" if summary["energy_neutral"] else "no")
    if summary["battery_empty_s"] == summary["battery_empty_s"]:  # not nan
        t.add_row("battery first empty", f"{_clock(summary['battery_empty_s'])} after the start")
    if summary["relay_lost"]:
        t.add_row(
            "relay lost (below its floor)",
            f"{_clock(summary['relay_lost_s'])} after the start, {summary['periods']:,} periods flown",
        )


def _wind_rows(t: Table, summary: dict) -> None:
    """The wind figures of a run in moving air (docs/model.md, "Wind")."""
    if "mean_ground_speed_mps" not in summary:
        return
    t.add_row("mean ground speed", f"{summary['mean_ground_speed_mps']:.2f} m/s")
    if summary["relay_blown_away"]:
        t.add_row(
            "blown away (wind >= airspeed)",
            f"{summary['wind_over_airspeed_s']:,.1f} s: the relay could not hold its ground",
        )


def _print_summary(r, path) -> None:
    t = Table(title=f"relaysim run: {r.scenario} / {r.strategy} / seed {r.seed}", show_header=False)
    t.add_column("what", style="bold")
    t.add_column("value", justify="right")
    t.add_row("scenario file", Text(escaped(path)))  # Text: a file name is not markup
    t.add_row("control periods", f"{r.periods:,} ({r.summary['duration_s']:,.0f} s simulated)")
    t.add_row("mean throughput (psi)", f"{r.mean_throughput_bps:.4f} bit/s")
    t.add_row("mean planned throughput", f"{r.mean_planned_throughput_bps:.4f} bit/s")
    t.add_row(
        "mean end-to-end flow, fair",
        f"{r.summary['mean_flow_bps']:.4f}, {r.summary['mean_fair_bps']:.4f} bit/s",
    )
    if "n_relays" in r.summary:  # several relays (docs/model.md, "Several relays")
        t.add_row("relays", f"{r.summary['n_relays']} (each link's rate per relay: table link_summary)")
        t.add_row("availability (every UAV has a route)", f"{r.summary['availability']:.1%} of the time")
    else:
        for node, rate in r.link_mean_rate_bps.items():
            t.add_row(f"  link {node} mean rate", f"{rate:.4f} bit/s")
    _energy_rows(t, r.summary)
    _wind_rows(t, r.summary)
    t.add_row("mode", f"{r.summary['mode']}: {r.summary['mode_reason']}")
    t.add_row("wall time", f"{r.wall_s:.2f} s ({r.summary['us_per_period']:.2f} µs / period)")
    out.print(t)
    out.print(
        f"results: {escaped(r.out_dir)}/ (tables trace, links, summary, link_summary; runs/)",
        soft_wrap=True,
        markup=False,
        highlight=False,
    )


@cli.command()
@click.argument("scenario", metavar="SCENARIO")
@click.option(
    "--strategies",
    "names",
    default="fixed,capf,capf-game",
    show_default=True,
    help="Comma-separated strategies; gains are relative to the first (or --baseline).",
)
@click.option("--baseline", metavar="NAME", help="The strategy gains are relative to (default: the first).")
@_METRIC
@click.option(
    "--replications",
    "-r",
    default=10,
    show_default=True,
    type=click.IntRange(min=1, max=MAX_REPLICATIONS),
    help="Seeds per strategy (the same seeds for every strategy).",
)
@click.option(
    "--seed",
    "first_seed",
    type=click.IntRange(min=0),
    default=None,
    help="First seed (default: the scenario's); replications use seed, seed+1, ...",
)
@_JOBS
@_SCHEDULER
@_scenario_options
@_OUT
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
@_policy_options
def compare(
    scenario,
    names,
    baseline,
    metric,
    replications,
    first_seed,
    jobs,
    scheduler,
    executor,
    connect_timeout,
    overrides,
    channel_model,
    out_dir,
    quiet,
    policy_fn,
    policy_model,
):
    """Paired comparison: every strategy on the same seeds (common random numbers).

    Prints, per strategy, the mean throughput with a 95% confidence interval across
    replications, the paired gain over the first strategy with its own interval, and the
    advantage ratio (share of recorded periods in which it beats the first strategy).
    """
    import os

    scheduler = _scheduler(executor, scheduler)
    from relaysim import registry
    from relaysim.experiment import ORACLE_NOTE, check_strategies
    from relaysim.experiment import compare as compare_runs
    from relaysim.loading import find_scenario

    strategies = [n.strip() for n in names.split(",") if n.strip()]
    overrides, imports = _channel_model(overrides, channel_model)
    s, note = _load_named(find_scenario(scenario), overrides, (*strategies, *imports))
    if len(strategies) < 2:
        raise click.UsageError("give at least two strategies, e.g. --strategies fixed,capf")
    check_strategies(strategies)
    for name in strategies:
        registry.load(name)
    options = _options(strategies, policy_fn, policy_model)
    seed0 = s.seed if first_seed is None else first_seed
    seeds = list(range(seed0, seed0 + replications))
    total = len(seeds) * len(strategies)
    jobs = min(jobs or os.cpu_count() or 1, total)  # never more workers than runs
    with Progress(
        TextColumn("[bold]runs"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=err,
        transient=True,
        disable=quiet or not err.is_terminal,
    ) as bar:
        task = bar.add_task("", total=total)
        table, path = compare_runs(
            s,
            strategies,
            seeds,
            out_dir,
            jobs,
            lambda: bar.advance(task),
            scheduler,
            connect_timeout,
            metric,
            baseline,
            options,
        )
    base = baseline or strategies[0]
    t = Table(
        title=f"relaysim compare: {s.name}, {metric}, {replications} paired replications "
        f"(seeds {seeds[0]}-{seeds[-1]})"
    )
    for col in (
        "strategy",
        f"mean {metric} (bit/s) [95% CI]",
        f"gain over {base} % [95% CI]",
        f"advantage over {base}",
    ):
        t.add_column(col, justify="right")
    for row in table.itertuples():
        t.add_row(
            f"{row.strategy} *" if row.oracle else row.strategy,
            f"{row.mean_throughput_bps:.4f} [{row.ci_low:.4f}, {row.ci_high:.4f}]",
            f"{row.gain_pct:+.2f} [{row.gain_ci_low:+.2f}, {row.gain_ci_high:+.2f}]",
            f"{row.advantage_ratio:.3f} ({row.advantage_ticks:,} periods)",
        )
    if table.oracle.any():
        t.caption = f"* {ORACLE_NOTE}"
    Console(width=max(out.width, 100)).print(t)  # four wide columns
    if note:
        err.print(note, highlight=False, markup=False, soft_wrap=True)
    out.print(
        f"results: {escaped(out_dir)}/ (comparison table: {escaped(path)})",
        soft_wrap=True,
        markup=False,
        highlight=False,
    )


@cli.command()
@click.argument("sweep_file", metavar="SWEEP.yaml")
@_JOBS
@_SCHEDULER
@_OUT
@click.option("--fail-fast", is_flag=True, help="Stop at the first failing run (default: record it, go on).")
@click.option(
    "--dry-run", is_flag=True, help="Print the run matrix and what is already complete; run nothing."
)
@click.option(
    "--progress",
    "progress_mode",
    type=click.Choice(["bar", "jsonl"]),
    default="bar",
    show_default=True,
    help="Progress display: a bar, or a JSON line per finished run on stderr (for scripts).",
)
@click.option("--quiet", "-q", is_flag=True, help="No progress display.")
@_policy_options
def sweep(
    sweep_file,
    jobs,
    scheduler,
    executor,
    connect_timeout,
    out_dir,
    fail_fast,
    dry_run,
    progress_mode,
    quiet,
    policy_fn,
    policy_model,
):
    """Run a parameter sweep: grid and zipped axes x strategies x seeds, resumable.

    The run matrix and every run's id (a hash of the resolved scenario, strategy, parameters and
    seed) are fixed before anything runs. Runs already complete in DIR are skipped; partial or
    failed ones are run again; one another relaysim process is writing is waited for (and not
    run again if that completed it). The sweep file format is in docs/results.md.
    """
    import os

    scheduler = _scheduler(executor, scheduler)
    from relaysim import registry
    from relaysim.experiment import (
        check_runs,
        held_elsewhere,
        load_sweep,
        plan_sweep,
        run_status,
        run_sweep,
        sweep_table,
        write_sweep_table,
    )

    strategies = load_sweep(sweep_file)[0]["strategies"]
    options = _options(sorted(strategies), policy_fn, policy_model)
    for name in sorted(strategies):
        registry.load(name)
    runs = plan_sweep(sweep_file, options)
    check_runs(runs, options)  # before anything runs, and in a dry run
    status = [run_status(out_dir, r) for r in runs]
    # Being written by another relaysim process (the same sweep started twice, or the workers
    # of a killed one not ended yet): waited for, then counted as done elsewhere or run here.
    busy = [s != "complete" and held_elsewhere(out_dir, r) for r, s in zip(runs, status, strict=True)]
    stale = f", {status.count('stale')} stale: run again" if "stale" in status else ""
    held = f", {sum(busy)} being written by another relaysim process" if any(busy) else ""
    out.print(
        f"sweep {escaped(sweep_file)}: {len(runs)} runs "
        f"({status.count('complete')} already complete{stale}{held})",
        markup=False,
        highlight=False,
        soft_wrap=True,  # one line, however long the file name
    )
    if dry_run:
        shown = ["running elsewhere" if b else s for s, b in zip(status, busy, strict=True)]
        out.print(sweep_table(runs).assign(status=shown).to_string(index=False))
        return
    write_sweep_table(runs, out_dir, Path(sweep_file).stem)
    todo = len(runs) - status.count("complete")
    jobs = max(1, min(jobs or os.cpu_count() or 1, todo))  # never more workers than runs to do
    from relaysim.progress import Campaign

    with Campaign(todo, jobs, "quiet" if quiet else progress_mode, err) as campaign:
        report = run_sweep(
            runs, out_dir, jobs, fail_fast, campaign.update, scheduler, connect_timeout, options
        )
    elsewhere = report["elsewhere"]
    out.print(
        f"done {len(report['done'])}, skipped {len(report['skipped'])} (complete), "
        f"failed {len(report['failed'])}"
        + (
            f", done elsewhere {len(elsewhere)} (by another relaysim process, waited for)"
            if elsewhere
            else ""
        )
    )
    reasons = _counted(reason for _, reason in report["stale"])
    if reasons:
        out.print(f"  re-ran {len(report['stale'])} stale runs: {reasons}", soft_wrap=True)
    for run_id, error in report["failed"]:
        out.print(f"  failed {run_id}: {one_line(error)}", soft_wrap=True, markup=False, highlight=False)
    if report["failed"]:
        raise SystemExit(1)


@cli.command()
@click.argument("file", metavar="FILE")
@_scenario_options
@click.option("--json", "as_json", is_flag=True, help="Print the resolved scenario as JSON.")
def validate(file, overrides, channel_model, as_json):
    """Check a scenario file and print its resolved values (defaults filled in)."""
    from relaysim.engine.run import check_strategy_params
    from relaysim.loading import find_scenario, load_scenario

    path = find_scenario(file)
    overrides, imports = _channel_model(overrides, channel_model)
    s = load_scenario(path, overrides, imports=imports)
    check_strategy_params(s)
    from relaysim.channel_models import create

    create(s)  # the channel model and its model_params (its table is built only by a run)
    resolved = s.resolved()
    if as_json:
        click.echo(json.dumps(resolved, indent=2))
        return
    click.echo(f"# {path}: valid")
    click.echo(yaml.safe_dump(resolved, sort_keys=False, default_flow_style=None, width=100), nl=False)


@cli.command()
def strategies():
    """List every installed strategy: built-in and third-party alike."""
    from relaysim import registry

    _plugin_table(registry.STRATEGIES, "strategies")


@cli.command()
def channels():
    """List every installed channel model (``channel.model``): built-in and third-party alike."""
    from relaysim import registry

    _plugin_table(registry.CHANNELS, "channel models")


@cli.command()
def envs():
    """List the Gymnasium benchmark suite (needs the [rl] extra): each environment's id, scenario,
    step, episode and sizes, for gymnasium.make(ID) (docs/rl.md)."""
    try:
        import relaysim.gym as rgym
    except ImportError:
        raise RelaysimError("relaysim envs needs gymnasium: pip install -e '.[rl]'") from None
    from relaysim.agent import action_size, observation_size
    from relaysim.loading import find_scenario, load_scenario

    t = Table(title="relaysim's Gymnasium environments (import relaysim.gym; docs/rl.md)")
    for col in ("id", "scenario", "periods a step", "steps an episode", "reward", "obs", "action"):
        t.add_column(col, justify="left" if col in ("id", "scenario", "reward") else "right", no_wrap=True)
    for e in rgym.SUITE:
        s = load_scenario(find_scenario(e.scenario))
        periods = e.episode_periods or s.duration.control_periods
        step_s = e.decision_every_periods * s.control_period_s
        energy_on = s.energy is not None
        t.add_row(
            e.id,
            e.scenario,
            f"{e.decision_every_periods:,} ({step_s:g} s)",
            f"{periods // e.decision_every_periods:,}",
            e.reward,
            str(observation_size(len(s.node_ids), energy_on)),
            str(action_size(energy_on)),
        )
    Console(width=max(out.width, 110)).print(t)
    out.print(f"and {rgym.ENV_ID}: any scenario, every argument yours (docs/rl.md)")


def _plugin_table(group, title: str) -> None:
    t = Table(title=f"{title} (entry-point group {group.group})", show_lines=True)
    t.add_column("name", no_wrap=True)
    t.add_column("what it is, and where it comes from", overflow="fold")
    for name in group.available():
        where = group.info(name)
        t.add_row(
            name, f"{group.describe(name)}\n[dim]{where.distribution} {where.version} · {where.target}[/dim]"
        )
    out.print(t)


@cli.command()
@click.option("--scenario", default="paper-s2", show_default=True, help="Scenario to time.")
@click.option(
    "--strategies",
    "names",
    default="fixed,capf,capf-game",
    show_default=True,
    help="Comma-separated strategies.",
)
@click.option(
    "--periods",
    default=200_000,
    show_default=True,
    type=click.IntRange(min=1000),
    help="Control periods per timed event-mode run (fused and floor runs take 10x).",
)
@click.option(
    "--repeat",
    default=3,
    show_default=True,
    type=click.IntRange(min=1),
    help="Timed runs per strategy and mode (the median is reported).",
)
@click.option(
    "--every",
    default=100,
    show_default=True,
    type=click.IntRange(min=1),
    help="record.every_periods for the timed runs.",
)
@click.option(
    "--full",
    is_flag=True,
    help="Also time full-length fused runs (with Parquet, fresh processes) of the fusable strategies.",
)
@click.option("--startup", is_flag=True, help="Also time cold (empty cache) and warm start.")
@click.option(
    "--complexity",
    is_flag=True,
    help="Instead: wall time and objective evaluations per decision against the number of mission "
    "UAVs, for every installed strategy (writes Parquet, and a PNG with matplotlib).",
)
@click.option(
    "--ns", default="1,2,4,8,16,32,64", show_default=True, help="Mission-UAV counts for --complexity."
)
@click.option(
    "--decisions",
    default=15,
    show_default=True,
    type=click.IntRange(min=1),
    help="Timed decisions per strategy and n for --complexity (the median is reported).",
)
@click.option(
    "--out",
    "out_dir",
    default="results",
    show_default=True,
    callback=_folder,
    help="Where --complexity writes.",
)
@click.option(
    "--memory",
    "memory_periods",
    type=click.IntRange(min=1000),
    default=None,
    metavar="PERIODS",
    help="Also measure peak RSS of a fresh process running this many "
    "periods, and a third of it (flat memory check).",
)
@click.option(
    "--gym",
    "gym_steps",
    is_flag=True,
    help="Instead: Gymnasium environment steps per second at decision_every_periods 1, 10 and 100 "
    "(needs the [rl] extra).",
)
@click.option(
    "--energy/--no-energy",
    default=True,
    show_default=True,
    help="Also time fused capf on solar-24h-summer with the energy model on and off.",
)
@click.option(
    "--wind/--no-wind",
    default=True,
    show_default=True,
    help="Also time fused capf on paper-s2 with wind off, a constant wind, and that with gusts.",
)
@click.option(
    "--propagation",
    is_flag=True,
    help="Also time fused capf on paper-s2 under the paper's law, on a round Earth, and under P.528.",
)
@click.option(
    "--live",
    is_flag=True,
    help="Also time fused capf on paper-s2 with the live view serving a tab, and without it "
    "(needs relaysim[live]).",
)
@click.option(
    "--reference/--no-reference",
    default=True,
    show_default=True,
    help="Also time fused capf against the independent reference loop (relaysim/reference.py).",
)
def bench(
    scenario,
    names,
    periods,
    repeat,
    every,
    full,
    startup,
    complexity,
    ns,
    decisions,
    out_dir,
    memory_periods,
    gym_steps,
    energy,
    wind,
    propagation,
    live,
    reference,
):
    """Time the control loop: ns per control period, event and fused mode, the floor, and fused
    capf against an independent reference loop of the same physics.

    A benchmark, not a test: results depend on the machine. Quote medians.
    """
    from relaysim import registry
    from relaysim.bench import child_run, start_times, time_floor, time_runs

    if gym_steps:
        _bench_gym(scenario, repeat)
        return
    if complexity:
        from relaysim.bench import complexity_report

        complexity_report(tuple(int(x) for x in ns.split(",")), decisions, out_dir, out, err)
        return
    chosen = tuple(n.strip() for n in names.split(",") if n.strip())
    rows = []
    with Progress(
        TextColumn("timing"), BarColumn(), MofNCompleteColumn(), console=err, transient=True
    ) as bar:
        task = bar.add_task("", total=len(chosen) * repeat * 2)
        for name in chosen:
            event = time_runs(scenario, name, "event", periods, repeat, every, lambda: bar.advance(task))
            fusable = callable(getattr(registry.load(name), "fused", None))
            fused = floor = None
            if fusable:
                fused = time_runs(
                    scenario, name, "fused", 10 * periods, repeat, every, lambda: bar.advance(task)
                )
                floor = time_floor(scenario, name, 10 * periods, repeat)
            rows.append((name, event, fused, floor))
    t = Table(
        title=f"relaysim bench: {scenario}, record every {every}, median of {repeat} "
        f"({periods:,} periods event, {10 * periods:,} fused and floor)"
    )
    t.caption = (
        "ns per control period (median); ratios from this one run; no floor ('-') for a strategy "
        "that replans in Python"
    )
    for col in ("strategy", "event ns", "fused ns", "floor ns", "fused/floor", "event/floor", "event/fused"):
        t.add_column(col, justify="right")
    for name, event, fused, floor in rows:
        if fused is None:
            t.add_row(name, f"{event.median_ns:,.0f}", "-", "-", "-", "-", "-")
            continue
        if floor is None:  # a strategy that replans in Python has no compiled stretch alone
            t.add_row(name, f"{event.median_ns:,.0f}", f"{fused.median_ns:,.0f}", "-", "-", "-",
                      f"{event.median_ns / fused.median_ns:.1f}x")  # fmt: skip
            continue
        t.add_row(
            name,
            f"{event.median_ns:,.0f}",
            f"{fused.median_ns:,.0f}",
            f"{floor.median_ns:,.0f}",
            f"{fused.median_ns / floor.median_ns:.2f}x",
            f"{event.median_ns / floor.median_ns:.1f}x",
            f"{event.median_ns / fused.median_ns:.1f}x",
        )
    Console(width=max(out.width, 100)).print(t)  # the seven columns need more than 80
    if reference:
        _bench_reference(scenario, 10 * periods, repeat, every)
    if energy:
        _bench_energy(10 * periods, repeat, every)
    if wind:
        _bench_wind(10 * periods, repeat, every)
    if propagation:
        _bench_propagation(10 * periods, repeat, every)
    if live:
        _bench_live(10 * periods, repeat, every)
    if full:
        _bench_full(scenario, tuple(name for name, _, fused, _ in rows if fused is not None), repeat)
    if startup:
        cold, warm = start_times(scenario, "capf")
        out.print(
            f"start-up, fresh process, 1,000 periods capf: cold cache {cold:.1f} s "
            f"(compiles), warm cache {warm:.1f} s"
        )
    if memory_periods:
        third = max(1000, memory_periods // 3)
        small = child_run(scenario, "capf", third)[0]
        big = child_run(scenario, "capf", memory_periods)[0]
        out.print(
            f"peak RSS, capf (auto mode): {small:.0f} MB at {third:,} periods, "
            f"{big:.0f} MB at {memory_periods:,} periods"
        )


def _bench_gym(scenario: str, repeat: int) -> None:
    """Environment steps per second, and how much of a step is the compiled periods."""
    try:
        import gymnasium  # noqa: F401
    except ImportError:
        raise RelaysimError("bench --gym needs gymnasium: pip install -e '.[rl]'") from None
    from relaysim.bench import time_floor, time_gym, time_gym_vector

    floor = time_floor(scenario, "fixed", 1_000_000, repeat).median_ns  # a held heading, like an action
    t = Table(title=f"relaysim bench --gym: {scenario}, a constant action, median of {repeat}")
    for col in ("decision_every_periods", "steps/s", "µs per step", "periods/s", "of it the floor's periods"):
        t.add_column(col, justify="right")
    for every, steps in ((1, 20_000), (10, 10_000), (100, 5_000)):
        rate = statistics.median(time_gym(scenario, every, steps, repeat))
        share = every * floor / 1e9 * rate
        t.add_row(str(every), f"{rate:,.0f}", f"{1e6 / rate:,.1f}", f"{rate * every:,.0f}", f"{share:.0%}")
    Console(width=max(out.width, 100)).print(t)
    n_envs = os.cpu_count() or 2
    v = Table(title=f"vectorised: {n_envs} environments (one per core), Gymnasium's vector envs")
    columns = ("decision_every_periods", "vector env", "steps/s (all)", "periods/s (all)", "against one env")
    for col in columns:
        v.add_column(col, justify="right")
    for every, steps in ((100, 5_000), (1000, 1_000)):  # 1000: the benchmark suite's step
        one = statistics.median(time_gym(scenario, every, steps, repeat))
        v.add_row(str(every), "one env", f"{one:,.0f}", f"{one * every:,.0f}", "1.00x")
        for name, asynchronous in (("SyncVectorEnv", False), ("AsyncVectorEnv", True)):
            rate = statistics.median(time_gym_vector(scenario, every, steps, repeat, n_envs, asynchronous))
            v.add_row("", name, f"{rate:,.0f}", f"{rate * every:,.0f}", f"{rate / one:.2f}x")
    Console(width=max(out.width, 100)).print(v)
    out.print(f"floor: {floor:,.0f} ns per period (fixed's compiled stretch, no SimPy)")


def _bench_full(scenario: str, names: tuple[str, ...], repeat: int) -> None:
    """Full-length fused runs of ``names`` (relaysim.bench.time_full): medians, and each against
    the first (``fixed`` when it is among them)."""
    from relaysim.bench import time_full
    from relaysim.loading import find_scenario, load_scenario

    if not names:
        return
    names = tuple(sorted(names, key=lambda name: name != "fixed"))
    loaded = load_scenario(find_scenario(scenario))
    n = loaded.duration.control_periods
    with Progress(
        TextColumn("full runs"), BarColumn(), MofNCompleteColumn(), console=err, transient=True
    ) as bar:
        task = bar.add_task("", total=repeat * len(names))
        walls = time_full(scenario, names, repeat, lambda: bar.advance(task))
    med = {name: statistics.median(v) for name, v in walls.items()}
    t = Table(
        title=f"full runs: {loaded.name}, {n:,} periods fused with Parquet, median of {repeat}, alternating",
        min_width=90,
    )
    t.caption = (
        "each run in a fresh process after a warm-up run there (numba's cached code loaded); "
        "ratios from this one run"
    )
    t.add_column("strategy")
    t.add_column("run s", justify="right")
    t.add_column(f"/ {names[0]}", justify="right")
    for name in names:
        t.add_row(name, f"{med[name]:.3g}", f"{med[name] / med[names[0]]:.2f}x")
    Console(width=max(out.width, 100)).print(t)


def _bench_reference(scenario: str, periods: int, repeat: int, every: int) -> None:
    """Fused capf and its floor against the independent reference loop (relaysim/reference.py),
    alternating; docs/design.md, "The independent reference", says what the ratios mean."""
    from relaysim.bench import time_reference
    from relaysim.reference import ReferenceUnsupported

    rounds = max(repeat, 5)
    try:
        with Progress(
            TextColumn("reference"), BarColumn(), MofNCompleteColumn(), console=err, transient=True
        ) as bar:
            task = bar.add_task("", total=rounds)
            ns = time_reference(scenario, periods, rounds, every, lambda: bar.advance(task))
    except ReferenceUnsupported as exc:
        out.print(f"independent reference: not timed on {scenario}: {exc}")
        return
    med = {k: statistics.median(v) for k, v in ns.items()}
    t = Table(
        title=f"independent reference: capf on {scenario}, {periods:,} periods, median of {rounds}, "
        "alternating"
    )
    t.caption = "fused capf / reference: target <= 1.3x (issue 17); ratios from this one run"
    t.add_column("")
    t.add_column("ns per period", justify="right")
    t.add_row("fused capf (whole run)", f"{med['fused']:,.0f}")
    t.add_row("floor (the engine's compiled stretch)", f"{med['floor']:,.0f}")
    t.add_row("reference, one thread", f"{med['reference']:,.0f}")
    t.add_row("  of it positions and fading", f"{med['world']:,.0f}")
    t.add_row("  of it the periods' arithmetic", f"{med['periods']:,.0f}")
    t.add_row("fused capf / reference", f"{med['fused'] / med['reference']:.2f}x")
    t.add_row("floor / reference's arithmetic", f"{med['floor'] / med['periods']:.2f}x")
    Console(width=max(out.width, 100)).print(t)


def _bench_energy(periods: int, repeat: int, every: int) -> None:
    """The cost of the energy model: fused capf and the floor with it on and off. The runs
    alternate (off, on, off, on, ...) so that the machine's drift falls on both alike."""
    import statistics

    from relaysim.bench import time_floor, time_runs

    scenario = "solar-24h-summer"
    modes = (("energy off", ("energy=null",)), ("energy on", ()))
    fused: dict[str, list[float]] = {label: [] for label, _ in modes}
    floor: dict[str, list[float]] = {label: [] for label, _ in modes}
    rounds = max(repeat, 5)
    with Progress(
        TextColumn("energy"), BarColumn(), MofNCompleteColumn(), console=err, transient=True
    ) as bar:
        task = bar.add_task("", total=2 * rounds)
        for _ in range(rounds):
            for label, overrides in modes:
                fused[label] += time_runs(
                    scenario, "capf", "fused", periods, 1, every, None, overrides
                ).ns_per_period
                floor[label] += time_floor(scenario, "capf", periods, 1, overrides).ns_per_period
                bar.advance(task)
    med = {k: (statistics.median(fused[k]), statistics.median(floor[k])) for k in fused}
    t = Table(
        title=f"energy model: capf fused on {scenario}, {periods:,} periods, median of {rounds}, alternating"
    )
    for col in ("", "fused ns", "floor ns"):
        t.add_column(col, justify="right")
    for label, (f, fl) in med.items():
        t.add_row(label, f"{f:,.0f}", f"{fl:,.0f}")
    (f0, l0), (f1, l1) = med["energy off"], med["energy on"]
    t.add_row("on / off", f"{f1 / f0:.2f}x", f"{l1 / l0:.2f}x")
    Console(width=max(out.width, 100)).print(t)


def _bench_wind(periods: int, repeat: int, every: int) -> None:
    """The cost of wind: fused capf on paper-s2 with wind off, a constant wind and a constant
    wind with gusts (relaysim.bench.WIND_CASES), alternating; medians and the ratios to off."""
    from relaysim.bench import WIND_CASES

    _bench_cases(
        "wind", WIND_CASES, periods, repeat, every,
        ratios=(("constant / off", "constant wind"), ("gusts / off", "constant wind + gusts")),
        caption="gusts / off: target <= 1.15x (issue 17); ratios from this one run",
    )  # fmt: skip


def _bench_propagation(periods: int, repeat: int, every: int) -> None:
    """The cost of the propagation models: fused capf on paper-s2 under the paper's law, on a
    round Earth, and under P.528's table (relaysim.bench.PROPAGATION_CASES)."""
    from relaysim.bench import PROPAGATION_CASES

    _bench_cases(
        "propagation", PROPAGATION_CASES, periods, repeat, every,
        ratios=(("round Earth / paper", "paper, round Earth"), ("p528 / paper", "p528")),
        caption="p528 / paper: target <= 1.2x (issue 19); ratios from this one run",
    )  # fmt: skip


def _bench_cases(title: str, cases, periods: int, repeat: int, every: int, ratios, caption: str) -> None:
    """Fused capf on paper-s2 in each of ``cases``, alternating; medians and ``ratios`` ((label,
    case) pairs) to the first case."""
    from relaysim.bench import time_cases

    def timed(scenario, rounds, advance):
        return time_cases(scenario, cases, periods, rounds, every, advance)

    _bench_table(title, timed, periods, repeat, ratios, caption)


def _bench_live(periods: int, repeat: int, every: int) -> None:
    """The live view's cost: fused capf on paper-s2 with it (a tab reading) and without."""
    from relaysim.bench import time_live
    from relaysim.live import require_websockets

    require_websockets()

    def timed(scenario, rounds, advance):
        return time_live(scenario, periods, rounds, every, advance)

    _bench_table(
        "live view", timed, periods, repeat,
        ratios=(("with / without", "with --live (a tab reading)"),),
        caption="with / without: target <= 1.1x (issue 21); ratios from this one run",
    )  # fmt: skip


def _bench_table(title: str, timed, periods: int, repeat: int, ratios, caption: str) -> None:
    """Run ``timed(scenario, rounds, advance)`` (label -> ns per period samples, the first label
    the reference) under a progress bar; print the medians and ``ratios`` to the first."""
    scenario = "paper-s2"
    rounds = max(repeat, 5)
    with Progress(TextColumn(title), BarColumn(), MofNCompleteColumn(), console=err, transient=True) as bar:
        task = bar.add_task("", total=rounds)
        ns = timed(scenario, rounds, lambda: bar.advance(task))
    med = {k: statistics.median(v) for k, v in ns.items()}
    heading = f"{title}: capf fused on {scenario}, {periods:,} periods, median of {rounds}, alternating"
    t = Table(title=heading)
    t.caption = caption
    t.add_column("")
    t.add_column("fused ns", justify="right")
    for label in ns:
        t.add_row(label, f"{med[label]:,.0f}")
    first = med[next(iter(ns))]
    for label, case in ratios:
        t.add_row(label, f"{med[case] / first:.2f}x")
    Console(width=max(out.width, 100)).print(t)


@cli.command()
@click.argument("results", metavar="RESULTS", default="results")
@click.option(
    "--table",
    default="summary",
    show_default=True,
    type=click.Choice(["trace", "links", "summary", "link_summary"]),
    help="Which table.",
)
@click.option("--where", metavar="EXPR", help="Filter, e.g. \"strategy == 'capf' and seed in [1, 2]\".")
@click.option("--group-by", metavar="COLS", help="Comma-separated columns to group by.")
@click.option(
    "--metrics",
    metavar="COLS",
    help="Comma-separated columns or agg(column), e.g. mean_throughput_bps,std(wall_s).",
)
@click.option(
    "--format", "fmt", default="table", show_default=True, type=click.Choice(["table", "csv", "json"])
)
def query(results, table, where, group_by, metrics, fmt):
    """Query a results folder (filters are pushed down to the Parquet partitions)."""
    from relaysim.results import query as run_query

    # Empty names are kept, for query() to refuse in one line (--group-by '' or 'seed,,x').
    split = lambda text: [c.strip() for c in text.split(",")] if text is not None else None  # noqa: E731
    df = run_query(results, table, where, split(group_by), split(metrics))
    if fmt == "csv":
        click.echo(df.to_csv(index=False), nl=False)
    elif fmt == "json":
        click.echo(df.to_json(orient="records", indent=2))
    else:
        t = Table(title=f"{results}/{table}: {len(df):,} rows")
        for col in df.columns:
            t.add_column(str(col), overflow="fold")
        cells = [
            [f"{v:.6g}" if isinstance(v, float) else str(v) for v in row]
            for row in df.head(200).itertuples(index=False)
        ]
        for row in cells:
            t.add_row(*row)
        console = out
        if not out.is_terminal:
            # Into a file or a pipe: as wide as the table, so that every row is one line (the
            # 80 columns of a terminal-less console would fold each cell a letter per line).
            from rich.cells import cell_len

            widths = [
                max([cell_len(str(c)), *(cell_len(r[i]) for r in cells)]) for i, c in enumerate(df.columns)
            ]
            console = Console(width=max(80, sum(widths) + 3 * len(widths) + 1), file=out.file)
        console.print(t)
        if len(df) > 200:
            console.print(f"(first 200 of {len(df):,} rows; use --format csv for all)", soft_wrap=True)


@cli.command()
@click.argument("results", metavar="RESULTS", default="results")
@click.option(
    "--out",
    "out_dir",
    default="report",
    show_default=True,
    metavar="DIR",
    callback=_folder,
    help="Where to write.",
)
@click.option(
    "--baseline", metavar="NAME", help="The strategy gains are against (default: fixed, if it ran)."
)
@_METRIC
def report(results, out_dir, baseline, metric):
    """Figures (PNG) and an HTML page with the comparison tables, from a results folder."""
    from relaysim.report import build_report

    page = build_report(results, out_dir, baseline, metric)
    out.print(f"report: {escaped(page)}", soft_wrap=True, markup=False, highlight=False)


@cli.command()
@click.argument("results", metavar="RESULTS", default="results")
@click.option(
    "--scenario", metavar="NAME", help="The scenario to replay (needed when the results hold several)."
)
@click.option(
    "--strategy",
    "-s",
    "strategies",
    multiple=True,
    metavar="NAME",
    help="A strategy to draw (repeatable; default: every strategy run with that seed), side by side.",
)
@click.option("--seed", type=click.IntRange(min=0), help="The paired seed (default: the smallest there).")
@click.option(
    "--pace",
    type=float,
    callback=_pace,
    metavar="X",
    help="Simulated seconds a wall second (default: the whole run in about a minute).",
)
@_live_server_options
@click.option(
    "--screenshot",
    metavar="PNG",
    help="Play the replay in a headless Chromium, save the page as PNG when it ends, and exit.",
)
def view(results, scenario, strategies, seed, pace, host, port, screenshot):
    """Replay finished runs from a results folder in the live view's page.

    Draws one relay per strategy on one map (a paired seed: the same mission UAVs), with their
    psi, flow and fair over time; the page's controls pause it and set its pace. Stays until
    Ctrl-C. Needs relaysim[live].
    """
    from relaysim.channel_models import build_channel
    from relaysim.engine.frames import Clock
    from relaysim.live import LiveView, hello_for, require_websockets
    from relaysim.replay import Player, load_replay

    require_websockets()
    r = load_replay(results, scenario, strategies, seed)
    if r.nodes is None:
        err.print(
            "note: these results have no node positions (record.links off, or written before "
            "relaysim recorded them): the map shows the relays only",
            highlight=False,
            markup=False,
            soft_wrap=True,
        )
    s = r.scenario
    title = f"{s.name} / {', '.join(r.strategies)} / seed {r.seed} (replay)"
    clock = Clock(pace if screenshot is None else None)
    live = LiveView(hello_for(s, build_channel(s), r.strategies, title), clock, host=host, port=port)
    url = live.start()
    player = Player(r, live, clock)
    if screenshot is not None:
        player.default_pace = max(float(r.times[-1] - r.times[0]) / 3.0, 1e-9)  # three seconds
    player.start()
    try:
        if screenshot is not None:
            _screenshot(url, player, screenshot)
            return
        err.print(
            f"live view (replay): {url}  (Ctrl-C to stop)", highlight=False, markup=False, soft_wrap=True
        )
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        player.stop()
        live.close()


def _screenshot(url: str, player, png: str) -> None:
    """The page at ``url`` once ``player`` has finished, as ``png``, from a headless Chromium."""
    from relaysim.devtools import Browser

    with Browser() as b:
        b.open(url)
        if not player.finished.wait(120) or not b.wait_for(
            "window.relaysim.done && window.relaysim.drawn > 0"
        ):
            raise RelaysimError("the replay did not finish drawing within two minutes")
        time.sleep(0.5)  # the last frame's drawing
        try:
            b.screenshot(png)
        except OSError as exc:
            raise RelaysimError(f"cannot write {png}: {exc}") from None
    out.print(f"screenshot: {escaped(png)}", soft_wrap=True, markup=False, highlight=False)


@cli.group(invoke_without_command=True)
@click.pass_context
def cache(ctx):
    """Where compiled code is cached, its size and entries (``relaysim cache clear`` empties it).

    The cache is keyed on relaysim's version and sources and, for a plugin, on the sources of
    its whole package, so it cannot go stale; clearing it only costs a recompilation. The P.528
    loss tables cached there (folder p528/) are listed with what each holds.
    """
    if ctx.invoked_subcommand is not None:
        return
    from relaysim.compiled import cache_entries, cache_root

    entries = cache_entries()
    total = sum(e.bytes for e in entries)
    out.print(f"cache: {cache_root()}  ({len(entries)} folders, {total / 1e6:.1f} MB)", soft_wrap=True)
    if not entries:
        return
    t = Table()
    for col in ("folder", "files", "MB", "in use"):
        t.add_column(col, justify="left" if col == "folder" else "right")
    for e in entries:
        t.add_row(e.name, f"{e.files:,}", f"{e.bytes / 1e6:.1f}", "yes" if e.current else "")
    out.print(t)
    from relaysim.p528_tables import cached_tables

    tables = cached_tables()
    if tables:
        t = Table()
        for col in ("P.528 table (p528/)", "MHz", "height pairs (m)", "grid (d x p)", "MB"):
            right, wraps = col in ("MHz", "MB"), col == "height pairs (m)"
            t.add_column(col, justify="right" if right else "left", no_wrap=not wraps)
        for c in tables:
            pairs = ", ".join(f"{a:g}-{b:g}" for a, b in c.pairs_m) if c.f_mhz is not None else "unreadable"
            mhz, size = (f"{c.f_mhz:g}" if c.f_mhz is not None else ""), f"{c.bytes / 1e6:.1f}"
            t.add_row(Text(escaped(c.name)), mhz, pairs, f"{c.distances} x {c.percentages}", size)
        Console(width=max(out.width, 120)).print(t)  # the file name whole


@cache.command("clear")
def cache_clear():
    """Remove every compiled-code cache folder of relaysim and its plugins."""
    from relaysim.compiled import cache_root, clear_cache

    freed = clear_cache()
    out.print(f"cleared {cache_root()} ({freed / 1e6:.1f} MB)", soft_wrap=True)


@cli.command()
def schema():
    """Print the JSON Schema of scenario files (for editors and validators)."""
    from relaysim.scenario import Scenario

    click.echo(json.dumps(Scenario.model_json_schema(), indent=2))


def _warning_line(message, category, filename, lineno, file=None, line=None) -> None:
    click.echo(f"warning: {one_line(message)}", err=True)


def main() -> None:
    """The console script: every error is one line (click's usage errors too) and a non-zero
    exit; Ctrl-C exits 130; a warning (a skipped unreadable file) is one ``warning:`` line."""
    import warnings

    warnings.showwarning = _warning_line
    try:
        code = cli.main(prog_name="relaysim", standalone_mode=False)
    except click.UsageError as exc:
        where = exc.ctx.command_path if exc.ctx is not None else "relaysim"
        click.echo(f"error: {one_line(exc.format_message())} (see '{where} --help')", err=True)
        sys.exit(exc.exit_code)
    except click.ClickException as exc:
        click.echo(f"error: {one_line(exc.format_message())}", err=True)
        sys.exit(exc.exit_code)
    except (KeyboardInterrupt, click.exceptions.Abort):
        click.echo("interrupted", err=True)
        sys.exit(130)
    sys.exit(code if isinstance(code, int) else 0)
