"""The dispatcher protocol and the base class of the vehicle-initiated rules."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from fms.actions import IDLE_TASK
from fms.control import Level
from fms.plant import Controller, Plant


@runtime_checkable
class Dispatcher(Controller, Protocol):
    """A decider the benchmark can run: a ``fms.plant.Controller``.

    ``bind(plant, rng)`` is called once per run before it starts, ``decide(agv)`` at every
    decision point of every AGV, answering with one action of ``level``: task codes for
    ``Level.TASK`` (the plant's router drives), primitive codes for ``Level.PRIMITIVE``.
    A dispatcher must draw all its randomness from the ``rng`` it is bound with, so that a run
    is reproducible from its seed.
    """


class TaskRule:
    """Base of the vehicle-initiated dispatching rules (Egbelu & Tanchoco, 1984).

    A vehicle that has become free picks one open request (``fms.actions``: a material
    request per type, an assembly request per Pi); with none open it idles once and decides
    again. The plant reserves what the chosen request serves, so no two AGVs serve the same
    request. Subclasses define ``choose``; ties are broken by the oldest request, then the
    lowest request id, so every rule is deterministic.
    """

    level = Level.TASK

    def __init__(self) -> None:
        self.plant: Plant | None = None
        self.rng: np.random.Generator | None = None

    def bind(self, plant: Plant, rng: np.random.Generator) -> None:
        """Attach to a new run."""
        self.plant = plant
        self.rng = rng

    def decide(self, agv: int) -> int:
        """The task serving the chosen open request, or idle if none is open."""
        plant = self.plant
        assert plant is not None, "bind() first"
        since = plant.request_since
        requests = [r for r in range(len(since)) if since[r] >= 0.0]
        if not requests:
            return IDLE_TASK
        return self.choose(plant, agv, requests) + 1

    def choose(self, plant: Plant, agv: int, requests: list[int]) -> int:
        """Pick one of ``requests`` (non-empty list of open request ids) for ``agv``."""
        raise NotImplementedError
