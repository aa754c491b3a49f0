"""Where a sweep's runs execute: in this process, in a local process pool, or on Dask.

Every executor runs the same picklable function, :func:`fms_bench.runner.execute`, on the
same :class:`~fms_bench.runner.RunSpec` values, and each run's files are written by the
process that ran it, so the results do not depend on the executor (the tests check it; only
the wall-time fields differ). Executors yield ``(index, row)`` pairs as runs finish, in
whatever order they finish; the caller puts them back in order.

* :class:`InProcess`: one run after another here (``--workers 1``); progress per chunk.
* :class:`LocalPool`: a ``concurrent.futures.ProcessPoolExecutor``; worker processes are
  started once and reused, so start-up and imports are paid once per worker, not per run.
  Workers report their progress per chunk through a queue.
* :class:`DaskExecutor`: Dask distributed, on an existing cluster (``scheduler``) or on a
  ``LocalCluster`` it starts and stops. Workers write the run files themselves, so on a real
  cluster the output directory must be on a file system every worker shares. Dask is the
  optional extra ``fms-bench[distributed]``.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import multiprocessing
import queue
import signal
import sys
import threading
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from types import TracebackType
from typing import Any

from fms_bench.runner import RunSpec, execute, record_failure
from user_errors import UserError

ProgressSink = Callable[[int, float], None]
"""Called in the parent with (run index, simulated seconds reached)."""

Job = tuple[int, RunSpec, Path]
"""A run to do: its index in the sweep, its spec and the sweep folder it writes into (one
executor may run the jobs of several sweeps, as ``fms_bench.sweep.run_sweeps`` does)."""

DASK_MISSING = (
    "the dask executor needs Dask distributed: install 'fms-bench[distributed]' "
    "(pip install 'fms-bench[distributed]')"
)


class ExecutorUnavailable(UserError):
    """An executor cannot be used here (a missing optional dependency, no scheduler)."""


class Executor:
    """The interface of the executors; use as a context manager.

    Attributes:
        kind: ``"in-process"``, ``"local"`` or ``"dask"``, for the provenance.
        workers: how many runs execute at once.
        scheduler: the Dask scheduler's address, if any.
    """

    kind = "in-process"
    workers = 1
    scheduler: str | None = None

    def __enter__(self) -> Executor:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        value: BaseException | None,
        trace: TracebackType | None,
    ) -> None:
        self.close(interrupted=kind is not None)

    def run(
        self, jobs: Sequence[Job], progress: ProgressSink
    ) -> Iterator[tuple[int, dict[str, Any]]]:
        """Execute ``jobs``; yield ``(index, row)`` as each finishes."""
        raise NotImplementedError

    def close(self, *, interrupted: bool = False) -> None:
        """Release workers; on interruption, stop the runs in flight at once."""


class InProcess(Executor):
    """Runs one after another in this process."""

    def run(
        self, jobs: Sequence[Job], progress: ProgressSink
    ) -> Iterator[tuple[int, dict[str, Any]]]:
        """Execute ``jobs`` in order; yield ``(index, row)`` after each."""
        for index, spec, out in jobs:
            yield index, execute(spec, out, functools.partial(progress, index))


# --- local process pool -------------------------------------------------------------------

_worker_queue: Any = None


def _init_worker(progress_queue: Any) -> None:
    """Pool worker start-up: the parent handles Ctrl-C; progress goes to the parent's queue."""
    global _worker_queue
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _worker_queue = progress_queue


def _pool_task(index: int, spec: RunSpec, out: Path) -> tuple[int, dict[str, Any]]:
    """One run in a pool worker, reporting its progress to the parent."""
    channel = _worker_queue

    def report(t: float) -> None:
        if channel is not None:
            channel.put((index, t))

    return index, execute(spec, out, report)


def _context() -> multiprocessing.context.BaseContext:
    # fork where it is safe (Linux): workers start in milliseconds with every module, and
    # every dispatcher registered at run time, already there. Elsewhere spawn.
    methods = multiprocessing.get_all_start_methods()
    method = "fork" if sys.platform.startswith("linux") and "fork" in methods else "spawn"
    return multiprocessing.get_context(method)


class LocalPool(Executor):
    """A pool of ``workers`` processes on this machine.

    Args:
        workers: number of worker processes (>= 1).
    """

    kind = "local"

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self._pool: ProcessPoolExecutor | None = None
        self._queue: Any = None
        self._listener: threading.Thread | None = None
        self._stop = threading.Event()

    def run(
        self, jobs: Sequence[Job], progress: ProgressSink
    ) -> Iterator[tuple[int, dict[str, Any]]]:
        """Submit every job, then yield ``(index, row)`` as runs finish.

        A worker that dies (killed, out of memory) breaks the pool: the runs not finished by
        then are yielded as failed rows, so a ``--resume`` reruns them.
        """
        context = _context()
        self._queue = context.Queue()
        # The pool forks its workers at the first submit: no thread of ours runs before then.
        self._pool = ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=context,
            initializer=_init_worker,
            initargs=(self._queue,),
        )
        futures: dict[Future[tuple[int, dict[str, Any]]], Job] = {
            self._pool.submit(_pool_task, *job): job for job in jobs
        }
        self._listener = threading.Thread(
            target=self._listen, args=(progress,), name="fms-bench-progress", daemon=True
        )
        self._listener.start()
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            for future in done:
                index, spec, out = futures[future]
                try:
                    yield future.result()
                except BrokenProcessPool:
                    yield index, _lost(spec, out, "a worker process died (BrokenProcessPool)")

    def _listen(self, progress: ProgressSink) -> None:
        while not self._stop.is_set():
            try:
                index, t = self._queue.get(timeout=0.2)
            except queue.Empty:
                continue
            except (EOFError, OSError, ValueError):
                return
            progress(index, t)

    def close(self, *, interrupted: bool = False) -> None:
        """Shut the pool down; on interruption, kill the workers and drop pending runs."""
        self._stop.set()
        pool = self._pool
        if pool is not None:
            if interrupted:
                processes = list(getattr(pool, "_processes", {}).values())
                pool.shutdown(wait=False, cancel_futures=True)
                for process in processes:
                    with contextlib.suppress(Exception):
                        process.terminate()
            else:
                pool.shutdown(wait=True)
        if self._listener is not None:
            self._listener.join(timeout=2)
        if self._queue is not None:
            with contextlib.suppress(Exception):
                self._queue.close()
                self._queue.cancel_join_thread()


def _lost(spec: RunSpec, out: Path, message: str) -> dict[str, Any]:
    """Record a run whose worker died before it could record anything itself."""
    return record_failure(
        spec, out, kind="WorkerLost", message=message, trace=traceback.format_exc(), wall_s=None
    )


# --- Dask -----------------------------------------------------------------------------------


def _dask_task(index: int, spec: RunSpec, out: str) -> tuple[int, dict[str, Any]]:
    """One run on a Dask worker."""
    return index, execute(spec, Path(out))


def dask_available() -> bool:
    """Whether Dask distributed can be imported."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


class DaskExecutor(Executor):
    """Dask distributed: an existing cluster at ``scheduler``, or a ``LocalCluster``.

    Args:
        workers: worker processes of the ``LocalCluster`` (one thread each); ignored with
            ``scheduler``, where the cluster has the workers it has.
        scheduler: address of a running scheduler, e.g. ``tcp://10.0.0.5:8786``.

    Raises:
        ExecutorUnavailable: Dask distributed is not installed, or the scheduler cannot be
            reached.
    """

    kind = "dask"

    def __init__(self, workers: int, scheduler: str | None = None) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise ExecutorUnavailable(DASK_MISSING) from None
        self.scheduler = scheduler
        self._cluster: Any = None
        quiet = logging.ERROR
        for name in ("distributed", "distributed.worker", "distributed.scheduler"):
            logging.getLogger(name).setLevel(quiet)
        try:
            if scheduler is None:
                self._cluster = LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=":0",  # any free port: never clash with a running one
                    silence_logs=quiet,
                )
                self._client = Client(self._cluster)
                self.workers = workers
            else:
                self._client = Client(scheduler, timeout="10s")
                self.workers = max(1, len(self._client.scheduler_info().get("workers", {})))
        except (OSError, ValueError) as error:  # ValueError: an address Dask cannot parse
            self.close()
            where = scheduler or "a local cluster"
            raise ExecutorUnavailable(f"cannot connect to Dask at {where}: {error}") from None
        self._futures: list[Any] = []

    def run(
        self, jobs: Sequence[Job], progress: ProgressSink
    ) -> Iterator[tuple[int, dict[str, Any]]]:
        """Submit every job; yield ``(index, row)`` as runs finish (no per-chunk progress)."""
        from distributed import as_completed

        submitted = {
            self._client.submit(_dask_task, index, spec, str(out.resolve()), pure=False): (
                index,
                spec,
                out,
            )
            for index, spec, out in jobs
        }
        self._futures = list(submitted)
        for future in as_completed(self._futures):
            index, spec, out = submitted[future]
            try:
                result: tuple[int, dict[str, Any]] = future.result()
            except Exception as error:  # the task never returned: its workers died
                result = index, _lost(spec, out, f"{type(error).__name__}: {error}")
            yield result

    def close(self, *, interrupted: bool = False) -> None:
        """Cancel what is left, close the client, and stop the cluster if this started it."""
        client = getattr(self, "_client", None)
        if client is not None:
            with contextlib.suppress(Exception):
                if interrupted and self._futures:
                    client.cancel(self._futures, force=True)
                client.close()
        if self._cluster is not None:
            with contextlib.suppress(Exception):
                self._cluster.close()
            self._cluster = None


def make_executor(kind: str, *, workers: int, n_jobs: int, scheduler: str | None) -> Executor:
    """The executor the CLI asked for.

    Args:
        kind: ``"local"`` or ``"dask"``.
        workers: requested number of workers.
        n_jobs: runs to do; a local pool never gets more workers than runs, and a local
            sweep with one worker or one run executes in process.
        scheduler: a Dask scheduler's address.
    """
    if kind == "dask":
        return DaskExecutor(workers=max(1, min(workers, n_jobs)), scheduler=scheduler)
    workers = max(1, min(workers, n_jobs))
    if workers == 1:
        return InProcess()
    return LocalPool(workers)
