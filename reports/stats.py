"""Confidence intervals over replications, and paired differences (common random numbers)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from scipy import stats

CONFIDENCE = 0.95
"""Level of every interval in the report."""


@dataclass(frozen=True)
class Interval:
    """A mean over ``n`` replications and its two-sided Student-t confidence interval.

    Attributes:
        mean: the sample mean (nan when n is 0).
        low: lower end; nan when n < 2 (no interval from one replication).
        high: upper end; nan when n < 2.
        n: replications.
    """

    mean: float
    low: float
    high: float
    n: int

    @property
    def half_width(self) -> float:
        """Half the interval's width (nan when there is none)."""
        return (self.high - self.low) / 2

    def excludes(self, value: float) -> bool:
        """Whether the interval lies wholly on one side of ``value``."""
        return not math.isnan(self.low) and (self.low > value or self.high < value)


def t_interval(values: Sequence[float], confidence: float = CONFIDENCE) -> Interval:
    """The mean of ``values`` with its Student-t interval (n - 1 degrees of freedom)."""
    n = len(values)
    if n == 0:
        return Interval(math.nan, math.nan, math.nan, 0)
    mean = math.fsum(values) / n
    if n < 2:
        return Interval(mean, math.nan, math.nan, n)
    variance = math.fsum((v - mean) ** 2 for v in values) / (n - 1)
    quantile = float(stats.t.ppf(0.5 + confidence / 2, n - 1))
    half = quantile * math.sqrt(variance / n)
    return Interval(mean, mean - half, mean + half, n)


def paired_difference(
    values: Mapping[int, float], baseline: Mapping[int, float], confidence: float = CONFIDENCE
) -> Interval:
    """The mean of ``values[s] - baseline[s]`` over the seeds both have, with its interval.

    With common random numbers, seed s gives both dispatchers the same arrivals, part types
    and assembly times, so the paired differences have a far smaller variance than the two
    samples.
    """
    common = sorted(set(values) & set(baseline))
    return t_interval([values[s] - baseline[s] for s in common], confidence)
