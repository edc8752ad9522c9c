"""Vehicle state from MAVLink telemetry, in the controller's paper frame, with its timestamp and age.

Sources: ODOMETRY (preferred: one message, one instant), or LOCAL_POSITION_NED + ATTITUDE_QUATERNION (whose body
rates are used). The conversion is the library's NED/FRD adapter (``offboard.adapters.paper_state_from_ned_frd``):
NED → paper (north, east, up) for position and velocity, ``q_ned_frd`` → paper angles (ψ, θ, φ), body rates
(p, q, r) → angle rates.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from offboard.adapters import paper_state_from_ned_frd as paper_state_from_ned
from offboard.frames import ned_to_paper

# Frames of ODOMETRY.child_frame_id in which the twist is expressed in body axes.
_BODY_FRAMES = frozenset({mavlink2.MAV_FRAME_BODY_FRD, mavlink2.MAV_FRAME_BODY_NED,
                          getattr(mavlink2, "MAV_FRAME_BODY_OFFSET_NED", 9)})
_LOCAL_FRAMES = frozenset({mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_LOCAL_FRD})


class StateSample(NamedTuple):
    """One state sample (immutable; a named tuple because one is built per state message).

    Attributes
    ----------
    t_s
        Vehicle timestamp (s since the vehicle's boot): the service's time base.
    arrival_s
        Wall-clock (monotonic) arrival time (s): for age and staleness only.
    raw
        (13,) as received: position NED (m), velocity (m/s; NED, or FRD when ``velocity_in_body``), ``q_ned_frd``,
        body rates FRD (rad/s).
    converted
        (17,) ``paper_state_from_ned_frd(raw)``: valid flag, the paper-frame state (12) and the normalized
        ``q_ned_frd`` (NaN when not valid).
    velocity_in_body
        The received velocity is on the body axes (ODOMETRY with a body ``child_frame_id``).
    valid
        False for a NaN/Inf sample or a degenerate quaternion (then the paper-frame fields are NaN).
    source
        ``"odometry"`` or ``"local_position"``.
    paper_state
        (12,) ``(position, velocity, η, η̇)`` in the paper frame, packed as the controller takes it.

    The other fields are views of these, made when read (a sample on the control path reads few of them):
    ``position_ned_m``, ``velocity_ned_m_s`` (NED, rotated from the body axes when received on them),
    ``q_ned_frd`` (normalized when valid), ``omega_frd_rad_s`` as received; ``position_m``, ``velocity_m_s``,
    ``eta_rad``, ``eta_rate_rad_s`` in the paper frame (north, east, up; ψ, θ, φ), views of ``paper_state``.
    """

    t_s: float
    arrival_s: float
    raw: np.ndarray
    converted: np.ndarray
    velocity_in_body: bool
    valid: bool
    source: str
    paper_state: np.ndarray

    @property
    def position_ned_m(self) -> np.ndarray:
        return self.raw[0:3]

    @property
    def velocity_ned_m_s(self) -> np.ndarray:
        if self.velocity_in_body and self.valid:
            return ned_to_paper(self.converted[4:7].copy())  # the paper frame's velocity back in NED
        return self.raw[3:6]

    @property
    def q_ned_frd(self) -> np.ndarray:
        return self.converted[13:17] if self.valid else self.raw[6:10]

    @property
    def omega_frd_rad_s(self) -> np.ndarray:
        return self.raw[10:13]

    @property
    def position_m(self) -> np.ndarray:
        return self.paper_state[0:3]

    @property
    def velocity_m_s(self) -> np.ndarray:
        return self.paper_state[3:6]

    @property
    def eta_rad(self) -> np.ndarray:
        return self.paper_state[6:9]

    @property
    def eta_rate_rad_s(self) -> np.ndarray:
        return self.paper_state[9:12]

    def age_s(self, now_s: float) -> float:
        """Seconds since arrival."""
        return now_s - self.arrival_s


def _sample(t_s: float, arrival_s: float, raw: np.ndarray, velocity_in_body: bool, source: str) -> StateSample:
    c = paper_state_from_ned(raw, velocity_in_body)
    valid = c.item(0) == 1.0 and math.isfinite(t_s)
    if not valid:
        c = np.full(17, np.nan)
    return StateSample(t_s, arrival_s, raw, c, velocity_in_body, valid, source, c[1:13])


def make_sample(t_s: float, arrival_s: float, position_ned_m: np.ndarray, velocity_ned_m_s: np.ndarray,
                q_ned_frd: np.ndarray, omega_frd_rad_s: np.ndarray, source: str) -> StateSample:
    """Build a sample, converting to the paper frame; non-finite or degenerate input yields ``valid=False``."""
    raw = np.concatenate([position_ned_m, velocity_ned_m_s, q_ned_frd, omega_frd_rad_s]).astype(float)
    return _sample(float(t_s), arrival_s, raw, False, source)


def sample_from_odometry(msg: mavlink2.MAVLink_odometry_message, arrival_s: float) -> StateSample | None:
    """ODOMETRY → sample. Returns None for a pose frame the service does not fly in (only local NED/FRD).

    The twist is in ``child_frame_id``: body frames are rotated into NED with the message's own attitude.
    """
    if msg.frame_id not in _LOCAL_FRAMES:
        return None
    q = msg.q
    raw = np.array((msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz, q[0], q[1], q[2], q[3], msg.rollspeed,
                    msg.pitchspeed, msg.yawspeed))
    return _sample(msg.time_usec * 1e-6, arrival_s, raw, msg.child_frame_id in _BODY_FRAMES, "odometry")


class PairAssembler:
    """LOCAL_POSITION_NED + ATTITUDE_QUATERNION → samples.

    A sample is emitted when both parts have been updated since the last one (so two streams at different
    rates yield samples at the slower rate, each made of the two freshest parts); its time is the later of the
    two timestamps.
    """

    def __init__(self) -> None:
        self._pos: mavlink2.MAVLink_local_position_ned_message | None = None
        self._att: mavlink2.MAVLink_attitude_quaternion_message | None = None
        self._pos_new = False
        self._att_new = False

    def add(self, msg: mavlink2.MAVLink_message, arrival_s: float) -> StateSample | None:
        """Feed one message of either type; return a sample when a fresh pair is complete."""
        if msg.get_msgId() == mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            self._pos, self._pos_new = msg, True
        else:
            self._att, self._att_new = msg, True
        if not (self._pos_new and self._att_new):
            return None
        self._pos_new = self._att_new = False
        pos, att = self._pos, self._att
        assert pos is not None and att is not None
        t_s = max(pos.time_boot_ms, att.time_boot_ms) * 1e-3
        raw = np.array((pos.x, pos.y, pos.z, pos.vx, pos.vy, pos.vz, att.q1, att.q2, att.q3, att.q4,
                        att.rollspeed, att.pitchspeed, att.yawspeed))
        return _sample(t_s, arrival_s, raw, False, "local_position")


class RateGate:
    """Admit samples at most ``max_rate_hz`` by their *vehicle* timestamps (deterministic in lockstep).

    A sample is admitted when it is no earlier than a quarter period before the next due time; the due time
    then advances by one period (never to less than half a period after the sample, so a burst after a gap
    does not run back to back). A steady stream above the cap is thinned to the cap on average; one at or
    below the cap passes whole even with timestamp jitter.
    """

    def __init__(self, max_rate_hz: float) -> None:
        self.period_s = 1.0 / max_rate_hz
        self._due_s = -math.inf

    def would_admit(self, t_s: float) -> bool:
        """What :meth:`admit` would answer for ``t_s``, changing nothing."""
        return not t_s < self._due_s - 0.25 * self.period_s

    def admit(self, t_s: float) -> bool:
        p = self.period_s
        if t_s < self._due_s - 0.25 * p:
            return False
        self._due_s = max(self._due_s + p, t_s + 0.5 * p)
        return True
