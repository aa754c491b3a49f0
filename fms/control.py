"""The words of the decision interface, below the plant: levels of answers, bad answers.

An AGV reaches a decision point whenever its last action (primitive or task) has ended, the
paper's tau_continue scheme: only that AGV chooses, seeing what the others are doing now. The
plant then calls ``controller.decide(agv)``. The controller answers with an action code
(``fms.actions``) at once, the fast path, or with a SimPy event that it triggers later with the
action as the event's value; the AGV waits on that event. An external driver
(``fms.run.Stepper``) uses the second form to step the model one decision at a time, with no
threads.

The ``Controller`` protocol itself is ``fms.plant.Controller``: it names the ``Plant`` a
controller binds to, and the plant names it, so both live in one module. What the plant's
processes call on a bound controller, ``Decider``, is here, below both. This module imports
nothing of ``fms``; the plant and the deciders import it.
"""

from __future__ import annotations

from collections.abc import Generator
from enum import StrEnum
from typing import Any, Protocol, runtime_checkable

import simpy

ProcessGenerator = Generator[simpy.Event, Any, None]
"""The type of a SimPy process function's generator."""


class Level(StrEnum):
    """What a controller's answers mean."""

    TASK = "task"
    """Task codes (idle, DMi, DAi); the plant's router carries each out by shortest path."""
    PRIMITIVE = "primitive"
    """Primitive codes (left, forward, right, unload, idle, load-i), one per decision."""


class ControllerError(RuntimeError):
    """A controller answered with something that is not an action of its level."""


@runtime_checkable
class Decider(Protocol):
    """What the plant's processes call on their controller once it is bound: its level and
    ``decide`` (``fms.plant.Controller`` adds ``bind``)."""

    @property
    def level(self) -> Level:
        """Whether ``decide`` answers with task codes or primitive codes."""
        ...

    def decide(self, agv: int) -> int | simpy.Event:
        """Choose the next action of AGV ``agv`` (0-based), or return an event that will."""
        ...
