"""Recording a run for watching it later: AGV positions, loads and buffer levels over time.

A :class:`TraceRecorder` is an optional observer of a :class:`fms.plant.Plant`. Passed to
``Plant.run(until, observer=recorder.observe)``, it is called after every simulation event
and appends a row to a table whenever something that table records has changed (an event
that changes nothing recorded, such as a rejected arrival, adds no row). The state between
two rows is the state of the first, so the trace is lossless at event resolution.

Without an observer ``Plant.run`` takes its usual path, which has no per-event hook at all:
tracing that is off costs nothing. A traced run draws the same random numbers and processes
the same events in the same order, so its results are those of an untraced run (tested).

The trace is stored columnar in a numpy ``.npz`` archive of typed arrays, read without
pickle (:func:`save_trace`, :func:`load_trace`). Two tables, because AGVs move at almost
every event and levels change a few times per assembly:

=================  ========  =================================================
array              dtype     contents
=================  ========  =================================================
``agv_time_s``     float64   (A,) simulated time of each AGV row
``agv_location``   integer   (A, n_agvs) layout node index of each AGV
``agv_load``       integer   (A, n_agvs) 0 empty, i part i, n + i assembly i
``levels_time_s``  float64   (L,) simulated time of each levels row
``warehouse``      integer   (L, n) parts waiting in the warehouse, per type
``input_buffer``   integer   (L, n) parts in Di, per machine
``output_buffer``  integer   (L, n) assemblies at Pi, per machine
``delivered``      integer   (L,) assemblies unloaded so far
``meta``           str       JSON: format version, scenario, layout, seed,
                             horizon, sizes and capacities
=================  ========  =================================================

Integer arrays are stored in the smallest signed type that holds their values (int8 for
the paper's plant but for the warehouse counts and deliveries).
"""

from __future__ import annotations

import json
import zipfile
from array import array
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from user_errors import UserError

if TYPE_CHECKING:
    from fms.plant import Plant

TRACE_FILE = "trace.npz"
"""The trace's file name in a run directory."""

TRACE_FORMAT = 1
"""Version of the archive layout above; a reader refuses other versions."""

CHUNK_ROWS = 65_536
"""Rows of a table a recorder keeps in Python lists before moving them into typed arrays."""

_ARRAYS = (
    "agv_time_s",
    "agv_location",
    "agv_load",
    "levels_time_s",
    "warehouse",
    "input_buffer",
    "output_buffer",
    "delivered",
)


class TraceError(UserError, ValueError):
    """A trace file that is missing, unreadable or not a trace of this format."""


class TraceRecorder:
    """Records the plant's visible state after every event that changes it.

    Two tables, each with its own time column, because they change at very different rates:
    the AGV table (locations and loads) at almost every event, the levels table (warehouse,
    Di, Pi, deliveries) at a few events per assembly. The first row of each is the plant's
    state when the recorder is made.

    Args:
        plant: the plant to watch.

    Attributes:
        observe: the observer to pass to ``Plant.run``; call it after every event.
    """

    def __init__(self, plant: Plant) -> None:
        self.plant = plant
        # Rows go into plain lists first (a list extend copies references; an array's
        # converts every element, five times slower) and into typed arrays every CHUNK_ROWS
        # rows, which bounds the lists' memory.
        self._agv_time: list[float] = []
        self._agv_state: list[int] = []  # per row: every AGV's location, then every load
        self._agv_time_done = array("d")
        self._agv_state_done = array("h")
        self._levels_time: list[float] = []
        # per row: the warehouse per type, every Di, every Pi, the deliveries
        self._levels_state: list[int] = []
        self._levels_time_done = array("d")
        self._levels_state_done = array("i")
        self.observe = self._observer()
        self.observe()

    def _observer(self) -> Callable[[], None]:
        # A closure over local names: this runs after every event, and a local or cell read
        # is the cheapest access Python has (no attribute lookups on self).
        plant = self.plant
        env = plant.env
        location, load = plant.agv_location, plant.agv_load
        warehouse, inputs, outputs = plant.warehouse, plant.input_buffer, plant.output_buffer
        agv_times = self._agv_time
        agv_time, add_state = agv_times.append, self._agv_state.extend
        levels_times = self._levels_time
        levels_time, add_levels = levels_times.append, self._levels_state.extend
        add_delivered = self._levels_state.append
        flush = self._flush
        # What the last rows hold. Rule: every change of a warehouse, Di or Pi level moves
        # plant.levels_version; a delivery moves assemblies_delivered (and an AGV's load).
        # The copies are updated in place (slice assignment): no allocation per event.
        last_location = [-1] * len(location)
        last_load = [-1] * len(load)
        last_version = -1
        last_delivered = -1

        def observe() -> None:
            nonlocal last_version, last_delivered
            if location != last_location or load != last_load:
                last_location[:] = location
                last_load[:] = load
                agv_time(env.now)
                add_state(location)
                add_state(load)
                if len(agv_times) >= CHUNK_ROWS:
                    flush()
            version, delivered = plant.levels_version, plant.assemblies_delivered
            if version != last_version or delivered != last_delivered:
                last_version, last_delivered = version, delivered
                levels_time(env.now)
                add_levels(map(len, warehouse))
                add_levels(map(len, inputs))
                add_levels(map(len, outputs))
                add_delivered(delivered)
                if len(levels_times) >= CHUNK_ROWS:
                    flush()

        return observe

    def _flush(self) -> None:
        """Move the rows from the lists into the typed arrays."""
        for done, rows in (
            (self._agv_time_done, self._agv_time),
            (self._agv_state_done, self._agv_state),
            (self._levels_time_done, self._levels_time),
            (self._levels_state_done, self._levels_state),
        ):
            done.fromlist(rows)  # type: ignore[arg-type]
            rows.clear()

    @property
    def rows(self) -> int:
        """Rows recorded so far, both tables."""
        agv = len(self._agv_time_done) + len(self._agv_time)
        return agv + len(self._levels_time_done) + len(self._levels_time)

    def trace(self, horizon_s: float) -> Trace:
        """The rows so far as a :class:`Trace` of a run of ``horizon_s`` simulated seconds."""
        self._flush()
        plant = self.plant
        scenario = plant.scenario
        n, agvs = plant.n_types, plant.n_agvs
        meta = {
            "format": TRACE_FORMAT,
            "scenario": scenario.name,
            "layout": scenario.layout,
            "seed": plant.seed,
            "horizon_s": horizon_s,
            "n_types": n,
            "n_agvs": agvs,
            "input_capacity": plant.input_capacity,
            "output_capacity": plant.output_capacity,
        }
        state = _matrix(self._agv_state_done, np.int16, 2 * agvs)
        levels = _matrix(self._levels_state_done, np.int32, 3 * n + 1)
        return Trace(
            agv_time_s=np.frombuffer(self._agv_time_done, dtype=np.float64).copy(),
            agv_location=state[:, :agvs].copy(),
            agv_load=state[:, agvs:].copy(),
            levels_time_s=np.frombuffer(self._levels_time_done, dtype=np.float64).copy(),
            warehouse=levels[:, :n].copy(),
            input_buffer=levels[:, n : 2 * n].copy(),
            output_buffer=levels[:, 2 * n : 3 * n].copy(),
            delivered=levels[:, 3 * n].copy(),
            meta=meta,
        )


def _matrix(values: array[int], dtype: type[np.generic], columns: int) -> np.ndarray:
    """A view of ``values`` as rows of ``columns``; the caller copies what it keeps."""
    return np.frombuffer(values, dtype=dtype).reshape(-1, columns)


@dataclass(frozen=True)
class Trace:
    """A recorded run: two tables of rows, each row the state from its time to the next.

    Attributes:
        agv_time_s: (A,) simulated time of each AGV row, non-decreasing.
        agv_location: (A, n_agvs) layout node index of each AGV.
        agv_load: (A, n_agvs) load status (``Plant.agv_load``'s encoding: 0 empty, i part
            i, n + i assembly i).
        levels_time_s: (L,) simulated time of each levels row, non-decreasing.
        warehouse: (L, n) parts waiting in the warehouse, per type.
        input_buffer: (L, n) parts in Di.
        output_buffer: (L, n) assemblies at Pi.
        delivered: (L,) assemblies unloaded so far.
        meta: format version, scenario name, layout source, seed, horizon, sizes and
            capacities.
    """

    agv_time_s: np.ndarray
    agv_location: np.ndarray
    agv_load: np.ndarray
    levels_time_s: np.ndarray
    warehouse: np.ndarray
    input_buffer: np.ndarray
    output_buffer: np.ndarray
    delivered: np.ndarray
    meta: dict[str, Any]

    @property
    def horizon_s(self) -> float:
        """Simulated seconds the run covered."""
        return float(self.meta["horizon_s"])

    def agv_row(self, t: float) -> int:
        """Index of the AGV row in force at time ``t``: the last one at or before it."""
        return _row_at(self.agv_time_s, t)

    def levels_row(self, t: float) -> int:
        """Index of the levels row in force at time ``t``: the last one at or before it."""
        return _row_at(self.levels_time_s, t)


def _row_at(times: np.ndarray, t: float) -> int:
    return max(0, int(np.searchsorted(times, t, side="right")) - 1)


def _smallest(values: np.ndarray) -> np.ndarray:
    """An integer array in the smallest signed type holding its values (it compresses faster)."""
    if values.dtype.kind != "i" or values.size == 0:
        return values
    low, high = int(values.min()), int(values.max())
    for dtype in (np.int8, np.int16, np.int32):
        info = np.iinfo(dtype)
        if info.min <= low and high <= info.max:
            return values.astype(dtype, copy=False)
    return values


def save_trace(trace: Trace, path: Path) -> None:
    """Write ``trace`` to ``path``: an ``.npz`` archive of typed arrays, no pickled objects.

    Integer arrays are stored in the smallest signed type that holds them, deflated at
    level 1: a tenth of the time of numpy's default level for a file about 6 % larger.
    """
    arrays = {name: _smallest(getattr(trace, name)) for name in _ARRAYS}
    arrays["meta"] = np.array(json.dumps(trace.meta, sort_keys=True))
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as archive:
        for name, values in arrays.items():
            with archive.open(f"{name}.npy", "w", force_zip64=True) as member:
                np.lib.format.write_array(member, values, allow_pickle=False)


def load_trace(path: Path) -> Trace:
    """Read a trace written by :func:`save_trace`.

    Raises:
        TraceError: the file is missing, not an ``.npz`` archive, or not a trace of this
            format.
    """
    path = Path(path)
    if not path.is_file():
        raise TraceError(f"{path}: no such file")
    # numpy reads a file that is no zip archive as a pickled one and then advises loading
    # it unsafely: a user must never see that, so such a file is refused here by what it is.
    if not zipfile.is_zipfile(path):
        raise TraceError(f"{path}: not a trace (not a numpy .npz archive; empty or damaged?)")
    try:
        with np.load(path, allow_pickle=False) as archive:
            missing = [name for name in (*_ARRAYS, "meta") if name not in archive.files]
            if missing:
                raise TraceError(f"{path}: not a trace (no {', '.join(missing)})")
            meta = json.loads(str(archive["meta"]))
            arrays = {name: archive[name] for name in _ARRAYS}
    except FileNotFoundError:
        raise TraceError(f"{path}: no such file") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as error:
        if isinstance(error, TraceError):
            raise
        raise TraceError(f"{path}: not a readable trace ({error})") from None
    if not isinstance(meta, dict) or meta.get("format") != TRACE_FORMAT:
        version = meta.get("format") if isinstance(meta, dict) else None
        raise TraceError(f"{path}: trace format {version!r}, this version reads {TRACE_FORMAT}")
    return Trace(meta=meta, **arrays)
