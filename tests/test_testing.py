"""check_strategy catches each way a plugin can break the contract."""

import random

import pytest

from relaysim.strategy import Decision
from relaysim.testing import check_strategy


class Good:
    name = "good"

    def reset(self, ctx):
        self.rng = ctx.rng

    def decide(self, obs):
        return Decision((1.0, self.rng.normal()), {"k": 1.0})


def variant(**methods):
    return type("Variant", (Good,), methods)


def test_a_good_strategy_passes():
    check_strategy(Good)


@pytest.mark.parametrize(
    ("cls", "problem"),
    [
        (variant(name=""), "non-empty string class attribute 'name'"),
        (variant(decide=lambda self, obs: (1.0, 0.0)), "not a relaysim.strategy.Decision"),
        (variant(decide=lambda self, obs: Decision((0.0, 0.0))), "not finite and non-zero"),
        (variant(decide=lambda self, obs: Decision((1.0, 2.0, 3.0))), "shape (3,)"),
        (variant(decide=lambda self, obs: Decision((1.0, 0.0), {"x": "high"})), "is not a number"),
        (
            variant(decide=lambda self, obs: Decision((1.0, 0.0), {f"k{obs.tick % 2}": 1.0})),
            "info keys changed",
        ),
        (
            variant(decide=lambda self, obs: (obs.csi.__setitem__(0, 9.0), Decision((1.0, 0.0)))[1]),
            "wrote into the observation",
        ),
        (variant(decide=lambda self, obs: Decision((1.0, random.random()))), "decided differently"),
        (variant(reset=lambda self, ctx: 1 / 0), "reset(ctx) raised ZeroDivisionError"),
        (
            variant(
                decide=lambda self, obs: Decision((obs.csi_age_s[0] + 1.0, 1.0)) if obs.tick < 2 else 1 / 0
            ),
            "decide() raised ZeroDivisionError",
        ),
    ],
)
def test_contract_breaches_are_reported(cls, problem):
    with pytest.raises(AssertionError, match="breaks the strategy contract") as info:
        check_strategy(cls)
    assert problem in str(info.value)


def test_bad_parameters_are_reported():
    with pytest.raises(AssertionError, match="cannot be built"):
        check_strategy(Good, {"nope": 1})


def test_info_buffer_is_a_fixed_key_mapping_over_its_array():
    from relaysim.strategy import InfoBuffer

    info = InfoBuffer(("a", "b"))
    info.array[:] = (1.5, 2.5)
    assert dict(info) == {"a": 1.5, "b": 2.5} and len(info) == 2
    assert list(info.values()) == [1.5, 2.5]
    assert info.get("c", -1.0) == -1.0
    info.array[0] = 9.0
    assert info["a"] == 9.0
