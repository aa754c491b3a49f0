"""The report's online-against-frozen section: its figures from run files."""

from __future__ import annotations

import pandas as pd
import pytest

from reports.evaluation import online_throughput


def test_online_throughput_is_the_mean_of_the_last_tenth_of_the_windows() -> None:
    frame = pd.DataFrame({"throughput_per_min": [float(v) for v in range(1, 21)]})
    assert online_throughput(frame) == 19.5  # windows 19 and 20
    short = pd.DataFrame({"throughput_per_min": [1.0, 2.0, 4.0]})
    assert online_throughput(short) == 4.0  # at least one window
    assert online_throughput(frame, share=0.25) == pytest.approx((16 + 17 + 18 + 19 + 20) / 5)
