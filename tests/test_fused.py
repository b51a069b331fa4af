"""Fused mode gives exactly the results of event mode, and falls back to it when it must."""

import textwrap

import numpy as np
import pandas as pd
import pytest

from relaysim.engine import simulate
from relaysim.errors import ScenarioError, StrategyRuntimeError
from relaysim.results import load_results
from relaysim.scenario import find_scenario, load_scenario

CSI = {
    "perfect": [],
    "latency": ["csi.latency_s=0.05"],
    "loss+error": ["csi.loss_probability=0.3", "csi.error_db=2"],
    "latency+error, no turn limit": [
        "csi.latency_s=0.035",
        "csi.error_db=1",
        "relay.max_turn_rate_deg_s=null",
    ],
    "slow csi + latency between ticks": ["csi.period_s=0.03", "csi.latency_s=0.015"],
    "csi between ticks": ["csi.period_s=0.015", "csi.allow_unaligned_period=true"],
    "csi between ticks + latency + loss": [
        "csi.period_s=0.025",
        "csi.allow_unaligned_period=true",
        "csi.latency_s=0.012",
        "csi.loss_probability=0.2",
    ],
}
CASES = [("paper-s2", st, name) for st in ("fixed", "capf", "capf-game") for name in CSI] + [
    (sc, st, "perfect") for sc in ("paper-s1", "paper-s3") for st in ("fixed", "capf", "capf-game")
]


def both_modes(tmp_path, scenario, strategy, overrides):
    s = load_scenario(
        find_scenario(scenario),
        ["duration.control_periods=6000", "record.every_periods=7", "record.chunk_rows=64", *overrides],
    )
    out = {}
    for mode in ("event", "fused"):
        r = simulate(s, strategy=strategy, mode=mode, out_dir=tmp_path / mode)
        assert r.summary["mode"] == mode
        out[mode] = (r, load_results(tmp_path / mode))
    return out


@pytest.mark.parametrize(("scenario", "strategy", "csi"), CASES)
def test_fused_and_event_modes_are_identical(tmp_path, scenario, strategy, csi):
    out = both_modes(tmp_path, scenario, strategy, CSI[csi])
    (re, e), (rf, f) = out["event"], out["fused"]
    for table in ("trace", "links", "link_summary"):
        pd.testing.assert_frame_equal(getattr(e, table), getattr(f, table), check_exact=True)
    assert len(e.trace) == 6000 // 7 + 1
    assert re.mean_throughput_bps == rf.mean_throughput_bps
    assert re.mean_planned_throughput_bps == rf.mean_planned_throughput_bps
    assert re.link_mean_rate_bps == rf.link_mean_rate_bps


def test_auto_picks_fused_for_builtins_and_says_why(tiny, tmp_path):
    r = simulate(tiny, out_dir=tmp_path)
    assert r.summary["mode"] == "fused" and "compiled kernel" in r.summary["mode_reason"]
    assert pd.read_parquet(tmp_path / "summary")["mode"].tolist() == ["fused"]


PLUGIN = textwrap.dedent('''
    import math
    from relaysim.compiled import kernel
    from relaysim.strategy import Decision, FusedDecide, InfoBuffer

    class PythonOnly:
        """Fly east."""
        name = "python-only"
        def reset(self, ctx):
            pass
        def decide(self, obs):
            return Decision((1.0, 0.0))

    @kernel
    def nan_after_5s(t_s, relay_xy, heading, node_xy, csi, csi_time, rates, psi, prev, params, info):
        info[0] = t_s
        return (math.nan, 1.0) if t_s >= 5.0 else (1.0, 0.0)

    class NanLater:
        name = "nan-later"
        def reset(self, ctx):
            self.info = InfoBuffer(("t",))
        def decide(self, obs):
            dx, dy = nan_after_5s(obs.time_s, obs.relay_xy, obs.heading, obs.node_xy, obs.csi,
                                  obs.csi_time_s, obs.rates_bps, obs.throughput_bps,
                                  obs.prev_throughput_bps, self.info.array, self.info.array)
            return Decision((dx, dy), self.info)
        def fused(self):
            return FusedDecide(nan_after_5s, self.info.array, self.info)
''')


@pytest.fixture
def plugin(tmp_path, monkeypatch):
    (tmp_path / "fused_plugins.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    return "fused_plugins"


def test_python_plugins_run_in_event_mode(tiny, tmp_path, plugin):
    r = simulate(tiny, strategy=f"{plugin}:PythonOnly", out_dir=tmp_path / "a")
    assert r.summary["mode"] == "event" and "no compiled kernel" in r.summary["mode_reason"]
    with pytest.raises(ScenarioError, match="fused mode is not possible: strategy .* has no compiled kernel"):
        simulate(tiny, strategy=f"{plugin}:PythonOnly", mode="fused", out_dir=tmp_path / "b")


def test_csi_between_ticks_runs_fused(tiny_dict, tmp_path):
    from relaysim.scenario import scenario_from_dict

    tiny_dict["csi"] = {"period_s": 0.015, "allow_unaligned_period": True}
    r = simulate(scenario_from_dict(tiny_dict), out_dir=tmp_path)
    assert r.summary["mode"] == "fused" and "compiled kernel" in r.summary["mode_reason"]


def test_a_bad_compiled_decision_fails_the_same_way_in_both_modes(tiny, tmp_path, plugin):
    messages, kept = [], []
    for mode in ("event", "fused"):
        with pytest.raises(StrategyRuntimeError) as info:
            simulate(tiny, strategy=f"{plugin}:NanLater", mode=mode, out_dir=tmp_path / mode)
        messages.append(str(info.value))
        part = tmp_path / mode / "trace" / "scenario=tiny" / f"strategy={plugin}.NanLater" / "seed=3"
        kept.append(pd.read_parquet(part).sort_values("tick").reset_index(drop=True))
    assert messages[0] == messages[1]
    assert "control period 500" in messages[0] and "invalid heading (nan, 1.0)" in messages[0]
    pd.testing.assert_frame_equal(kept[0], kept[1])
    assert kept[0].tick.max() == 490 and np.isclose(kept[0].info_t.iloc[-1], 4.9)
