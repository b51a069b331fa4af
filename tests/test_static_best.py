"""static-best: the oracle reaches it and nobody else; its centre is the best static one."""

import math
import textwrap

import numpy as np
import pandas as pd
import pytest

from relaysim import registry
from relaysim.engine import simulate
from relaysim.engine.run import make_context
from relaysim.scenario import scenario_from_dict
from relaysim.testing import check_strategy

ONE_UAV = {
    "name": "one-uav",
    "seed": 2,
    "strategy": "static-best",
    "duration": {"control_periods": 40000},
    "relay": {"start_xy_m": [150000.0, 0.0]},
    "rates": "table1",
    "record": {"every_periods": 100},
    "mission_uavs": [
        {
            "id": "m1",
            "altitude_m": 5000,
            "path": {"kind": "circle", "center_xy_m": [380000, 0], "radius_m": 20000, "speed_mps": 80},
        }
    ],
}

SNOOP = textwrap.dedent('''
    from relaysim.strategy import Decision

    class Snoop:
        """Fails if it is handed the oracle."""
        name = "snoop"
        wants_oracle = "yes"  # not True: no oracle
        def reset(self, ctx):
            if ctx.oracle is not None:
                raise RuntimeError("got the oracle")
        def decide(self, obs):
            return Decision((1.0, 0.0))
''')


def test_only_a_strategy_that_asks_gets_the_oracle(tiny, tmp_path, monkeypatch):
    assert make_context(tiny).oracle is None
    (tmp_path / "snoop_plugin.py").write_text(SNOOP)
    monkeypatch.syspath_prepend(str(tmp_path))
    r = simulate(tiny, strategy="snoop_plugin:Snoop", out_dir=tmp_path / "o")
    assert r.summary["oracle"] is False
    for name in registry.available():
        cls = registry.load(name)
        assert (getattr(cls, "wants_oracle", False) is True) == (name == "static-best")


def brute_force(s, objective: str, step_m: float = 2000.0):
    """J on a fine grid, computed here from the paper's formulas (not relaysim's channel)."""
    t = np.linspace(0, s.duration.control_periods * s.control_period_s, 41)  # static-best: every 10 s
    c = s.mission_uavs[0].path
    w = c.speed_mps / c.radius_m
    uav = np.stack(
        [c.center_xy_m[0] + c.radius_m * np.cos(w * t), c.center_xy_m[1] + c.radius_m * np.sin(w * t)], 1
    )
    xs, ys = np.arange(0, 420001, step_m), np.arange(-60000, 60001, step_m)
    q = np.stack(np.meshgrid(xs, ys, indexing="ij"), -1).reshape(-1, 2)
    h0 = 20000.0
    d_gs = np.sqrt((q**2).sum(1) + h0**2)[:, None].repeat(len(t), 1)
    d_uav = np.sqrt(((q[:, None, :] - uav[None]) ** 2).sum(-1) + (h0 - 5000) ** 2)

    def rate(d):
        snr = 7.84 * (100000.0 / d) ** 2
        r = np.select([snr >= 7.2, snr >= 3.6, snr >= 1.8], [4.0, 3.0, 2.0], 1.0)
        return np.where(d <= 300000.0, r, 0.0)

    c0, c1 = rate(d_gs), rate(d_uav)
    value = {"psi": c0 + c1, "flow": np.minimum(c0, c1), "fair": np.minimum(c0, c1)}[objective]
    j = value.mean(1)
    return float(j.max()), q[int(j.argmax())]


@pytest.mark.parametrize("objective", ["psi", "flow"])
def test_the_centre_is_the_best_static_one(objective):
    s = scenario_from_dict(ONE_UAV)
    strat = registry.create("static-best", {"objective": objective})
    strat.reset(make_context(s, oracle=True))
    best, _ = brute_force(s, objective)
    assert strat.predicted >= best - 1e-9  # at least the fine grid's best
    assert strat.predicted <= best + 0.05  # and not a value the formulas cannot reach
    if objective == "flow":
        assert strat.predicted <= 4.0  # flow is capped by the GS hop


def test_a_run_orbits_there_and_reports_it(tmp_path):
    s = scenario_from_dict(ONE_UAV)
    r = simulate(s, out_dir=tmp_path)
    summary = pd.read_parquet(tmp_path / "summary")
    assert summary.oracle.tolist() == [True]
    cx, cy = r.summary["strategy_center_x_m"], r.summary["strategy_center_y_m"]
    trace = pd.read_parquet(tmp_path / "trace").sort_values("tick")
    flown = math.hypot(trace.relay_x_m.iloc[-1] - 150000.0, trace.relay_y_m.iloc[-1])
    assert flown > 9000  # it left the start (25 m/s x 400 s = 10 km)
    toward = np.hypot(trace.relay_x_m - cx, trace.relay_y_m - cy)
    assert toward.iloc[-1] < toward.iloc[0]  # towards its centre
    assert r.summary["strategy_predicted_bps"] > 0


def test_static_best_honours_the_contract():
    check_strategy(registry.load("static-best"), {"grid": 11, "sample_every_s": 5.0})


def test_compare_against_the_oracle_baseline(tmp_path):
    from relaysim.experiment import compare

    s = scenario_from_dict({**ONE_UAV, "duration": {"control_periods": 20000}})
    table, _ = compare(s, ["static-best", "capf", "capf-game"], [1, 2], tmp_path, baseline="static-best")
    assert table.baseline.unique().tolist() == ["static-best"]
    assert table.set_index("strategy").loc["static-best"].gain_pct == 0.0
