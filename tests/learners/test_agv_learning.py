"""What the AGV learners learn: frozen policies, cooperation, fast paths, policy keys."""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from dispatchers import make
from fms.run import simulate
from fms.scenario import load_scenario, replace_in
from learners.agv_dispatchers import PAPER_EPSILON, HierarchicalLearner
from learners.maxq import ReferenceAgent
from learners.team import TeamLearner


def _frozen_throughput(learner: HierarchicalLearner, seed: int, horizon_s: float) -> float:
    learner.set_evaluation(True)
    result = simulate(load_scenario("paper-slow"), learner, seed=seed, horizon_s=horizon_s)
    return float(result.summary["throughput_per_min"])  # type: ignore[arg-type]


def _trained(tmp_path: Path, alpha: float, name: str) -> Path:
    learner = HierarchicalLearner(mode="coop", alpha=alpha)
    simulate(load_scenario("paper-slow"), learner, seed=1, horizon_s=40000.0)
    path = tmp_path / f"{name}.npz"
    learner.save_policy(path)
    return path


def test_a_trained_frozen_policy_beats_an_untrained_one_on_held_out_seeds(
    tmp_path: Path,
) -> None:
    # Fails if nothing is learned: with alpha = 0 the "trained" tables stay empty and the
    # frozen policy is as good as an untrained one.
    trained, untrained = _trained(tmp_path, 0.2, "trained"), _trained(tmp_path, 0.0, "zero")
    for seed in (1001, 1002):
        frozen = HierarchicalLearner(mode="coop")
        frozen.load_policy(trained)
        blank = HierarchicalLearner(mode="coop")
        blank.load_policy(untrained)
        ours, theirs = (
            _frozen_throughput(frozen, seed, 10000.0),
            _frozen_throughput(blank, seed, 10000.0),
        )
        assert ours > 0.5 and ours > 3 * theirs, (seed, ours, theirs)


def _team_after(mode: str, joint: str = "same-task") -> HierarchicalLearner:
    learner = HierarchicalLearner(mode=mode, joint=joint)
    simulate(load_scenario("paper-slow"), learner, seed=2, horizon_s=20000.0)
    return learner


def _set_root_choice(learner: HierarchicalLearner, agent: int, name: str) -> None:
    """Put ``agent`` at Root having chosen the child ``name`` (pushed if composite)."""
    graph = learner.graph
    root = graph.subtasks[graph.root]
    child = graph.index(name)
    stack = learner.agents[agent].stack
    del stack[1:]
    stack[0][1] = root.children.index(child)
    if not graph.subtasks[child].primitive:
        stack.append([child, -1, 0])
    team = learner.agents[0].team
    if team is not None:
        team.epoch[1] += 1  # what the teammates see has changed


def test_the_joint_contexts_and_codes_of_hand_checked_team_states() -> None:
    for joint in ("same-task", "full"):
        learner = _team_after("coop", joint)
        graph = learner.graph
        team = learner.agents[0].team
        assert team is not None
        # U_root is the paper's, DM1..4 and DA1..4 in id order; idle is not in it.
        members = graph.joint_values[graph.root]
        u_root = [graph.subtasks[i].name for i in sorted(members, key=members.__getitem__)]
        assert u_root == [*(f"DM{i}" for i in range(1, 5)), *(f"DA{i}" for i in range(1, 5))]
        _set_root_choice(learner, 1, "DM1")
        _set_root_choice(learner, 2, "idle")  # runs none of U_root: -1
        _set_root_choice(learner, 3, "DM1")
        others = team.others(0, graph.root)
        assert others == (0, -1, 0)
        root = graph.subtasks[graph.root]
        dm1, idle, da2 = (root.children.index(graph.index(n)) for n in ("DM1", "idle", "DA2"))
        if joint == "same-task":
            # How many others run the child being valued; idle's values are not joint.
            assert [team.code(graph.root, p, others) for p in (dm1, idle, da2)] == [2, 0, 0]
        else:
            # The ordered tuple in base |U_root| + 1 = 9: digits (0+1, -1+1, 0+1).
            assert {team.code(graph.root, p, others) for p in (dm1, idle, da2)} == {82}
            assert team.context_size(graph.root) == 729


def test_cooperative_root_choices_depend_on_the_teammates_and_selfish_ones_do_not() -> None:
    # Fails when cooperation is lost (e.g. a constant joint key): then coop-hrl is
    # selfish-hrl in disguise and no teammate situation changes any choice.
    def choices(learner: HierarchicalLearner) -> set[tuple[int, int]]:
        graph = learner.graph
        agent = learner.agents[0]
        agent.settings.learning = False
        differing = set()
        rng = np.random.default_rng(0)
        for _ in range(300):
            status = 0
            levels = rng.integers(0, 4, 8).tolist()
            flags = rng.integers(0, 2, 4).tolist()
            state = (int(rng.integers(0, 100)), 0, status, *levels, *flags, 0)
            seen = set()
            for teammates in (
                ("idle", "idle", "idle"),
                ("DM1", "DM2", "DA1"),
                ("DA4", "DA4", "DM4"),
            ):
                for k, name in enumerate(teammates, start=1):
                    _set_root_choice(learner, k, name)
                qs = agent._qs(graph.root, state)
                seen.add(max(qs, key=qs.__getitem__))
            if len(seen) > 1:
                differing.add((state[0], len(seen)))
        return differing

    assert choices(_team_after("coop"))
    assert not choices(_team_after("selfish"))


def _tables(learner: HierarchicalLearner) -> list[object]:
    tables: list[object] = []
    for agent in learner.agents:
        tables += [*agent.tables.v, *agent.tables.c, agent.tables.model]
    return tables


@pytest.mark.parametrize("mode", ["selfish", "coop", "coop-nav"])
def test_fast_leaf_steps_update_and_choose_as_the_general_path(
    mode: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    scenario = load_scenario("paper-slow")
    for seed in (3, 4):
        fast = HierarchicalLearner(mode=mode)
        simulate(scenario, fast, seed=seed, horizon_s=4000.0)
        general = HierarchicalLearner(mode=mode)
        with monkeypatch.context() as patch:
            # The learner builds its agents on the general path alone.
            patch.setattr(TeamLearner, "agent_class", ReferenceAgent)
            simulate(scenario, general, seed=seed, horizon_s=4000.0)
        assert {type(agent) for agent in general.agents} == {ReferenceAgent}
        assert _tables(fast) == _tables(general)


def test_learners_never_use_the_plants_reservations() -> None:
    # Claims are the rules' device (a task-level AGV claims what it serves); the learners
    # must coordinate by what they learn, so no claim may ever be open in their runs.
    for name in ("single-hrl", "selfish-hrl", "coop-hrl", "coop-hrl-nav", "flat-q"):
        watched = _ClaimsAtEachDecision(make(name))
        simulate(load_scenario("paper-slow"), watched, seed=1, horizon_s=3000.0)  # type: ignore[arg-type]
        assert len(watched.open_claims) > 1000 and not any(watched.open_claims), name


class _ClaimsAtEachDecision:
    """A learner, as the plant sees it, that also counts the claims open at each decision.

    A wrapper, not a method patched on the learner: a compiled learner (mypyc, setup.py)
    has no per-instance attributes to patch."""

    def __init__(self, learner: Any) -> None:
        self.learner = learner
        self.open_claims: list[int] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self.learner, name)

    def decide(self, agv: int) -> int:
        plant = self.learner.plant
        self.open_claims.append(
            sum(plant.warehouse_claimed) + sum(plant.input_reserved) + sum(plant.output_claimed)
        )
        return int(self.learner.decide(agv))


def test_joint_full_keys_at_32_agvs_survive_a_policy_round_trip(tmp_path: Path) -> None:
    scenario = replace_in(load_scenario("paper-slow"), **{"agvs.count": 32, "agvs.start": []})
    learner = HierarchicalLearner(mode="coop", joint="full")
    simulate(scenario, learner, seed=1, horizon_s=300.0)
    root_table = learner.agents[0].tables.c[learner.graph.root]
    assert max(root_table) > 2**63  # the keys outgrow int64
    path = tmp_path / "coop32.npz"
    learner.save_policy(path)
    again = HierarchicalLearner(mode="coop", joint="full")
    again.load_policy(path)
    simulate(scenario, again, seed=1, horizon_s=1.0)
    # bind() applied the loaded tables; the first second's updates may add entries.
    assert all(
        again.agents[k].tables.c[learner.graph.root].get(key) is not None
        for k in (0,)
        for key in root_table
    )


def _greedy_navigation_loops(learner: HierarchicalLearner) -> tuple[int, int]:
    """(walks that never arrive, walks): from every location and heading a navigation
    subtask holds values for, follow its frozen greedy moves on the layout."""
    plant = learner.plant
    assert plant is not None
    branch = plant.layout.branch
    graph = learner.graph
    loops = walks = 0
    for agent in learner.agents:
        for nav, task in enumerate(graph.subtasks):
            if not task.name.startswith("Nav"):
                continue
            n_children = len(task.children)
            for location, heading in {divmod(key // n_children, 4) for key in agent.tables.c[nav]}:
                state = (location, heading, *[0] * 14)
                visited: set[tuple[int, int]] = set()
                while not task.terminated(state) and (state[0], state[1]) not in visited:
                    visited.add((state[0], state[1]))
                    qs = agent._qs(nav, state)
                    move = max(qs, key=qs.__getitem__)
                    state = (
                        branch[state[0]][state[1]][move],
                        (state[1] + move - 1) % 4,
                        *state[2:],
                    )
                walks += 1
                loops += not task.terminated(state)
    return loops, walks


def test_planning_removes_every_navigation_loop() -> None:
    # Measured on main before planning: a frozen greedy policy circled for ever wherever a
    # rarely visited state kept an early, optimistic value (held-out seed 1002).
    loops, stats = {}, {}
    variants = {
        "none": {"planning": "none"},
        "end": {"planning": "end"},
        "periodic": {},  # the default: every 10,000 s and at the end
    }
    for name, settings in variants.items():
        learner = HierarchicalLearner(mode="coop", **settings)
        simulate(load_scenario("paper-slow"), learner, seed=2, horizon_s=25000.0)
        learner.end_training()
        learner.set_evaluation(True)
        loops[name] = _greedy_navigation_loops(learner)
        stats[name] = {key: value for key, value in learner.stats().items() if "planning" in key}
    assert loops == {"none": (892, 4160), "end": (0, 4160), "periodic": (0, 4160)}
    assert stats == {
        "none": {},
        "end": {"planning_sweeps": [74, 74, 75, 74]},
        "periodic": {"planning_sweeps": [5, 5, 4, 5], "periodic_planning_sweeps": 317},
    }


def test_end_training_plans_once_and_the_saved_policy_holds_its_result(tmp_path: Path) -> None:
    learner = HierarchicalLearner(mode="selfish")
    simulate(load_scenario("paper-slow"), learner, seed=3, horizon_s=5000.0)
    before = [dict(table) for table in learner.agents[0].tables.c]
    learner.save_policy(tmp_path / "p.npz")  # plans first
    after = [dict(table) for table in learner.agents[0].tables.c]
    root = learner.graph.root
    assert after[root] == before[root]  # the root is left as learned
    assert after != before
    learner.end_training()  # a second call changes nothing
    assert [dict(table) for table in learner.agents[0].tables.c] == after
    loaded = HierarchicalLearner(mode="selfish")
    loaded.load_policy(tmp_path / "p.npz")
    simulate(load_scenario("paper-slow"), loaded, seed=3, horizon_s=1.0)
    assert (
        loaded.agents[0].tables.c[learner.graph.index("NavLoad")]
        == after[learner.graph.index("NavLoad")]
    )


def test_without_planning_no_model_is_recorded() -> None:
    learner = HierarchicalLearner(mode="coop", planning="none")
    simulate(load_scenario("paper-slow"), learner, seed=3, horizon_s=2000.0)
    assert all(agent.tables.model is None for agent in learner.agents)
    with pytest.raises(RuntimeError, match="needs a recorded model"):
        learner.agents[0].consolidate()
    with pytest.raises(ValueError, match="planning must be one of none, end"):
        HierarchicalLearner(planning="dyna")


def test_a_frozen_greedy_coop_policy_holds_its_training_level(tmp_path: Path) -> None:
    # Train 200,000 s on paper-slow, evaluate greedy on a held-out seed. Without planning
    # the frozen policy falls to three quarters of its training level here.
    scenario = load_scenario("paper-slow")
    frozen = {}
    for planning in ("none", "periodic"):
        learner = HierarchicalLearner(mode="coop", planning=planning, evaluation_epsilon=0.0)
        online = simulate(scenario, learner, seed=2, horizon_s=200000.0)
        rows = online.timeseries[-len(online.timeseries) // 10 :]
        level = float(np.mean([row[1] for row in rows]))
        learner.save_policy(tmp_path / f"{planning}.npz")
        evaluated = HierarchicalLearner(mode="coop", planning=planning, evaluation_epsilon=0.0)
        evaluated.load_policy(tmp_path / f"{planning}.npz")
        evaluated.set_evaluation(True)
        result = simulate(scenario, evaluated, seed=1002, horizon_s=50000.0)
        frozen[planning] = float(result.summary["throughput_per_min"]) / level  # type: ignore[arg-type]
    assert frozen["periodic"] > 0.95 and frozen["none"] < 0.8, frozen


def test_a_frozen_agent_leaves_a_loop_that_changes_nothing(tmp_path: Path) -> None:
    # On paper every frozen greedy AGV idled for ever from the start: its idle value, learned
    # in the first minutes when every value read 0, looked cheaper than any delivery.
    scenario = load_scenario("paper")
    learner = HierarchicalLearner(mode="coop")
    simulate(scenario, learner, seed=1, horizon_s=5000.0)
    learner.save_policy(tmp_path / "coop.npz")
    delivered = {}
    for flag in (False, True):
        frozen = HierarchicalLearner(mode="coop", frozen_self_loops=flag)
        frozen.load_policy(tmp_path / "coop.npz")
        frozen.set_evaluation(True)
        result = simulate(scenario, frozen, seed=1001, horizon_s=3000.0)
        delivered[flag] = result.summary["assemblies_delivered"]
    assert delivered == {False: 0, True: 480}
    with pytest.raises(ValueError, match="frozen_self_loops must be true or false"):
        HierarchicalLearner(frozen_self_loops="yes")


def _root_states_of_agent_0(learner: HierarchicalLearner, seed: int) -> list[tuple[int, ...]]:
    """The states AGV 0 chooses at Root in, over 5,000 s of ``learner``'s run.

    At each of AGV 0's decisions while its agent's stack holds the root alone, what
    ``HierarchicalLearner.observe`` gives: the state its next ``step`` starts from there
    (``observe`` changes nothing with the default reward). Read through a wrapper the plant
    calls, not a method patched on the agents' class: that class is compiled (mypyc,
    setup.py) and calls its own methods directly."""
    seen: list[tuple[int, ...]] = []

    class Watched(_ClaimsAtEachDecision):
        def decide(self, agv: int) -> int:
            agent = self.learner.agents[0] if self.learner.agents else None
            if agv == 0 and agent is not None and len(agent.stack) == 1:
                plant = self.learner.plant
                previous = self.learner._previous_status[0]
                seen.append(self.learner.observe(0, plant.agv_load[0], previous)[0])
            return int(self.learner.decide(agv))

    simulate(load_scenario("paper-slow"), Watched(learner), seed=seed, horizon_s=5000.0)  # type: ignore[arg-type]
    assert seen
    return seen


def test_a_frozen_agent_backs_off_from_an_unseen_joint_value_to_its_other_contexts(
    tmp_path: Path,
) -> None:
    # A frozen coop agent meets a Root state under a teammate context it never learned in:
    # it reads the mean of that state's values under the contexts it did learn in, and the
    # frozen_unseen rule (here "worst", the worst value of the table) only without backoff.
    learner = HierarchicalLearner(mode="coop")
    simulate(load_scenario("paper-slow"), learner, seed=2, horizon_s=5000.0)
    learner.save_policy(tmp_path / "coop.npz")
    frozen = {}
    for backoff in (True, False):
        frozen[backoff] = HierarchicalLearner(
            mode="coop", frozen_joint_backoff=backoff, frozen_unseen="worst"
        )
        frozen[backoff].load_policy(tmp_path / "coop.npz")
        frozen[backoff].set_evaluation(True)
    states = _root_states_of_agent_0(frozen[True], 1001)
    simulate(load_scenario("paper-slow"), frozen[False], seed=1001, horizon_s=1.0)
    agent, plain = frozen[True].agents[0], frozen[False].agents[0]
    root = learner.graph.root
    team = agent.team
    assert team is not None
    _, n_children, table, key, per_child, cooperative, *_ = agent._qs_info[root]
    assert cooperative and per_child
    size = agent._context_sizes[root]
    children = learner.graph.subtasks[root].children
    contexts = list(itertools.product(range(-1, 8), repeat=3))  # what 3 teammates may run
    checked = 0
    for state in dict.fromkeys(states):
        for pos in agent._qs(root, state):
            own = key(state, pos)
            codes = [table.get((own * size + code) * n_children + pos) for code in range(size)]
            learned = [value for value in codes if value is not None]
            if not learned or len(learned) == size:
                continue
            others = next((c for c in contexts if codes[team.code(root, pos, c)] is None), None)
            if others is None:
                continue  # idle's values are not joint: one code only
            v = agent.value(children[pos], state)
            assert agent._qs(root, state, others=others)[pos] == pytest.approx(
                v + sum(learned) / len(learned)
            )
            assert plain._qs(root, state, others=others)[pos] == pytest.approx(
                v + min(table.values())
            )
            checked += 1
    assert checked == 2  # (state, child) pairs of this seeded run with an unseen joint entry
    with pytest.raises(ValueError, match="frozen_joint_backoff must be true or false"):
        HierarchicalLearner(frozen_joint_backoff=1)


def test_root_explores_longer_than_navigation_so_no_agv_keeps_a_poor_station(
    tmp_path: Path,
) -> None:
    # With the old default (every subtask on PAPER_EPSILON, exploration over by 22,500 s)
    # this training seed settles on a poor allocation of AGVs to stations and keeps it.
    scenario = load_scenario("paper-slow")
    frozen = {}
    for name, settings in {"default": {}, "paper": {"epsilon": PAPER_EPSILON}}.items():
        learner = HierarchicalLearner(mode="coop", **settings)
        simulate(scenario, learner, seed=19, horizon_s=100000.0)
        learner.save_policy(tmp_path / f"{name}.npz")
        evaluated = HierarchicalLearner(mode="coop", **settings)
        evaluated.load_policy(tmp_path / f"{name}.npz")
        evaluated.set_evaluation(True)
        result = simulate(scenario, evaluated, seed=1009, horizon_s=20000.0)
        frozen[name] = round(float(result.summary["throughput_per_min"]), 3)  # type: ignore[arg-type]
    assert frozen == {"default": 1.794, "paper": 1.301}
    epsilon = HierarchicalLearner().settings.epsilon
    assert isinstance(epsilon, dict)
    assert [round(epsilon[name].value(30000.0), 4) for name in ("Root", "*")] == [0.0743, 0.0029]
