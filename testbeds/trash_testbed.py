"""The two-robot trash collection task as a testbed (``docs/testbeds.md``, ``docs/trash.md``).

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
    act(robot, view, reward, now) -> int        # a testbeds.trash.Action code
    finish(robot, view, reward, now, terminal) -> None
    single_robot: bool     # drive one robot from robots.single_start (else every start)

and optionally ``set_evaluation(on)`` with an ``evaluating`` property (the frozen episode).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from testbeds import trash_scenario
from testbeds.base import Outcome, ProgressCallback, controller_entry
from testbeds.trash import (
    FIGURE_1,
    N_CANS,
    Episode,
    TrashWorld,
    floor_plan,
    run_episode,
    served_labels,
)
from testbeds.trash_scenario import TrashScenario

TIMESERIES_COLUMNS = (
    "t_steps",
    "episode",
    "steps",
    "finished",
    "behaviours",
    "t1_robot",
    "t2_robot",
)
"""Columns of a trash run's ``timeseries.csv``, one row per episode: the run's clock at the
episode's end, its number (from 1), its steps, whether it was done (1) or cut (0), the
behaviours the robots started, and the robot (1-based, 0 for none) that put each can's trash
in the Dump."""

CONTROLLERS: dict[str, tuple[str, dict[str, Any]]] = {
    "single-hrl": ("learners.trash:TrashHRL", {"mode": "single"}),
    "selfish-hrl": ("learners.trash:TrashHRL", {"mode": "selfish"}),
    "coop-hrl": ("learners.trash:TrashHRL", {"mode": "coop"}),
    "com-coop-hrl": ("learners.trash:TrashHRL", {"mode": "com-coop"}),
    "flat-q": ("learners.trash:TrashFlatQ", {}),
    "nearest-can": ("dispatchers.trash:NearestCan", {}),
}
"""Dispatcher name (its id without the version) -> the trash controller it names here, and
the kwargs that replace the registry's plant-specific defaults (``mode``)."""


PAPER_SPLIT = (2, 1)
"""Figure 2's split: T1 served by A2, T2 by A1 (the robot nearer each can's room)."""


def make_world(scenario: TrashScenario, *, single_robot: bool) -> TrashWorld:
    """The scenario's world: every robot of ``robots.start``, or one from ``single_start``."""
    starts = (scenario.robots.single_start,) if single_robot else scenario.robots.start
    return TrashWorld(
        FIGURE_1, starts=starts, durations=scenario.durations, capacity=scenario.robots.capacity
    )


def _row(clock: int, number: int, episode: Episode) -> tuple[float, ...]:
    return (
        float(clock),
        float(number),
        float(episode.steps),
        float(episode.finished),
        float(episode.behaviours),
        *(float(robot) for robot in episode.served),
    )


def summarize(
    scenario: TrashScenario,
    world: TrashWorld,
    episodes: list[Episode],
    *,
    steps: int,
    behaviours: int,
    policy: Episode | None,
) -> dict[str, Any]:
    """The run's figures (``docs/trash.md`` section 7)."""
    n = len(episodes)
    tail = episodes[n - max(1, round(n * scenario.metrics.tail_share)) :] if n else []
    mean = float(np.mean([e.steps for e in tail])) if tail else None
    done_tail = [e for e in tail if e.finished]
    served_share = {
        f"T{k + 1}": [
            sum(1 for e in done_tail if e.served[k] == robot + 1) / len(done_tail)
            if done_tail
            else None
            for robot in range(world.n_robots)
        ]
        for k in range(N_CANS)
    }
    split = (
        sum(1 for e in done_tail if e.served == PAPER_SPLIT) / len(done_tail)
        if done_tail and world.n_robots == 2
        else None
    )
    summary: dict[str, Any] = {
        "scenario": scenario.name,
        "testbed": "trash",
        "headline": "mean_steps_per_episode",
        "headline_value": mean,
        "headline_better": "lower",
        "measures": [
            "mean_steps_per_episode",
            "episodes",
            "mean_steps_per_episode_whole_run",
            "paper_split_share",
        ],
        "learning_curves": [{"x": "episode", "y": "steps", "log": True}],
        "horizon_unit": "steps",
        "steps": steps,
        "robots": world.n_robots,
        "primitive_actions": behaviours,
        "episodes": n,
        "episodes_finished": sum(1 for e in episodes if e.finished),
        "episodes_cut": sum(1 for e in episodes if not e.finished),
        "tail_episodes": len(tail),
        "mean_steps_per_episode": mean,
        "mean_steps_per_episode_whole_run": (
            float(np.mean([e.steps for e in episodes])) if episodes else None
        ),
        "first_episode_steps": episodes[0].steps if episodes else None,
        "served_share": served_share,
        "paper_split_share": split,
    }
    if policy is not None:
        summary["policy_episode"] = {
            "steps": policy.steps,
            "finished": policy.finished,
            "served": list(policy.served),
        }
        # What the report draws (reports.routes): the learned policy as Figure 2 draws it.
        summary["routes"] = {
            "title": f"{policy.steps} steps" + ("" if policy.finished else ", cut"),
            "caption": (
                "The learned policy as the paper's Figure 2 draws it: the episode played "
                "frozen after the run, each robot's route (A1 blue, A2 red) and the cans it "
                "put in the Dump."
            ),
            "plan": floor_plan(world.layout),
            "paths": [[list(cell) for cell in path] for path in policy.paths],
            "labels": served_labels(policy.served, world.n_robots),
        }
    return summary


class TrashTestbed:
    """The trash collection task: horizons in steps, robots as agents."""

    name = "trash"
    horizon_unit = "steps"
    default_horizon = 200_000.0
    """``--horizon`` when none is given: about 3,000 episodes of the cooperating pair, which
    then finish within a few steps of the optimum (docs/trash.md section 9)."""
    baselines: tuple[str, ...] = ("nearest-can-v0",)

    def builtin_scenarios(self) -> list[str]:
        """``testbeds/data/trash*.toml``."""
        return trash_scenario.builtin_scenarios()

    def load_scenario(self, source: str | Path) -> TrashScenario:
        """``testbeds.trash_scenario.load_scenario``."""
        return trash_scenario.load_scenario(source)

    def scenario_to_toml(self, scenario: Any) -> str:
        """``testbeds.trash_scenario.scenario_to_toml``."""
        return trash_scenario.scenario_to_toml(scenario)

    def check(self, scenario: Any, source: str) -> None:
        """A trash scenario names no other file: nothing more to check."""

    def agents(self, scenario: Any) -> int:
        """The robot count of ``robots.start``."""
        return len(scenario.robots.start)

    def factory_for(
        self, dispatcher_id: str, factory: Callable[..., Any]
    ) -> tuple[Callable[..., Any], dict[str, Any]]:
        """The trash controller of ``CONTROLLERS`` for the dispatcher's name, and the kwargs
        that replace the registry's plant defaults (``mode``)."""
        return controller_entry(dispatcher_id, CONTROLLERS, "trash task")

    def controller(
        self, dispatcher_id: str, factory: Callable[..., Any], kwargs: Mapping[str, Any]
    ) -> Any:
        """The trash controller for the dispatcher, with the user's settings."""
        target, defaults = self.factory_for(dispatcher_id, factory)
        return target(**{**kwargs, **defaults})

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
            rows.append(_row(clock, len(episodes), episode))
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
