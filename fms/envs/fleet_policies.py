"""Two dispatching rules written over the fleet-dispatch observation alone.

``nearest_station(view)`` chooses what NSF (``nsf-v0``) chooses and ``modified_sttf(view)``
what MOD STTF (``mod-sttf-v0``) chooses, reading nothing but the observation vector and the
mask of ``fms.envs.fleet``; run as policies they reproduce those rules' ``summary.json``
exactly (tests/fms/envs/test_fleet.py), which shows that the decision points and the
features hold everything those rules use. They are also the shortest examples of a policy
over ``FleetDispatch-v0``: a callable (observation, mask) -> action.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from fms.envs.fleet import OWN_FEATURES, SLOT_FEATURES, FleetView

Policy = Callable[[np.ndarray, np.ndarray], int]

_F = len(SLOT_FEATURES)
_SLOT = {name: j for j, name in enumerate(SLOT_FEATURES)}
_OWN = {name: j for j, name in enumerate(OWN_FEATURES)}


def nearest_station(view: FleetView) -> Policy:
    """NSF over the observation: the open request with the nearest pick-up (ties: the
    oldest, then the lowest slot); idle with none open; never diverts at an opening."""
    slots, moves = view.n_slots, view.max_moves
    opening = slots * _F + _OWN["opening"]

    def policy(observation: np.ndarray, mask: np.ndarray) -> int:
        if observation[opening] > 0.5:
            return 0
        best: tuple[tuple[float, ...], int] | None = None
        for r in range(slots):
            row = observation[r * _F : (r + 1) * _F]
            if row[_SLOT["open"]] > 0.5:
                key = (round(float(row[_SLOT["travel"]]) * moves), float(row[_SLOT["age_rank"]]))
                if best is None or key < best[0]:
                    best = (key, r)
        return 0 if best is None else best[1] + 1

    return policy


def modified_sttf(view: FleetView) -> Policy:
    """MOD STTF over the observation (``min_gain`` 1, its default).

    A free vehicle takes the nearest available request, an open one before a take-over at
    the same distance, then the oldest, then the lowest slot. At an opening, an idle vehicle
    takes the new request, and one on its way takes it if that saves at least one move.
    """
    slots, moves = view.n_slots, view.max_moves
    own = slots * _F

    def policy(observation: np.ndarray, mask: np.ndarray) -> int:
        if observation[own + _OWN["opening"]] > 0.5:
            new = next(r for r in range(slots) if observation[r * _F + _SLOT["new"]] > 0.5)
            if observation[own + _OWN["en_route"]] < 0.5:
                return new + 1
            to_new = round(float(observation[new * _F + _SLOT["travel"]]) * moves)
            to_own = round(float(observation[own + _OWN["task_travel"]]) * moves)
            return new + 1 if to_own - to_new >= 1 else 0
        best: tuple[tuple[float, ...], int] | None = None
        for r in range(slots):
            row = observation[r * _F : (r + 1) * _F]
            if row[_SLOT["available"]] > 0.5:
                held = 0.0 if row[_SLOT["open"]] > 0.5 else 1.0
                age = float(row[_SLOT["age_rank"]]) if not held else 0.0
                key = (round(float(row[_SLOT["travel"]]) * moves), held, age)
                if best is None or key < best[0]:
                    best = (key, r)
        return 0 if best is None else best[1] + 1

    return policy
