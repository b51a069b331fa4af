"""CAPF (Algorithm 1) and CAPF+game (eq. 14) against hand-computed cases."""

import math

import numpy as np
import pytest

from relaysim_strategies.capf import (
    RULE_ANGLE_KEEP,
    RULE_ANGLE_TURN,
    RULE_NO_FORCE,
    RULE_THROUGHPUT_FELL,
    Capf,
    capf_rule,
    included_angle,
    synthetic_force,
)
from relaysim_strategies.capf_game import CapfGame, game_weights


def test_synthetic_force_by_hand_eq8():
    # Relay at (100, 0); GS at the origin, h0 = 2; UAV at (100, 100), h1 = 4; w = (1, 1).
    # eq. 8: x = -w0 x0 / (h0 |R0|) + w1 (x1 - x0) / (h1 d1) = -100/(2*100) + 0 = -0.5
    #        y = -w0 y0 / (h0 |R0|) + w1 (y1 - y0) / (h1 d1) = 0 + 100/(4*100) = 0.25
    xy = np.array([[0.0, 0.0], [100.0, 100.0]])
    fx, fy = synthetic_force(100.0, 0.0, xy, np.array([2.0, 4.0]), np.array([1.0, 1.0]))
    assert (fx, fy) == pytest.approx((-0.5, 0.25))


def test_weights_scale_the_pulls():
    xy = np.array([[0.0, 0.0], [100.0, 100.0]])
    fx, fy = synthetic_force(100.0, 0.0, xy, np.array([2.0, 4.0]), np.array([0.5, 3.0]))
    assert (fx, fy) == pytest.approx((-0.25, 0.75))


def test_weaker_channel_pulls_harder():
    # Two nodes at the same distance on opposite sides: the one with lower CSI wins (eq. 6).
    xy = np.array([[-10.0, 0.0], [10.0, 0.0]])
    fx, _ = synthetic_force(0.0, 0.0, xy, np.array([1.0, 5.0]), np.ones(2))
    assert fx == pytest.approx(-1.0 + 0.2)


def test_node_directly_below_contributes_nothing():
    xy = np.array([[0.0, 0.0], [5.0, 0.0]])
    assert synthetic_force(0.0, 0.0, xy, np.ones(2), np.ones(2)) == pytest.approx((1.0, 0.0))


def test_included_angle_eq11():
    assert included_angle(1.0, 0.0, 0.0, 3.0) == pytest.approx(math.pi / 2)
    assert included_angle(1.0, 0.0, -2.0, 0.0) == pytest.approx(math.pi)
    assert included_angle(1.0, 0.0, 5.0, 5.0) == pytest.approx(math.pi / 4)


def test_throughput_fell_follows_the_force():
    dx, dy, _, rule = capf_rule(1.0, 0.0, 0.0, 2.0, psi=5.0, prev_psi=6.0, delta_min=3.0, inclusive=True)
    assert (dx, dy, rule) == (0.0, 2.0, RULE_THROUGHPUT_FELL)


def test_throughput_held_uses_the_angle_rule():
    # delta = 90 deg > delta_min = 10 deg: turn to f_sum.
    d = capf_rule(1.0, 0.0, 0.0, 2.0, 5.0, 5.0, math.radians(10), True)
    assert d[3] == RULE_ANGLE_TURN and d[:2] == (0.0, 2.0)
    # delta = 5.71 deg < 10 deg: keep the heading.
    d = capf_rule(1.0, 0.0, 1.0, 0.1, 5.0, 4.0, math.radians(10), True)
    assert d[3] == RULE_ANGLE_KEEP and d[:2] == (1.0, 0.0)


def test_equal_angle_depends_on_the_rule():
    delta = included_angle(1.0, 0.0, 1.0, 1.0)
    assert capf_rule(1.0, 0.0, 1.0, 1.0, 5.0, 5.0, delta, True)[3] == RULE_ANGLE_TURN
    assert capf_rule(1.0, 0.0, 1.0, 1.0, 5.0, 5.0, delta, False)[3] == RULE_ANGLE_KEEP


def test_first_period_has_no_previous_throughput():
    d = capf_rule(1.0, 0.0, 0.0, 1.0, 5.0, math.nan, 0.1, True)
    assert d[3] == RULE_ANGLE_TURN


def test_cancelled_forces_keep_the_heading():
    assert capf_rule(0.0, 1.0, 0.0, 0.0, 1.0, 2.0, 0.1, True)[::3] == (0.0, RULE_NO_FORCE)


def test_parameters_are_validated():
    with pytest.raises(ValueError, match="angle_rule"):
        Capf(angle_rule="=>")
    with pytest.raises(ValueError, match="delta_min_deg"):
        Capf(delta_min_deg=-1)
    with pytest.raises(ValueError, match="max_weight"):
        CapfGame(max_weight=0.5)


def test_game_weights_eq14_by_hand():
    # ln(C/h): ln(2/4) < ln(3/2) > ln(1/1): I = 1 (C/h = 1.5).
    # w_i = (h_i C_I) / (h_I C_i): w0 = 4*3/(2*2) = 3, w1 = 1, w2 = 1*3/(2*1) = 1.5
    w = np.empty(3)
    best = game_weights(np.array([4.0, 2.0, 1.0]), np.array([2.0, 3.0, 1.0]), 1e6, w)
    assert best == 1
    np.testing.assert_allclose(w, [3.0, 1.0, 1.5])


def test_game_weights_guards():
    w = np.empty(3)
    game_weights(np.array([1.0, 2.0, 3.0]), np.array([1.0, 0.0, 2.0]), 50.0, w)
    np.testing.assert_allclose(w, [1.0, 50.0, 1.5])  # zero rate: max_weight
    game_weights(np.array([1.0, 2.0, 3.0]), np.zeros(3), 50.0, w)
    np.testing.assert_allclose(w, [1.0, 1.0, 1.0])  # nothing to go on: equal weights
