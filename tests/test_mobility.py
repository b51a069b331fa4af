"""Paths are exact by arc length: known points at known times, constant speed, no drift."""

import math

import numpy as np
import pytest

from relaysim.mobility import Circle, Polyline, Stationary, rectangle


def test_circle_known_points():
    c = Circle((10.0, -5.0), radius_m=100.0, speed_mps=2 * math.pi)  # one lap per 100 s
    assert c.loop_period_s == pytest.approx(100.0)
    p = c.positions(np.array([0.0, 25.0, 50.0, 75.0]))
    np.testing.assert_allclose(p, [[110, -5], [10, 95], [-90, -5], [10, -105]], atol=1e-9)


def test_circle_clockwise_and_phase():
    c = Circle((0.0, 0.0), 100.0, 2 * math.pi, clockwise=True, start_phase=0.25)
    # phase 0.25 clockwise from east is south; a quarter lap later it is west.
    np.testing.assert_allclose(c.positions(np.array([0.0, 25.0])), [[0, -100], [-100, 0]], atol=1e-9)


def test_rectangle_corners_anticlockwise_and_clockwise():
    # 40 x 20 rectangle, perimeter 120 m at 1 m/s, starting at the south-west corner.
    ccw = rectangle((0.0, 0.0), (40.0, 20.0), 1.0)
    np.testing.assert_allclose(
        ccw.positions(np.array([0, 40, 60, 100, 120.0])),
        [[-20, -10], [20, -10], [20, 10], [-20, 10], [-20, -10]],
        atol=1e-9,
    )
    cw = rectangle((0.0, 0.0), (40.0, 20.0), 1.0, clockwise=True)
    np.testing.assert_allclose(
        cw.positions(np.array([0, 20, 60, 80.0])), [[-20, -10], [-20, 10], [20, 10], [20, -10]], atol=1e-9
    )
    np.testing.assert_allclose(cw.positions(np.array([10.0])), [[-20, 0]], atol=1e-9)


def test_rectangle_start_phase():
    r = rectangle((0.0, 0.0), (40.0, 20.0), 1.0, start_phase=0.5)  # 60 m along: NE corner
    np.testing.assert_allclose(r.positions(np.array([0.0])), [[20, 10]], atol=1e-9)


def test_polyline_constant_speed_by_arc_length():
    p = Polyline(((0.0, 0.0), (30.0, 40.0), (30.0, 0.0)), speed_mps=5.0)  # sides 50, 40, 30
    assert p.length_m == pytest.approx(120.0)
    t = np.linspace(0, 24, 2401)
    xy = p.positions(t)
    step = np.hypot(*np.diff(xy, axis=0).T)
    # Between samples the distance is speed * dt except across a corner, where it is shorter.
    assert step.max() == pytest.approx(5.0 * 0.01, rel=1e-9)
    np.testing.assert_allclose(p.positions(np.array([10.0])), [[30, 40]], atol=1e-9)


def test_no_drift_over_long_runs():
    r = rectangle((1000.0, 0.0), (60000.0, 41807.2), 80.0, clockwise=True)
    laps = 1000
    np.testing.assert_allclose(
        r.positions(np.array([laps * r.loop_period_s])), r.positions(np.array([0.0])), atol=1e-6
    )


def test_stationary():
    np.testing.assert_array_equal(Stationary((3.0, 4.0)).positions(np.zeros(3)), [[3, 4]] * 3)
