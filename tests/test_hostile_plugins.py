"""Plugins that cheat or crash: extreme headings fly, writes into the observation change
nothing, and any exception or exit from plugin code ends that run as failed in one line."""

import json
import math
import textwrap

import numpy as np
import pandas as pd
import pytest

from relaysim.engine import simulate
from relaysim.errors import StrategyLoadError, StrategyRuntimeError
from relaysim.kinematics import steer
from relaysim.results import load_results

from .conftest import run_cli

PLUGINS = textwrap.dedent('''
    import sys
    import numpy as np
    from relaysim.strategy import Decision, FusedDecide, InfoBuffer

    class Base:
        name = "base"
        def reset(self, ctx):
            pass
        def decide(self, obs):
            return Decision((1.0, 0.5))

    class Huge(Base):
        def decide(self, obs):
            return Decision((1e308, 1e308))

    class Tiny(Base):
        def decide(self, obs):
            return Decision((5e-324, 0.0))

    class Vandal(Base):
        """Writes into every array it is handed, then decides like Base."""
        def decide(self, obs):
            d = super().decide(obs)
            obs.relay_xy[0] = np.nan
            obs.relay_xy[1] += 1e5
            obs.heading[:] = 0.0
            obs.node_xy[:] = 0.0
            obs.csi[:] = 1e9
            obs.csi_time_s[:] = -1.0
            obs.rates_bps[:] = 99.0
            return d

    class ExitsInDecide(Base):
        def decide(self, obs):
            if obs.tick == 40:
                sys.exit(0)
            return Decision((1.0, 0.0))

    class ExitsInReset(Base):
        def reset(self, ctx):
            sys.exit(3)

    class RaisesInInit(Base):
        def __init__(self):
            raise RuntimeError("no licence")

    class FusedRaises(Base):
        def fused(self):
            raise KeyError("kernel")

    class FusedGarbage(Base):
        def fused(self):
            return 42

    class FusedBadInfo(Base):
        def fused(self):
            from relaysim.engine.decision import hold_heading
            return FusedDecide(hold_heading, np.zeros(0), {"a": 1.0})

    def info_class(value):
        class Info(Base):
            def decide(self, obs):
                return Decision((1.0, 0.0), {"x": value})
        return Info

    StringInfo = info_class("high")
    NoneInfo = info_class(None)
    ListInfo = info_class([1.0])
    ComplexInfo = info_class(1j)
    HugeInfo = info_class(10**400)
    BytesInfo = info_class(b"1")
    DictInfo = info_class({"a": 1})
    NumericStringInfo = info_class("1.5")
''')


@pytest.fixture
def plug(tmp_path, monkeypatch):
    (tmp_path / "hostile_plugins.py").write_text(PLUGINS)
    monkeypatch.syspath_prepend(str(tmp_path))
    return "hostile_plugins"


@pytest.mark.parametrize(("dx", "dy"), [(1e308, 1e308), (5e-324, 0.0), (-1e308, 5e-324), (1e-200, -1e-200)])
def test_steer_survives_extreme_headings(dx, dy):
    hx, hy = steer(0.0, 1.0, dx, dy, math.inf)
    norm = math.hypot(dx / max(abs(dx), abs(dy)), dy / max(abs(dx), abs(dy)))
    assert (hx, hy) == pytest.approx((dx / max(abs(dx), abs(dy)) / norm, dy / max(abs(dx), abs(dy)) / norm))
    assert math.hypot(hx, hy) == pytest.approx(1.0)


@pytest.mark.parametrize(("cls", "heading"), [("Huge", 45.0), ("Tiny", 0.0)])
def test_extreme_headings_fly(tiny_dict, tmp_path, plug, cls, heading):
    from relaysim.scenario import scenario_from_dict

    tiny_dict["relay"]["max_turn_rate_deg_s"] = None  # turn at once: the heading is the decision's
    simulate(scenario_from_dict(tiny_dict), strategy=f"{plug}:{cls}", out_dir=tmp_path)
    trace = load_results(tmp_path).trace.sort_values("tick")
    assert trace.heading_deg.iloc[-1] == pytest.approx(heading)
    moved = np.hypot(trace.relay_x_m.diff(), trace.relay_y_m.diff()).iloc[1:]
    assert np.allclose(moved, 25.0 * 0.01 * 10)  # cruise speed x period x recorded every 10


def test_writes_into_the_observation_change_nothing(tiny, tmp_path, plug):
    traces = []
    for cls in ("Base", "Vandal"):
        simulate(tiny, strategy=f"{plug}:{cls}", out_dir=tmp_path / cls)
        traces.append(load_results(tmp_path / cls).trace.drop(columns="strategy").sort_values("tick"))
    pd.testing.assert_frame_equal(traces[0].reset_index(drop=True), traces[1].reset_index(drop=True))
    assert not traces[1].isna().any().any()


@pytest.mark.parametrize(
    ("cls", "tick", "cause"),
    [("ExitsInDecide", 40, "SystemExit: 0"), ("ExitsInReset", 0, "reset() raised SystemExit: 3")],
)
def test_an_exit_in_plugin_code_fails_the_run_in_one_line(tiny, tiny_file, tmp_path, plug, cls, tick, cause):
    with pytest.raises(StrategyRuntimeError, match=f"control period {tick}") as info:
        simulate(tiny, strategy=f"{plug}:{cls}", out_dir=tmp_path / "api")
    assert cause in str(info.value)
    env = {**__import__("os").environ, "PYTHONPATH": str(tmp_path)}
    done = run_cli(
        "run", str(tiny_file), "--strategy", f"{plug}:{cls}", "--out", str(tmp_path / "cli"), env=env
    )
    assert done.returncode == 1 and done.stderr.strip().count("\n") == 0
    assert f"strategy '{plug}:{cls}' failed at control period {tick}" in done.stderr
    manifest = next((tmp_path / "cli").glob("runs/**/manifest.json"))
    assert json.loads(manifest.read_text())["status"] == "failed"


@pytest.mark.parametrize(
    "cls",
    [
        "StringInfo",
        "NoneInfo",
        "ListInfo",
        "ComplexInfo",
        "HugeInfo",
        "BytesInfo",
        "DictInfo",
        "NumericStringInfo",
    ],
)
def test_an_info_value_that_is_not_a_number_fails_in_one_line(tiny, tmp_path, plug, cls):
    with pytest.raises(StrategyRuntimeError) as info:
        simulate(tiny, strategy=f"{plug}:{cls}", out_dir=tmp_path)
    text = str(info.value)
    assert "Decision.info['x']" in text and "is not a number" in text and "\n" not in text


@pytest.mark.parametrize(
    ("cls", "message"),
    [
        ("RaisesInInit", "failed to build: RuntimeError: no licence"),
        ("FusedRaises", "fused() raised KeyError"),
        ("FusedGarbage", "fused() must return a relaysim FusedDecide, got int"),
        ("FusedBadInfo", "FusedDecide.info must be an InfoBuffer"),
    ],
)
def test_broken_construction_is_one_line(tiny, tmp_path, plug, cls, message):
    with pytest.raises(StrategyLoadError) as info:
        simulate(tiny, strategy=f"{plug}:{cls}", out_dir=tmp_path)
    assert message in str(info.value) and "\n" not in str(info.value)
