"""The plant's own error, in a module of its own: ``fms.plant``'s other modules are compiled
(mypyc, setup.py), and a compiled class cannot derive from ``AssertionError``."""


class InvariantError(AssertionError):
    """The plant's state broke a rule that must always hold (a bug, never a user error)."""
