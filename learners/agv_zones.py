"""Zone control for the AGV learners: an AGV that would idle where another waits makes way.

Under zone control (docs/model.md section 4.5) an AGV may not enter a node another occupies,
and every guide path is one-way, so an AGV that idles on a node holds up every AGV behind it.
A learner's AGV idles when Root has nothing to start, in particular when it carries part i
to a full Di: in the paper's layout Di lies on the only way to Pi, so the AGVs queued behind
it can never empty Pi, Mi never takes from Di, and the plant gridlocks (measured: no
delivery in 50,000 s). ``MakeWay`` turns such an idle into the move that makes way: the
learner's own choice of action (docs/model.md section 9.9), not a rule of the model, so the
industrial rules keep the physics they are judged by.
"""

from __future__ import annotations

from fms.actions import Primitive
from fms.plant import Plant

_IDLE = int(Primitive.IDLE)


class MakeWay:
    """Turns an idle on a node another AGV waits to enter into a move off it.

    The move is, among the AGV's branches at its (location, heading), one whose next node is
    free, the one that leads back to the node soonest (so an AGV that idled at a station is
    back there soonest); with no free branch, that branch anyway, so the AGV queues behind
    the one ahead, which makes way in turn. Ties go to the lower move code (left, forward,
    right). Deterministic and without randomness.

    Args:
        plant: a plant under zone control.
    """

    def __init__(self, plant: Plant) -> None:
        self.plant = plant
        layout = plant.layout
        distance = layout.distance

        def way_back(node: int, heading: int) -> list[int]:
            ahead = layout.branch[node][heading]
            moves = [move for move in range(3) if ahead[move] >= 0]
            return sorted(moves, key=lambda move: (distance[ahead[move]][node], move))

        # Per (node, heading): the existing moves, nearest way back first.
        self._moves = [
            [way_back(node, heading) for heading in range(4)] for node in range(len(layout.branch))
        ]
        self._branch = layout.branch

    def __call__(self, agv: int, action: int) -> int:
        """``action``, or the move that makes way if it is idle on an awaited node."""
        if action != _IDLE:
            return action
        plant = self.plant
        node = plant.agv_location[agv]
        if not plant.awaited(node):
            return action
        heading = plant.agv_heading[agv]
        moves = self._moves[node][heading]
        if not moves:
            return action  # a dead end: nowhere to go (no built-in layout has one)
        branch = self._branch[node][heading]
        occupied = plant.occupied
        for move in moves:
            if not occupied(branch[move]):
                return move
        return moves[0]
