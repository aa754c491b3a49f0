"""``fms-bench list``: the built-in scenarios and the registered dispatchers."""

from __future__ import annotations

import testbeds
from dispatchers import registered
from fms_bench.cli.checks import plugin_health


def command_list() -> int:
    """Print every built-in scenario (its first description line; suite ones marked with
    their score) and every registered dispatcher (a plugin that cannot load marked BROKEN)."""
    names = testbeds.builtin_scenarios()
    specs = registered()
    # One width for both tables, so that long ids (plugins) keep the columns aligned.
    width = max(len(text) for text in [*names, *(spec.id for spec in specs)])
    print("scenarios:")
    for name in names:
        scenario = testbeds.load_scenario(name)
        summary = scenario.description.splitlines()[0] if scenario.description else ""
        if getattr(scenario, "suite", False):  # plant scenarios belong to the suite or not
            summary = f"[suite, {scenario.metrics.score}] {summary}"
        print(f"  {name:<{width}}  {summary}".rstrip())
    print("dispatchers:")
    for spec in specs:
        print(f"  {spec.id:<{width}}  {spec.family:<8} {plugin_health(spec)}".rstrip())
    return 0
