"""Planners that think slowly and fly fast: a kernel every period and a Python replan step on a
schedule (relaysim.strategy.KernelStrategy.replan), the same in both modes."""

import numpy as np
import pandas as pd
import pytest

from relaysim.compiled import kernel
from relaysim.engine.run import simulate_with
from relaysim.errors import RelaysimError
from relaysim.results import load_results
from relaysim.strategy import KernelStrategy
from relaysim.testing import check_strategy


@kernel
def toward(t_s, relay_xy, heading, node_xy, links, own, params, info, command):
    """Fly towards the point in params[1:3]; info: how many replans there were, and the last's tick."""
    info[0], info[1] = params[0], params[3]
    return params[1] - relay_xy[0], params[2] - relay_xy[1]


class Planner(KernelStrategy):
    """Every 70 periods: aim at mission UAV 1's reported position, shifted by the tick (so that
    a replan at another tick, or a missed one, shows in the flight)."""

    name = "replan-test"
    kernel = toward
    info_keys = ("plans", "planned_at")

    def __init__(self, every: int = 70):
        self.replan_every_periods = every

    def setup(self, ctx):
        return np.array([0.0, 0.0, 0.0, -1.0])

    def replan(self, obs):
        p = self.params
        p[0] += 1
        p[1], p[2] = obs.node_xy[1, 0] + 10.0 * obs.tick, obs.node_xy[1, 1]
        p[3] = obs.tick


def _run(s, strategy, mode, tmp_path):
    out = tmp_path / mode
    simulate_with(strategy, s.model_copy(update={"mode": mode}), out_dir=out)
    return load_results(out).trace.sort_values("tick").reset_index(drop=True)


def _scenario(tiny_dict, *sets):
    from relaysim.scenario import apply_override, scenario_from_dict

    for item in ("record.every_periods=1", "duration.control_periods=1000", *sets):
        apply_override(tiny_dict, item)
    return scenario_from_dict(tiny_dict)


@pytest.mark.parametrize(
    "sets",
    [(), ("csi.latency_s=0.05", "csi.loss_probability=0.3", "csi.error_db=2")],
    ids=["perfect CSI", "latency, loss, error"],
)
def test_both_modes_replan_at_the_same_periods_and_fly_the_same(tiny_dict, tmp_path, sets):
    s = _scenario(tiny_dict, *sets)
    event, fused = _run(s, Planner(), "event", tmp_path), _run(s, Planner(), "fused", tmp_path)
    pd.testing.assert_frame_equal(event, fused, check_exact=True)
    # The schedule by hand: the first decision, then every 70 periods after the previous replan.
    decided = event[event.info_plans.notna()]
    first = int(decided.tick.iloc[0])
    expected_last = first + 70 * ((999 - first) // 70)
    assert decided.info_plans.iloc[-1] == (999 - first) // 70 + 1
    assert decided.info_planned_at.iloc[-1] == expected_last
    # Between replans the kernel flies with what the latest replan left (planned_at holds).
    held = decided[(decided.tick > first) & (decided.tick < first + 70)]
    assert (held.info_planned_at == first).all() and len(held) == 69


def test_without_a_replan_step_nothing_changes(tiny_dict, tmp_path):
    class Never(Planner):
        name = "never-replans"

        def __init__(self):
            self.replan_every_periods = None

    s = _scenario(tiny_dict)
    t = _run(s, Never(), "fused", tmp_path)
    assert (t.info_plans.dropna() == 0.0).all()  # setup's params, never replanned


def test_replan_is_checked_by_the_conformance_kit():
    check_strategy(Planner)


class Rebinds(Planner):
    name = "rebinds-params"

    def replan(self, obs):
        self._params = np.zeros(4)


class Raises(Planner):
    name = "replan-raises"

    def replan(self, obs):
        raise ZeroDivisionError("no plan")


@pytest.mark.parametrize("mode", ["event", "fused"])
@pytest.mark.parametrize(
    ("strategy", "says"), [(Rebinds, "rebound params"), (Raises, "ZeroDivisionError: no plan")]
)
def test_a_broken_replan_ends_the_run_in_one_line(tiny_dict, tmp_path, mode, strategy, says):
    s = _scenario(tiny_dict)
    with pytest.raises(RelaysimError) as err:
        _run(s, strategy(), mode, tmp_path)
    assert says in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("every", [0, -3, 2.5, True])
def test_a_bad_interval_is_refused(tiny_dict, tmp_path, every):
    s = _scenario(tiny_dict)
    with pytest.raises((RelaysimError, ValueError), match="replan_every"):
        _run(s, Planner(every), "fused", tmp_path)
