"""Rate tables: the paper's thresholds, lower bounds inclusive, monotone rates."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from relaysim.rates import RateTable, mode_of


def test_table1_boundaries_are_lower_inclusive():
    t = RateTable.named("table1")
    h = [0.0, 1.7999999, 1.8, 3.5999, 3.6, 7.1999, 7.2, 1e9]
    assert t.rate(h).tolist() == [1, 1, 2, 2, 3, 3, 4, 4]


def test_table2_rates():
    assert RateTable.named("table2").rate([0.5, 2.0, 5.0, 10.0]).tolist() == [1, 2, 4, 6]


@pytest.mark.parametrize(
    ("thresholds", "rates", "message"),
    [
        ([1.8, 1.8, 7.2], [1, 2, 3, 4], "ascending"),
        ([3.6, 1.8], [1, 2, 3], "ascending"),
        ([1.8, 3.6], [1, 2], "one more rate"),
        ([1.8, 3.6], [1, 3, 2], "non-decreasing"),
        ([1.8, 3.6], [-1, 2, 3], "non-negative"),
    ],
)
def test_invalid_tables_are_refused(thresholds, rates, message):
    with pytest.raises(ValueError, match=message):
        RateTable.from_values(thresholds, rates)


@given(st.lists(st.floats(0, 1e4, allow_nan=False), min_size=1, max_size=50))
def test_rate_is_non_decreasing_in_snr(values):
    t = RateTable.named("table1")
    h = np.sort(np.array(values))
    assert np.all(np.diff(t.rate(h)) >= 0)


@given(st.floats(0, 100, allow_nan=False))
def test_compiled_mode_matches_searchsorted(h):
    t = RateTable.named("table2")
    assert mode_of(h, t.table) == int(t.mode(h))
