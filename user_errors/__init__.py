"""The one base class of every error that is the user's mistake, not the program's.

A scenario, layout or settings file that does not load, an unknown dispatcher, a policy file
that does not fit, a report that cannot be built from the folders named, a bad command line:
each package raises its own subclass of :class:`UserError`, and the ``fms-bench`` command
turns any of them into one line on stderr and exit code 2, where any other exception is a
bug with its traceback.

This package imports nothing, so that every package may import it: the plant (``fms``), the
learners' domain-free core and the testbeds as well as the runner above them.
"""

from __future__ import annotations

__all__ = ["UserError"]


class UserError(Exception):
    """A mistake of the user's: a bad file, name, value or combination of options.

    Its message is one line that names what is wrong and, where one exists, what to do
    instead; it is shown as it is, without a traceback. Subclasses keep their older bases
    too (``ScenarioError`` is still a ``ValueError``), so code that catches those still works.
    """
