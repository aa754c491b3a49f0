"""``python -m fms.envs.bench``: environment steps per second, against the in-process path.

Each workload is one controller driving the plant for one seed and horizon three ways: in
process (``fms.run.simulate``, the controller answering inside the simulation: the fast path),
stepped from outside through ``fms.run.Stepper`` (what the environments are built on), and
through the AEC API (``aec_env``, the same controller answering each agent that
``agent_iter()`` selects, after ``last()`` has built its observation). All three make the same
decisions, which the benchmark checks, so the ratio of their costs is the interface's cost for
the same work. An environment step is one decision of one AGV.

Workloads (none imports a dispatcher: ``fms`` never does):

* ``task / nearest``: task level, the nearest open request first (the NSF rule's choice:
  nearest pick-up point along the guide path, then the oldest request, then the lowest id);
* ``primitive / nearest``: the same choices, driven one primitive at a time by shortest path,
  reserving what it serves through ``Plant.declare_task`` as the router does;
* ``primitive / random``: a uniformly random action among those the action mask allows.

Times are CPU seconds of this process (``time.process_time``), the best of ``--repeat``
alternating runs, so other work on a shared machine does not count against either path.
The machine's own speed still moves from one second to the next, so ``--instructions`` also
counts each workload's instructions under valgrind (``fms.callgrind``): in process and through
the AEC API, each minus the same run 1 simulated second long (imports and set-up), per step,
and their ratio, which does not move from run to run.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from fms import callgrind
from fms.actions import EMPTY, IDLE_TASK, Primitive, load_action
from fms.control import Level
from fms.envs.aec import aec_env
from fms.envs.core import Observer
from fms.layout import Layout, load_layout
from fms.plant import Controller, Plant
from fms.run import Stepper, simulate
from fms.scenario import Scenario, ScenarioError, load_scenario
from fms.streams import BATCH

TARGET_PRIMITIVE_STEPS_PER_S = 20_000
"""The interface's speed target at primitive level, through the AEC API."""


def _nearest_request(plant: Plant, agv: int) -> int:
    """The task serving the nearest open request (NSF's choice), or idle if none is open."""
    since = plant.request_since
    requests = [r for r in range(len(since)) if since[r] >= 0.0]
    if not requests:
        return IDLE_TASK
    row = plant.layout.distance[plant.agv_location[agv]]
    pickup = plant.request_pickup_node
    return min(requests, key=lambda r: (row[pickup(r)], since[r], r)) + 1


class NearestTask:
    """Task level: the nearest open request first (the NSF rule's choices)."""

    level = Level.TASK

    def __init__(self) -> None:
        self.plant: Plant | None = None

    def bind(self, plant: Plant, rng: np.random.Generator) -> None:
        """Attach to a new run."""
        self.plant = plant

    def decide(self, agv: int) -> int:
        """The nearest open request's task, or idle."""
        assert self.plant is not None, "bind() first"
        return _nearest_request(self.plant, agv)


class NearestByPrimitives:
    """Primitive level: the nearest open request first, driven move by move.

    A free AGV picks a task as ``NearestTask`` does and declares it (claiming what it serves),
    then answers each decision with the move along the shortest path towards the pick-up
    point, the load there, the moves towards the drop point and the unload.
    """

    level = Level.PRIMITIVE

    def __init__(self) -> None:
        self.plant: Plant | None = None
        self._task: list[int] = []

    def bind(self, plant: Plant, rng: np.random.Generator) -> None:
        """Attach to a new run."""
        self.plant = plant
        self._task = [IDLE_TASK] * plant.n_agvs

    def decide(self, agv: int) -> int:
        """The next primitive of the AGV's task (choosing a task first if it has none)."""
        plant = self.plant
        assert plant is not None, "bind() first"
        n = plant.n_types
        task = self._task[agv]
        if task == IDLE_TASK:
            task = _nearest_request(plant, agv)
            if task == IDLE_TASK:
                return int(Primitive.IDLE)
            plant.declare_task(agv, task)
            self._task[agv] = task
        loc = plant.agv_location[agv]
        if plant.agv_load[agv] == EMPTY:
            target = plant.request_pickup_node(task - 1)
            if loc == target:
                return load_action(task if task <= n else task - n)
        else:
            target = plant.drop_nodes[task - 1] if task <= n else plant.unload_node
            if loc == target:
                self._task[agv] = IDLE_TASK
                return int(Primitive.UNLOAD)
        layout = plant.layout
        return int(layout.turn_to(loc, plant.agv_heading[agv], layout.next_hop[loc][target]))


def _uniforms(rng: np.random.Generator) -> Iterator[float]:
    while True:
        yield from rng.random(BATCH).tolist()


class RandomLegal:
    """Primitive level: a uniformly random action among those the action mask allows.

    In process it computes the mask itself (``Observer.mask_values``); through the AEC API
    ``choose`` takes the mask of the observation. Both draw from a generator seeded alike.
    """

    level = Level.PRIMITIVE

    def __init__(self, *, seed: int = 0) -> None:
        self.seed = seed
        self.plant: Plant | None = None
        self._observer: Observer | None = None
        self._draws: Iterator[float] = iter(())

    def bind(self, plant: Plant, rng: np.random.Generator) -> None:
        """Attach to a new run (the choices draw from their own seeded generator)."""
        self.plant = plant
        self._observer = Observer(plant.scenario, plant.layout, level=Level.PRIMITIVE, count_cap=1)
        self._observer.bind(plant)
        self._draws = _uniforms(np.random.default_rng(self.seed))

    def choose(self, mask: Sequence[int | bool]) -> int:
        """A uniformly random legal action of ``mask``."""
        legal = [a for a, ok in enumerate(mask) if ok]
        return legal[int(next(self._draws) * len(legal))]

    def decide(self, agv: int) -> int:
        """A random legal primitive for ``agv``."""
        assert self._observer is not None, "bind() first"
        return self.choose(self._observer.mask_values(agv))


@dataclass(frozen=True)
class Timing:
    """One workload's figures.

    Attributes:
        workload: ``"<level> / <controller>"``.
        steps: decisions made (environment steps) in one run.
        in_process_s: best CPU time in process.
        stepper_s: best CPU time stepped through ``fms.run.Stepper`` (no environment).
        aec_s: best CPU time through the AEC API.
        same_run: whether both paths delivered the same assemblies with the same actions.
    """

    workload: str
    steps: int
    in_process_s: float
    stepper_s: float
    aec_s: float
    same_run: bool

    @property
    def aec_steps_per_s(self) -> float:
        """Environment steps per wall-clock second through the AEC API."""
        return self.steps / self.aec_s

    @property
    def in_process_steps_per_s(self) -> float:
        """Decisions per wall-clock second in process."""
        return self.steps / self.in_process_s

    @property
    def stepper_steps_per_s(self) -> float:
        """Decisions per CPU second through ``fms.run.Stepper``."""
        return self.steps / self.stepper_s

    @property
    def ratio(self) -> float:
        """Wall time through the AEC API over wall time in process, for the same work."""
        return self.aec_s / self.in_process_s


def _fingerprint(plant: Plant) -> tuple[int, int, int]:
    return plant.assemblies_delivered, plant.parts_arrived, sum(plant.primitive_actions)


def _in_process(
    scenario: Scenario, layout: Layout, controller: Controller, seed: int, horizon_s: float
) -> tuple[float, int, tuple[int, int, int]]:
    start = time.process_time()
    plant = simulate(scenario, controller, seed=seed, horizon_s=horizon_s, layout=layout).plant
    wall = time.process_time() - start
    return wall, sum(plant.decisions), _fingerprint(plant)


def _through_stepper(
    scenario: Scenario,
    layout: Layout,
    controller: Controller,
    level: Level,
    seed: int,
    horizon_s: float,
) -> tuple[float, int, tuple[int, int, int]]:
    start = time.process_time()
    stepper = Stepper(scenario, seed=seed, horizon_s=horizon_s, level=level, layout=layout)
    controller.bind(stepper.plant, np.random.default_rng(seed))
    steps = 0
    while (agv := stepper.next_agent()) is not None:
        answer = controller.decide(agv)
        assert isinstance(answer, int)
        stepper.act(answer)
        steps += 1
    wall = time.process_time() - start
    return wall, steps, _fingerprint(stepper.plant)


def _through_aec(
    scenario: Scenario,
    layout: Layout,
    controller: NearestTask | NearestByPrimitives | RandomLegal,
    level: Level,
    seed: int,
    horizon_s: float,
) -> tuple[float, int, tuple[int, int, int]]:
    env = aec_env(scenario=scenario, level=level, horizon_s=horizon_s, layout=layout)
    start = time.process_time()
    env.reset(seed=seed)
    plant = env.unwrapped.plant
    controller.bind(plant, np.random.default_rng(seed))
    index = {name: k for k, name in enumerate(env.possible_agents)}
    # The loop a user writes: which controller it is, is known before it starts.
    random = controller if isinstance(controller, RandomLegal) else None
    steps = 0
    for agent in env.agent_iter():
        observation, _, terminated, truncated, _ = env.last()
        if terminated or truncated:
            env.step(None)
            continue
        if random is not None:
            action = random.choose(observation["action_mask"].tolist())
        else:
            action = controller.decide(index[agent])
        env.step(action)
        steps += 1
    wall = time.process_time() - start
    return wall, steps, _fingerprint(plant)


def run_workload(
    name: str,
    make: Callable[[], NearestTask | NearestByPrimitives | RandomLegal],
    level: Level,
    scenario: Scenario,
    layout: Layout,
    *,
    seed: int,
    horizon_s: float,
    repeat: int,
) -> Timing:
    """Time one workload ``repeat`` times both ways, alternately; keep the best of each."""
    in_process: list[float] = []
    stepped: list[float] = []
    aec: list[float] = []
    same = True
    steps = 0
    for _ in range(repeat):
        wall, steps_in, print_in = _in_process(scenario, layout, make(), seed, horizon_s)
        in_process.append(wall)
        wall, steps_st, print_st = _through_stepper(
            scenario, layout, make(), level, seed, horizon_s
        )
        stepped.append(wall)
        wall, steps, print_aec = _through_aec(scenario, layout, make(), level, seed, horizon_s)
        aec.append(wall)
        same = same and steps == steps_in == steps_st and print_in == print_st == print_aec
    return Timing(
        workload=name,
        steps=steps,
        in_process_s=min(in_process),
        stepper_s=min(stepped),
        aec_s=min(aec),
        same_run=same,
    )


def _workloads(
    seed: int,
) -> list[tuple[str, Callable[[], NearestTask | NearestByPrimitives | RandomLegal], Level]]:
    """Each workload's name, its controller's maker and its level."""
    return [
        ("task / nearest", NearestTask, Level.TASK),
        ("primitive / nearest", NearestByPrimitives, Level.PRIMITIVE),
        ("primitive / random", lambda: RandomLegal(seed=seed), Level.PRIMITIVE),
    ]


def run_bench(scenario: Scenario, *, seed: int, horizon_s: float, repeat: int) -> list[Timing]:
    """Every workload on ``scenario`` for ``horizon_s`` simulated seconds."""
    layout = load_layout(scenario.layout)
    return [
        run_workload(
            name, make, level, scenario, layout, seed=seed, horizon_s=horizon_s, repeat=repeat
        )
        for name, make, level in _workloads(seed)
    ]


SETUP_HORIZON_S = 1.0
"""The run whose instructions are subtracted as set-up: the same workload, this long."""

PATHS = ("in-process", "aec")
"""The two paths ``--instructions`` counts."""


@dataclass(frozen=True)
class Counts:
    """One workload's instructions on both paths, set-up subtracted.

    Attributes:
        workload: its name.
        steps: environment steps (decisions) of the run, set-up's subtracted.
        in_process: instructions of the in-process run.
        aec: instructions of the run through the AEC API.
    """

    workload: str
    steps: int
    in_process: int
    aec: int

    @property
    def ratio(self) -> float:
        """AEC cost / in-process cost for the same decisions, in instructions."""
        return self.aec / self.in_process


def count_instructions(scenario: str, *, seed: int, horizon_s: float) -> list[Counts]:
    """Count every workload's instructions on both paths (four processes a workload, two at
    a time), each minus its set-up (the same run, ``SETUP_HORIZON_S`` long)."""
    names = [name for name, _, _ in _workloads(seed)]
    run = ["--scenario", scenario, "--seed", str(seed)]
    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {
            (name, path, horizon): pool.submit(
                callgrind.counted,
                "fms.envs.bench",
                [*run, "--horizon", repr(horizon), "--count", path, "--workload", name],
            )
            for name in names
            for path in PATHS
            for horizon in (horizon_s, SETUP_HORIZON_S)
        }
        done = {key: future.result() for key, future in futures.items()}

    def net(name: str, path: str) -> tuple[int, int]:
        """(instructions, steps) of one path, set-up subtracted."""
        full, out = done[name, path, horizon_s]
        setup, setup_out = done[name, path, SETUP_HORIZON_S]
        return full - setup, int(out.split()[-1]) - int(setup_out.split()[-1])

    counts = []
    for name in names:
        in_process, steps = net(name, "in-process")
        aec, _ = net(name, "aec")
        counts.append(Counts(workload=name, steps=steps, in_process=in_process, aec=aec))
    return counts


def _run_counted(scenario: Scenario, workload: str, path: str, seed: int, horizon_s: float) -> int:
    """One counted process: the workload on one path; prints and returns its steps."""
    layout = load_layout(scenario.layout)
    _, make, level = next(w for w in _workloads(seed) if w[0] == workload)
    if path == "aec":
        _, steps, _ = _through_aec(scenario, layout, make(), level, seed, horizon_s)
    else:
        _, steps, _ = _in_process(scenario, layout, make(), seed, horizon_s)
    print(f"steps: {steps}")
    return steps


def format_counts(counts: Sequence[Counts]) -> str:
    """The counts as a text table."""
    lines = [f"{'workload':<22}{'steps':>8}{'AEC instr/step':>16}{'in-process':>12}{'ratio':>7}"]
    for c in counts:
        lines.append(
            f"{c.workload:<22}{c.steps:>8}{c.aec / c.steps:>16,.0f}"
            f"{c.in_process / c.steps:>12,.0f}{c.ratio:>7.2f}"
        )
    lines.append(
        "instructions under callgrind, set-up subtracted; ratio = AEC / in-process, "
        "for the same decisions"
    )
    return "\n".join(lines)


def format_table(timings: Sequence[Timing]) -> str:
    """The figures as a text table."""
    lines = [
        f"{'workload':<22}{'steps':>8}{'AEC steps/s':>13}{'Stepper/s':>11}{'in-process/s':>14}"
        f"{'ratio':>7}{'same run':>10}"
    ]
    for t in timings:
        lines.append(
            f"{t.workload:<22}{t.steps:>8}{t.aec_steps_per_s:>13,.0f}"
            f"{t.stepper_steps_per_s:>11,.0f}{t.in_process_steps_per_s:>14,.0f}"
            f"{t.ratio:>7.2f}{'yes' if t.same_run else 'NO':>10}"
        )
    lines.append(
        "steps/s are per CPU second; ratio = AEC cost / in-process cost for the same decisions"
    )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print its table; exit 1 if the two paths ever differed."""
    parser = argparse.ArgumentParser(
        prog="python -m fms.envs.bench",
        description="Environment steps per second at both levels, against the in-process path.",
    )
    parser.add_argument("--scenario", default="paper", help="scenario name or TOML path")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--horizon", type=float, default=2000.0, help="simulated seconds")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each path; best kept")
    parser.add_argument(
        "--instructions",
        action="store_true",
        help="also count each path's instructions under valgrind (about two minutes)",
    )
    # One counted process of --instructions (internal).
    parser.add_argument("--count", choices=PATHS, help=argparse.SUPPRESS)
    parser.add_argument("--workload", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.repeat < 1 or not args.horizon > 0:
        parser.error("--repeat must be >= 1 and --horizon > 0")
    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if args.count is not None:
        _run_counted(scenario, args.workload, args.count, args.seed, args.horizon)
        return 0
    if args.instructions and not callgrind.available():
        print(f"error: {callgrind.VALGRIND_MISSING}", file=sys.stderr)
        return 2
    timings = run_bench(scenario, seed=args.seed, horizon_s=args.horizon, repeat=args.repeat)
    print(
        f"scenario {scenario.name}, seed {args.seed}, horizon {args.horizon:g} s, "
        f"best of {args.repeat}"
    )
    print(format_table(timings))
    primitive = [t for t in timings if t.workload.startswith("primitive")]
    slowest = min(t.aec_steps_per_s for t in primitive)
    verdict = "met" if slowest >= TARGET_PRIMITIVE_STEPS_PER_S else "NOT met"
    print(
        f"primitive level through the AEC API: at least {slowest:,.0f} steps/s "
        f"(target {TARGET_PRIMITIVE_STEPS_PER_S:,}: {verdict})"
    )
    if args.instructions:
        print("counting instructions under callgrind ...", flush=True)
        counts = count_instructions(args.scenario, seed=args.seed, horizon_s=args.horizon)
        print(format_counts(counts))
    return 0 if all(t.same_run for t in timings) else 1


if __name__ == "__main__":
    sys.exit(main())
