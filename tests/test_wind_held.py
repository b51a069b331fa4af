"""A period whose wind cannot have changed skips computing it (relaysim.wind.wind_held), and the
wind's speed is computed again only when the wind changes (WindSlot.SPEED, read by drift).
Values by hand: a 3-4-5 wind; tests/test_wind_engine.py checks whole runs in wind."""

from __future__ import annotations

import math

import numpy as np

from relaysim.layout import OwnField, RelaySlot, WindSlot
from relaysim.wind import drift, new_wind_state, wind_held, wind_now, wind_seen

DT = 0.01
STEADY = np.zeros(1), np.array([[[0.0, 3.0, 4.0]]])  # (3, 4) m/s at every altitude, at all times
GUST = np.array([[0.0, 0.0], [1.0, 0.0]])  # absolute samples 10 and 11 of a block from 10
NO_ERR = np.zeros((1, 2))


def _own() -> np.ndarray:
    return np.zeros(len(OwnField))


def test_a_new_state_holds_nothing():
    w = new_wind_state(DT, steady=True)
    assert w[WindSlot.STEADY] == 1.0 and w[WindSlot.SPEED] == 0.0  # the wind (0, 0)
    assert not wind_held(w, 20_000.0, 0, 0)  # no wind made yet (indices nan)
    assert new_wind_state(DT)[WindSlot.STEADY] == 0.0


def test_held_only_for_the_same_altitude_and_samples():
    w, own = new_wind_state(DT, steady=True), _own()
    wind_now(w, *STEADY, GUST, 0, 10, NO_ERR, 0, 0, 0.0, 20_000.0, own)
    assert (w[WindSlot.E], w[WindSlot.N], w[WindSlot.SPEED]) == (3.0, 4.0, 5.0)
    assert (own[OwnField.wind_east_mps], own[OwnField.wind_north_mps]) == (3.0, 4.0)
    assert wind_held(w, 20_000.0, 10, 0)
    assert not wind_held(w, 20_000.5, 10, 0)  # another altitude
    assert not wind_held(w, 20_000.0, 11, 0)  # the next gust sample
    assert not wind_held(w, 20_000.0, 10, 1)  # the next estimate-error sample
    w[WindSlot.STEADY] = 0.0  # a mean that varies in time is never held
    assert not wind_held(w, 20_000.0, 10, 0)


def test_a_held_wind_is_what_the_strategy_sees():
    w, own = new_wind_state(DT, steady=True), _own()
    wind_now(w, *STEADY, GUST, 0, 10, np.array([[0.5, -0.5]]), 0, 0, 0.0, 0.0, own)
    own[:] = 0.0
    wind_seen(w, own)
    assert (own[OwnField.wind_east_mps], own[OwnField.wind_north_mps]) == (3.5, 3.5)


def test_speed_follows_the_wind_and_drift_counts_time_over_the_airspeed():
    w, own = new_wind_state(DT, steady=True), _own()
    relay = np.zeros(len(RelaySlot))
    wind_now(w, *STEADY, GUST, 0, 10, NO_ERR, 0, 0, 0.0, 0.0, own)
    drift(relay, w, 5.0)  # |w| = 5 is at least an airspeed of 5: the period counts
    assert w[WindSlot.T_OVER] == DT
    drift(relay, w, 5.000001)
    assert w[WindSlot.T_OVER] == DT
    wind_now(w, *STEADY, GUST, 1, 11, NO_ERR, 0, 0, DT, 0.0, own)  # gust +1 m/s east: (4, 4)
    assert w[WindSlot.SPEED] == math.hypot(4.0, 4.0)
    drift(relay, w, 5.6)  # 4 sqrt(2) = 5.657 >= 5.6
    assert w[WindSlot.T_OVER] == 2 * DT
    # the air carried the relay (3, 4) Tc twice, then (4, 4) Tc
    assert relay[RelaySlot.X] == 3.0 * DT + 3.0 * DT + 4.0 * DT
    assert relay[RelaySlot.Y] == 4.0 * DT + 4.0 * DT + 4.0 * DT
