"""Scenarios: every setting of one benchmark plant, as typed, frozen, validated data.

One package, three concepts:

- ``fms.scenario.config``: the dataclasses (:class:`Scenario` and its tables) and the rules
  each value must keep, whether it comes from a file, a dict or a constructor call;
- ``fms.scenario.files``: the plant's scenario files, read by the scenario-file loader
  (``fms.loader``), the built-in scenarios and the suite, and writing a scenario back;
- ``fms.scenario.fit``: whether a scenario fits the layout it names.

Errors are :class:`ScenarioError` (a ``ValueError``) naming the file and the dotted key.
"""

from __future__ import annotations

from fms.scenario.config import (
    PART_MIX_TOLERANCE,
    SCORES,
    AgvConfig,
    ArrivalConfig,
    BreakdownConfig,
    DemandPhase,
    MachineConfig,
    MetricsConfig,
    RewardConfig,
    Scenario,
    ScenarioError,
)
from fms.scenario.files import (
    builtin_scenarios,
    load_scenario,
    replace_in,
    scenario_from_dict,
    scenario_to_dict,
    scenario_to_toml,
    suite_scenarios,
)
from fms.scenario.fit import check_layout

__all__ = [
    "PART_MIX_TOLERANCE",
    "SCORES",
    "AgvConfig",
    "ArrivalConfig",
    "BreakdownConfig",
    "DemandPhase",
    "MachineConfig",
    "MetricsConfig",
    "RewardConfig",
    "Scenario",
    "ScenarioError",
    "builtin_scenarios",
    "check_layout",
    "load_scenario",
    "replace_in",
    "scenario_from_dict",
    "scenario_to_dict",
    "scenario_to_toml",
    "suite_scenarios",
]
