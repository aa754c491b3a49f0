"""The industrial dispatching rules, as the AGV dispatching literature defines them.

Source: E. J. Egbelu and J. M. A. Tanchoco (1984), "Characterization of automatic guided
vehicle dispatching rules", International Journal of Production Research 22(3), 359-374:
vehicle-initiated rules, applied when a vehicle becomes free and picks its next job. The
definitions and tie-breaks are those of docs/model.md section 6.
"""

from __future__ import annotations

from dispatchers.base import TaskRule
from fms.plant import Plant


class FirstComeFirstServe(TaskRule):
    """FCFS (modified first come first serve): the oldest open request first."""

    def choose(self, plant: Plant, agv: int, requests: list[int]) -> int:
        since = self.request_times
        return min(requests, key=lambda r: (since[r], r))


class HighestQueueFirst(TaskRule):
    """HQF / MOQS (maximum outgoing queue size): the request whose pick-up queue is longest.

    The pick-up queue of a material request is the warehouse's unclaimed parts of its type;
    that of an assembly request the unclaimed assemblies at its Pi.
    """

    def choose(self, plant: Plant, agv: int, requests: list[int]) -> int:
        since = self.request_times
        queue = plant.request_queue_length
        return min(requests, key=lambda r: (-queue(r), since[r], r))


class NearestStationFirst(TaskRule):
    """NSF / STTF (shortest travel time first): the request whose pick-up point is nearest.

    Distance is the number of moves along the one-way guide path from the vehicle's location
    (every move takes the same mean time, so this is travel time).
    """

    def choose(self, plant: Plant, agv: int, requests: list[int]) -> int:
        since = self.request_times
        row = plant.layout.distance[plant.agv_location[agv]]
        pickup = plant.request_pickup_node
        return min(requests, key=lambda r: (row[pickup(r)], since[r], r))


class MinimumRemainingQueueSpace(TaskRule):
    """MROQS (minimum remaining outgoing queue space): the pick-up queue with least room left.

    In Egbelu and Tanchoco's study it avoided the shop locking that MOQS and STTF caused with
    finite queues. An unbounded warehouse always has room, so material requests come after
    every assembly request unless the warehouse has a capacity.
    """

    def choose(self, plant: Plant, agv: int, requests: list[int]) -> int:
        since = self.request_times
        room = plant.request_queue_room
        return min(requests, key=lambda r: (room(r), since[r], r))


class RandomWorkCentre(TaskRule):
    """RW (random work centre): a uniformly random open request, from the run's stream."""

    def choose(self, plant: Plant, agv: int, requests: list[int]) -> int:
        assert self.rng is not None
        return requests[int(self.rng.integers(len(requests)))]
