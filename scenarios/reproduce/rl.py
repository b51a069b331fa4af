"""docs/rl.md, "Results" (issue 20): the committed PPO model against the built-in strategies, a
scripted and a random policy, on paired seeds, full length; and the same model on other
scenarios (generalisation).

    python scenarios/reproduce/rl.py run [-r 5] [--out results/rl5] [--model examples/models/ppo-paper-s2.zip]
    python scenarios/reproduce/rl.py table [--out results/rl5]

``run`` calls ``relaysim compare`` once per policy (one policy per comparison: every policy run is
named ``policy``; each beside ``capf``, whose runs are the same in every folder), each into its
own folder ``OUT-<name>-<scenario>``, seeds 1 and up in every one, so the runs are paired across
folders. ``table`` prints the Markdown tables of docs/rl.md
from those folders: per strategy the mean psi and flow over the seeds with their 95 % t-intervals,
and the paired gain over ``capf`` with its own interval.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pandas as pd

from relaysim.experiment import t_interval
from relaysim.results import load_results

MODEL = "examples/models/ppo-paper-s2.zip"
EVERY = "strategy_params.policy.decision_every_periods=1000"
BUILTIN = "capf,fixed,capf-game,static-best,learn-static"

#: (folder name, compare arguments) of the paper-s2 table.
MAIN = (
    ("builtin", ["--strategies", BUILTIN]),
    ("ppo", ["--strategies", "capf,policy", "--baseline", "capf", "--policy-model", "{model}"]),
    (
        "scripted",
        [
            "--strategies",
            "capf,policy",
            "--baseline",
            "capf",
            "--policy",
            "relaysim_strategies.policies:toward_centroid",
        ],
    ),
    (
        "random",
        [
            "--strategies",
            "capf,policy",
            "--baseline",
            "capf",
            "--policy",
            "relaysim_strategies.policies:random_turn",
        ],
    ),
)

#: Scenarios the paper-s2 model is also flown on, and the strategies beside it there.
ELSEWHERE = ("paper-s3", "paper-s2-wind", "paper-s2-p528", "paper-s1")
ORDER = ("random", "fixed", "capf", "capf-game", "scripted", "ppo", "learn-static", "static-best")


def compare(scenario: str, name: str, args: list[str], out: str, reps: int, model: str) -> None:
    cmd = [sys.executable, "-m", "relaysim", "compare", scenario, *[a.format(model=model) for a in args],
           "-r", str(reps), "--jobs", "2", "--out", f"{out}-{name}-{scenario}", "--set", EVERY]  # fmt: skip
    print("$", " ".join(cmd[2:]), flush=True)
    done = subprocess.run(cmd, check=False)
    if done.returncode != 0:
        print(f"  (exit {done.returncode}: reported as it is)", flush=True)


def run(out: str, reps: int, model: str) -> None:
    for name, args in MAIN:
        compare("paper-s2", name, args, out, reps, model)
    for scenario in ELSEWHERE:
        compare(scenario, "ppo", MAIN[1][1], out, reps, model)
        compare(scenario, "builtin", ["--strategies", "fixed,static-best"], out, reps, model)


def per_seed(out: str, scenario: str) -> pd.DataFrame:
    """One row per (strategy, seed): psi and flow; a policy run is named after its folder."""
    rows = []
    for folder in sorted(Path(out).parent.glob(f"{Path(out).name}-*-{scenario}")):
        name = folder.name[len(Path(out).name) + 1 : -len(scenario) - 1]
        s = load_results(folder, tables=("summary",)).summary  # one scenario a folder
        s = s.assign(strategy=[name if st == "policy" else st for st in s.strategy])
        rows.append(s[["strategy", "seed", "mean_throughput_bps", "mean_flow_bps"]])
    return pd.concat(rows).drop_duplicates(["strategy", "seed"]).set_index(["strategy", "seed"])


def table(out: str, scenario: str) -> str:
    data = per_seed(out, scenario)
    lines = [
        f"{scenario}, {data.index.get_level_values('seed').nunique()} paired seeds",
        "",
        "| strategy | psi (bit/s) | psi vs capf | flow (bit/s) | flow vs capf |",
        "|---|---|---|---|---|",
    ]
    present = [s for s in ORDER if s in data.index.get_level_values("strategy")]
    for st in present:
        cells = [st]
        for col in ("mean_throughput_bps", "mean_flow_bps"):
            v = data.loc[st, col]
            cells.append(str(t_interval(v.to_numpy())))
            base = data.loc["capf", col].reindex(v.index)
            gain = t_interval((100.0 * (v - base) / base).dropna().to_numpy())
            cells.append("-" if st == "capf" else f"{gain.mean:+.1f} % [{gain.low:+.1f}, {gain.high:+.1f}]")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("what", choices=("run", "table"))
    p.add_argument("-r", "--replications", type=int, default=5)
    p.add_argument("--out", default="results/rl5")
    p.add_argument("--model", default=MODEL)
    a = p.parse_args()
    if a.what == "run":
        run(a.out, a.replications, a.model)
        return
    for scenario in ("paper-s2", *ELSEWHERE):
        try:
            print(table(a.out, scenario), end="\n\n")
        except (ValueError, KeyError, FileNotFoundError) as exc:
            print(f"{scenario}: no results ({exc})\n")


if __name__ == "__main__":
    main()
