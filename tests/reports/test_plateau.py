"""The plateau check tells a learning curve still rising from one that has levelled off."""

from __future__ import annotations

import numpy as np
import pandas as pd

from reports.plateau import plateau_check, plateau_table


def _series(slope: float, seeds: int = 3, windows: int = 100) -> pd.DataFrame:
    rng = np.random.default_rng(0)
    rows = []
    for seed in range(1, seeds + 1):
        for w in range(windows):
            level = 2.0 + slope * w + rng.normal(0.0, 0.05)
            rows.append({"dispatcher": "coop-hrl-v0", "seed": seed, "t_s": 600.0 * (w + 1),
                         "throughput_per_min": level})
    return pd.DataFrame(rows)


def test_a_rising_curve_is_still_rising_and_a_flat_one_has_a_plateau() -> None:
    rising = plateau_check(_series(0.01), warmup_s=0.0)
    flat = plateau_check(_series(0.0), warmup_s=0.0)
    assert rising is not None and rising["verdict"] == "still rising"
    assert flat is not None and flat["verdict"] == "plateau"
    one_seed = plateau_check(_series(0.01, seeds=1), warmup_s=0.0)
    assert one_seed is not None and one_seed["verdict"] == "still rising"


def test_too_short_a_run_gives_no_verdict_and_the_table_names_each_learner() -> None:
    assert plateau_check(_series(0.0, windows=8), warmup_s=0.0) is None
    table = plateau_table(_series(0.0), ["coop-hrl-v0"], warmup_s=0.0, horizon_s=60_000.0)
    assert table is not None and table.rows[0][0] == "`coop-hrl-v0`"
    assert table.rows[0][-1] == "plateau"
