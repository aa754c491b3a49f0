"""learners: the paper's hierarchical multi-agent learners on a domain-agnostic MAXQ core.

``learners.maxq`` and ``learners.schedules`` know nothing about any domain; ``learners.agv``
and ``learners.agv_dispatchers`` put them on the AGV plant, ``learners.taxi`` on Dietterich's
taxi.
"""
