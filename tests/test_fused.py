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


def both_modes(tmp_path, scenario, strategy, overrides, base=("duration.control_periods=6000",
               "record.every_periods=7", "record.chunk_rows=64")):  # fmt: skip
    s = load_scenario(find_scenario(scenario), [*base, *overrides])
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


#: Summary keys that differ between the modes by design: timing, the mode itself, and the
#: run's identity (``run_id`` and the ``*_hash`` keys may hash the scenario document, whose
#: ``mode`` field is the run's mode).
PER_MODE = {"wall_s", "us_per_period", "mode", "mode_reason", "run_id"}


def assert_identical(out) -> None:
    """Every column of every row of every table, and every summary value, bit for bit."""
    (re, e), (rf, f) = out["event"], out["fused"]
    for table in ("trace", "links", "link_summary"):
        pd.testing.assert_frame_equal(getattr(e, table), getattr(f, table), check_exact=True)
    se, sf = ({k: v for k, v in r.summary.items() if k not in PER_MODE and not k.endswith("_hash")}
              for r in (re, rf))  # fmt: skip
    assert se.keys() == sf.keys()
    for key, value in se.items():
        same = (
            np.float64(value).tobytes() == np.float64(sf[key]).tobytes()
            if isinstance(value, float)
            else (value == sf[key])
        )
        assert same, (key, value, sf[key])


# The relay lost part-way through a recording interval: paper scenario 2 on a winter night with a
# 1 Wh battery, 10 m above its floor (15 km). By hand (docs/model.md, "Energy"): level flight at
# 25 m/s and rho(15 km) = 0.195 kg/m^3 draws about 960 W, so the battery (3420 J it can give)
# empties after ~3.6 s; then it glides, sinking P_drag / W = ~0.95 m/s, and falls below the floor
# ~10.6 s later: lost at ~14.2 s, period ~141, recorded although 141 is no multiple of 7.
LOST = ["energy={}", "site.latitude_deg=40", "site.longitude_deg=0", "start_utc=2026-12-21T00:00:00Z",
        "energy.battery.capacity_wh=1", "relay.altitude_m=15010", "control_period_s=0.1"]  # fmt: skip
LOST_BASE = ("duration.control_periods=3000", "record.every_periods=7", "record.chunk_rows=16")


@pytest.mark.parametrize("strategy", ["fixed", "capf", "capf-game", "capf-solar", "static-best"])
def test_the_lost_relays_row_is_identical_in_both_modes(tmp_path, strategy):
    out = both_modes(tmp_path, "paper-s2", strategy, LOST, LOST_BASE)
    assert_identical(out)
    r, res = out["event"]
    assert r.summary["relay_lost"]
    flown = r.summary["periods"]
    assert 120 <= flown <= 300  # lost within a minute, as worked out above (capf-solar slows down)
    trace = res.trace
    last = int(trace.tick.iloc[-1])
    assert last == flown - 1 and last % 7 != 0  # the lost period, recorded out of turn
    assert len(trace) == (last - 1) // 7 + 2
    info = [c for c in trace.columns if c.startswith("info_")]
    assert info and trace[info].iloc[-1].notna().any()  # the lost period's own decision's values
    if strategy == "fixed":
        # Its info is the radial error at the position the period started from, which the row
        # records: r - R about the default centre (the relay's start, (150 km, 0)), R = 5 km.
        radial = np.hypot(trace.relay_x_m - 150_000.0, trace.relay_y_m) - 5_000.0
        np.testing.assert_allclose(trace.info_radial_error_m, radial, rtol=0, atol=1e-6)


# In wind (issue 17): a mean, gusts on a grid coarser than the period and an estimation error the
# strategy sees; with the CSI's latency, loss and error; with the energy model on a profile over
# altitude; with CSI instants between ticks (the relay part-way along a drifting period).
WIND = "wind={mean_mps: [-8.0, 5.0], gusts: {sigma_mps: 3.0, time_scale_s: 20.0, step_s: 0.05}, " \
       "estimate_error: {sigma_mps: 1.0, time_scale_s: 60.0, step_s: 0.1}}"  # fmt: skip
WIND_CASES = {
    "wind, latency, loss, error": [WIND, "csi.latency_s=0.05", "csi.loss_probability=0.3", "csi.error_db=2"],
    "wind above airspeed": ["wind={mean_mps: [-30.0, 0.0], gusts: {sigma_mps: 2.0, time_scale_s: 5.0}}"],
    "wind, csi between ticks": [WIND, "csi.period_s=0.025", "csi.allow_unaligned_period=true",
                                "csi.latency_s=0.012"],
    "wind profile, energy on, latency": [
        *LOST[:4], "csi.latency_s=0.03",
        "wind={profile: [{altitude_m: 15000, mean_mps: [2.0, 0.0]}, "
        "{altitude_m: 25000, mean_mps: [-22.0, 6.0]}], "
        "gusts: {sigma_mps: 2.0, time_scale_s: 30.0}, estimate_error: {sigma_mps: 0.5, time_scale_s: 10.0}}",
    ],
}  # fmt: skip


@pytest.mark.parametrize("case", list(WIND_CASES))
@pytest.mark.parametrize("strategy", ["fixed", "capf", "capf-game", "capf-solar"])
def test_fused_and_event_modes_are_identical_in_wind(tmp_path, strategy, case):
    if strategy == "capf-solar" and "energy" not in case:
        pytest.skip("capf-solar flies with the energy model on")
    base = ("duration.control_periods=20000", "record.every_periods=7", "record.chunk_rows=256")
    out = both_modes(tmp_path, "paper-s2", strategy, WIND_CASES[case], base)
    assert_identical(out)
    r, res = out["event"]
    assert "ground_speed_mps" in res.trace.columns and "mean_ground_speed_mps" in r.summary
    assert r.summary["relay_blown_away"] is (case == "wind above airspeed")


@pytest.mark.parametrize(
    "overrides",
    [
        ["csi.latency_s=1"],  # the first report arrives after the run's 50 periods
        [*LOST, "csi.latency_s=30", "duration.control_periods=3000"],  # lost at ~14 s, before it
    ],
    ids=["latency longer than the run", "lost before the first report"],
)
@pytest.mark.parametrize("strategy", ["fixed", "capf"])
def test_a_strategy_that_never_decides_records_no_info_columns_in_either_mode(tmp_path, strategy, overrides):
    base = ("duration.control_periods=50", "record.every_periods=7", "record.chunk_rows=16")
    out = both_modes(tmp_path, "paper-s2", strategy, overrides, base)
    assert_identical(out)
    for mode in ("event", "fused"):
        r, res = out[mode]
        assert not [c for c in res.trace.columns if c.startswith("info_")], mode
        last = r.summary["periods"] - 1
        assert res.trace.tick.tolist()[:-1] == list(range(0, last, 7))


@pytest.mark.parametrize("strategy", ["fixed", "capf", "capf-game"])
def test_a_run_that_ends_between_recorded_periods_is_identical_in_both_modes(tmp_path, strategy):
    # 1003 periods recorded every 13: the last recorded period is 1001 (= 13 x 77), the last
    # flown 1002; parts of 16 rows; delayed and lost reports.
    base = ("duration.control_periods=1003", "record.every_periods=13", "record.chunk_rows=16")
    out = both_modes(tmp_path, "paper-s2", strategy, ["csi.latency_s=0.05", "csi.loss_probability=0.3"], base)
    assert_identical(out)
    trace = out["event"][1].trace
    assert trace.tick.tolist() == list(range(0, 1003, 13)) and trace.tick.iloc[-1] == 1001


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


def test_an_invalid_first_decision_keeps_the_same_columns_in_both_modes(tiny_dict, tmp_path, plugin):
    # The first report arrives after 6 s, when the kernel already returns nan: the first decision
    # (period 600) is invalid. Event mode learnt the info keys from it, so fused mode must show
    # them too (NaN: no decision was recorded).
    from relaysim.scenario import scenario_from_dict

    tiny_dict["csi"] = {"latency_s": 6.0}
    s = scenario_from_dict(tiny_dict)
    messages, kept = [], []
    for mode in ("event", "fused"):
        with pytest.raises(StrategyRuntimeError) as info:
            simulate(s, strategy=f"{plugin}:NanLater", mode=mode, out_dir=tmp_path / mode)
        messages.append(str(info.value))
        part = tmp_path / mode / "trace" / "scenario=tiny" / f"strategy={plugin}.NanLater" / "seed=3"
        kept.append(pd.read_parquet(part).sort_values("tick").reset_index(drop=True))
    assert messages[0] == messages[1] and "control period 600" in messages[0]
    pd.testing.assert_frame_equal(kept[0], kept[1])
    assert kept[0].tick.tolist() == list(range(0, 600, 10)) and kept[0].info_t.isna().all()
