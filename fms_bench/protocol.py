"""The train/evaluate protocol: what a policy file was trained on, and whether it fits a run.

A policy saved by a run records (under ``"trained_on"`` in its metadata, see
``learners.policy``) the dispatcher id and version, its settings, the AGV count, the scenario's
name and digest, the training seeds and simulated seconds, and the package version. Before a
run loads a policy, :func:`check_fit` compares that record with the run: another dispatcher or
AGV count is refused; another scenario is refused unless the run allows a transfer study, and
then the run is marked as a transfer.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fms.scenario import Scenario, scenario_to_toml
from fms_bench.workspace import normalise_json, package_version
from learners.policy import TRAINED_ON, PolicyError, read_policy_meta

ALLOW_OTHER_SCENARIO = "--allow-other-scenario"
"""The command-line flag that permits loading a policy trained on another scenario."""


def scenario_digest(scenario: Scenario) -> str:
    """SHA-256 of the resolved scenario, name and description left out (a renamed copy of a
    scenario is the same plant)."""
    anonymous = dataclasses.replace(scenario, name="-", description="")
    return hashlib.sha256(scenario_to_toml(anonymous).encode("utf-8")).hexdigest()


def trained_on(
    *,
    dispatcher: str,
    settings: Mapping[str, Any],
    scenario: Scenario,
    seed: int,
    horizon_s: float,
    before: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The ``"trained_on"`` record of a policy learned in one run.

    Args:
        dispatcher: the run's dispatcher id.
        settings: its kwargs (the registry's defaults and the user's).
        scenario: the run's scenario.
        seed: the run's seed.
        horizon_s: its simulated seconds.
        before: the record of a policy the run continued from, whose seeds and seconds add up.
    """
    seeds = [*(before or {}).get("seeds", []), seed]
    total = float((before or {}).get("training_s", 0.0)) + horizon_s
    return {
        "dispatcher": dispatcher,
        "settings": normalise_json(dict(settings)),
        "agvs": scenario.agvs.count,
        "scenario": scenario.name,
        "scenario_digest": scenario_digest(scenario),
        "seeds": seeds,
        "horizon_s": horizon_s,
        "training_s": total,
        "package_version": package_version(),
    }


@dataclass(frozen=True)
class Fit:
    """How a policy file fits a run that loads it.

    Attributes:
        record: the policy's ``"trained_on"`` record (empty for a plugin's own file format).
        transfer: the policy was trained on another scenario (allowed by the run).
    """

    record: Mapping[str, Any]
    transfer: bool


def read_trained_on(path: Path) -> dict[str, Any] | None:
    """The ``"trained_on"`` record of the policy file ``path``; None for a file that is not a
    learners' ``.npz`` policy (a plugin's own format, which only the plugin can check)."""
    try:
        meta = read_policy_meta(path)
    except PolicyError:
        return None
    record = meta.get(TRAINED_ON)
    return dict(record) if isinstance(record, Mapping) else {}


def check_fit(
    path: Path, *, dispatcher: str, scenario: Scenario, allow_other_scenario: bool
) -> Fit:
    """Whether the policy in ``path`` may be loaded into a run of ``dispatcher`` on ``scenario``.

    Raises:
        PolicyError: one line naming the file, what it was trained on and what the run has.
    """
    record = read_trained_on(path)
    if record is None:
        return Fit(record={}, transfer=False)
    if not record:
        if allow_other_scenario:
            return Fit(record={}, transfer=True)
        raise PolicyError(
            f"{path}: the policy does not record what it was trained on (saved outside a "
            f"fms-bench run); add {ALLOW_OTHER_SCENARIO} to load it anyway"
        )
    trained_by = record.get("dispatcher")
    if trained_by != dispatcher:
        raise PolicyError(
            f"{path}: policy trained by {trained_by}, not {dispatcher}; a policy loads only "
            "into the dispatcher (id and version) that trained it"
        )
    agvs = record.get("agvs")
    if agvs != scenario.agvs.count:
        raise PolicyError(
            f"{path}: policy trained with {agvs} AGV(s), scenario {scenario.name!r} has "
            f"{scenario.agvs.count}"
        )
    digest = record.get("scenario_digest")
    if digest == scenario_digest(scenario):
        return Fit(record=record, transfer=False)
    if allow_other_scenario:
        return Fit(record=record, transfer=True)
    raise PolicyError(
        f"{path}: policy trained on scenario {record.get('scenario')!r}, this run's scenario "
        f"{scenario.name!r} is another plant (scenario digests differ); evaluate on "
        f"--scenario {record.get('scenario')}, or add {ALLOW_OTHER_SCENARIO} for a transfer study"
    )
