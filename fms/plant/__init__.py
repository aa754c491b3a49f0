"""The simulated plant (``Plant``) and what deciders need to know of it.

One concept a module: ``model`` (the ``Plant`` and its ``Controller`` protocol), ``state``
(what there is: buffers, AGVs, counters, the questions deciders ask), ``requests`` (claims,
requests, diversions), ``machines`` (arrivals and machines), ``agvs`` (the AGV processes).
"""

from fms.plant.model import Controller, Plant
from fms.plant.state import (
    AgvActivity,
    InvariantError,
    Item,
    MachineState,
    WindowStart,
    default_starts,
    edge_means,
)

__all__ = [
    "AgvActivity",
    "Controller",
    "InvariantError",
    "Item",
    "MachineState",
    "Plant",
    "WindowStart",
    "default_starts",
    "edge_means",
]
