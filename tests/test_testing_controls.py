"""check_strategy sees the controls: an energy-on variant of its scenario, observations carrying
the energy state, and the whole decision (heading, speed and climb commands, every info value)
compared between decide() and the fused kernel, and between two fresh instances."""

import math
import random
import textwrap
import time

import numpy as np
import pytest

from relaysim import registry
from relaysim.engine.run import energy_model
from relaysim.strategy import Decision
from relaysim.testing import check_scenario, check_strategy, observations_for

PLUGIN = textwrap.dedent('''
    import numpy as np
    from relaysim import KernelStrategy, kernel
    from relaysim.strategy import Decision, FusedDecide, InfoBuffer


    @kernel
    def steady(t_s, relay_xy, heading, node_xy, csi, csi_time, rates, psi, prev, params, info,
               energy, command):
        info[0] = params[0]
        command[0] = params[1]  # speed
        command[1] = params[2]  # climb
        return 1.0, 0.0


    @kernel
    def east(t_s, relay_xy, heading, node_xy, csi, csi_time, rates, psi, prev, params, info):
        info[0] = 1.0
        return 1.0, 0.0


    @kernel
    def east_scribbling(t_s, relay_xy, heading, node_xy, csi, csi_time, rates, psi, prev, params,
                        info, energy, command):
        energy[2] = 0.5  # writes the state of charge: fused mode's own state
        return 1.0, 0.0


    class Steady(KernelStrategy):
        """Speed 20 m/s, climb 0.5 m/s, info k = 1, east: decide() is the kernel's."""
        name = "steady"
        kernel = steady
        info_keys = ("k",)

        def setup(self, ctx):
            return np.array([1.0, 20.0, 0.5])


    class SpeedDiffers(Steady):
        name = "speed-differs"

        def decide(self, obs):
            d = super().decide(obs)
            return d._replace(speed_mps=d.speed_mps + 1.0)


    class ClimbDiffers(Steady):
        name = "climb-differs"

        def decide(self, obs):
            d = super().decide(obs)
            return d._replace(climb_mps=d.climb_mps - 0.25)


    class InfoDiffersAtOddTicks(Steady):
        """Same keys; the value differs at odd periods only, which a trace recorded every 50
        periods never shows."""
        name = "info-differs"

        def decide(self, obs):
            d = super().decide(obs)
            if obs.tick % 2:
                self._info.array[0] = 2.0
            return d


    class SpeedFromPythonOnly(KernelStrategy):
        """An 11-argument kernel cannot command a speed; decide() does."""
        name = "speed-from-python"
        kernel = east
        info_keys = ("k",)

        def decide(self, obs):
            return super().decide(obs)._replace(speed_mps=20.0)


    class KernelScribbles:
        """decide() computes what the kernel does, but the kernel writes into the energy state."""
        name = "kernel-scribbles"

        def reset(self, ctx):
            self.info = InfoBuffer(())

        def decide(self, obs):
            return Decision((1.0, 0.0), self.info)

        def fused(self):
            return FusedDecide(east_scribbling, np.zeros(0), self.info)
''')


@pytest.fixture
def plugin(tmp_path, monkeypatch):
    (tmp_path / "kit_control_plugins.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    import kit_control_plugins

    return kit_control_plugins


def breaches(cls, *args, **kwargs) -> str:
    with pytest.raises(AssertionError, match="breaks the strategy contract") as info:
        check_strategy(cls, *args, **kwargs)
    return str(info.value)


def test_a_controls_kernel_strategy_passes_in_both_variants(plugin):
    check_strategy(plugin.Steady)


@pytest.mark.parametrize(
    ("cls", "difference"),
    [
        # decide() adds 1 m/s to the kernel's 20 m/s.
        ("SpeedDiffers", "at observation 0 speed_mps is 21.0 from decide() and 20.0 from the fused kernel"),
        # decide() takes 0.25 m/s off the kernel's 0.5 m/s.
        ("ClimbDiffers", "at observation 0 climb_mps is 0.25 from decide() and 0.5 from the fused kernel"),
        # The first odd observation is 1; the kernel writes 1.0, decide() then 2.0.
        (
            "InfoDiffersAtOddTicks",
            "at observation 1 info['k'] is 2.0 from decide() and 1.0 from the fused kernel",
        ),
        # The kernel leaves the speed command as the engine fills it, nan (hold).
        (
            "SpeedFromPythonOnly",
            "at observation 0 speed_mps is 20.0 from decide() and nan from the fused kernel",
        ),
    ],
)
def test_a_kernel_whose_commands_or_info_values_differ_from_decide_is_caught(plugin, cls, difference):
    text = breaches(getattr(plugin, cls))
    assert "fused() and decide() disagree" in text and "make decide() call the fused kernel" in text
    # In both variants: the commands are compared even where the engine ignores them.
    assert f"with the energy model off: fused() and decide() disagree ({difference})" in text
    assert f"with the energy model on: fused() and decide() disagree ({difference})" in text


def test_a_kernel_that_writes_into_the_observation_is_caught(plugin):
    text = breaches(plugin.KernelScribbles, energy=True)
    assert "the fused kernel wrote into the observation's arrays (observation 0)" in text


class NeedsEnergy:
    """Commands the least-power speed, and records the state of charge; refuses to run without
    the energy model."""

    name = "needs-energy"
    needs_energy = True

    def reset(self, ctx):
        if ctx.energy is None:
            raise ValueError("needs the energy model")
        self.model = ctx.energy

    def decide(self, obs):
        speed = self.model.min_power_speed(obs.altitude_m)
        return Decision((1.0, 0.0), {"soc": obs.soc}, speed_mps=speed, climb_mps=-math.inf)


def test_a_strategy_that_needs_energy_is_accepted():
    check_strategy(NeedsEnergy)  # the old kit rejected it: reset() raised without energy


def test_a_strategy_that_needs_energy_cannot_be_checked_without_it():
    assert "needs_energy = True, so it cannot be checked with energy=False" in breaches(
        NeedsEnergy, energy=False
    )
    off = check_scenario(False)
    assert "needs_energy = True but the scenario has no energy model" in breaches(NeedsEnergy, scenario=off)
    with pytest.raises(ValueError, match="scenario= or energy=, not both"):
        check_strategy(NeedsEnergy, scenario=off, energy=True)


class ReadsEnergy:
    """Reads the energy state in both variants (the old kit's observations had none)."""

    name = "reads-energy"

    def reset(self, ctx):
        pass

    def decide(self, obs):
        return Decision((1.0, 0.0), {"altitude": float(obs.energy[0]), "soc": obs.soc})


def test_observations_carry_the_energy_state():
    check_strategy(ReadsEnergy)


def test_without_energy_the_observations_carry_what_the_engine_gives():
    # CHECK_SCENARIO's relay has the scenario defaults: 20 km, 25 m/s; the rest is unknown.
    for obs in observations_for(check_scenario(False), 5):
        assert obs.energy[:2].tolist() == [20000.0, 25.0] and np.isnan(obs.energy[2:]).all()


def test_with_energy_the_observations_span_the_airframes_states():
    s = check_scenario(True)
    a, model = s.energy.airframe, energy_model(s)
    e = np.stack([obs.energy for obs in observations_for(s, 200)])
    z, v, soc, solar, electrical, elevation = e.T
    assert z.min() == a.min_altitude_m and z.max() == a.max_altitude_m  # both ends of the band
    assert all(model.stall_speed(zi) <= vi <= a.max_speed_mps for zi, vi in zip(z, v, strict=True))
    assert 0.0 <= soc.min() < 0.2 and (soc == 1.0).sum() == 50  # every fourth one full
    assert (solar[elevation < 0] == 0).all() and (solar[elevation > 10] > 0).all()
    assert elevation.min() < 0 < elevation.max()
    assert (electrical >= a.avionics_w + a.payload_w).all()  # the loads are always drawn


def test_the_energy_observations_drive_every_branch_of_capf_solars_policy():
    from relaysim.engine.run import make_context

    s = check_scenario(True)
    strategy = registry.create("capf-solar")
    strategy.reset(make_context(s))
    codes = {strategy.decide(obs).info["policy"] for obs in observations_for(s, 200)}
    assert codes == {0.0, 1.0, 2.0}  # hold, climb with the surplus, glide at night


@pytest.mark.parametrize(
    ("decide", "field"),
    [
        (lambda self, obs: Decision((1.0, 0.0), {"k": random.random()}), "info['k']"),
        (lambda self, obs: Decision((1.0, 0.0), {}, speed_mps=20.0 + random.random()), "speed_mps"),
        (lambda self, obs: Decision((1.0, 0.0), {}, climb_mps=random.random()), "climb_mps"),
        (lambda self, obs: Decision((1.0, 0.0), {}, target_altitude_m=random.random()), "target_altitude_m"),
    ],
)
def test_two_instances_must_agree_on_every_value_not_only_the_keys(decide, field):
    cls = type("Unseeded", (ReadsEnergy,), {"decide": decide})
    text = breaches(cls, run=False)
    assert "decided differently (at observation 0 " + field in text and "use ctx.rng" in text


def test_nan_info_values_and_held_commands_are_the_same_every_time():
    cls = type("Unknown", (ReadsEnergy,), {"decide": lambda self, obs: Decision((1.0, 0.0), {"k": math.nan})})
    check_strategy(cls, run=False)


def test_wall_clock_info_is_checked_but_not_compared():
    def timed(self, obs):
        return Decision((1.0, 0.0), {"decision_s": time.perf_counter(), "k": 1.0})

    untimed = type("Timed", (ReadsEnergy,), {"decide": timed})
    assert "info['decision_s'] is" in breaches(untimed, run=False)
    check_strategy(type("Timed", (untimed,), {"wall_clock_info": ("decision_s",)}), run=False)


def test_commands_that_are_not_numbers_are_reported():
    cls = type("Fast", (ReadsEnergy,), {"decide": lambda self, obs: Decision((1.0, 0.0), speed_mps="fast")})
    assert "Decision.speed_mps = 'fast' is not a number (or None)" in breaches(cls)


def builtins() -> list[str]:
    return [n for n in registry.available() if registry.info(n).distribution == "relaysim"]


#: What a built-in needs to be checked: the policy is command-line-only code (--policy), so the
#: check gives it a scripted one, for the observation of each variant (1 or 3 actions).
BUILTIN_CHECKS = {
    "policy": [
        ({"policy": "tests.rl_policies:weakest"}, False),
        ({"policy": "tests.rl_policies:climb_slow"}, True),
    ],
    "static-best": [({"grid": 11, "sample_every_s": 5.0}, None)],
}


def test_the_builtins_include_the_energy_and_policy_strategies():
    assert {"capf-solar", "policy"} <= set(builtins())


@pytest.mark.parametrize("name", builtins())
def test_every_builtin_passes_the_stricter_check(name):
    for params, energy in BUILTIN_CHECKS.get(name, [({}, None)]):
        check_strategy(registry.load(name), params, energy=energy)
