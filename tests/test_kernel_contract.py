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
        ("FourArgs", r"contract_plugins\.four_args takes 4 arguments; the contract is 11 positional"),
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
