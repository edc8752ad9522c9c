"""Vehicle state from MAVLink telemetry, in the controller's paper frame, with its timestamp and age.

Sources: ODOMETRY (preferred: one message, one instant), or LOCAL_POSITION_NED + ATTITUDE_QUATERNION (whose body
rates are used). Every frame conversion goes through ``offboard.frames``: NED → paper (north, east, up) for
position and velocity, ``q_ned_frd`` → paper angles (ψ, θ, φ), body rates (p, q, r) → angle rates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from offboard.frames import ned_to_paper, paper_angles_from_quat, paper_rates_from_body_rates, rotation_from_quat

# Frames of ODOMETRY.child_frame_id in which the twist is expressed in body axes.
_BODY_FRAMES = frozenset({mavlink2.MAV_FRAME_BODY_FRD, mavlink2.MAV_FRAME_BODY_NED,
                          getattr(mavlink2, "MAV_FRAME_BODY_OFFSET_NED", 9)})
_MAX_COS_PHI_SINGULAR = 1e-3


@dataclass(frozen=True, slots=True)
class StateSample:
    """One state sample.

    Attributes
    ----------
    t_s
        Vehicle timestamp (s since the vehicle's boot): the service's time base.
    arrival_s
        Wall-clock (monotonic) arrival time (s): for age and staleness only.
    position_ned_m, velocity_ned_m_s, q_ned_frd, omega_frd_rad_s
        As received (NED / FRD).
    position_m, velocity_m_s, eta_rad, eta_rate_rad_s
        In the paper frame (north, east, up; ψ, θ, φ), for the controller.
    valid
        False for a NaN/Inf sample or a degenerate quaternion (then the paper-frame fields are NaN).
    source
        ``"odometry"`` or ``"local_position"``.
    """

    t_s: float
    arrival_s: float
    position_ned_m: np.ndarray
    velocity_ned_m_s: np.ndarray
    q_ned_frd: np.ndarray
    omega_frd_rad_s: np.ndarray
    position_m: np.ndarray
    velocity_m_s: np.ndarray
    eta_rad: np.ndarray
    eta_rate_rad_s: np.ndarray
    valid: bool
    source: str

    def age_s(self, now_s: float) -> float:
        """Seconds since arrival."""
        return now_s - self.arrival_s


def make_sample(t_s: float, arrival_s: float, position_ned_m: np.ndarray, velocity_ned_m_s: np.ndarray,
                q_ned_frd: np.ndarray, omega_frd_rad_s: np.ndarray, source: str) -> StateSample:
    """Build a sample, converting to the paper frame; non-finite or degenerate input yields ``valid=False``."""
    raw = (position_ned_m, velocity_ned_m_s, q_ned_frd, omega_frd_rad_s)
    valid = math.isfinite(t_s) and all(bool(np.all(np.isfinite(a))) for a in raw)
    if valid:
        qn = math.sqrt(float(q_ned_frd @ q_ned_frd))
        valid = 0.5 < qn < 1.5
    if valid:
        q = q_ned_frd / qn
        eta = paper_angles_from_quat(q)
        valid = abs(math.cos(eta[2])) > _MAX_COS_PHI_SINGULAR
    if not valid:
        nan3 = np.full(3, np.nan)
        return StateSample(t_s, arrival_s, position_ned_m, velocity_ned_m_s, q_ned_frd, omega_frd_rad_s,
                           nan3, nan3, nan3, nan3, False, source)
    return StateSample(t_s, arrival_s, position_ned_m, velocity_ned_m_s, q, omega_frd_rad_s,
                       ned_to_paper(position_ned_m), ned_to_paper(velocity_ned_m_s), eta,
                       paper_rates_from_body_rates(eta, omega_frd_rad_s), True, source)


def sample_from_odometry(msg: mavlink2.MAVLink_odometry_message, arrival_s: float) -> StateSample | None:
    """ODOMETRY → sample. Returns None for a pose frame the service does not fly in (only local NED).

    The twist is in ``child_frame_id``: body frames are rotated into NED with the message's own attitude.
    """
    if msg.frame_id not in (mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_LOCAL_FRD):
        return None
    q = np.array(msg.q, dtype=float)
    v = np.array((msg.vx, msg.vy, msg.vz), dtype=float)
    if msg.child_frame_id in _BODY_FRAMES and np.all(np.isfinite(q)) and float(q @ q) > 0.25:
        v = rotation_from_quat(q) @ v
    return make_sample(msg.time_usec * 1e-6, arrival_s, np.array((msg.x, msg.y, msg.z), dtype=float), v, q,
                       np.array((msg.rollspeed, msg.pitchspeed, msg.yawspeed), dtype=float), "odometry")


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
        return make_sample(t_s, arrival_s, np.array((pos.x, pos.y, pos.z), dtype=float),
                           np.array((pos.vx, pos.vy, pos.vz), dtype=float),
                           np.array((att.q1, att.q2, att.q3, att.q4), dtype=float),
                           np.array((att.rollspeed, att.pitchspeed, att.yawspeed), dtype=float), "local_position")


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

    def admit(self, t_s: float) -> bool:
        p = self.period_s
        if t_s < self._due_s - 0.25 * p:
            return False
        self._due_s = max(self._due_s + p, t_s + 0.5 * p)
        return True
