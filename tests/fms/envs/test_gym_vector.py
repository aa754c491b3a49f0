"""Tests for fms.envs.gym_vector: ``AGV-v0`` vectorised by batches of plants per worker.

The claim under test: ``AgvVectorEnv`` returns exactly what Gymnasium's ``SyncVectorEnv`` over
the same ``AgvEnv``s returns, in this process (``workers=0``) and through worker processes,
across episode ends (next-step autoreset) and resets.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from typing import Any

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.utils.env_match import check_environments_match
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from fms.actions import IDLE_TASK, Primitive
from fms.envs import AgvEnv, AgvVectorEnv
from fms.envs.gym_vector import INFO_KEYS, share_bounds

HORIZON_S = 12.0
"""Short enough that episodes end within the runs below (an idle primitive lasts 1 s)."""


def sync_vector(num_envs: int, **kwargs: Any) -> SyncVectorEnv:
    return SyncVectorEnv([lambda: AgvEnv(**kwargs) for _ in range(num_envs)])


def assert_same(expected: Any, got: Any) -> None:
    """The same structure, keys, dtypes and values, array by array (np.array_equal)."""
    assert type(expected) is type(got)
    if isinstance(expected, dict):
        assert expected.keys() == got.keys()
        for key in expected:
            assert_same(expected[key], got[key])
    elif isinstance(expected, tuple):
        assert len(expected) == len(got)
        for e, g in zip(expected, got, strict=True):
            assert_same(e, g)
    else:
        assert isinstance(expected, np.ndarray)
        assert expected.dtype == got.dtype and expected.shape == got.shape
        assert np.array_equal(expected, got)


@pytest.fixture
def vectors(
    request: pytest.FixtureRequest,
) -> Iterator[tuple[str, SyncVectorEnv, AgvVectorEnv]]:
    level, workers, main_share = request.param
    kwargs = {"scenario": "paper", "level": level, "horizon_s": HORIZON_S}
    reference = sync_vector(5, **kwargs)
    vector = AgvVectorEnv(num_envs=5, workers=workers, main_share=main_share, **kwargs)
    yield level, reference, vector
    reference.close()
    vector.close()


@pytest.mark.parametrize(
    "vectors",
    [
        ("primitive", 0, True),
        ("task", 0, True),
        ("primitive", 2, True),
        ("task", 2, True),
        ("primitive", 3, False),
        ("task", 3, False),
    ],
    indirect=True,
    ids=[
        "primitive-in-process",
        "task-in-process",
        "primitive-2-workers-main-sharing",
        "task-2-workers-main-sharing",
        "primitive-3-worker-processes",
        "task-3-worker-processes",
    ],
)
def test_it_returns_what_sync_vector_env_returns_across_episode_ends(
    vectors: tuple[str, SyncVectorEnv, AgvVectorEnv],
) -> None:
    level, reference, vector = vectors
    assert vector.single_observation_space == reference.single_observation_space
    assert vector.observation_space == reference.observation_space
    assert vector.action_space == reference.action_space
    assert vector.metadata["autoreset_mode"] is reference.metadata["autoreset_mode"]
    rng = np.random.default_rng(7)
    n_actions = int(reference.single_action_space.n)  # type: ignore[attr-defined]
    idle = int(Primitive.IDLE) if level == "primitive" else IDLE_TASK
    truncations = 0
    autoresets = 0
    for seed in (3, [11, None, 12, 13, 14]):
        # None: that environment draws its seed from the generator its last seed gave.
        expected = reference.reset(seed=seed)
        assert_same(expected, vector.reset(seed=seed))
        ended = np.zeros(5, dtype=bool)
        for _ in range(40):
            # Idle (1 s) or any action, masked-out ones included: they are carried out, and
            # fail at once.
            actions = np.where(rng.random(5) < 0.6, idle, rng.integers(0, n_actions, size=5))
            step = reference.step(actions)
            assert_same(step, vector.step(actions))
            _, rewards, terminated, truncated, infos = step
            # Next-step autoreset: an environment that ended is reset, with reward 0.
            assert np.all(rewards[ended] == 0.0) and not np.any(truncated[ended])
            assert np.all(infos["time_s"][ended] == 0.0)
            autoresets += int(ended.sum())
            truncations += int(truncated.sum())
            ended = terminated | truncated
    assert truncations >= 10 and autoresets >= 10  # the runs did cross episode ends


def test_shares_are_contiguous_and_as_even_as_the_counts_allow() -> None:
    assert share_bounds(32, 2) == [0, 16, 32]
    assert share_bounds(5, 2) == [0, 2, 5]
    assert share_bounds(3, 3) == [0, 1, 2, 3]


def test_this_process_steps_one_share_unless_told_not_to() -> None:
    sharing = AgvVectorEnv(num_envs=4, workers=2, horizon_s=HORIZON_S)
    waiting = AgvVectorEnv(num_envs=4, workers=2, main_share=False, horizon_s=HORIZON_S)
    alone = AgvVectorEnv(num_envs=4, workers=1, horizon_s=HORIZON_S)
    try:
        assert len(sharing._processes) == 1 and sharing._share is not None
        assert len(sharing._share.envs) == 2
        assert len(waiting._processes) == 2 and waiting._share is None
        assert alone._processes == [] and alone._share is not None
        assert len(alone._share.envs) == 4
        actions = np.array([1, 2, 0, 3])
        assert_same(sharing.reset(seed=5), waiting.reset(seed=5))
        assert_same(sharing.step(actions), waiting.step(actions))
    finally:
        for vector in (sharing, waiting, alone):
            vector.close()


def test_more_workers_than_environments_start_one_per_environment() -> None:
    vector = AgvVectorEnv(num_envs=2, workers=4, horizon_s=HORIZON_S)
    try:
        assert vector.workers == 2
        observation, _ = vector.reset(seed=1)
        assert observation["observation"].shape[0] == 2
    finally:
        vector.close()


def test_make_vec_builds_it_with_the_vector_entry_point() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # make_vec warns of missing autoreset metadata
        vector = gymnasium.make_vec(
            "fms.envs:AGV-batched-v0",
            num_envs=4,
            vectorization_mode="vector_entry_point",
            workers=2,
            scenario="paper",
            horizon_s=HORIZON_S,
        )
    try:
        assert isinstance(vector, AgvVectorEnv)
        assert vector.num_envs == 4 and vector.workers == 2
        assert vector.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
        assert vector.spec is not None and vector.spec.kwargs["workers"] == 2
        reference = sync_vector(4, scenario="paper", horizon_s=HORIZON_S)
        assert_same(reference.reset(seed=5), vector.reset(seed=5))
        actions = np.zeros(4, dtype=np.int64)
        assert_same(reference.step(actions), vector.step(actions))
        reference.close()
    finally:
        vector.close()
    # The other modes still give Gymnasium's own vectors.
    sync = gymnasium.make_vec(
        "fms.envs:AGV-v0", num_envs=2, vectorization_mode="sync", horizon_s=HORIZON_S
    )
    assert isinstance(sync, SyncVectorEnv)
    sync.close()


def test_gymnasium_checks_pass() -> None:
    # Gymnasium (1.x) ships no checker for vector environments (check_env takes one Env);
    # check_environments_match compares two environments step by step on sampled actions,
    # and its flag comparisons take one environment per vector.
    check_environments_match(
        sync_vector(1, level="primitive", horizon_s=HORIZON_S),
        AgvVectorEnv(num_envs=1, workers=1, level="primitive", horizon_s=HORIZON_S),
        num_steps=30,
        seed=2,
        skip_render=True,
    )
    vector = AgvVectorEnv(num_envs=3, level="primitive", horizon_s=HORIZON_S)
    reference = sync_vector(3, level="primitive", horizon_s=HORIZON_S)
    observation, _ = vector.reset(seed=1)
    assert data_equivalence(observation, reference.reset(seed=1)[0], exact=True)
    assert vector.observation_space.contains(observation)
    # Fresh arrays at every call (env_checker's check_returned_data_not_reused, batched).
    first = vector.step(np.zeros(3, dtype=np.int64))
    kept = {key: value.copy() for key, value in first[0].items()}
    second = vector.step(np.full(3, int(Primitive.IDLE), dtype=np.int64))
    assert data_equivalence(first[0], kept, exact=True)
    assert first[0]["observation"] is not second[0]["observation"]
    # Gymnasium's vector wrappers take it as they take SyncVectorEnv.
    wrapped = gymnasium.wrappers.vector.RecordEpisodeStatistics(vector)
    wrapped_reference = gymnasium.wrappers.vector.RecordEpisodeStatistics(reference)
    wrapped.reset(seed=2)
    wrapped_reference.reset(seed=2)
    episodes = False
    for _ in range(int(HORIZON_S) + 2):
        actions = np.full(3, int(Primitive.IDLE), dtype=np.int64)  # 1 s each
        got, expected = wrapped.step(actions), wrapped_reference.step(actions)
        for infos in (got[4], expected[4]):
            infos.get("episode", {}).pop("t", None)  # the episodes' wall times
        assert data_equivalence(expected, got, exact=True)
        episodes = episodes or "episode" in got[4]
    assert episodes
    wrapped.close()
    wrapped_reference.close()


def test_infos_carry_every_key_with_its_mask() -> None:
    vector = AgvVectorEnv(num_envs=2, horizon_s=HORIZON_S)
    _, infos = vector.reset(seed=1)
    assert set(infos) == set(INFO_KEYS) | {f"_{key}" for key in INFO_KEYS}
    assert infos["assemblies_delivered"].dtype == np.int64
    assert all(infos[f"_{key}"].all() for key in INFO_KEYS)
    vector.close()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"num_envs": 0}, r"num_envs must be an int >= 1 \(got 0\)"),
        ({"num_envs": "2"}, r"num_envs must be an int >= 1 \(got '2'\)"),
        ({"num_envs": True}, r"num_envs must be an int >= 1 \(got True\)"),
        ({"workers": -1}, r"workers must be an int >= 0 \(got -1\)"),
        ({"workers": 1.5}, r"workers must be an int >= 0 \(got 1.5\)"),
        ({"context": "threads"}, r"context must be None or one of .* \(got 'threads'\)"),
        ({"render_mode": "ansi"}, "does not render"),
        ({"horizon_s": -1.0}, "horizon"),
    ],
)
def test_bad_arguments_are_refused_before_any_process_starts(
    kwargs: dict[str, Any], message: str
) -> None:
    with pytest.raises(ValueError, match=message):
        AgvVectorEnv(**{"workers": 2, **kwargs})


def test_an_unknown_environment_argument_is_named_as_agv_env_names_it() -> None:
    with pytest.raises(TypeError, match="unknown argument 'levl'; did you mean 'level'"):
        gymnasium.make_vec(
            "fms.envs:AGV-batched-v0", num_envs=2, levl="task"
        )


def test_bad_calls_are_refused_with_the_reason() -> None:
    vector = AgvVectorEnv(num_envs=3, workers=2, level="primitive", horizon_s=HORIZON_S)
    with pytest.raises(RuntimeError, match="reset"):
        vector.step([0, 0, 0])
    with pytest.raises(ValueError, match="2 seeds for 3 environments"):
        vector.reset(seed=[1, 2])
    vector.reset(seed=1)
    with pytest.raises(ValueError, match="actions must be 3 ints"):
        vector.step([0, 0])
    with pytest.raises(ValueError, match="actions must be 3 ints"):
        vector.step(np.array([0.0, 1.0, 2.0]))
    with pytest.raises(ValueError, match=r"actions must be in 0\.\.8"):
        vector.step([0, 9, 0])
    vector.step([0, 1, 2])  # still usable after a refused call
    vector.close()
    with pytest.raises(RuntimeError, match="closed"):
        vector.step([0, 0, 0])
    vector.close()  # closing twice is harmless


def test_a_worker_that_dies_is_reported_not_waited_for() -> None:
    vector = AgvVectorEnv(num_envs=2, workers=2, horizon_s=HORIZON_S)
    vector.reset(seed=1)
    process = vector._processes[0]
    process.kill()
    process.join(timeout=10)
    with pytest.raises(RuntimeError, match="worker"):
        vector.step([0, 0])
    assert vector.closed


def test_workers_started_by_spawn_return_the_same() -> None:
    # The start method Gymnasium's AsyncVectorEnv defaults to off Linux (and Python 3.14's
    # default, forkserver, likewise pickles the worker's arguments).
    vector = AgvVectorEnv(num_envs=2, workers=2, context="spawn", horizon_s=HORIZON_S)
    reference = sync_vector(2, horizon_s=HORIZON_S)
    try:
        assert_same(reference.reset(seed=4), vector.reset(seed=4))
        for action in (1, 2, 0, 3):
            actions = np.array([action, IDLE_TASK])
            assert_same(reference.step(actions), vector.step(actions))
    finally:
        vector.close()
        reference.close()


def test_make_vec_without_a_mode_builds_it_in_process_for_the_batched_id_only() -> None:
    # make_vec takes an id's vector_entry_point when no mode is given: AGV-batched-v0 has one
    # (with no workers, the same environments stepped in this process); AGV-v0 has none, so
    # it keeps Gymnasium's SyncVectorEnv, wrappers and all.
    vector = gymnasium.make_vec("fms.envs:AGV-batched-v0", num_envs=2, horizon_s=HORIZON_S)
    assert isinstance(vector, AgvVectorEnv) and vector.workers == 0
    reference = sync_vector(2, horizon_s=HORIZON_S)
    assert_same(reference.reset(seed=9), vector.reset(seed=9))
    vector.close()
    reference.close()
    plain = gymnasium.make_vec(
        "fms.envs:AGV-v0",
        num_envs=2,
        horizon_s=HORIZON_S,
        wrappers=[gymnasium.wrappers.RecordEpisodeStatistics],
    )
    assert isinstance(plain, SyncVectorEnv)
    plain.close()
