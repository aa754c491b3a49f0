"""One benchmark run: build the dispatcher, simulate, write the run's files."""

from __future__ import annotations

import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from dispatchers import make, resolve
from fms.metrics import TIMESERIES_COLUMNS
from fms.run import simulate
from fms.scenario import Scenario, scenario_to_toml
from fms_bench.workspace import (
    RESULT_COLUMNS,
    provenance,
    run_dir,
    to_csv,
    to_json,
    write_atomic,
)


@dataclass(frozen=True)
class RunSpec:
    """What to run: one scenario, one dispatcher, one seed, one horizon.

    Attributes:
        scenario: the resolved scenario.
        dispatcher: a registered dispatcher id or bare name.
        seed: the run's seed.
        horizon_s: simulated seconds.
        debug: check the plant's invariants after every event.
    """

    scenario: Scenario
    dispatcher: str
    seed: int
    horizon_s: float
    debug: bool = False


def execute(spec: RunSpec, out_root: Path) -> dict[str, Any]:
    """Run ``spec`` and write its files under ``out_root``; return its ``results.csv`` row.

    The summary is written last, so a run directory with a ``summary.json`` is complete.
    """
    dispatcher_id = resolve(spec.dispatcher).id
    started = datetime.now(UTC).isoformat(timespec="seconds")
    clock = time.perf_counter()
    result = simulate(
        spec.scenario,
        make(dispatcher_id),
        seed=spec.seed,
        horizon_s=spec.horizon_s,
        debug=spec.debug,
    )
    wall_s = time.perf_counter() - clock
    summary: dict[str, Any] = {"dispatcher": dispatcher_id, **result.summary}
    summary["wall_s"] = wall_s
    summary["wall_actions_per_s"] = summary["primitive_actions"] / wall_s if wall_s > 0 else None
    directory = run_dir(out_root, spec.scenario.name, dispatcher_id, spec.seed)
    write_atomic(directory / "timeseries.csv", to_csv(TIMESERIES_COLUMNS, result.timeseries))
    write_atomic(directory / "scenario.toml", scenario_to_toml(spec.scenario))
    write_atomic(
        directory / "provenance.json", to_json(provenance(wall_s=wall_s, started_utc=started))
    )
    write_atomic(directory / "summary.json", to_json(summary))
    row = {column: summary.get(column) for column in RESULT_COLUMNS}
    row["status"] = "ok"
    row["error"] = ""
    return row
