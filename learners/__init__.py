"""learners: the paper's hierarchical multi-agent learners on a domain-agnostic MAXQ core.

``learners.maxq``, ``learners.schedules``, ``learners.policy`` and ``learners.flatq`` know
nothing about any domain; ``learners.agv`` and ``learners.agv_dispatchers`` put them on the
AGV plant. The other testbeds' task graphs and learners sit in their own packages
(``testbeds.taxi``, ``testbeds.trash``).
"""
