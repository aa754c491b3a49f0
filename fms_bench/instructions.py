"""The model's cost in machine instructions (``fms-bench bench --instructions``).

``fms-bench bench`` reads wall clocks, and on a shared 2-core host the speed of the machine
itself moves by up to a factor of two from one second to the next: the model and the bare loop
timed one after the other can give ratios from 1.6 to 2.6 for the same run
(docs/cli.md, "bench"). An instruction count does not move. This module counts, under
valgrind's callgrind, the instructions of

* the run (``fms.run.simulate``, and ``end_training`` for the protocol's workload), minus those
  of the same run 1 simulated second long (imports, the scenario and the plant built), per
  primitive action; and
* the bare SimPy loop of as many timeout events (``fms_bench.bench._bare_loop``), minus that
  of no event, per event;

and reports their ratio, the cost per action in bare SimPy events as ``bench`` defines it, in
instructions instead of seconds. Instructions are not time: a loop that misses the cache costs
more time per instruction, so the two ratios differ (what users wait on is time; this ratio
tells apart a change's effect from the machine's moods). Each counted process runs with
``PYTHONHASHSEED=0``, so that string hashing, and with it the collector's timing, is the same
every time.
"""

from __future__ import annotations

import argparse
import re
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

from fms.callgrind import VALGRIND_MISSING, available, counted

__all__ = ["VALGRIND_MISSING", "InstructionCounts", "available", "count"]

SETUP_HORIZON_S = 1.0
"""The run whose instructions are subtracted as set-up: the same run, this long."""


@dataclass(frozen=True)
class InstructionCounts:
    """The counts, and the ratio that matters.

    Attributes:
        primitive_actions: primitive AGV actions in the run.
        model: instructions of the run, set-up subtracted.
        bare: instructions of the bare loop of ``primitive_actions`` events, set-up subtracted.
    """

    primitive_actions: int
    model: int
    bare: int

    @property
    def per_action(self) -> float:
        """Instructions per primitive action."""
        return self.model / self.primitive_actions

    @property
    def per_bare_event(self) -> float:
        """Instructions per bare SimPy timeout event."""
        return self.bare / self.primitive_actions

    @property
    def ratio(self) -> float:
        """Cost per action in bare SimPy events, counted in instructions."""
        return self.model / self.bare


def count(
    scenario: str, *, dispatcher: str, seed: int, horizon_s: float, train: bool
) -> InstructionCounts:
    """Count the run's and the bare loop's instructions (four processes, two at a time).

    Args:
        scenario: a built-in scenario's name or a scenario file, as ``bench`` takes it.
        dispatcher: the dispatcher's id or name.
        seed: the run's seed.
        horizon_s: the run's simulated seconds.
        train: also count ``end_training`` (the protocol's workload).
    """
    run = ["run", scenario, dispatcher, str(seed)]
    flag = ["--train"] if train else []
    with ThreadPoolExecutor(max_workers=2) as pool:
        full = pool.submit(_counted, [*run, repr(horizon_s), *flag])
        setup = pool.submit(_counted, [*run, repr(SETUP_HORIZON_S), *flag])
        model_total, actions = full.result()
        setup_total, _ = setup.result()
        bare = pool.submit(_counted, ["bare", str(actions)])
        bare_setup = pool.submit(_counted, ["bare", "0"])
        bare_total, _ = bare.result()
        bare_setup_total, _ = bare_setup.result()
    return InstructionCounts(
        primitive_actions=actions,
        model=model_total - setup_total,
        bare=bare_total - bare_setup_total,
    )


def _counted(arguments: list[str]) -> tuple[int, int]:
    """Run this module's ``main`` on ``arguments`` under callgrind: (instructions, actions)."""
    instructions, output = counted("fms_bench.instructions", arguments)
    actions = re.search(r"primitive actions: (\d+)", output)
    return instructions, int(actions.group(1)) if actions else 0


def main(argv: list[str] | None = None) -> None:
    """What one counted process does: ``run SCENARIO DISPATCHER SEED HORIZON [--train]`` or
    ``bare EVENTS``. Both import the same modules, so that set-up cancels out."""
    parser = argparse.ArgumentParser(prog="python -m fms_bench.instructions")
    parts = parser.add_subparsers(dest="part", required=True)
    run = parts.add_parser("run")
    run.add_argument("scenario")
    run.add_argument("dispatcher")
    run.add_argument("seed", type=int)
    run.add_argument("horizon", type=float)
    run.add_argument("--train", action="store_true")
    bare = parts.add_parser("bare")
    bare.add_argument("events", type=int)
    args = parser.parse_args(argv)

    import testbeds
    from dispatchers import make, resolve
    from fms.run import simulate
    from fms_bench.bench import _bare_loop

    if args.part == "bare":
        if args.events:
            _bare_loop(args.events)
        return
    scenario = testbeds.load_scenario(args.scenario)
    controller = make(resolve(args.dispatcher).id)
    result = simulate(scenario, controller, seed=args.seed, horizon_s=args.horizon)
    end_training = getattr(controller, "end_training", None)
    if args.train and callable(end_training):
        end_training()
    print(f"primitive actions: {int(result.summary['primitive_actions'])}")  # type: ignore[call-overload]


if __name__ == "__main__":
    main()
