"""Turn-rate limit and heading update."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from relaysim.kinematics import steer, turn_rate_from_bank


def test_turn_rate_from_bank_by_hand():
    # omega = g tan(5 deg) / v = 9.80665 * 0.0874886635 / 25 = 0.034318 rad/s = 1.9663 deg/s
    assert math.degrees(turn_rate_from_bank(5.0, 25.0)) == pytest.approx(1.96634, abs=1e-4)


def test_unlimited_turns_at_once():
    assert steer(1.0, 0.0, -3.0, 4.0, math.inf) == pytest.approx((-0.6, 0.8))


def test_limited_turn_goes_the_short_way_by_the_limit():
    hx, hy = steer(1.0, 0.0, 0.0, -1.0, math.radians(2.0))  # desired is 90 deg to the right
    assert math.degrees(math.atan2(hy, hx)) == pytest.approx(-2.0)
    hx, hy = steer(1.0, 0.0, -1.0, 0.001, math.radians(2.0))  # almost behind, on the left
    assert math.degrees(math.atan2(hy, hx)) == pytest.approx(2.0)


angles = st.floats(-math.pi, math.pi, allow_nan=False)


@given(angles, angles, st.floats(1e-6, 0.5))
def test_steer_properties(a, b, limit):
    hx, hy = steer(math.cos(a), math.sin(a), math.cos(b), math.sin(b), limit)
    assert math.hypot(hx, hy) == pytest.approx(1.0, abs=1e-12)
    turned = abs(math.remainder(math.atan2(hy, hx) - a, 2 * math.pi))
    assert turned <= limit + 1e-9
    before = abs(math.remainder(b - a, 2 * math.pi))
    after = abs(math.remainder(b - math.atan2(hy, hx), 2 * math.pi))
    assert after <= before + 1e-9
    if before <= limit:
        assert after == pytest.approx(0.0, abs=1e-7)
