"""The fused contract: a kernel that breaks it is refused in one line; check_strategy runs both
modes; KernelStrategy derives decide() from the kernel so the two cannot disagree."""

import textwrap

import numpy as np
import pytest

from relaysim.engine import simulate
from relaysim.errors import StrategyLoadError
from relaysim.testing import check_strategy

PLUGIN = textwrap.dedent('''
    import numba
    import numpy as np
    from relaysim import KernelStrategy, kernel
    from relaysim.strategy import Decision, FusedDecide, InfoBuffer


    @kernel
    def north(t_s, relay_xy, heading, node_xy, csi, csi_time, rates, psi, prev, params, info):
        info[0] = params[0]
        return 0.0, 1.0


    @kernel
    def four_args(t_s, relay_xy, heading, node_xy):
        return 0.0, 1.0


    @kernel
    def returns_text(t_s, relay_xy, heading, node_xy, csi, csi_time, rates, psi, prev, params, info):
        return "north"


    @numba.njit(cache=True)
    def plain_numba(t_s, relay_xy, heading, node_xy, csi, csi_time, rates, psi, prev, params, info):
        return 0.0, 1.0


    class Base:
        name = "base"
        KERNEL = north

        def reset(self, ctx):
            self.info = InfoBuffer(("p",))

        def decide(self, obs):
            return Decision((0.0, 1.0), self.info)

        def fused(self):
            return FusedDecide(type(self).KERNEL, np.array([1.0]), self.info)


    class EastButNorth(Base):
        """decide() flies east while the kernel flies north."""
        name = "east-but-north"

        def decide(self, obs):
            self.info.array[0] = 1.0
            return Decision((1.0, 0.0), self.info)


    class FourArgs(Base):
        KERNEL = four_args


    class ReturnsText(Base):
        KERNEL = returns_text


    class PlainNumba(Base):
        KERNEL = plain_numba


    class NotCompiled(Base):
        KERNEL = staticmethod(lambda *args: (0.0, 1.0))


    class InsideReset(Base):
        name = "inside-reset"

        def fused(self):
            @kernel
            def local(t_s, relay_xy, heading, node_xy, csi, csi_time, rates, psi, prev, params, info):
                return 0.0, 1.0

            return FusedDecide(local, np.array([1.0]), self.info)


    class North(KernelStrategy):
        name = "north"
        kernel = north
        info_keys = ("p",)

        def setup(self, ctx):
            return np.array([2.5])
''')


@pytest.fixture
def plugin(tmp_path, monkeypatch):
    (tmp_path / "contract_plugins.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    import contract_plugins

    return contract_plugins


@pytest.mark.parametrize(
    ("cls", "message"),
    [
        (
            "FourArgs",
            r"contract_plugins\.four_args takes 4 arguments; the contract is 9 positional arguments "
            r"\(time_s, relay_xy, heading, node_xy, links, own, params, info, command\), or the older 11",
        ),
        ("InsideReset", r"InsideReset\.fused\.<locals>\.local is defined inside a function"),
        (
            "PlainNumba",
            r"plain_numba is cached by numba\.njit\(cache=True\); decorate it with @relaysim\.kernel",
        ),
        ("NotCompiled", r"is a function, not a function decorated with @relaysim\.kernel"),
        ("ReturnsText", r"returns_text does not compile for the contract's argument types"),
    ],
)
@pytest.mark.parametrize("mode", ["auto", "fused"])
def test_a_kernel_that_breaks_the_contract_is_refused_in_one_line(tiny, tmp_path, plugin, cls, message, mode):
    with pytest.raises(StrategyLoadError, match=message) as info:
        simulate(tiny, strategy=f"contract_plugins:{cls}", mode=mode, out_dir=tmp_path)
    text = str(info.value)
    assert "\n" not in text and text.startswith(f"strategy 'contract_plugins:{cls}': its fused() kernel")


def test_a_broken_kernel_is_one_line_on_the_command_line(tiny_file, tmp_path, plugin):
    from tests.conftest import run_cli

    env = {**__import__("os").environ, "PYTHONPATH": str(tmp_path)}
    done = run_cli(
        "run",
        str(tiny_file),
        "--strategy",
        "contract_plugins:FourArgs",
        "--out",
        str(tmp_path / "o"),
        env=env,
    )
    assert done.returncode == 1
    assert done.stderr.strip().count("\n") == 0 and "takes 4 arguments" in done.stderr
    assert "Traceback" not in done.stderr


def test_check_strategy_catches_decide_and_kernel_disagreeing(plugin):
    with pytest.raises(AssertionError, match="fused\\(\\) and decide\\(\\) disagree") as info:
        check_strategy(plugin.EastButNorth)
    assert "make decide() call the fused kernel" in str(info.value)


def test_check_strategy_reports_a_broken_kernel(plugin):
    with pytest.raises(AssertionError, match="takes 4 arguments"):
        check_strategy(plugin.FourArgs)


def test_a_kernel_strategy_passes_and_decides_through_its_kernel(plugin, tiny, tmp_path):
    check_strategy(plugin.North)
    r = simulate(tiny, strategy="contract_plugins:North", mode="event", out_dir=tmp_path)
    from relaysim.results import load_results

    trace = load_results(tmp_path).trace
    assert (trace.info_p == 2.5).all()  # setup()'s params reached the kernel
    assert np.allclose(trace.heading_deg.iloc[-1], 90.0)  # north, after turning from 90 deg
    assert r.summary["mode"] == "event"


def test_builtins_are_kernel_strategies():
    from relaysim import KernelStrategy, registry

    for name in ("fixed", "capf", "capf-game"):
        cls = registry.load(name)
        assert issubclass(cls, KernelStrategy) and cls.decide is KernelStrategy.decide


# The packed contract (relaysim.contract) ----------------------------------------------------

PACKED_PLUGIN = textwrap.dedent('''
    from enum import IntEnum

    import numpy as np
    from relaysim import KernelStrategy, kernel
    from relaysim.layout import CmdField, LinkField, OwnField


    class OldOwn(IntEnum):
        """OwnField as a kernel written when it had only its first eight fields saw it."""
        altitude_m = 0
        speed_mps = 1
        soc = 2
        solar_w = 3
        electrical_w = 4
        sun_elevation_deg = 5
        throughput_bps = 6
        prev_throughput_bps = 7


    @kernel
    def packed_north(t_s, relay_xy, heading, node_xy, links, own, params, info, command):
        info[0] = own[OwnField.altitude_m]
        info[1] = own[OwnField.throughput_bps]
        info[2] = own[OwnField.prev_throughput_bps]
        total = 0.0
        for i in range(links.shape[1]):
            total += links[LinkField.rates_bps, i]
        info[3] = total
        info[4] = own.shape[0]
        info[5] = links.shape[0]
        command[CmdField.speed_mps] = params[0]
        return 0.0, 1.0


    @kernel
    def old_packed(t_s, relay_xy, heading, node_xy, links, own, params, info, command):
        info[0] = own[OldOwn.throughput_bps]
        info[1] = own[OldOwn.altitude_m]
        return 0.0, 1.0


    @kernel
    def energy_size(t_s, relay_xy, heading, node_xy, csi, csi_time, rates, psi, prev, params, info,
                    energy, command):
        info[0] = energy.shape[0]
        return 0.0, 1.0


    class PackedNorth(KernelStrategy):
        name = "packed-north"
        kernel = packed_north
        info_keys = ("altitude", "psi", "prev", "rates", "own_size", "link_rows")

        def setup(self, ctx):
            return np.array([24.0])


    class OldPacked(KernelStrategy):
        name = "old-packed"
        kernel = old_packed
        info_keys = ("psi", "altitude")


    class EnergySize(KernelStrategy):
        name = "energy-size"
        kernel = energy_size
        info_keys = ("size",)
''')


@pytest.fixture
def packed(tmp_path, monkeypatch):
    (tmp_path / "packed_plugins.py").write_text(PACKED_PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    import packed_plugins

    return packed_plugins


def test_the_contract_is_told_by_its_positional_arguments(packed, plugin):
    from relaysim.contract import CONTROLS, PACKED, STEER, contract_of

    assert contract_of(packed.packed_north) is PACKED and contract_of(packed.old_packed) is PACKED
    assert contract_of(plugin.north) is STEER and contract_of(packed.energy_size) is CONTROLS
    assert contract_of(plugin.four_args) is None
    assert contract_of(lambda a, b, c, d, e, f, g, h, *, i: 0) is None  # keyword-only: none
    assert [len(c.args) for c in (STEER, CONTROLS, PACKED)] == [11, 13, 9]


@pytest.mark.parametrize("mode", ["event", "fused"])
def test_a_packed_kernel_reads_own_and_link_fields_by_name(packed, tiny, tmp_path, mode):
    from relaysim.contract import N_LINK_FIELDS
    from relaysim.layout import N_OWN
    from relaysim.results import load_results

    simulate(tiny, strategy="packed_plugins:PackedNorth", mode=mode, out_dir=tmp_path)
    r = load_results(tmp_path)
    t = r.trace[r.trace.info_psi.notna()]  # from the strategy's first decision on
    assert len(t) > 100
    assert (t.info_altitude == tiny.relay.altitude_m).all()  # the scenario's: no energy model
    # psi_k is what the engine records as the period's planned throughput; psi_k-1 the one before
    # (every period is decided, one row in ten recorded).
    assert (t.info_psi == t.planned_throughput_bps).all()
    # psi (eq. 10) is the sum of the rates chosen from the reported CSI: links' rates_bps row.
    assert (t.info_rates == t.info_psi).all() and (t.info_psi > 0).any()
    assert (t.info_own_size == N_OWN).all() and (t.info_link_rows == N_LINK_FIELDS).all()
    assert np.allclose(t.heading_deg.iloc[-1], 90.0)  # north


def test_packed_and_steer_kernels_see_the_same_throughputs(packed, tiny, tmp_path):
    """psi_k-1 in own is the previous period's psi_k: with every period recorded, row k's prev
    is row k-1's psi."""
    from relaysim.loading import scenario_from_dict
    from relaysim.results import load_results

    d = tiny.model_dump()
    d["record"] = {**d["record"], "every_periods": 1}
    s = scenario_from_dict(d)
    simulate(s, strategy="packed_plugins:PackedNorth", mode="fused", out_dir=tmp_path)
    t = load_results(tmp_path).trace
    t = t[t.info_psi.notna()].sort_values("tick")
    assert (np.diff(t.tick.to_numpy()) == 1).all()
    assert (t.info_prev.to_numpy()[1:] == t.info_psi.to_numpy()[:-1]).all()


def test_an_old_packed_kernel_keeps_working_when_fields_are_appended(packed, tiny, tmp_path):
    """A kernel compiled against OwnField's first eight names reads the same slots with more
    fields after them, in a run and called directly on a longer own block."""
    from relaysim.layout import N_OWN, OwnField
    from relaysim.results import load_results

    assert [OwnField[m.name] for m in packed.OldOwn] == list(packed.OldOwn)  # append-only
    assert len(packed.OldOwn) <= N_OWN
    simulate(tiny, strategy="packed_plugins:OldPacked", mode="fused", out_dir=tmp_path)
    t = load_results(tmp_path).trace
    t = t[t.info_psi.notna()]
    assert (t.info_psi == t.planned_throughput_bps).all() and (t.info_altitude == tiny.relay.altitude_m).all()
    # Ten more fields than today: the kernel (already compiled for f8[::1]) still reads slot 6.
    own = np.arange(N_OWN + 10, dtype=np.float64)
    info = np.zeros(2)
    xy = np.zeros(2)
    packed.old_packed(0.0, xy, np.array([1.0, 0.0]), np.zeros((3, 2)), np.zeros((3, 3)), own, np.zeros(0),
                      info, np.full(3, np.nan))  # fmt: skip
    assert info.tolist() == [6.0, 0.0]


@pytest.mark.parametrize("mode", ["event", "fused"])
def test_a_controls_kernel_gets_exactly_six_energy_fields(packed, tiny, tmp_path, mode):
    from relaysim.layout import N_OWN
    from relaysim.results import load_results

    assert N_OWN > 6
    simulate(tiny, strategy="packed_plugins:EnergySize", mode=mode, out_dir=tmp_path)
    t = load_results(tmp_path).trace
    assert (t.info_size.dropna() == 6).all() and t.info_size.notna().sum() > 100


def test_packed_kernel_strategies_pass_check_strategy(packed):
    check_strategy(packed.PackedNorth)
    check_strategy(packed.OldPacked)


def test_a_kernel_is_called_from_a_hand_built_observation(packed):
    """call_kernel builds own and links from an Observation without them: the throughputs from
    its fields, the energy fields it has, nan for the rest."""
    from relaysim.contract import PACKED, call_kernel
    from relaysim.strategy import Observation

    node = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    obs = Observation(3, 1.5, np.zeros(2), np.array([1.0, 0.0]), node, np.ones(3), np.zeros(3),
                      np.array([1.0, 2.0, 4.0]), 7.0, 5.0, np.array([18_000.0, 25.0]))  # fmt: skip
    info, command = np.zeros(6), np.zeros(3)
    assert call_kernel(PACKED, packed.packed_north, obs, np.array([21.0]), info, command) == (0.0, 1.0)
    from relaysim.contract import N_LINK_FIELDS
    from relaysim.layout import N_OWN

    # rates 1 + 2 + 4; every OwnField slot and every LinkField row (whatever their number)
    assert info.tolist() == [18_000.0, 7.0, 5.0, 7.0, float(N_OWN), float(N_LINK_FIELDS)]
    assert command[0] == 21.0 and np.isnan(command[1:]).all()  # nan (hold) unless set


def test_an_observation_gives_every_own_and_link_field_by_name():
    from relaysim.layout import N_OWN, LinkField, OwnField
    from relaysim.strategy import Observation

    own = np.arange(N_OWN, dtype=np.float64) + 0.5
    links = np.arange(LinkField.end() * 3, dtype=np.float64).reshape(LinkField.end(), 3)
    f = LinkField
    obs = Observation(0, 0.0, np.zeros(2), np.array([1.0, 0.0]), np.zeros((3, 2)), links[f.csi],
                      links[f.csi_time_s], links[f.rates_bps], own[OwnField.throughput_bps],
                      own[OwnField.prev_throughput_bps], own, links)  # fmt: skip
    for field in OwnField:
        assert getattr(obs, field.name) == field + 0.5
    for row in LinkField:
        assert getattr(obs, row.name).tolist() == [3 * row, 3 * row + 1, 3 * row + 2]
    short = obs._replace(energy=own[:6], links=None)  # built by hand with fewer fields
    assert short.soc == 2.5 and short.throughput_bps == own[OwnField.throughput_bps]  # a tuple field
    beyond = [m.name for m in OwnField if m >= 6 and m.name not in Observation._fields]
    assert all(np.isnan(getattr(short, name)) for name in beyond)
    assert all(np.isnan(getattr(short, row.name)).all() for row in LinkField if row >= 3)
    with pytest.raises(AttributeError, match="no attribute 'wind_speed_typo'"):
        _ = obs.wind_speed_typo
