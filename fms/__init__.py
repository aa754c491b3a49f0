"""fms: a SimPy model of the paper's flexible manufacturing system with AGVs.

The model only: layout, scenario, plant processes, metrics and the decision interface.
Deciders live in ``dispatchers`` and ``learners`` and plug in through ``fms.plant.Controller``.
"""

__version__ = "0.1.0"
