"""The figures' data: the smoothed learning curve's rolling mean and its span."""

from __future__ import annotations

import pandas as pd
import pytest

from reports.figures import rolling_mean, smoothing_windows


@pytest.mark.parametrize(
    ("n_windows", "span"), [(1, 1), (7, 1), (8, 2), (12, 3), (33, 3), (100, 5), (166, 8)]
)
def test_the_span_is_a_twentieth_of_the_run_at_least_three_at_most_a_quarter(
    n_windows: int, span: int
) -> None:
    assert smoothing_windows(n_windows) == span


def test_the_rolling_mean_is_centred_per_run_and_drops_the_ends() -> None:
    rows = [
        # Given out of time order, and two runs interleaved.
        ("s", "d", 2, 300.0, 10.0),
        ("s", "d", 1, 300.0, 6.0),
        ("s", "d", 1, 100.0, 0.0),
        ("s", "d", 2, 100.0, 1.0),
        ("s", "d", 1, 200.0, 3.0),
        ("s", "d", 2, 200.0, 4.0),
        ("s", "d", 1, 400.0, 9.0),
        ("s", "d", 1, 500.0, 12.0),
    ]
    frame = pd.DataFrame(
        rows, columns=["scenario", "dispatcher", "seed", "t_s", "throughput_per_min"]
    )
    smooth = rolling_mean(frame, 3)
    got = {(int(r.seed), r.t_s): r.throughput_per_min for r in smooth.itertuples()}
    assert got == {(1, 200.0): 3.0, (1, 300.0): 6.0, (1, 400.0): 9.0, (2, 200.0): 5.0}
    assert rolling_mean(frame, 1) is frame
