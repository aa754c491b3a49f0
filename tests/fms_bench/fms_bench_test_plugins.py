"""Dispatchers the fms_bench tests register at run time (not a test module).

``Boom`` raises mid-run, as a broken plugin would. ``Interrupting`` raises
``KeyboardInterrupt`` as Ctrl-C would. ``TinyLearner`` is a rule with the learner hooks the
runner calls: kwargs, ``save_policy`` / ``load_policy`` / ``set_evaluation`` and ``stats``.
``SaveFails`` is a TinyLearner whose ``save_policy`` raises. ``NoZones`` refuses zone control
when it is bound, as a dispatcher that cannot drive a plant says so.
"""

from __future__ import annotations

import json
import multiprocessing
import os
from pathlib import Path

import numpy as np

from dispatchers.rules import NearestStationFirst
from fms.plant import Plant


class Boom(NearestStationFirst):
    """Raises at the first decision after 100 simulated seconds."""

    def decide(self, agv: int) -> int:
        assert self.plant is not None
        if self.plant.now > 100.0:
            raise RuntimeError("boom at t > 100 s")
        return super().decide(agv)


class Interrupting(NearestStationFirst):
    """Raises KeyboardInterrupt at its first decision, like Ctrl-C during the run."""

    def decide(self, agv: int) -> int:
        raise KeyboardInterrupt


class Dying(NearestStationFirst):
    """Kills the worker process it runs in, as the out-of-memory killer would."""

    def decide(self, agv: int) -> int:
        if multiprocessing.current_process().name != "MainProcess":
            os._exit(17)
        raise RuntimeError("Dying is only for pool workers")


class TinyLearner(NearestStationFirst):
    """NSF with a setting, a policy file and statistics, like a learner."""

    def __init__(self, *, alpha: float = 0.5, epsilon: dict[str, str] | None = None) -> None:
        super().__init__()
        if not 0 < alpha <= 1:
            raise ValueError(f"alpha must be in (0, 1], got {alpha}")
        self.alpha = alpha
        self.epsilon = epsilon or {}
        self.evaluation = False
        self.loaded: str | None = None

    def set_evaluation(self, on: bool) -> None:
        self.evaluation = on

    def save_policy(self, path: Path) -> None:
        Path(path).write_text(json.dumps({"alpha": self.alpha}))

    def load_policy(self, path: Path) -> None:
        self.loaded = json.loads(Path(path).read_text())["alpha"]

    def stats(self) -> dict[str, object]:
        return {
            "table_entries": 42,
            "bytes": 1024,
            "alpha": self.alpha,
            "evaluation": self.evaluation,
            "loaded_alpha": self.loaded,
            "epsilon": dict(self.epsilon),
        }


class SaveFails(TinyLearner):
    """A learner whose policy cannot be saved, as on a full disk."""

    def save_policy(self, path: Path) -> None:
        raise OSError("disk full")


class NoZones(NearestStationFirst):
    """NSF that refuses zone control when bound: a refusal before any run."""

    def bind(self, plant: Plant, rng: np.random.Generator) -> None:
        if plant.zone_control:
            raise ValueError("no-zones cannot drive a plant under zone control")
        super().bind(plant, rng)
