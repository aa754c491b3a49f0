"""``AGV-v0`` vectorised by batches: ``num_envs`` plants shared among ``workers`` processes.

``gymnasium.make_vec("fms.envs:AGV-batched-v0", num_envs=32, workers=2, scenario="paper")``
(the id's vector entry point, make_vec's default for it) builds an ``AgvVectorEnv``. It returns
what Gymnasium's ``SyncVectorEnv`` over the same ``AgvEnv``s returns (same seeds, same
observations, rewards, flags and infos, the same next-step autoreset), but each worker
exchanges one message per step, whatever ``num_envs``: it steps its share of the environments
and writes the results into arrays shared with the main process. The main process steps the
first share itself meanwhile (``main_share``), and each side polls its pipe for a moment
before it sleeps on it (``_Waiter``).

Why: Gymnasium's ``AsyncVectorEnv`` runs one environment per process and pays a pipe round
trip, pickling and a process wake-up per environment per step, which costs more than a plant
step (``python -m fms.envs.vector_bench`` prints both), so two of its workers step fewer
plants per second than one process does. With a share of many environments per message that
round trip is paid once per share.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import pickle
import select
import time
import traceback
from collections.abc import Callable, Sequence
from itertools import pairwise
from multiprocessing.connection import Connection
from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector.utils import batch_space

from fms.envs.gym_env import AgvEnv

INFO_KEYS = ("time_s", "assemblies_delivered", "throughput_per_min")
"""The keys of ``AgvEnv``'s info (``fms.envs.core.info_of``), in the order the batch holds them."""

_INFO_DTYPES = (np.float64, np.int64, np.float64)
"""Each info key's batch dtype: what ``SyncVectorEnv`` makes of a float and an int."""

Shape = tuple[int, tuple[tuple[str, tuple[int, ...], str], ...]]
"""What a ``_Batch`` holds: its rows, and (key, shape, dtype) of each observation entry."""

StepResult = tuple[Any, Any, bool, bool, dict[str, Any]]
"""One environment's (observation, reward, terminated, truncated, info)."""


def batch_shape(num_envs: int, space: gymnasium.spaces.Dict) -> Shape:
    """A ``_Batch``'s shape for ``num_envs`` observations of the ``Dict`` space ``space``."""
    entries = []
    for key, entry in space.spaces.items():
        if entry.shape is None or entry.dtype is None:
            raise ValueError(f"observation entry {key!r} has no fixed shape and dtype")
        entries.append((key, tuple(entry.shape), np.dtype(entry.dtype).str))
    return num_envs, tuple(entries)


class _Batch:
    """The arrays one step fills, one row per environment, over buffers that may be shared.

    Args:
        shape: rows and observation entries (``batch_shape``).
        buffers: the raw buffers to view (``_Batch.allocate``'s), or None for private ones.
    """

    def __init__(self, shape: Shape, buffers: Sequence[Any] | None = None) -> None:
        num_envs, entries = shape
        layout: list[tuple[str, tuple[int, ...], Any]] = [("actions", (num_envs,), np.int64)]
        layout += [(f"obs:{key}", (num_envs, *dims), dtype) for key, dims, dtype in entries]
        layout += [
            ("rewards", (num_envs,), np.float64),
            ("terminations", (num_envs,), np.bool_),
            ("truncations", (num_envs,), np.bool_),
        ]
        layout += [
            (key, (num_envs,), dtype) for key, dtype in zip(INFO_KEYS, _INFO_DTYPES, strict=True)
        ]
        self.layout = layout
        self.observation_keys = tuple(key for key, _, _ in entries)
        if buffers is None:
            buffers = [bytearray(_nbytes(dims, dtype)) for _, dims, dtype in layout]
        self.arrays = {
            name: np.frombuffer(buffer, dtype=dtype).reshape(dims)
            for (name, dims, dtype), buffer in zip(layout, buffers, strict=True)
        }
        # What ``write`` fills, looked up once (it runs once per environment per step).
        arrays = self.arrays
        self._observation_rows = [(key, arrays[f"obs:{key}"]) for key in self.observation_keys]
        self._info_rows = [(key, arrays[key]) for key in INFO_KEYS]
        self._rewards = arrays["rewards"]
        self._terminations = arrays["terminations"]
        self._truncations = arrays["truncations"]

    @staticmethod
    def allocate(context: Any, shape: Shape) -> list[Any]:
        """Raw shared buffers for a ``_Batch`` of this shape (``context.RawArray``s)."""
        layout = _Batch(shape, buffers=None).layout
        return [context.RawArray("b", _nbytes(dims, dtype)) for _, dims, dtype in layout]

    def write(self, i: int, result: StepResult) -> None:
        """Row ``i`` := one environment's step result."""
        observation, reward, terminated, truncated, info = result
        for key, array in self._observation_rows:
            array[i] = observation[key]
        self._rewards[i] = reward
        self._terminations[i] = terminated
        self._truncations[i] = truncated
        for key, array in self._info_rows:
            array[i] = info[key]


def _nbytes(shape: tuple[int, ...], dtype: Any) -> int:
    return int(np.prod(shape)) * np.dtype(dtype).itemsize


def share_bounds(num_envs: int, workers: int) -> list[int]:
    """The first row of each worker's share, then ``num_envs``: shares as even as the counts
    allow, in environment order (``[0, 16, 32]`` for 32 environments, 2 workers)."""
    return [num_envs * w // workers for w in range(workers + 1)]


class _Share:
    """One share of the environments: their autoreset flags, stepped into a ``_Batch``.

    Args:
        envs: the share's environments.
        start: the row of the first in the batch.
    """

    def __init__(self, envs: list[AgvEnv], start: int) -> None:
        self.envs = envs
        self.start = start
        self.autoreset = [False] * len(envs)

    def reset(self, batch: _Batch, seeds: Sequence[int | None], options: Any) -> None:
        """Reset every environment of the share (``seeds`` one per environment)."""
        for j, env in enumerate(self.envs):
            observation, info = env.reset(seed=seeds[j], options=options)
            batch.write(self.start + j, (observation, 0.0, False, False, info))
            self.autoreset[j] = False

    def step(self, batch: _Batch) -> None:
        """Step every environment of the share with its action in ``batch``.

        Rule (Gymnasium's next-step autoreset, as ``SyncVectorEnv`` does it): an environment
        whose last step ended it is reset instead, its action ignored, with reward 0 and
        neither flag set.
        """
        actions = batch.arrays["actions"]
        autoreset = self.autoreset
        for j, env in enumerate(self.envs):
            i = self.start + j
            result: StepResult
            if autoreset[j]:
                observation, info = env.reset()
                result = (observation, 0.0, False, False, info)
            else:
                result = env.step(int(actions[i]))
            autoreset[j] = bool(result[2] or result[3])
            batch.write(i, result)


SPIN_S = 0.002
"""How long a process polls its pipe before it sleeps on it (``_Waiter``)."""


_STEP = pickle.dumps(("step", None))
_DONE = pickle.dumps(None)
"""The two messages of every step, pickled once (what ``Connection.send`` would send)."""


class _Waiter:
    """Waits for a message on one pipe: polls it for up to ``SPIN_S``, then sleeps in ``recv``.

    Why: a process asleep on a pipe takes tens to hundreds of microseconds to wake on a
    virtual machine, as long as several plant steps; polling for the short waits between
    steps (the policy's time, the other share's) skips that wake-up. Past ``SPIN_S`` the
    caller blocks and leaves the core to others. A ``select.poll`` object registered once
    polls in about a microsecond (``Connection.poll`` builds a selector per call).
    """

    def __init__(self, connection: Connection) -> None:
        self.connection = connection
        self._poll: Any = None
        if hasattr(select, "poll"):  # not on Windows: recv sleeps at once there
            self._poll = select.poll()
            self._poll.register(connection.fileno(), select.POLLIN)

    def recv(self) -> Any:
        """The next message (``EOFError`` if the other end has closed)."""
        if self._poll is None:
            return self.connection.recv()
        poll = self._poll.poll
        clock = time.perf_counter
        deadline = clock() + SPIN_S
        while not poll(0) and clock() < deadline:
            pass
        return self.connection.recv()


def _worker(
    connection: Connection,
    env_kwargs: dict[str, Any],
    start: int,
    count: int,
    shape: Shape,
    buffers: list[Any],
) -> None:
    """A worker process: build its share, then answer each command with None or an error."""
    try:
        batch = _Batch(shape, buffers=buffers)
        share = _Share([AgvEnv(**env_kwargs) for _ in range(count)], start)
    except Exception:
        connection.send(traceback.format_exc())
        return
    connection.send(None)
    waiter = _Waiter(connection)
    while True:
        try:
            command, data = waiter.recv()
        except EOFError:  # the main process is gone
            return
        if command == "close":
            return
        try:
            if command == "step":
                share.step(batch)
            else:
                share.reset(batch, *data)
        except Exception:
            connection.send(traceback.format_exc())
        else:
            connection.send_bytes(_DONE)


class AgvVectorEnv(gymnasium.vector.VectorEnv[Any, Any, Any]):
    """``num_envs`` ``AgvEnv``s as one vector environment, stepped by ``workers`` processes.

    Observations, rewards, flags and infos are what ``SyncVectorEnv`` over the same
    environments returns (next-step autoreset; infos as Gymnasium batches them, each key
    with its ``_key`` mask), in fresh arrays at every call. Each worker steps a contiguous
    share of the environments (``share_bounds``). With ``workers=0`` the environments are
    stepped in this process, as ``SyncVectorEnv`` does.

    Args:
        num_envs: environments in the vector.
        workers: processes stepping the environments, one share each (at most
            ``num_envs``); 0: every environment lives in this process.
        main_share: this process steps the first share itself while ``workers - 1`` worker
            processes step the others (so ``workers=1`` is ``workers=0``); False: ``workers``
            worker processes, this one only waits for them. True is faster on a machine
            with as many cores as workers (``python -m fms.envs.vector_bench``).
        context: the ``multiprocessing`` start method (``"fork"``, ``"spawn"``,
            ``"forkserver"``; None: the platform's default).
        **env_kwargs: ``AgvEnv``'s arguments (``scenario``, ``level``, ``horizon_s``, ...),
            the same for every environment.

    Raises:
        ValueError: a bad ``num_envs``, ``workers`` or ``context``, a ``render_mode``, or an
            argument ``AgvEnv`` refuses (``TypeError`` for an unknown one, as ``AgvEnv``).
    """

    metadata: dict[str, Any] = {"autoreset_mode": gymnasium.vector.AutoresetMode.NEXT_STEP}  # noqa: RUF012

    def __init__(
        self,
        *,
        num_envs: int = 1,
        workers: int = 0,
        main_share: bool = True,
        context: str | None = None,
        **env_kwargs: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1 (got {num_envs!r})")
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
            raise ValueError(f"workers must be an int >= 0 (got {workers!r})")
        if context is not None and context not in multiprocessing.get_all_start_methods():
            raise ValueError(
                f"context must be None or one of {multiprocessing.get_all_start_methods()} "
                f"(got {context!r})"
            )
        if env_kwargs.get("render_mode") is not None:
            raise ValueError("AgvVectorEnv does not render; make single environments to draw")
        self.num_envs = num_envs
        self.workers = min(workers, num_envs)
        self._connections: list[Connection] = []
        self._waiters: list[_Waiter] = []
        self._processes: list[Any] = []
        self._share: _Share | None = None
        self._reset_done = False
        probe = AgvEnv(**env_kwargs)  # checks the arguments here, before any process starts
        self.single_observation_space = probe.observation_space
        self.single_action_space = probe.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.render_mode = None
        self._n_actions = probe.observer.n_actions
        shape = batch_shape(num_envs, probe.observer.observation_space)
        # The shares: (first row, stop) of each worker process's, after this process's own.
        self._worker_rows: list[tuple[int, int]] = []
        if self.workers == 0 or (self.workers == 1 and main_share):
            self._batch = _Batch(shape)
            self._share = _Share([probe, *(AgvEnv(**env_kwargs) for _ in range(num_envs - 1))], 0)
            return
        ctx: Any = multiprocessing.get_context(context)
        buffers = _Batch.allocate(ctx, shape)
        self._batch = _Batch(shape, buffers=buffers)
        shares = list(pairwise(share_bounds(num_envs, self.workers)))
        if main_share:
            # This process steps the first share while the worker processes step theirs:
            # it would only wait otherwise, and one process fewer contends for the cores.
            stop = shares.pop(0)[1]
            self._share = _Share([probe, *(AgvEnv(**env_kwargs) for _ in range(stop - 1))], 0)
        self._worker_rows = shares
        for start, stop in shares:
            parent, child = ctx.Pipe()
            process = ctx.Process(
                target=_worker,
                args=(child, env_kwargs, start, stop - start, shape, buffers),
                daemon=True,
            )
            process.start()
            child.close()
            self._connections.append(parent)
            self._waiters.append(_Waiter(parent))
            self._processes.append(process)
        self._collect()

    def _command(self, messages: Sequence[bytes], own: Callable[[_Share], None]) -> None:
        """Send each worker its message (pickled), do ``own`` on this process's share (if it
        has one) while they work, then wait for every answer (``_collect``)."""
        for connection, message in zip(self._connections, messages, strict=True):
            try:
                connection.send_bytes(message)
            except (BrokenPipeError, OSError):
                self.close()
                raise RuntimeError("an AgvVectorEnv worker process has ended") from None
        try:
            if self._share is not None:
                own(self._share)
        finally:
            # Every answer is read even when this share failed: the pipes stay in step.
            self._collect()

    def _collect(self) -> None:
        """Wait for every worker's answer; close and raise if any reported an error."""
        errors = []
        for waiter in self._waiters:
            try:
                error = waiter.recv()
            except EOFError:
                error = "the worker process ended without answering"
            if error is not None:
                errors.append(error)
        if errors:
            self.close()
            raise RuntimeError(f"an AgvVectorEnv worker failed:\n{errors[0]}")

    def _check_open(self) -> None:
        if self.closed:
            raise RuntimeError("the vector environment is closed")

    def _results(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        arrays = self._batch.arrays
        observation = {key: arrays[f"obs:{key}"].copy() for key in self._batch.observation_keys}
        infos: dict[str, Any] = {}
        for key in INFO_KEYS:
            infos[key] = arrays[key].copy()
            infos[f"_{key}"] = np.ones(self.num_envs, dtype=np.bool_)
        return observation, infos

    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Reset every environment: seed ``seed + i`` for the i-th (as ``SyncVectorEnv``),
        or the i-th of a list of seeds, or none."""
        self._check_open()
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)  # type: ignore[arg-type]
            if len(seeds) != self.num_envs:
                raise ValueError(f"{len(seeds)} seeds for {self.num_envs} environments")
        self._command(
            [
                pickle.dumps(("reset", (seeds[start:stop], options)))
                for start, stop in self._worker_rows
            ],
            lambda share: share.reset(self._batch, seeds[: len(share.envs)], options),
        )
        self._reset_done = True
        return self._results()

    def step(
        self, actions: Any
    ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every environment with its action (an environment whose last step ended it
        is reset instead, its action ignored).

        Raises:
            ValueError: ``actions`` is not one int per environment in the action space.
        """
        self._check_open()
        if not self._reset_done:
            raise RuntimeError("reset() the vector environment before step()")
        batch_actions = np.asarray(actions)
        # dtype.kind "iu": signed or unsigned integers (np.issubdtype costs more, per step).
        if batch_actions.shape != (self.num_envs,) or batch_actions.dtype.kind not in "iu":
            raise ValueError(
                f"actions must be {self.num_envs} ints, one per environment "
                f"(got {batch_actions.dtype} of shape {batch_actions.shape})"
            )
        if batch_actions.min() < 0 or batch_actions.max() >= self._n_actions:
            raise ValueError(
                f"actions must be in 0..{self._n_actions - 1} (got {batch_actions.tolist()})"
            )
        self._batch.arrays["actions"][:] = batch_actions
        self._command([_STEP] * len(self._connections), lambda share: share.step(self._batch))
        arrays = self._batch.arrays
        observation, infos = self._results()
        return (
            observation,
            arrays["rewards"].copy(),
            arrays["terminations"].copy(),
            arrays["truncations"].copy(),
            infos,
        )

    def close_extras(self, **kwargs: Any) -> None:
        """Stop the workers (``close()`` calls this once)."""
        for connection in self._connections:
            with contextlib.suppress(BrokenPipeError, OSError):  # a worker gone already
                connection.send(("close", None))
        for process in self._processes:
            process.join(timeout=5)
            if process.is_alive():
                process.terminate()
                process.join(timeout=5)
        for connection in self._connections:
            connection.close()
        self._connections = []
        self._waiters = []
        self._processes = []
        if self._share is not None:
            for env in self._share.envs:
                env.close()


__all__ = ["INFO_KEYS", "AgvVectorEnv", "batch_shape", "share_bounds"]
