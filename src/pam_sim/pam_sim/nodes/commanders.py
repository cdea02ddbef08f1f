"""The one-commander rule of a pressure-applying node (plain state; the node polls the graph).

Every :data:`GRAPH_POLL_S` (steady clock) a :class:`~pam_sim.nodes.pressure_node.PressureNode`
counts the publishers on ``pressure_commands`` and the *other* publishers on ``muscle_pressures``
(ROS graph introspection, ``count_publishers``) and hands the counts to :meth:`Commanders.update`.
More than one commander, or a second pressure writer (a valve driver beside the simulator), is
a conflict: the node logs it as an error on each change and reports ERROR on ``/diagnostics``.
With ``refuse_multiple_commanders`` (:data:`REFUSE_MULTIPLE_COMMANDERS`; the node class picks the
default: on for the valve driver) every command is refused while more than one commander exists
and the safe state is applied every period (0 Pa if e-stopped); a fresh command is needed once the
second commander is gone (:attr:`Commanders.need_fresh`).
"""
from __future__ import annotations

from typing import Final

from pam_interfaces import topics
from pam_interfaces.param_spec import ParamSpec

GRAPH_POLL_S: Final[float] = 0.2
"""Interval of the commander count [s] (steady clock): a second commander is seen within
this plus the DDS discovery time (docs/interfaces.md states the measured figure)."""
REFUSE_MULTIPLE_COMMANDERS: Final = ParamSpec(
    "refuse_multiple_commanders", "bool", True,
    "Refuse every command and apply the safe state while more than one node publishes "
    "pressure_commands", read_only=True,
)


class Commanders:
    """The graph's commander counts and what they imply for the commands.

    Parameters
    ----------
    refuse_multiple : bool
        The node's ``refuse_multiple_commanders``: refuse commands while more than one commander exists.

    Attributes
    ----------
    count : int
        Publishers on ``pressure_commands`` at the last poll.
    other_writers : int
        Publishers on ``muscle_pressures`` other than the node's own at the last poll.
    refused : int
        Commands refused so far (counted by the node).
    need_fresh : bool
        Set while commands are refused; the node clears it when it accepts a fresh command, so the
        command from before the refusal is not resumed.
    """

    def __init__(self, refuse_multiple: bool) -> None:
        self.refuse_multiple = refuse_multiple
        self.count = 0
        self.other_writers = 0
        self.refused = 0
        self.need_fresh = False

    @property
    def refusing(self) -> bool:
        """True while commands are refused: more than one commander and ``refuse_multiple``."""
        return self.refuse_multiple and self.count > 1

    def conflict(self) -> str:
        """Return the commander conflict on the graph in one line, or "" if there is none."""
        parts = []
        if self.count > 1:
            parts.append(f"{self.count} publishers on {topics.PRESSURE_COMMANDS}"
                         + (" (commands refused, safe state applied)" if self.refusing else ""))
        if self.other_writers:
            parts.append(f"{self.other_writers} other publisher(s) on {topics.MUSCLE_PRESSURES}")
        return "; ".join(parts)

    def update(self, commanders: int, other_writers: int) -> bool:
        """Take the counts of a poll; return whether the conflict line changed (it may now be "")."""
        before = self.conflict()
        self.count, self.other_writers = commanders, other_writers
        if self.refusing:
            self.need_fresh = True
        return self.conflict() != before
