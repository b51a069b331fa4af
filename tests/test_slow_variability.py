"""A tabulated model's slow time variability (relaysim.channel.SlowVariability): a stationary
Gauss-Markov process that takes a new value every step and holds it in between, the same
whatever blocks it is drawn in, and a world that holds it for the scenario's step."""

import math

import numpy as np
import pytest

from relaysim.channel import SlowVariability
from relaysim.engine.world import World
from relaysim.loading import load_scenario

from .conftest import ROOT
from .test_channel_models import HERE, Spread


def per_period(v: SlowVariability, sizes) -> np.ndarray:
    out, k = [], 0
    for n in sizes:
        u, counts = v.steps(k, n)
        assert counts.sum() == n and (counts > 0).all()
        out.append(np.repeat(u, counts))
        k += n
    return np.concatenate(out)


def test_each_step_is_held_and_the_blocks_do_not_matter():
    rho, hold = math.exp(-1.0 / 300.0), 100
    whole = per_period(SlowVariability(np.random.default_rng(5), rho, hold), [1000] * 5)
    ragged = per_period(
        SlowVariability(np.random.default_rng(5), rho, hold), [1, 99, 100, 250, 50, 3000, 1500]
    )
    np.testing.assert_array_equal(whole, ragged)
    steps = whole.reshape(50, hold)
    assert (steps == steps[:, :1]).all()  # one value a step
    assert np.unique(steps[:, 0]).size == 50  # and a new one each step
    assert steps[0, 0] == np.random.default_rng(5).standard_normal()  # step 0: the stationary draw


def test_steps_are_a_stationary_gauss_markov_process():
    # AR(1) with rho 0.9 over 200,000 steps: about 10,500 independent values, so the mean is within
    # 0.01 (one standard error), the standard deviation within 0.014 and the lag-1 correlation
    # within 0.001 of 0, 1 and rho.
    rho = 0.9
    u, counts = SlowVariability(np.random.default_rng(1), rho, 10).steps(0, 10 * 200_000)
    assert u.size == 200_000 and (counts == 10).all()
    assert abs(u.mean()) < 0.05
    assert abs(u.std() - 1.0) < 0.05
    assert np.corrcoef(u[:-1], u[1:])[0, 1] == pytest.approx(rho, abs=0.005)


def test_blocks_out_of_order_are_refused():
    v = SlowVariability(np.random.default_rng(1), 0.5, 10)
    v.steps(0, 100)
    with pytest.raises(RuntimeError, match="out of order"):
        v.steps(500, 100)


@pytest.mark.parametrize("step_s, hold", [(1.0, 100), (0.01, 1), (0.25, 25)])
def test_the_world_holds_each_value_for_the_scenarios_step(step_s, hold):
    s = load_scenario(
        ROOT / "scenarios" / "paper-s2.yaml",
        [
            f"channel.model={HERE}:Spread",
            f"channel.variability_step_s={step_s}",
            "channel.variability_time_s=20",
        ],
        imports={f"{HERE}:Spread"},
    )
    w = World(s)
    n = w.n_links
    positions = w.draw_block(0, 1000).fade[:, n:]  # the table positions after the fading
    assert positions.shape == (1000, n)
    runs = positions.reshape(1000 // hold, hold, n)
    assert (runs == runs[:, :1]).all()  # one value a step
    # and a new one each step, unless both fall beyond the table's 10 % or 90 % (clamped there)
    first, last = 0.0, len(Spread.percentages) - 1.0
    steps = runs[:, 0]
    inside = (steps[1:] > first) & (steps[1:] < last) & (steps[:-1] > first) & (steps[:-1] < last)
    assert inside.sum() > steps.shape[0] // 4
    assert (np.diff(steps, axis=0)[inside] != 0).all()
