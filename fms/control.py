"""The decision interface between the plant and whatever drives its AGVs.

An AGV reaches a decision point whenever its last action (primitive or task) has ended, the
paper's tau_continue scheme: only that AGV chooses, seeing what the others are doing now. The
plant then calls ``controller.decide(agv)``. The controller answers with an action code
(``fms.actions``) at once, the fast path, or with a SimPy event that it triggers later with the
action as the event's value; the AGV waits on that event. An external driver
(``fms.run.Stepper``) uses the second form to step the model one decision at a time, with no
threads.
"""

from __future__ import annotations

from collections.abc import Generator
from enum import StrEnum
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
import simpy

if TYPE_CHECKING:
    from fms.plant import Plant


ProcessGenerator = Generator[simpy.Event, Any, None]
"""The type of a SimPy process function's generator."""


class Level(StrEnum):
    """What a controller's answers mean."""

    TASK = "task"
    """Task codes (idle, DMi, DAi); the plant's router carries each out by shortest path."""
    PRIMITIVE = "primitive"
    """Primitive codes (left, forward, right, unload, idle, load-i), one per decision."""


@runtime_checkable
class Controller(Protocol):
    """What the plant needs from a decider. Dispatchers and learners implement it."""

    @property
    def level(self) -> Level:
        """Whether ``decide`` answers with task codes or primitive codes."""
        ...

    def bind(self, plant: Plant, rng: np.random.Generator) -> None:
        """Attach to a new run before it starts; ``rng`` is the run's dispatcher stream."""
        ...

    def decide(self, agv: int) -> int | simpy.Event:
        """Choose the next action of AGV ``agv`` (0-based), or return an event that will."""
        ...


class ControllerError(RuntimeError):
    """A controller answered with something that is not an action of its level."""
