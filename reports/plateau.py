"""Has a learner stopped learning? The plateau check of its training runs' learning curves.

Per run, the throughput of the last fifth of the measured windows against the fifth before
it: a learner still learning at the end of its horizon rises between the two. The rise is
taken over the training seeds (each seed's rise, then the mean with its t-interval; with one
seed, Welch's interval over the two fifths' windows), and called

* **plateau**: the interval's upper end is below 2 % of the final level (no rise worth
  training longer for);
* **still rising**: the interval lies above 0;
* **unclear**: neither.

The learning curve is the time series' ``throughput_per_min`` (every delivery; the score's
served mix is measured over the whole window, not per window).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd
from scipy import stats

from reports.document import Table
from reports.stats import CONFIDENCE, Interval, t_interval

SHARE = 0.2
"""The share of the measured windows each of the two compared spans covers."""

FLAT = 0.02
"""A rise below this share of the final level counts as a plateau."""


def _fifths(frame: pd.DataFrame, warmup_s: float) -> tuple[np.ndarray, np.ndarray] | None:
    ordered = frame[frame["t_s"] > warmup_s].sort_values("t_s")
    values = ordered["throughput_per_min"].to_numpy(dtype=float)
    k = int(len(values) * SHARE)
    if k < 2:
        return None
    return values[-2 * k : -k], values[-k:]


def _welch(before: np.ndarray, last: np.ndarray) -> Interval:
    rise = float(last.mean() - before.mean())
    result = stats.ttest_ind(last, before, equal_var=False)
    ci = result.confidence_interval(CONFIDENCE)
    return Interval(rise, float(ci.low), float(ci.high), 1)


def plateau_check(series: pd.DataFrame, *, warmup_s: float) -> dict[str, object] | None:
    """One learner's verdict from its training runs' time series (one scenario); None if the
    runs are too short for two spans of at least two windows."""
    spans = {
        seed: found
        for seed, frame in series.groupby("seed")
        if (found := _fifths(frame, warmup_s)) is not None
    }
    if not spans:
        return None
    if len(spans) > 1:
        rise = t_interval([float(last.mean() - before.mean()) for before, last in spans.values()])
    else:
        rise = _welch(*next(iter(spans.values())))
    level = float(np.mean([last.mean() for _, last in spans.values()]))
    if not math.isnan(rise.high) and rise.high < FLAT * abs(level):
        verdict = "plateau"
    elif not math.isnan(rise.low) and rise.low > 0:
        verdict = "still rising"
    else:
        verdict = "unclear"
    return {"level": level, "rise": rise, "seeds": len(spans), "verdict": verdict}


def plateau_table(
    series: pd.DataFrame, learners: Sequence[str], *, warmup_s: float, horizon_s: float
) -> Table | None:
    """The plateau check of each of ``learners`` (training runs of one scenario)."""
    rows = []
    for learner in learners:
        found = plateau_check(series[series["dispatcher"] == learner], warmup_s=warmup_s)
        if found is None:
            continue
        rise = found["rise"]
        assert isinstance(rise, Interval)
        rows.append(
            [
                f"`{learner}`",
                f"{found['level']:.3f}",
                f"{rise.mean:+.3f} [{rise.low:+.3f}, {rise.high:+.3f}]",
                str(found["seeds"]),
                str(found["verdict"]),
            ]
        )
    if not rows:
        return None
    return Table(
        header=["learner", "last fifth /min", "rise over the fifth before [95% CI]", "seeds",
                "at the horizon"],
        rows=rows,
        note=(
            f"Plateau check at {horizon_s:g} s: throughput of the last fifth of the measured "
            "windows against the fifth before it, per training seed; plateau: the rise's "
            f"upper bound is below {FLAT:.0%} of the level; still rising: its lower bound is "
            "above 0 (train longer)."
        ),
    )
