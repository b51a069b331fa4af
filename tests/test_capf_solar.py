"""capf-solar's energy policy against the battery model: it stores surplus sun as height from the
battery's own taper onset (``battery.taper_soc``), where the battery stops taking charge freely,
so the panels' power is not curtailed while the battery tapers; values worked out by hand from
the taper of docs/model.md ("Energy", step 9)."""

from __future__ import annotations

import math

import pytest

from relaysim.engine import simulate
from relaysim.results import load_results
from relaysim.scenario import find_scenario, load_scenario

CLIMB, HOLD = 1, 0
CAPACITY_WH = 20.0  # a small battery: it reaches the taper, and passes it, within seconds
ETA_CHARGE = 0.95  # battery.charge_efficiency (default)
END_FRACTION = 0.02  # battery.taper_end_fraction (default)


def noon(*overrides, periods=4000):
    """Summer noon at 40 N, 20 km, 10 ms periods, every period recorded. The panels are cut to
    5 m^2 (about 1.3 kW in the sun against about 0.72 kW for level flight), so the surplus the
    policy climbs with stays within the motors' 1500 W and the climb can take all of it."""
    return load_scenario(
        find_scenario("paper-s2"),
        [
            f"duration.control_periods={periods}", "record.every_periods=1", "energy={}",
            "site.latitude_deg=40", "site.longitude_deg=0", "start_utc=2026-06-21T12:00:00Z",
            "energy.panel.area_m2=5", f"energy.battery.capacity_wh={CAPACITY_WH}", *overrides,
        ],
    )  # fmt: skip


def soc_before_each_period(trace, initial):
    """The state of charge at the start of each period (the trace records it after)."""
    return [initial, *trace.soc.iloc[:-1]]


def taper_curtailment_wh(capacity_wh, taper_soc, upto_soc):
    """Energy the panels must give up to charge the battery from ``taper_soc`` to ``upto_soc``
    under the taper, by hand: above the onset the battery takes the fraction
    ``a(s) = exp(-kappa (s - taper_soc))`` (``kappa = -ln(end fraction) / (1 - taper_soc)``) of
    the power P offered, so it stores ``eta_c P a`` and curtails ``P (1 - a)``: per stored joule,
    ``(1/a - 1) / eta_c`` curtailed, whatever P is. Integrated over the charge:
    ``E_max / eta_c [(exp(kappa x) - 1) / kappa - x]`` with ``x = upto_soc - taper_soc``."""
    kappa = -math.log(END_FRACTION) / (1.0 - taper_soc)
    x = upto_soc - taper_soc
    return capacity_wh / ETA_CHARGE * ((math.exp(kappa * x) - 1.0) / kappa - x)


@pytest.mark.parametrize(("taper_soc", "initial_soc"), [(None, 0.88), (0.8, 0.78)])
def test_capf_solar_climbs_from_the_batterys_taper_onset(tmp_path, taper_soc, initial_soc):
    # Default battery: taper onset 0.9; a battery whose taper starts at 0.8: it climbs from 0.8.
    # The threshold is the battery's, not a constant of the policy.
    over = [f"energy.battery.initial_soc={initial_soc}"]
    if taper_soc is not None:
        over.append(f"energy.battery.taper_soc={taper_soc}")
    onset = 0.9 if taper_soc is None else taper_soc
    s = noon(*over, periods=1500)
    simulate(s, strategy="capf-solar", out_dir=tmp_path)
    trace = load_results(tmp_path).trace.sort_values("tick")
    before = soc_before_each_period(trace, initial_soc)
    policy = trace.info_policy.astype(int).tolist()
    assert (trace.solar_w > trace.electrical_w.iloc[0]).all()  # the sun carries level flight
    # Below the onset it holds (the battery takes everything); from the onset it climbs. (The
    # policy sees the latest period's sun: none before the first period, so skip that one.)
    assert policy[1:] == [CLIMB if soc >= onset else HOLD for soc in before[1:]]
    assert policy[1] == HOLD and policy[-1] == CLIMB  # it reached the onset within the run
    # Climbing with the surplus keeps the battery at its onset (within a period's charge).
    assert max(before) < onset + 0.002
    assert trace.altitude_m.iloc[-1] > trace.altitude_m.iloc[0] + 2.0


def test_matching_the_taper_onset_curtails_far_less_than_a_higher_threshold(tmp_path):
    # From 0.88: with the threshold at the taper onset (0.9, the default) the climb takes the
    # surplus as soon as the battery would refuse part of it; with a threshold of 0.95 (the old
    # default) the battery must first be charged from 0.9 to 0.95 under the taper, curtailing
    # what the hand formula gives (2.21 Wh for 20 Wh, whatever the sun) before any climb.
    lost = taper_curtailment_wh(CAPACITY_WH, 0.9, 0.95)
    assert lost == pytest.approx(2.2146, abs=1e-3)  # 20 / 0.95 * ((e^1.956 - 1) / 39.12 - 0.05)
    s = noon("energy.battery.initial_soc=0.88")
    matched = simulate(s, strategy="capf-solar", out_dir=tmp_path / "matched")
    s_old = noon("energy.battery.initial_soc=0.88", "strategy_params.capf-solar.soc_full=0.95")
    old = simulate(s_old, strategy="capf-solar", out_dir=tmp_path / "old")
    old_trace = load_results(tmp_path / "old").trace
    assert old_trace.soc.max() >= 0.95  # the old threshold was reached within the run
    assert old.summary["energy_curtailed_wh"] >= 0.99 * lost
    assert old.summary["energy_curtailed_wh"] < 1.2 * lost  # and little more once it climbs
    assert matched.summary["energy_curtailed_wh"] < 0.02 * lost
    # The energy not curtailed went into height: the matched relay ends higher.
    assert matched.summary["final_altitude_m"] > old.summary["final_altitude_m"]


def test_soc_full_is_checked_and_defaults_to_the_battery():
    from relaysim_strategies.capf_solar import CapfSolar

    assert CapfSolar().soc_full is None  # from the battery at setup
    assert CapfSolar(soc_full=0.95).soc_full == 0.95
    for bad in (0.0, 1.5, float("nan")):
        with pytest.raises(ValueError, match="soc_full"):
            CapfSolar(soc_full=bad)


def test_the_solar_sensitivity_sweep_varies_one_assumption_at_a_time_from_the_24h_scenarios():
    # docs/reproduction.md's sensitivity table: its baseline rows must be the bundled 24-hour
    # scenarios (apart from the name, description and how often the trace is kept), and every
    # other row must differ from them in exactly the one assumption it names.
    import json

    from relaysim.experiment import plan_sweep

    from .conftest import ROOT

    runs = plan_sweep(ROOT / "scenarios/reproduce/solar-sensitivity.yaml")
    assert len(runs) == 2 * 5 * 2 * 5  # seasons x variants x strategies x seeds
    assert {r.seed for r in runs} == {1, 2, 3, 4, 5} and {r.strategy for r in runs} == {"capf", "capf-solar"}
    changed = {
        "energy.battery.capacity_wh": 12000,
        "energy.battery.initial_soc": 0.75,
        "energy.airframe.min_altitude_m": 18000,
        "duration.control_periods": 72 * 3600 * 100,  # 72 h of 10 ms periods
    }
    seen = set()
    for season, date in (("summer", "2026-06-21"), ("winter", "2026-12-21")):
        bundled = json.loads(load_scenario(find_scenario(f"solar-24h-{season}")).to_json())
        for r in runs:
            if not r.point["start_utc"].startswith(date):
                continue
            planned = json.loads(r.scenario_json)
            differ = {k for k in planned if planned[k] != bundled[k]} - {"name", "description", "record"}
            off = {k: v for k, v in changed.items() if r.point[k] == v}
            assert len(off) <= 1, r.point  # one assumption at a time
            assert differ == {k.split(".")[0] for k in off}, (r.point, differ)
            seen.add((season, *off))
    assert seen == {(s, *k) for s in ("summer", "winter") for k in [(), *((k,) for k in changed)]}
