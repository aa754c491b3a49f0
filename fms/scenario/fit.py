"""Whether a scenario fits its layout: the rules a scenario cannot check on its own.

A :class:`~fms.scenario.Scenario` is valid by itself; :func:`check_layout` checks it against
the layout its ``layout`` key names (one part type per machine, start nodes in the layout,
room for the default starts).
"""

from __future__ import annotations

import difflib

from fms.layout import Layout
from fms.scenario.config import Scenario, ScenarioError


def check_layout(scenario: Scenario, layout: Layout, *, source: str | None = None) -> None:
    """Check that ``scenario`` fits ``layout``, the layout its ``layout`` key names.

    A scenario is valid on its own (see :class:`Scenario`); these rules need the layout too:
    one part type per machine, every ``agvs.start`` node in the layout, and room for the
    default starts (one AGV per location). Everything that puts a scenario on a layout calls
    it: ``fms.plant.Plant``, the command line before any run, the RL environments.

    Args:
        scenario: the scenario.
        layout: its layout, loaded.
        source: where the scenario came from (its file), for the message.

    Raises:
        ScenarioError: naming the key at fault and the layout.
    """
    problem = _misfit(scenario, layout)
    if problem is not None:
        raise problem if source is None else problem.with_source(source)


def _misfit(scenario: Scenario, layout: Layout) -> ScenarioError | None:
    """The first rule of :func:`check_layout` that ``scenario`` breaks on ``layout``."""
    where = f"layout {layout.name!r} ({layout.source})"
    n = layout.n_types
    if scenario.n_types != n:
        return ScenarioError(
            f"arrivals.part_mix has {scenario.n_types} part types but {where} has {n} "
            f"machines (stations D1..D{n}, P1..P{n}): give arrivals.part_mix and "
            "machines.assembly_mean_s one entry per machine",
            key="arrivals.part_mix",
        )
    agvs = scenario.agvs
    nodes = layout.node_ids
    known = set(nodes)
    for i, node in enumerate(agvs.start):
        if node not in known:
            close = difflib.get_close_matches(node, nodes, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            return ScenarioError(
                f"agvs.start[{i}] is {node!r}, which is not a node of {where}{hint}",
                key="agvs.start",
            )
    if not agvs.start and agvs.count > len(nodes):
        return ScenarioError(
            f"agvs.count = {agvs.count} AGVs do not fit on the {len(nodes)} locations of "
            f"{where}: the default starts (agvs.start = []) put one AGV per location; use at "
            f"most {len(nodes)} AGVs or list agvs.start",
            key="agvs.count",
        )
    return None
