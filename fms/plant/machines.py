"""The plant's arrivals and machines as SimPy processes: parts arrive in the warehouse, a
machine takes a part from its Di, assembles it, and puts the assembly at its Pi; machines
fail and are repaired (docs/model.md sections 3 and 4.7)."""

from __future__ import annotations

import numpy as np

from fms.control import ProcessGenerator
from fms.plant.requests import Requests
from fms.plant.state import (
    MachineState,
)
from fms.streams import (
    categorical,
    exponentials,
    standard_normals,
    truncated_normal,
    uniforms,
)


class Machines(Requests):
    """The plant's arrival and machine processes (a part of ``fms.plant.model.Plant``)."""

    def _arrivals(self) -> ProcessGenerator:
        arrivals = self.scenario.arrivals
        low, high = arrivals.interarrival_bounds
        gaps = uniforms(self.streams.arrivals, low, high)
        types = categorical(self.streams.part_types, arrivals.part_mix)
        timeout = self.env.timeout
        capacity = self.warehouse_capacity
        schedule = arrivals.schedule
        # Changing demand (docs/model.md §3.4): per phase, its start, the factor on the base
        # inter-arrival draw, and the cumulative part mix the type draw is looked up in.
        starts = [0.0] + [phase.from_s for phase in schedule]
        scales = [1.0] + [
            phase.interarrival_mean_s / arrivals.interarrival_mean_s for phase in schedule
        ]
        mixes = [np.cumsum(arrivals.part_mix)] + [
            np.cumsum(phase.part_mix or arrivals.part_mix) for phase in schedule
        ]
        for mix in mixes:
            mix[-1] = 1.0  # guard the last bin against rounding, as categorical does
        unit = uniforms(self.streams.part_types, 0.0, 1.0) if schedule else None
        phase = 0
        last = len(starts) - 1
        while True:
            if unit is None:
                yield timeout(next(gaps))
                i = next(types)
            else:
                while phase < last and starts[phase + 1] <= self.env.now:
                    phase += 1
                yield timeout(next(gaps) * scales[phase])
                while phase < last and starts[phase + 1] <= self.env.now:
                    phase += 1
                i = int(np.searchsorted(mixes[phase], next(unit), side="right"))
            self.parts_arrived += 1
            self.offered_by_type[i] += 1
            queue = self.warehouse[i]
            if len(queue) >= capacity:
                self.parts_rejected += 1
                continue
            self._advance_levels()
            queue.append(self.env.now)
            self.arrived_by_type[i] += 1
            total = sum(len(q) for q in self.warehouse)
            if total > self.max_warehouse:
                self.max_warehouse = total
            self._refresh_material(i)

    def _set_machine_state(self, i: int, state: MachineState) -> None:
        now = self.env.now
        self.machine_time[i][self.machine_state[i]] += now - self._machine_since[i]
        self._machine_since[i] = now
        self.machine_state[i] = state

    def _machine(self, i: int) -> ProcessGenerator:
        machines = self.scenario.machines
        durations = truncated_normal(
            standard_normals(self.streams.assembly[i]),
            machines.assembly_mean_s[i],
            machines.assembly_sd_s,
            self.scenario.agvs.min_duration_s,
        )
        env = self.env
        inputs = self.input_buffer[i]
        outputs = self.output_buffer[i]
        breakdowns = self.scenario.breakdowns
        failing = breakdowns.machines_fail
        draws = exponentials(self.streams.machine_failures[i])
        mtbf, repair = breakdowns.machine_mtbf_s, breakdowns.machine_repair_mean_s
        to_failure = mtbf * next(draws) if failing else 0.0
        while True:
            if not inputs:
                self._set_machine_state(i, MachineState.STARVED)
                wake = self._machine_wake[i] = env.event()
                yield wake
            self._advance_levels()
            self.machine_item[i] = inputs.popleft()
            self.started_by_type[i] += 1
            self._refresh_material(i)
            self._set_machine_state(i, MachineState.BUSY)
            remaining = next(durations)
            if failing:
                # Rule: a machine wears only while it assembles; a failure pauses the
                # assembly, which resumes where it stopped once repaired. The part stays in
                # the machine (machine_item) throughout.
                while to_failure <= remaining:
                    yield env.timeout(to_failure)
                    remaining -= to_failure
                    self.machine_failures[i] += 1
                    self._set_machine_state(i, MachineState.DOWN)
                    yield env.timeout(repair * next(draws))
                    self._set_machine_state(i, MachineState.BUSY)
                    to_failure = mtbf * next(draws)
                to_failure -= remaining
            yield env.timeout(remaining)
            if len(outputs) >= self.output_capacity:
                # Rule: a machine whose Pi is full holds its assembly and is blocked.
                self._set_machine_state(i, MachineState.BLOCKED)
                wake = self._machine_wake[i] = env.event()
                yield wake
            self._advance_levels()
            item = self.machine_item[i]
            assert item is not None
            outputs.append(item)
            self.machine_item[i] = None
            if len(outputs) > self.max_output[i]:
                self.max_output[i] = len(outputs)
            self._refresh_assembly(i)

    def _wake_machine(self, i: int, waiting_in: MachineState) -> None:
        """Wake machine ``i`` if it waits in state ``waiting_in`` (starved or blocked)."""
        wake = self._machine_wake[i]
        if wake is not None and self.machine_state[i] == waiting_in:
            self._machine_wake[i] = None
            wake.succeed()
