"""A period whose wind cannot have changed skips computing it (relaysim.wind.wind_held: inside the
window its samples hold in), and the wind's speed is computed again only when the wind changes
(WindSlot.SPEED, read by drift).
Values by hand: a 3-4-5 wind; tests/test_wind_engine.py checks whole runs in wind."""

from __future__ import annotations

import math

import numpy as np

from relaysim.layout import OwnField, RelaySlot, WindSlot
from relaysim.wind import NO_STEP_US, drift, new_wind_state, sample_window, wind_held, wind_now, wind_seen

DT = 0.01
STEADY = np.zeros(1), np.array([[[0.0, 3.0, 4.0]]])  # (3, 4) m/s at every altitude, at all times
GUST = np.array([[0.0, 0.0], [1.0, 0.0]])  # absolute samples 10 and 11 of a block from 10
NO_ERR = np.zeros((1, 2))


def _own() -> np.ndarray:
    return np.zeros(len(OwnField))


def test_a_new_state_holds_nothing():
    w = new_wind_state(DT, steady=True)
    assert w[WindSlot.STEADY] == 1.0 and w[WindSlot.SPEED] == 0.0  # the wind (0, 0)
    assert not wind_held(w, 20_000.0, 0)  # no wind made yet (an empty window)
    assert new_wind_state(DT)[WindSlot.STEADY] == 0.0


def test_sample_windows_by_hand():
    # Samples every 1 s (1e6 us): t = 2.5 s is sample 2, held in [2 s, 3 s).
    assert sample_window(2_500_000, 1_000_000) == (2, 2_000_000, 3_000_000)
    assert sample_window(3_000_000, 1_000_000) == (3, 3_000_000, 4_000_000)  # a boundary opens the next
    assert sample_window(987_654_321, NO_STEP_US) == (0, 0, NO_STEP_US)  # not drawn: sample 0 for ever


def _made(w, own, t_us, z, gust_step_us=1_000_000, err_step_us=NO_STEP_US):
    """What before_decision does when the wind is not held: the samples at t_us, their window."""
    g, g0, g1 = sample_window(t_us, gust_step_us)
    r, r0, r1 = sample_window(t_us, err_step_us)
    gust = np.array([[0.0, 0.0]] * 10 + [[0.0, 0.0], [1.0, 0.0]])  # absolute samples 0 .. 11
    wind_now(w, *STEADY, gust, g, NO_ERR, r, t_us / 1e6, z, own)
    w[WindSlot.FROM_US], w[WindSlot.UNTIL_US] = max(g0, r0), min(g1, r1)


def test_held_only_for_the_same_altitude_and_inside_the_window():
    w, own = new_wind_state(DT, steady=True), _own()
    _made(w, own, 10_250_000, 20_000.0)  # gust sample 10, held in [10 s, 11 s)
    assert (w[WindSlot.E], w[WindSlot.N], w[WindSlot.SPEED]) == (3.0, 4.0, 5.0)
    assert (own[OwnField.wind_east_mps], own[OwnField.wind_north_mps]) == (3.0, 4.0)
    assert (w[WindSlot.FROM_US], w[WindSlot.UNTIL_US]) == (10_000_000, 11_000_000)
    assert wind_held(w, 20_000.0, 10_000_000) and wind_held(w, 20_000.0, 10_990_000)
    assert not wind_held(w, 20_000.5, 10_500_000)  # another altitude
    assert not wind_held(w, 20_000.0, 11_000_000)  # the next gust sample
    assert not wind_held(w, 20_000.0, 9_990_000)  # the previous one
    _made(w, own, 11_000_000, 20_000.0)
    assert (w[WindSlot.E], w[WindSlot.N]) == (4.0, 4.0)  # sample 11: +1 m/s east
    w[WindSlot.STEADY] = 0.0  # a mean that varies in time is never held
    assert not wind_held(w, 20_000.0, 11_000_000)


def test_the_window_is_where_both_samples_hold():
    # Gusts every 1 s, estimate errors every 0.4 s: at t = 10.5 s the error sample 26 holds in
    # [10.4 s, 10.8 s), inside the gust's [10 s, 11 s).
    g, g0, g1 = sample_window(10_500_000, 1_000_000)
    r, r0, r1 = sample_window(10_500_000, 400_000)
    assert (g, r) == (10, 26) and (max(g0, r0), min(g1, r1)) == (10_400_000, 10_800_000)


def test_a_held_wind_is_what_the_strategy_sees():
    w, own = new_wind_state(DT, steady=True), _own()
    wind_now(w, *STEADY, GUST, 0, np.array([[0.5, -0.5]]), 0, 0.0, 0.0, own)
    own[:] = 0.0
    wind_seen(w, own)
    assert (own[OwnField.wind_east_mps], own[OwnField.wind_north_mps]) == (3.5, 3.5)


def test_speed_follows_the_wind_and_drift_counts_time_over_the_airspeed():
    w, own = new_wind_state(DT, steady=True), _own()
    relay = np.zeros(len(RelaySlot))
    wind_now(w, *STEADY, GUST, 0, NO_ERR, 0, 0.0, 0.0, own)
    drift(relay, w, 5.0)  # |w| = 5 is at least an airspeed of 5: the period counts
    assert w[WindSlot.T_OVER] == DT
    drift(relay, w, 5.000001)
    assert w[WindSlot.T_OVER] == DT
    wind_now(w, *STEADY, GUST, 1, NO_ERR, 0, DT, 0.0, own)  # gust +1 m/s east: (4, 4)
    assert w[WindSlot.SPEED] == math.hypot(4.0, 4.0)
    drift(relay, w, 5.6)  # 4 sqrt(2) = 5.657 >= 5.6
    assert w[WindSlot.T_OVER] == 2 * DT
    # the air carried the relay (3, 4) Tc twice, then (4, 4) Tc
    assert relay[RelaySlot.X] == 3.0 * DT + 3.0 * DT + 4.0 * DT
    assert relay[RelaySlot.Y] == 4.0 * DT + 4.0 * DT + 4.0 * DT
