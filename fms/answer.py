"""The event a stepped AGV waits on for its decision (``fms.run.Stepper``).

It lives in a module of its own, which stays Python: ``fms/run.py`` is compiled
(``setup.py``), and mypyc cannot compile a subclass of SimPy's ``Event``.
"""

from __future__ import annotations

import simpy
from simpy.core import URGENT


class Answer(simpy.Event):
    """A deferred decision, answered by the stepper's caller.

    Rule: an answer is processed before any other event due at the same instant, as an
    in-process controller's answer is (it returns inside the AGV's own resumption). With a
    plain ``succeed`` the answer would queue behind events already scheduled for now (say a
    machine woken by the AGV's last unload), and the stepped run would drift from
    ``simulate``.
    """

    def answer(self, action: int) -> None:
        """Trigger the event with ``action`` as its value, ahead of the other events now."""
        self._ok = True
        self._value = action
        self.env.schedule(self, URGENT)
