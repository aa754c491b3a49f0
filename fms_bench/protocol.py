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
import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import testbeds
from fms.scenario import Scenario
from fms_bench.workspace import normalise_json, package_version
from learners.policy import TRAINED_ON, PolicyError, read_policy_meta

ALLOW_OTHER_SCENARIO = "--allow-other-scenario"
"""The command-line flag that permits loading a policy trained on another scenario."""


def scenario_digest(scenario: Scenario) -> str:
    """SHA-256 of the resolved scenario, name and description left out (a renamed copy of a
    scenario is the same plant)."""
    anonymous = dataclasses.replace(scenario, name="-", description="")
    text = testbeds.of(scenario).scenario_to_toml(anonymous)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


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
        "agvs": testbeds.of(scenario).agents(scenario),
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
    agents = testbeds.of(scenario).agents(scenario)
    if agvs != agents:
        raise PolicyError(
            f"{path}: policy trained with {agvs} AGV(s), scenario {scenario.name!r} has {agents}"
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


TRAINED_POLICY = "policy.npz"
"""The file name ``fms-bench train`` saves each run's policy under, in its run directory."""

HELD_OUT_START = 1001
"""The first held-out seed of ``fms-bench evaluate``: far from the training seeds 1..N."""

PROTOCOL_FILE = "protocol.json"
"""What ``fms-bench evaluate`` evaluated, written into its output directory for the report."""


@dataclass(frozen=True)
class TrainedRun:
    """A finished training run whose policy ``fms-bench evaluate`` can load.

    Attributes:
        directory: the run directory.
        scenario: the scenario it trained on (its ``scenario.toml``).
        dispatcher: the dispatcher id.
        kwargs: the dispatcher's user settings, as the run recorded them.
        seed: the training seed.
        horizon_s: simulated seconds of training.
        policy: the saved policy file.
    """

    directory: Path
    scenario: Scenario
    dispatcher: str
    kwargs: Mapping[str, Any]
    seed: int
    horizon_s: float
    policy: Path


def find_trained(root: Path) -> list[TrainedRun]:
    """Every finished run under ``root`` (``<scenario>/<dispatcher>/seed-<n>``) that saved a
    policy as ``fms-bench train`` does, sorted by scenario, dispatcher and seed.

    Raises:
        ScenarioError: a run's ``scenario.toml`` no longer loads.
        PolicyError: a run holds a policy beside a ``summary.json`` that cannot be read.
    """
    found = []
    for directory in sorted(path for path in root.glob("*/*/seed-*") if path.is_dir()):
        policy = directory / TRAINED_POLICY
        summary_path = directory / "summary.json"
        if not policy.is_file() or not summary_path.is_file():
            continue  # not a finished training run
        try:
            summary = json.loads(summary_path.read_text(encoding="utf-8"))
            if not isinstance(summary, dict):
                raise ValueError("not a JSON object")
            dispatcher, seed = str(summary["dispatcher"]), int(summary["seed"])
            horizon_s = float(summary["horizon_s"])
        except (OSError, ValueError, KeyError, TypeError) as error:
            # A policy beside a summary that cannot be read is a damaged training run: said
            # by name, not passed over as if there were none.
            raise PolicyError(
                f"{summary_path}: unreadable ({error}); the policy beside it cannot be "
                "evaluated: train that run again, or move its folder out"
            ) from None
        found.append(
            TrainedRun(
                directory=directory,
                scenario=testbeds.load_scenario(directory / "scenario.toml"),
                dispatcher=dispatcher,
                kwargs=dict(summary.get("dispatcher_kwargs") or {}),
                seed=seed,
                horizon_s=horizon_s,
                policy=policy,
            )
        )
    return sorted(found, key=lambda run: (run.scenario.name, run.dispatcher, run.seed))


def pair_policies(trained: list[TrainedRun], held_out: list[int]) -> dict[int, TrainedRun]:
    """Which policy evaluates which held-out seed: the j-th held-out seed (in the order given)
    gets the policy of the j-th training seed (sorted), cycling when there are more held-out
    seeds than policies. With as many of each, every frozen run is an independent replication
    of training and evaluation, so the t-interval over them counts both sources of variance."""
    ordered = sorted(trained, key=lambda run: run.seed)
    return {seed: ordered[j % len(ordered)] for j, seed in enumerate(held_out)}
