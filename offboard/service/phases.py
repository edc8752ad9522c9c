"""The phases of a flight and the transitions allowed between them: an explicit state machine.

``TRANSITIONS`` is the whole table; :class:`PhaseMachine` refuses anything else, so a mission step that would
move the service from, say, ``ENDING`` back to ``TRAJECTORY`` fails loudly instead of flying.

========================  =====================================================================================
phase                     what the service sends / does
========================  =====================================================================================
``CONNECTING``            nothing yet: waiting for the autopilot's heartbeat and a first state sample
``PRESTREAM``             proof-of-life setpoints (idle on the ground; the vehicle's attitude at hover thrust
                          in the air); the vehicle is not ours
``GROUND``                armed on the ground in OFFBOARD, the law taking off: level at zero thrust for the
                          spool-up, then the thrust ramp until the vehicle lifts off; the law does not run
                          (``mission.takeoff: reference``: the spool-up alone, then the trajectory from the ground)
``PX4_TAKEOFF``           the vehicle's own takeoff (AUTO.TAKEOFF) climbs; proof-of-life setpoints
``TAKEOFF``               lifted off: the law climbs to the takeoff altitude and settles there
``ENGAGING``              the law flies a hover at the current position (a vehicle already in the air);
                          OFFBOARD is requested once its first setpoint is on the wire
``TRAJECTORY``            the law flies the trajectory (OFFBOARD engaged)
``HOLD``                  the law holds the end point (still in OFFBOARD)
``LANDING``               the law descends at the landing speed until touchdown
``LANDED``                touchdown: level at zero thrust (the law stopped) until the vehicle disarms
``LEFT_OFFBOARD``         the vehicle left OFFBOARD (its failsafe, ours, a pilot): level hover setpoints, law
                          paused, until it is re-engaged or the mission ends
``ENDING``                the end action (Hold, or the vehicle's own Land) was commanded; hover setpoints go on
``DONE``                  the flight is over (any phase may end here: completion, failure, interruption)
========================  =====================================================================================
"""

from __future__ import annotations

from enum import Enum


class Phase(str, Enum):
    """A phase of the flight (the value is what the CSV log's ``phase`` column says)."""

    CONNECTING = "connecting"
    PRESTREAM = "prestream"
    GROUND = "ground"
    PX4_TAKEOFF = "px4-takeoff"
    TAKEOFF = "takeoff"
    ENGAGING = "engaging"
    TRAJECTORY = "trajectory"
    HOLD = "hold"
    LANDING = "landing"
    LANDED = "landed"
    LEFT_OFFBOARD = "left"
    ENDING = "ending"
    DONE = "done"


TRANSITIONS: dict[Phase, frozenset[Phase]] = {
    Phase.CONNECTING: frozenset({Phase.PRESTREAM}),
    Phase.PRESTREAM: frozenset({Phase.ENGAGING, Phase.GROUND, Phase.PX4_TAKEOFF}),
    Phase.GROUND: frozenset({Phase.TAKEOFF, Phase.TRAJECTORY, Phase.LEFT_OFFBOARD}),
    Phase.PX4_TAKEOFF: frozenset({Phase.ENGAGING}),
    Phase.TAKEOFF: frozenset({Phase.TRAJECTORY, Phase.LEFT_OFFBOARD}),
    Phase.ENGAGING: frozenset({Phase.TRAJECTORY, Phase.LEFT_OFFBOARD}),
    Phase.TRAJECTORY: frozenset({Phase.HOLD, Phase.LEFT_OFFBOARD}),
    Phase.HOLD: frozenset({Phase.ENDING, Phase.LANDING, Phase.LEFT_OFFBOARD}),
    Phase.LANDING: frozenset({Phase.LANDED, Phase.LEFT_OFFBOARD}),
    Phase.LANDED: frozenset(),
    Phase.LEFT_OFFBOARD: frozenset({Phase.ENGAGING, Phase.ENDING}),
    Phase.ENDING: frozenset(),
    Phase.DONE: frozenset(),
}
"""Allowed ``from → to`` moves; every phase may also go to ``DONE`` (see :meth:`PhaseMachine.finish`)."""

# Phases where the law's command is what the vehicle flies (or is about to fly, in ENGAGING).
LAW_PHASES = frozenset({Phase.ENGAGING, Phase.TAKEOFF, Phase.TRAJECTORY, Phase.HOLD, Phase.LANDING})
# Phases where the vehicle is ours, in the air, on a reference: the law's errors count as tracking errors and the
# networks may learn.
FLYING_PHASES = frozenset({Phase.TAKEOFF, Phase.TRAJECTORY, Phase.HOLD, Phase.LANDING})
# The mission's part of the flight: the trajectory and the hold at its end (trajectory.csv, the paper's figures).
MISSION_PHASES = frozenset({Phase.TRAJECTORY, Phase.HOLD})
# Phases on the ground in OFFBOARD: level setpoints at the thrust the phase gives, the law not running.
GROUND_PHASES = frozenset({Phase.GROUND, Phase.LANDED})
# Phases where the vehicle flies itself and hover setpoints keep the stream alive.
HOVER_PHASES = frozenset({Phase.LEFT_OFFBOARD, Phase.ENDING, Phase.DONE})


class IllegalTransitionError(RuntimeError):
    """A move that ``TRANSITIONS`` does not allow (a bug in the mission, never a vehicle event)."""


class PhaseMachine:
    """The current phase and the history of moves (``history``: list of ``(from, to)``)."""

    def __init__(self) -> None:
        self.phase = Phase.CONNECTING
        self.history: list[tuple[Phase, Phase]] = []

    def can(self, new: Phase) -> bool:
        """Whether ``to(new)`` would be accepted now."""
        return new is Phase.DONE or new in TRANSITIONS[self.phase]

    def to(self, new: Phase) -> None:
        """Move to ``new``; raises :class:`IllegalTransitionError` when the table does not allow it."""
        if not self.can(new):
            raise IllegalTransitionError(f"phase {self.phase.value} -> {new.value} is not allowed")
        self.history.append((self.phase, new))
        self.phase = new

    def finish(self) -> None:
        """Move to ``DONE`` (allowed from every phase; a no-op when already done)."""
        if self.phase is not Phase.DONE:
            self.to(Phase.DONE)
