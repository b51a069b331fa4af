"""The built-in strategies pass the conformance kit and behave as designed in the engine."""

import math

import numpy as np
import pytest

from relaysim.engine import simulate
from relaysim.results import load_results
from relaysim.testing import check_strategy
from relaysim_strategies.capf import Capf
from relaysim_strategies.capf_game import CapfGame
from relaysim_strategies.fixed import FixedCruise, orbit_direction


@pytest.mark.parametrize("cls", [FixedCruise, Capf, CapfGame])
def test_builtins_honour_the_contract(cls):
    check_strategy(cls)


def test_orbit_field_is_tangent_on_the_circle_and_radial_off_it():
    c = (0.0, 0.0)
    on = orbit_direction(np.array([100.0, 0.0]), np.array([1.0, 0.0]), *c, 100.0, 1.0, 4.0)
    assert on[1] > 0 and on[0] == pytest.approx(0.0) and on[2] == pytest.approx(0.0)
    cw = orbit_direction(np.array([100.0, 0.0]), np.array([1.0, 0.0]), *c, 100.0, -1.0, 4.0)
    assert cw[1] < 0
    outside = orbit_direction(np.array([1000.0, 0.0]), np.array([1.0, 0.0]), *c, 100.0, 1.0, 4.0)
    assert outside[0] < 0  # points inwards
    inside = orbit_direction(np.array([10.0, 0.0]), np.array([1.0, 0.0]), *c, 100.0, 1.0, 4.0)
    assert inside[0] > 0  # points outwards


def test_fixed_cruise_settles_on_its_orbit(tiny, tmp_path):
    s = tiny.model_copy(update={"duration": tiny.duration.model_copy(update={"control_periods": 60000})})
    simulate(s, strategy="fixed", out_dir=tmp_path)
    trace = load_results(tmp_path).trace
    late = trace[trace.time_s > 400]
    r = np.hypot(late.relay_x_m - 150000.0, late.relay_y_m)
    assert np.abs(r - 5000.0).max() < 50.0  # within 1% of the 5 km radius
    assert np.abs(late.info_radial_error_m).max() < 50.0


def test_capf_heads_for_the_weakest_links(tiny, tmp_path):
    # From the start the relay is ~150 km from the GS and ~200+ km from the UAVs: CAPF must
    # move it east, towards the weaker mission-UAV links.
    simulate(tiny, strategy="capf", out_dir=tmp_path)
    trace = load_results(tmp_path).trace.sort_values("tick")
    assert trace.relay_x_m.iloc[-1] > trace.relay_x_m.iloc[0] + 0.25 * 25 * 20
    assert set(trace.info_rule.unique()) <= {0.0, 1.0, 2.0}


def test_capf_game_records_eq14_weights(tiny, tmp_path):
    simulate(tiny, strategy="capf-game", out_dir=tmp_path)
    r = load_results(tmp_path)
    trace = r.trace.sort_values("tick")
    w = trace[["info_w_0", "info_w_1", "info_w_2"]].to_numpy()
    assert np.all(w >= 1.0) and np.all(np.isclose(w.min(axis=1), 1.0))
    # Recompute eq. 14 from the recorded links of one period: reported CSI and planned rates.
    links = r.links[r.links.tick == trace.tick.iloc[5]].sort_values("link")
    table = np.array([1.0, 2.0, 4.0, 6.0])  # table2
    modes = np.searchsorted([1.8, 3.6, 7.2], links.csi_reported, side="right")
    rates = table[modes]
    ratio = rates / links.csi_reported.to_numpy()
    np.testing.assert_allclose(w[5], ratio.max() / ratio, rtol=1e-12)
    assert math.isfinite(trace.info_best_link.iloc[5])
