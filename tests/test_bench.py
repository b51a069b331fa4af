"""``relaysim bench``: the independent reference's table (relaysim/reference.py) and the wind table."""

from __future__ import annotations

import re

from click.testing import CliRunner

from relaysim.cli import cli
from relaysim.loading import find_scenario


def bench(*args):
    base = ["bench", "--periods", "1000", "--repeat", "1", "--no-energy", "--no-wind", *args]
    result = CliRunner().invoke(cli, base)
    assert result.exit_code == 0, result.output
    return result.output


def test_bench_reports_fused_capf_against_the_reference():
    out = bench("--scenario", "default", "--strategies", "capf")
    title = "independent reference: capf on default, 10,000 periods, median of 5, alternating"
    assert title in " ".join(out.split())  # the console may wrap the title
    ns = {}
    for label in ("fused capf (whole run)", "reference, one thread", "of it positions and fading",
                  "of it the periods' arithmetic", "floor (the engine's compiled stretch)"):  # fmt: skip
        m = re.search(re.escape(label) + r"\s*│\s*([\d,]+)", out)
        assert m, label
        ns[label] = float(m.group(1).replace(",", ""))
        assert ns[label] > 0
    # Each round's total is its two parts, so each part's median is at most the total's.
    for part in ("of it positions and fading", "of it the periods' arithmetic"):
        assert ns[part] <= ns["reference, one thread"]
    ratio = float(re.search(r"fused capf / reference\s*│\s*([\d.]+)x", out).group(1))
    assert abs(ratio - ns["fused capf (whole run)"] / ns["reference, one thread"]) < 0.05


def test_bench_says_when_the_reference_cannot_model_the_scenario():
    out = bench("--scenario", "solar-24h-summer", "--strategies", "fixed")
    text = " ".join(out.split())
    assert "independent reference: not timed on solar-24h-summer" in text
    assert "does not model the energy model" in text


def test_no_reference():
    out = bench("--scenario", "default", "--strategies", "fixed", "--no-reference")
    assert "independent reference" not in out


def test_bench_times_fused_capf_in_wind():
    out = bench("--scenario", "default", "--strategies", "fixed", "--no-reference", "--wind")
    text = " ".join(out.split())
    assert "wind: capf fused on paper-s2, 10,000 periods, median of 5, alternating" in text
    ns = {}
    for label in ("wind off", "constant wind", "constant wind + gusts"):
        m = re.search(r"│ " + re.escape(label) + r"\s*│\s*([\d,]+)", out)
        assert m, label
        ns[label] = float(m.group(1).replace(",", ""))
        assert ns[label] > 0
    for label, case in (("constant / off", "constant wind"), ("gusts / off", "constant wind + gusts")):
        ratio = float(re.search(re.escape(label) + r"\s*│\s*([\d.]+)x", out).group(1))
        assert abs(ratio - ns[case] / ns["wind off"]) < 0.01  # the ratio of the medians shown
    assert "target <= 1.15x" in text


def test_no_wind():
    out = bench("--scenario", "default", "--strategies", "fixed", "--no-reference")
    assert "wind: capf fused" not in " ".join(out.split())


def test_a_strategy_that_replans_has_no_floor_and_the_table_says_so():
    from relaysim.bench import time_floor

    assert time_floor("paper-s2", "learn-static", 1000, 1) is None
    assert time_floor("paper-s2", "fixed", 1000, 1).median_ns > 0


def test_full_runs_are_timed_for_every_fusable_strategy_against_fixed(tmp_path):
    short = tmp_path / "short.yaml"
    default = find_scenario("default")
    short.write_text(f"extends: {default}\nname: short\nduration: {{control_periods: 3000}}\n")
    out = bench("--scenario", str(short), "--strategies", "learn-static,fixed", "--no-reference", "--full")
    text = " ".join(out.split())
    assert "full runs: short, 3,000 periods fused with Parquet, median of 1, alternating" in text
    full = out[out.index("full runs") :]
    seconds = {}
    for name in ("fixed", "learn-static"):
        m = re.search(r"│ " + re.escape(name) + r"\s*│\s*([\d.e-]+)\s*│\s*([\d.]+)x", full)
        assert m, name
        seconds[name], ratio = float(m.group(1)), float(m.group(2))
        assert seconds[name] > 0
        assert abs(ratio - seconds[name] / seconds["fixed"]) < 0.02  # three digits shown
    assert full.index("│ fixed ") < full.index("│ learn-static ")  # fixed first, the reference
