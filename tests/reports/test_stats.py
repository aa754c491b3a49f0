"""Confidence intervals and paired differences."""

from __future__ import annotations

import math

import pytest

from reports.stats import paired_difference, t_interval

T_975_2 = 4.302652729749464  # Student t, 97.5% quantile, 2 degrees of freedom
T_975_3 = 3.182446305284263  # ... 3 degrees of freedom


def test_t_interval_of_three_values() -> None:
    interval = t_interval([1.0, 2.0, 3.0])
    assert interval.mean == 2.0 and interval.n == 3
    assert interval.half_width == pytest.approx(T_975_2 * 1.0 / math.sqrt(3), rel=1e-12)
    assert interval.low == pytest.approx(2.0 - T_975_2 / math.sqrt(3), rel=1e-12)
    assert interval.excludes(5.0) and not interval.excludes(0.0)


def test_one_value_has_a_mean_but_no_interval() -> None:
    interval = t_interval([4.5])
    assert interval.mean == 4.5 and interval.n == 1
    assert math.isnan(interval.low) and math.isnan(interval.high)
    assert not interval.excludes(0.0)
    empty = t_interval([])
    assert empty.n == 0 and math.isnan(empty.mean)


def test_paired_differences_use_the_common_seeds_only() -> None:
    values = {1: 10.0, 2: 11.0, 3: 12.0, 4: 13.0, 9: 99.0}
    baseline = {1: 9.0, 2: 9.5, 3: 11.0, 4: 11.5, 5: 0.0}
    interval = paired_difference(values, baseline)
    diffs = [1.0, 1.5, 1.0, 1.5]
    sd = math.sqrt(sum((d - 1.25) ** 2 for d in diffs) / 3)
    assert interval.n == 4 and interval.mean == 1.25
    assert interval.half_width == pytest.approx(T_975_3 * sd / 2, rel=1e-12)
    # The same differences as two independent samples would give a far wider interval.
    assert interval.half_width < t_interval(list(values.values())[:4]).half_width
