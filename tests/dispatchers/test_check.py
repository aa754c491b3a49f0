"""Tests for dispatchers.check_dispatcher: every built-in passes; each kind of broken
dispatcher fails with a DispatcherCheckError that says what is wrong."""

from __future__ import annotations

import random
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from dispatchers import DispatcherCheckError, TaskRule, check_dispatcher, make
from dispatchers.registry import INDUSTRIAL_RULES
from fms.actions import IDLE_TASK, deliver_assembly
from fms.control import Level
from fms.plant import Plant
from fms.scenario import load_scenario, replace_in

HORIZON = 300.0


@pytest.fixture
def global_random_state() -> Iterator[None]:
    """Seed the global generators (so the test is repeatable) and restore them afterwards."""
    py_state, np_state = random.getstate(), np.random.get_state()
    random.seed(0)
    np.random.seed(0)
    yield
    random.setstate(py_state)
    np.random.set_state(np_state)


@pytest.mark.parametrize("rule", INDUSTRIAL_RULES)
def test_every_built_in_passes(rule: str) -> None:
    summary = check_dispatcher(lambda: make(rule), horizon_s=HORIZON)
    assert summary["horizon_s"] == HORIZON
    assert summary["seed"] == 7
    assert summary["assemblies_delivered"] > 0  # type: ignore[operator]


def test_check_accepts_a_scenario_object_and_seed() -> None:
    slow = replace_in(load_scenario("paper-slow"), name="slow-check")
    summary = check_dispatcher(lambda: make("nsf"), scenario=slow, seed=3, horizon_s=HORIZON)
    assert summary["scenario"] == "slow-check"
    assert summary["seed"] == 3


class AlwaysDa1(TaskRule):
    """Chooses DA1 whether or not an assembly waits at P1."""

    def decide(self, agv: int) -> int:
        return deliver_assembly(1, 4)


def test_choosing_a_closed_request_fails() -> None:
    with pytest.raises(DispatcherCheckError, match=r"chose task 5 for AGV 0 at t=0\.000, but its"):
        check_dispatcher(AlwaysDa1, horizon_s=HORIZON)


class OutOfRange(TaskRule):
    def decide(self, agv: int) -> int:
        return 9


def test_task_out_of_range_fails() -> None:
    with pytest.raises(DispatcherCheckError, match=r"chose task 9 .* tasks are 0\.\.8"):
        check_dispatcher(OutOfRange, horizon_s=HORIZON)


class Answers(TaskRule):
    """Answers ``value`` at every decision."""

    def __init__(self, value: Any) -> None:
        super().__init__()
        self.value = value

    def decide(self, agv: int) -> Any:
        return self.value


@pytest.mark.parametrize("value", [1.0, "0", None, np.int64(0), True])
def test_non_int_answer_fails(value: Any) -> None:
    with pytest.raises(DispatcherCheckError, match="an action is an int"):
        check_dispatcher(lambda: Answers(value), horizon_s=HORIZON)


class PrimitiveIdler:
    """A primitive-level dispatcher: idle, always; or one code out of range."""

    level = Level.PRIMITIVE

    def __init__(self, code: int = 4) -> None:
        self.code = code

    def bind(self, plant: Plant, rng: np.random.Generator) -> None:
        pass

    def decide(self, agv: int) -> int:
        return self.code


def test_primitive_level_dispatcher_passes_and_is_range_checked() -> None:
    summary = check_dispatcher(PrimitiveIdler, horizon_s=60.0)
    assert summary["assemblies_delivered"] == 0
    with pytest.raises(DispatcherCheckError, match=r"chose primitive 9 .* primitives are 0\.\.8"):
        check_dispatcher(lambda: PrimitiveIdler(9), horizon_s=60.0)


class PythonRandom(TaskRule):
    """Idles or picks an open request with the global ``random`` module: not reproducible."""

    def choose(self, plant: Plant, agv: int, requests: list[int]) -> int:
        return random.choice(requests)

    def decide(self, agv: int) -> int:
        return IDLE_TASK if random.random() < 0.5 else super().decide(agv)


class NumpyRandom(TaskRule):
    """The same with numpy's global generator."""

    def choose(self, plant: Plant, agv: int, requests: list[int]) -> int:
        return requests[int(np.random.randint(len(requests)))]

    def decide(self, agv: int) -> int:
        return IDLE_TASK if np.random.random() < 0.5 else super().decide(agv)


@pytest.mark.usefixtures("global_random_state")
@pytest.mark.parametrize("factory", [PythonRandom, NumpyRandom])
def test_global_random_state_fails(factory: type[TaskRule]) -> None:
    with pytest.raises(DispatcherCheckError, match="not deterministic under seed 7") as info:
        check_dispatcher(factory, horizon_s=HORIZON)
    assert "rng given to bind()" in str(info.value)


class SeededByBind(TaskRule):
    """Random, but from the stream it is bound with: reproducible."""

    def choose(self, plant: Plant, agv: int, requests: list[int]) -> int:
        assert self.rng is not None
        return requests[int(self.rng.integers(len(requests)))]


def test_randomness_from_the_bound_stream_passes() -> None:
    check_dispatcher(SeededByBind, horizon_s=HORIZON)


class Stateful(TaskRule):
    """Keeps a counter across runs: the second run (a new object from the factory) is fine,
    but sharing one object between both runs is not."""

    calls = 0

    def decide(self, agv: int) -> int:
        Stateful.calls += 1
        return IDLE_TASK if Stateful.calls % 7 else super().decide(agv)

    def choose(self, plant: Plant, agv: int, requests: list[int]) -> int:
        return requests[-1]


def test_state_carried_between_runs_fails() -> None:
    with pytest.raises(DispatcherCheckError, match="not deterministic"):
        check_dispatcher(Stateful, horizon_s=HORIZON)


class NoDecide:
    level = Level.TASK

    def bind(self, plant: Plant, rng: np.random.Generator) -> None:
        pass


class NoLevel:
    def bind(self, plant: Plant, rng: np.random.Generator) -> None:
        pass

    def decide(self, agv: int) -> int:
        return 0


class BadLevel(PrimitiveIdler):
    level = "joint"  # type: ignore[assignment]


def test_object_without_decide_fails() -> None:
    with pytest.raises(DispatcherCheckError, match="NoDecide is not a dispatcher"):
        check_dispatcher(NoDecide)  # type: ignore[arg-type]


def test_object_without_level_fails() -> None:
    with pytest.raises(DispatcherCheckError, match=r"needs level, bind\(\) and decide\(\)"):
        check_dispatcher(NoLevel)  # type: ignore[arg-type]


def test_unknown_level_fails() -> None:
    with pytest.raises(DispatcherCheckError, match=r"BadLevel\.level is 'joint'; allowed"):
        check_dispatcher(BadLevel)  # type: ignore[arg-type]


class Deferring(PrimitiveIdler):
    """Answers through SimPy events, the way an external driver does: ``delay`` seconds
    later, or never when ``delay`` is None."""

    def __init__(self, code: int = 4, delay: float | None = 0.0) -> None:
        super().__init__(code)
        self.delay = delay

    def bind(self, plant: Plant, rng: np.random.Generator) -> None:
        self.env = plant.env

    def decide(self, agv: int) -> Any:
        event = self.env.event()
        if self.delay is not None:
            self.env.timeout(self.delay).callbacks.append(lambda _: self.answer(event))
        return event

    def answer(self, event: Any) -> None:
        event.succeed(self.code)


def test_deferred_decisions_are_checked_and_traced() -> None:
    summary = check_dispatcher(lambda: Deferring(delay=0.5), horizon_s=20.0)
    decisions, actions = int(summary["decisions"]), int(summary["primitive_actions"])  # type: ignore[call-overload]
    assert actions > 4 * 10  # each AGV idles once every 1.5 s or so
    assert 0 <= decisions - actions <= 4  # an idle still running at the horizon
    with pytest.raises(DispatcherCheckError, match="chose primitive 9"):
        check_dispatcher(lambda: Deferring(code=9), horizon_s=20.0)


def test_no_decision_at_all_fails() -> None:
    with pytest.raises(DispatcherCheckError, match="made no decision"):
        check_dispatcher(lambda: Deferring(delay=None), horizon_s=10.0)
