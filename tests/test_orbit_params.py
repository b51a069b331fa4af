"""The orbit strategies' parameters (fixed, and the learners and static-best that fly its orbit):
a value of the wrong type is named in one line, not taken for a number or a sense."""

import pytest

from relaysim_strategies.fixed import FixedCruise
from relaysim_strategies.learn_static import LearnStatic


@pytest.mark.parametrize("factory", [FixedCruise, LearnStatic])
@pytest.mark.parametrize(
    ("key", "value", "says"),
    [
        ("radius_m", True, "radius_m must be a positive number"),
        ("radius_m", "abc", "radius_m must be a positive number"),
        ("convergence_gain", [1.0], "convergence_gain must be a positive number"),
        ("clockwise", "abc", "clockwise must be true or false"),
        ("clockwise", 2, "clockwise must be true or false"),
    ],
)
def test_a_wrong_type_is_refused(factory, key, value, says):
    with pytest.raises(ValueError, match=says):
        factory(**{key: value})


def test_good_values_still_work():
    assert FixedCruise(radius_m=3000, clockwise=True, convergence_gain=2.5).radius_m == 3000.0
