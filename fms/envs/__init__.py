"""Gymnasium and PettingZoo interfaces to the plant: ``pip install 'fms-bench[rl]'``.

* ``aec_env(scenario=..., level="task" | "primitive", horizon_s=...)``: the plant as a
  PettingZoo AEC environment, one agent per AGV, following the simulation's decision epochs;
  ``raw_env`` is the same without PettingZoo's checking wrappers.
* ``FleetDispatch-v0``: the whole fleet dispatched centrally at the plant's events, a request
  slot (or a rule) per decision, masked (``fms.envs.fleet_env.FleetDispatchEnv``).
* ``AGV-v0``: the one-AGV plant as a Gymnasium environment, registered when this package is
  imported, so ``gymnasium.make("fms.envs:AGV-v0", scenario="paper")`` works with nothing
  imported first. ``gymnasium.make_vec("fms.envs:AGV-batched-v0", num_envs=..., workers=...)``
  gives ``AgvVectorEnv``: the same environments in batches stepped by worker processes
  (``fms.envs.gym_vector``).

Both run the very plant ``fms.run.simulate`` runs (through ``fms.run.Stepper``), with the
same random streams for the same seed. This package is an interface layer: ``fms`` itself
never imports it, nor gymnasium or pettingzoo.
"""

import gymnasium

from fms.envs.aec import FmsAecEnv, aec_env, raw_env
from fms.envs.core import Observer
from fms.envs.fleet import FleetView
from fms.envs.fleet_env import FleetDispatchEnv
from fms.envs.gym_env import AgvEnv
from fms.envs.gym_vector import AgvVectorEnv

__all__ = [
    "AgvEnv",
    "AgvVectorEnv",
    "FleetDispatchEnv",
    "FleetView",
    "FmsAecEnv",
    "Observer",
    "aec_env",
    "raw_env",
]

GYM_ID = "AGV-v0"
"""The Gymnasium id of ``AgvEnv``; make it as ``"fms.envs:AGV-v0"``."""

if GYM_ID not in gymnasium.registry:
    gymnasium.register(id=GYM_ID, entry_point="fms.envs.gym_env:AgvEnv")

BATCHED_ID = "AGV-batched-v0"
"""``AGV-v0`` with ``AgvVectorEnv`` as its vector entry point (make_vec's default for it).

A separate id, so that ``make_vec("fms.envs:AGV-v0", ...)`` keeps Gymnasium's own default
(``SyncVectorEnv``, which takes ``wrappers`` and has ``call``); ``make("...AGV-batched-v0")``
is ``AGV-v0``."""

if BATCHED_ID not in gymnasium.registry:
    gymnasium.register(
        id=BATCHED_ID,
        entry_point="fms.envs.gym_env:AgvEnv",
        # Batches of plants per worker process (fms.envs.gym_vector), not one process per plant.
        vector_entry_point="fms.envs.gym_vector:AgvVectorEnv",
    )

FLEET_ID = "FleetDispatch-v0"
"""The Gymnasium id of ``FleetDispatchEnv``; make it as ``"fms.envs:FleetDispatch-v0"``."""

if FLEET_ID not in gymnasium.registry:
    gymnasium.register(id=FLEET_ID, entry_point="fms.envs.fleet_env:FleetDispatchEnv")
