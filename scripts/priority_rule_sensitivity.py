"""How a linear priority rule around MOD STTF scores when one of its weights moves.

    python scripts/priority_rule_sensitivity.py --scenario plant8-zones --step 0.1

A priority rule over ``FleetDispatch-v0``'s observation (``fms.envs.fleet``): at a FREE
decision the vehicle takes the available request slot of highest score,

    score = -moves to the pick-up + sum_j w_j * feature_j (+ a bias per part type),

and at an OPENING decision an idle vehicle takes the new request while ``take + w_o . f``
is at least 0, one on its way while its saving in moves minus ``gain`` plus ``w_o . f`` is.
At its initial weights (``initial``) the rule *is* MOD STTF (``mod-sttf-v0``): travel first,
then an open request before a take-over (-0.5), then the oldest (-0.4 x its age rank), and
at an opening a saving of at least one move (``gain`` 0.5); ``check`` runs both and
requires the same score. The script moves each weight by ``+step`` and ``-step`` alone and
prints the mean score change over ``--seeds`` seeds (10000 * 17 + 1 on: never a held-out
seed), positive where the move is better for the scenario's score.

A move of 0.1 changes no decision where the rule has a margin wider than that: the
take-over and age weights (their order is lexicographic, 0.5 and 0.4 apart), ``gain`` (moves
are integers: 0.5 +- 0.1 decides as 0.5 does), ``take`` and the opening weights (features
in [0, 1] against a margin of 0.5 or 10). Those rows read 0 by construction; the weights that
act at 0.1 are the ones that break ties between requests at the same travel (carry, levels
and room, the holder's travel, the type biases), and override the age order when they do.

It asks whether a learner searching the rules near the best one has anywhere to go: if
every single move loses, or gains less than the seeds can resolve, the neighbourhood of
MOD STTF is flat or a peak (docs/fleet-dispatch.md, "Results").
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from multiprocessing import Pool
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dispatchers.policy import FleetPolicyDispatcher
from dispatchers.registry import make
from fms.envs.fleet import OWN_FEATURES, SLOT_FEATURES, FleetView
from fms.layout import load_layout
from fms.metrics import HIGHER_IS_BETTER
from fms.run import simulate
from fms.scenario import load_scenario

F = len(SLOT_FEATURES)
SLOT = {name: j for j, name in enumerate(SLOT_FEATURES)}
OWN = {name: j for j, name in enumerate(OWN_FEATURES)}
FREE = (
    "takeover",
    "age_rank",
    "age",
    "carry",
    "pickup_level",
    "pickup_room",
    "drop_level",
    "drop_room",
    "assembly",
    "nearer",
    "holder_travel",
    "machine_down",
)
"""The slot features a FREE decision's score weighs (``carry`` and ``holder_travel`` in moves)."""
OPENING = ("carry", "nearer", "pickup_level", "drop_room", "machine_down", "age_rank")
"""The new request's features an OPENING decision weighs."""
SEED0 = 170_001
"""The first seed the script runs (training-side seeds: never the held-out 1001 on)."""


def names(n_types: int) -> list[str]:
    """Every weight's name, in the order of the weight vector."""
    return [*FREE, *(f"type{i + 1}" for i in range(n_types)), "gain", "take"] + [
        f"opening.{c}" for c in OPENING
    ]


def initial(n_types: int) -> np.ndarray:
    """The weights at which the rule is MOD STTF."""
    weights = np.zeros(len(names(n_types)))
    weights[FREE.index("takeover")] = -0.5
    weights[FREE.index("age_rank")] = -0.4
    weights[len(FREE) + n_types] = 0.5  # gain: a saving of at least one (integer) move
    weights[len(FREE) + n_types + 1] = 10.0  # take: an idle vehicle always takes
    return weights


def priority_rule(view: FleetView, weights: np.ndarray) -> Callable[[np.ndarray, np.ndarray], int]:
    """The rule with ``weights`` as a policy over the observation (observation, mask) -> action."""
    n, slots, moves = view.n_types, view.n_slots, view.max_moves
    own = slots * F
    free_columns = np.array([SLOT[c] for c in FREE])
    opening_columns = np.array([SLOT[c] for c in OPENING])
    in_moves = np.ones(len(FREE))
    in_moves[[FREE.index("carry"), FREE.index("holder_travel")]] = moves
    free_weights = weights[: len(FREE)] * in_moves
    type_bias = np.array([weights[len(FREE) + r % n] for r in range(slots)])
    gain, take = weights[len(FREE) + n], weights[len(FREE) + n + 1]
    opening_weights = weights[len(FREE) + n + 2 :]

    def policy(observation: np.ndarray, mask: np.ndarray) -> int:
        table = observation[:own].reshape(slots, F)
        if observation[own + OWN["opening"]] > 0.5:
            new = int(np.argmax(table[:, SLOT["new"]]))
            extra = float(table[new, opening_columns] @ opening_weights)
            if observation[own + OWN["en_route"]] < 0.5:
                return new + 1 if take + extra >= 0 else 0
            to_new = round(float(table[new, SLOT["travel"]]) * moves)
            to_own = round(float(observation[own + OWN["task_travel"]]) * moves)
            return new + 1 if (to_own - to_new) - gain + extra >= 0 else 0
        available = table[:, SLOT["available"]] > 0.5
        if not available.any():
            return 0
        score = -np.round(table[:, SLOT["travel"]] * moves) + table[:, free_columns] @ free_weights
        score = score + type_bias
        score[~available] = -np.inf
        return int(np.argmax(score)) + 1  # the lowest slot of equal scores, as MOD STTF

    return policy


def score(job: tuple[str, Sequence[float], int]) -> float:
    """The rule's score with ``weights`` on ``scenario`` and ``seed`` (20,000 s)."""
    scenario_name, weights, seed = job
    scenario = load_scenario(scenario_name)
    view = FleetView(scenario, load_layout(scenario.layout))
    dispatcher = FleetPolicyDispatcher(priority_rule(view, np.asarray(weights)))
    return float(simulate(scenario, dispatcher, seed=seed, horizon_s=20_000.0).summary["score"])


def check(scenario_name: str, seed: int) -> None:
    """Fail unless the rule at its initial weights scores what MOD STTF scores."""
    scenario = load_scenario(scenario_name)
    mine = score((scenario_name, list(initial(scenario.n_types)), seed))
    rule = simulate(scenario, make("mod-sttf"), seed=seed, horizon_s=20_000.0).summary["score"]
    if mine != rule:
        raise SystemExit(f"the initial weights are not MOD STTF: {mine!r} != {rule!r}")


def main(argv: Sequence[str] | None = None) -> int:
    """Print each weight's score change for +step and -step."""
    parser = argparse.ArgumentParser(prog="python scripts/priority_rule_sensitivity.py")
    parser.add_argument("--scenario", default="plant8-zones")
    parser.add_argument("--step", type=float, default=0.1)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    scenario = load_scenario(args.scenario)
    higher = HIGHER_IS_BETTER[scenario.metrics.score]
    seeds = [SEED0 + i for i in range(args.seeds)]
    check(args.scenario, seeds[0])
    base = initial(scenario.n_types)
    jobs = [(args.scenario, list(base), s) for s in seeds]
    for j in range(len(base)):
        for sign in (1.0, -1.0):
            moved = base.copy()
            moved[j] += sign * args.step
            jobs += [(args.scenario, list(moved), s) for s in seeds]
    with Pool(args.workers) as pool:
        scores = np.array(pool.map(score, jobs)).reshape(-1, len(seeds)).mean(axis=1)
    at_base = scores[0]
    changes = (scores[1:] - at_base).reshape(len(base), 2) * (1.0 if higher else -1.0)
    changes[changes == 0.0] = 0.0  # no "-0.000" where a move changed no decision
    print(
        f"{args.scenario}, {scenario.metrics.score}, seeds {seeds[0]}..{seeds[-1]}: "
        f"MOD STTF (the initial weights) {at_base:.4f}; change per move, + better"
    )
    for name, (up, down) in zip(names(scenario.n_types), changes, strict=True):
        print(f"{name:<22} +{args.step:g}: {up:+8.3f}   -{args.step:g}: {down:+8.3f}")
    better = int((changes > 0).sum())
    print(f"moves that score better: {better} of {changes.size}; best {changes.max():+.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
