"""The two-robot trash collection task as a testbed (``docs/testbeds.md``, ``docs/trash.md``).

One package holds the testbed: ``world`` (the rooms, the robots' behaviours, an episode),
``scenario`` (its scenario files; the built-in in ``data/``), ``episodes`` (a run's episodes
and measures), ``rules`` (the nearest-can rule), ``graph`` (the learners' task graph and state
abstractions, the paper's Figure 1) and ``learners`` (the hierarchical and flat learners).
This module is its plug: :data:`TESTBED`.

A run is as many episodes as fit in the horizon (in steps): each starts with the robots at
their starts and both cans full, and ends when both cans' trash is in the Dump (or is cut
after ``episodes.max_steps``). The learners learn across episodes; the time series has one
row per episode (the learning curve, steps to finish per episode); the summary leads with
``mean_steps_per_episode`` over the last ``metrics.tail_share`` of the episodes. After the
horizon, one more episode is run frozen (learning and exploration off, as evaluation runs)
with every robot's path recorded: the learned policy as the paper's Figure 2 draws it
(``policy_episode`` and ``routes`` in ``summary.json``, drawn by ``reports.routes``).

The controller protocol (what a trash learner implements)::

    bind(world: TrashWorld, rng: numpy.random.Generator) -> None
    act(robot, view, reward, now) -> int        # a testbeds.trash.world.Action code
    finish(robot, view, reward, now, terminal) -> None
    single_robot: bool     # drive one robot from robots.single_start (else every start)

and optionally ``set_evaluation(on)`` with an ``evaluating`` property (the frozen episode).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from testbeds.base import Controller, Controllers, Outcome, ProgressCallback
from testbeds.trash import scenario as trash_scenario
from testbeds.trash.episodes import (
    TIMESERIES_COLUMNS,
    Episode,
    make_world,
    row,
    run_episode,
    summarize,
)
from testbeds.trash.scenario import TrashScenario

_HRL = "testbeds.trash.learners:TrashHRL"

CONTROLLERS = Controllers(
    "trash",
    "the trash task",
    (
        Controller("single-hrl-v0", _HRL, {"mode": "single"}),
        Controller("selfish-hrl-v0", _HRL, {"mode": "selfish"}),
        Controller("coop-hrl-v0", _HRL, {"mode": "coop"}),
        Controller("com-coop-hrl-v0", _HRL, {"mode": "com-coop"}),
        Controller("flat-q-v0", "testbeds.trash.learners:TrashFlatQ"),
        Controller("nearest-can-v0", "testbeds.trash.rules:NearestCan"),
    ),
    method="act",
)
"""The registered dispatcher ids that run on the trash task, and what each builds here: the
paper's learners as trash learners (their ``mode`` fixed by the id, in place of the registry's
plant defaults) and the trash task's rule. Every other id is refused here by name."""


class TrashTestbed:
    """The trash collection task: horizons in steps, robots as agents."""

    name = "trash"
    horizon_unit = "steps"
    default_horizon = 200_000.0
    """``--horizon`` when none is given: about 3,000 episodes of the cooperating pair, which
    then finish within a few steps of the optimum (docs/trash.md section 9)."""
    baselines: tuple[str, ...] = ("nearest-can-v0",)
    controllers = CONTROLLERS

    def builtin_scenarios(self) -> list[str]:
        """``testbeds/trash/data/*.toml``."""
        return trash_scenario.builtin_scenarios()

    def load_scenario(self, source: str | Path) -> TrashScenario:
        """``testbeds.trash.scenario.load_scenario``."""
        return trash_scenario.load_scenario(source)

    def scenario_to_toml(self, scenario: Any) -> str:
        """``testbeds.trash.scenario.scenario_to_toml``."""
        return trash_scenario.scenario_to_toml(scenario)

    def check(self, scenario: Any, source: str) -> None:
        """A trash scenario names no other file: nothing more to check."""

    def agents(self, scenario: Any) -> int:
        """The robot count of ``robots.start``."""
        return len(scenario.robots.start)

    def counts(self, scenario: Any) -> dict[str, int]:
        """The robots' locations, views and flat states (``testbeds.trash.graph.counts``)."""
        from testbeds.trash.graph import counts

        return counts(scenario)

    def simulate(
        self,
        scenario: Any,
        controller: Any,
        *,
        seed: int,
        horizon: float,
        debug: bool = False,
        progress: ProgressCallback | None = None,
    ) -> Outcome:
        """Episodes for ``horizon`` steps (a whole number) with ``controller`` deciding.

        An episode still running at the horizon is cut there and left out of the episodes
        (its steps count in ``steps``), unless no episode ended before it: then it is the
        run's one, cut, episode.
        """
        total = int(horizon)
        if total != horizon or total < 1:
            raise ValueError(f"horizon must be a positive whole number of steps (got {horizon})")
        world = make_world(scenario, single_robot=bool(getattr(controller, "single_robot", False)))
        controller.bind(world, np.random.default_rng(np.random.SeedSequence(seed)).spawn(1)[0])
        cap = scenario.episodes.max_steps
        clock = behaviours = 0
        episodes: list[Episode] = []
        rows: list[tuple[float, ...]] = []
        reported = 0
        while clock < total:
            limit = min(cap, total - clock)
            episode = run_episode(world, controller, clock=clock, max_steps=limit)
            clock += episode.steps
            behaviours += episode.behaviours
            if debug:
                world.check()
            if not episode.finished and limit < cap and episodes:
                break  # the horizon cut it: not an episode of the run
            episodes.append(episode)
            rows.append(row(clock, len(episodes), episode))
            if progress is not None and clock * 50 >= (reported + 1) * total:
                reported = clock * 50 // total
                progress(float(clock))
        policy = None
        if callable(getattr(controller, "set_evaluation", None)):
            was = bool(getattr(controller, "evaluating", False))
            controller.set_evaluation(True)
            policy = run_episode(world, controller, clock=clock, max_steps=cap, record_paths=True)
            controller.set_evaluation(was)
        if progress is not None and reported < 50:
            progress(float(total))
        summary = summarize(
            scenario, world, episodes, steps=clock, behaviours=behaviours, policy=policy
        )
        return Outcome(summary=summary, columns=TIMESERIES_COLUMNS, rows=rows)


TESTBED = TrashTestbed()
"""The trash testbed, as ``testbeds.TESTBEDS`` names it."""
