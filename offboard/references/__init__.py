"""Everything a vehicle can be asked to follow, behind one protocol (``offboard.references.base``).

``sample(t_s) -> ReferenceSample`` (position, velocity, acceleration, jerk, yaw, yaw rate) and
``sample_many(t_s) -> (N, 14)``, in the paper frame (north, east, up) and SI units, defined on
``[t0_s, tf_s]`` and held at the end point outside it. Each reference here also has ``moved(offset, delay)`` and
``starting_at(position, t0)`` (the service's translated and time-shifted forms).

- ``MinimumJerk``, ``hover``: Section V's quintic segment, and a constant reference;
- ``waypoints``: multi-waypoint minimum jerk, through the points or stopping at each;
- ``Circle``, ``Lemniscate``: closed curves with a smooth ramp in and out;
- ``TableReference``, ``table_reference_from_csv``: a CSV table (t, north, east, up[, yaw]) with derivatives;
- ``ConstantYaw``, ``LinearYaw``, ``TravelYaw``: ψ_d profiles;
- ``Chain``, ``Moved``, ``quintic_join``: composition (a join into a reference, a reference moved in space/time).
"""

from offboard.references.base import (
    SAMPLE_ACCELERATION,
    SAMPLE_JERK,
    SAMPLE_POSITION,
    SAMPLE_SIZE,
    SAMPLE_VELOCITY,
    SAMPLE_YAW,
    SAMPLE_YAW_RATE,
    Reference,
    ReferenceSample,
)
from offboard.references.core import Chain, Moved, ReferenceBase
from offboard.references.periodic import Circle, Lemniscate, PhaseReference
from offboard.references.segment import (
    MinimumJerk,
    PiecewiseQuintic,
    hover,
    join_duration_s,
    min_jerk_sample,
    quintic_join,
)
from offboard.references.table import TableError, TableReference, read_table_csv, table_reference_from_csv
from offboard.references.waypoints import waypoints
from offboard.references.yaw import ConstantYaw, LinearYaw, TravelYaw, YawProfile

__all__ = [
    "SAMPLE_ACCELERATION", "SAMPLE_JERK", "SAMPLE_POSITION", "SAMPLE_SIZE", "SAMPLE_VELOCITY", "SAMPLE_YAW",
    "SAMPLE_YAW_RATE", "Chain", "Circle", "ConstantYaw", "Lemniscate", "LinearYaw", "MinimumJerk", "Moved",
    "PhaseReference", "PiecewiseQuintic", "Reference", "ReferenceBase", "ReferenceSample", "TableError",
    "TableReference", "TravelYaw", "YawProfile", "hover", "join_duration_s", "min_jerk_sample", "quintic_join",
    "read_table_csv", "table_reference_from_csv", "waypoints",
]
