"""The learning agent's observation vector (relaysim.agent) is declared by part
(relaysim.layout.ObsPart): on a hand-made geometry every named part holds the values worked out
by hand, at the offsets the documented order gives (a trained policy depends on both)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from relaysim import energy as E
from relaysim.agent import (
    Interface,
    observation_bounds,
    observation_names,
    observation_parts,
    observation_size,
)
from relaysim.channel import ChannelModel
from relaysim.layout import N_OWN, EnergyConst, ObsEnergy, ObsPart, OwnField, obs_at
from relaysim.rates import RateTable

D_M = 10_000.0  # the range limit: positions are divided by it


def _ctx(energy_on: bool) -> SimpleNamespace:
    """What Interface reads of a StrategyContext: three links (the GS first), D = 10 km, rates up
    to 4 bit/s; with energy, a band of 10-20 km, 40 m/s at most, panels of 2734 W at 1367 W/m2
    (K_PANEL 2), motors of 900 W and loads of 100 W."""
    energy = None
    if energy_on:
        c = np.zeros(len(EnergyConst))
        c[E.K_PANEL], c[E.P_LOADS] = 2.0, 100.0
        air = SimpleNamespace(
            min_altitude_m=10_000.0, max_altitude_m=20_000.0, max_speed_mps=40.0, motor_max_w=900.0
        )
        energy = SimpleNamespace(constants=c, airframe=air, stall_speed=lambda z: 15.0)
    return SimpleNamespace(
        node_ids=("gs", "u1", "u2"),
        energy=energy,
        channel=ChannelModel(7.84, 1000.0, 2.0, D_M, 0.0, np.zeros(3)),
        rate_table=RateTable.from_values((1.8, 3.6, 7.2), (1.0, 2.0, 3.0, 4.0)),
        max_turn_rate_rad_s=0.1,
        design_turn_rate_rad_s=0.1,
        control_period_s=0.01,
    )


def _observe(energy_on: bool) -> np.ndarray:
    """The relay at (1000, 2000) heading (0.6, 0.8) at t = 30 s. GS 5 km south of it, reported
    CSI 100 (20 dB) 2 s ago at the top rate; u1 3 km east and 4 km north, CSI 0.1 (-10 dB) 20 s
    ago at 1 bit/s; u2 150 km east (15 D, beyond the bound), no report yet. Own state: 15 km,
    30 m/s, soc 0.25, 1367 W solar, 500 W electrical, the sun 30 degrees up."""
    relay_xy, heading = np.array([1000.0, 2000.0]), np.array([0.6, 0.8])
    node_xy = np.array([[1000.0, -3000.0], [4000.0, 6000.0], [151_000.0, 2000.0]])
    csi = np.array([100.0, 0.1, math.nan])
    csi_time = np.array([28.0, 10.0, math.nan])
    rates = np.array([4.0, 1.0, 0.0])
    own = np.full(N_OWN, math.nan)
    own[OwnField.altitude_m], own[OwnField.speed_mps], own[OwnField.soc] = 15_000.0, 30.0, 0.25
    own[OwnField.solar_w], own[OwnField.electrical_w], own[OwnField.sun_elevation_deg] = 1367.0, 500.0, 30.0
    return Interface(_ctx(energy_on)).observe(30.0, relay_xy, heading, node_xy, csi, csi_time, rates, own)


#: The parts worked out by hand (module docstrings: CSI in dB / 10, 0 before a report; positions
#: / D clipped to 10; rates / the top rate; ages / 10 s capped at 1, 1 before a report).
EXPECTED = {
    "csi_db": [2.0, -1.0, 0.0],
    "position": [0.0, -0.5, 0.3, 0.4, 10.0, 0.0],  # dx, dy of each link
    "rate": [1.0, 0.25, 0.0],
    "age": [0.2, 1.0, 1.0],
    "heading": [0.6, 0.8],
    "energy": [0.5, 0.75, 0.25, 0.5, 0.5, 0.5],  # altitude, speed, soc, solar, electrical, sin
}
#: Where each part sits with three links, by hand: 3 + 6 + 3 + 3 + 2 (+ 6) values.
SPANS = {"csi_db": (0, 3), "position": (3, 9), "rate": (9, 12), "age": (12, 15), "heading": (15, 17),
         "energy": (17, 23)}  # fmt: skip


@pytest.mark.parametrize("energy_on", [False, True], ids=["energy-off", "energy-on"])
def test_each_named_part_holds_its_hand_computed_values(energy_on):
    v = _observe(energy_on)
    assert v.dtype == np.float32 and v.shape == (23 if energy_on else 17,)
    parts = observation_parts(v, 3, energy_on)
    names = [p.name for p in ObsPart if energy_on or p is not ObsPart.energy]
    assert list(parts) == names
    for name, got in parts.items():
        assert got == pytest.approx(np.float32(EXPECTED[name]), rel=1e-6, abs=1e-7), name
        a, b = SPANS[name]  # ... at the offsets of the documented order
        assert np.array_equal(v[a:b], got)
    assert observation_size(3, energy_on) == v.size == obs_at(3, energy_on)[-1]


def test_value_names_and_bounds_follow_the_parts():
    names = observation_names(("gs", "u1", "u2"), True)
    assert names[3:9] == ["dx_gs", "dy_gs", "dx_u1", "dy_u1", "dx_u2", "dy_u2"]
    assert names[15:] == ["heading_cos", "heading_sin", *ObsEnergy.names()]
    low, high = observation_bounds(3, True)
    assert list(low[:3]) == [-12.0] * 3 and list(high[3:9]) == [10.0] * 6
    assert list(low[9:15]) == [0.0] * 6 and list(high[9:15]) == [1.0] * 6
    assert list(low[17:]) == [-1.0, 0.0, 0.0, 0.0, 0.0, -1.0]
    assert list(high[17:]) == [2.0, 1.0, 1.0, 2.0, 2.0, 1.0]


def test_a_vector_of_another_size_is_refused_in_one_line():
    with pytest.raises(ValueError, match="an observation of 3 links has 17 values"):
        observation_parts(np.zeros(23), 3, False)
