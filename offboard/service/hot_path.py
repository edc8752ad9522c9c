"""The control loop's hot case in one compiled call: ODOMETRY's datagram in, SET_ATTITUDE_TARGET's frame out.

For an unsigned link, an ODOMETRY frame and the law (``nab``, ``nab-frozen``) engaged with attitude output,
:func:`odometry_to_attitude_target` does in one call what the service's Python path does between a datagram's
receipt and its answer's ``sendto``:

1. the frame checks of ``offboard.link.codec.decode_fast`` (marker, flags, length, message id, CRC with its extra
   byte), the sender (the vehicle's system and component) and the pose frame (local NED/FRD);
2. the state conversion, ``offboard.adapters.paper_state_from_ned_frd`` (NED/FRD → the paper frame), whose
   validity check is the service's finiteness check;
3. the reference's sample (its compiled program, ``offboard.references.compiled``), the law's compiled update
   (``offboard.control.controller.packed_step``) and the command's finiteness check
   (``offboard.service.setpoints.command_is_finite``);
4. the attitude setpoint of ``offboard.service.setpoints.attitude_setpoint`` for a command within the limits
   (tilt, minimum vertical force, thrust clip, ``thrust_at_current_tilt``, ``feedforward_rates``), in that order;
5. the SET_ATTITUDE_TARGET frame ``offboard.link.codec.encode_set_attitude_target`` packs.

It returns the frame's length, or a negative status naming why it does not handle the datagram: another frame, a
state or command that is not finite, a setpoint the limits change (saturation), a value a float32 cannot carry.
Then the law's arrays are as they were before the call, and the datagram takes the service's Python path from the
start, so the vehicle sees the same frames either way. Everything that is not on the way to the send (the
``StateSample``, the ``Command``, counters, logs) is built by the caller after the send.
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from offboard._jit import njit
from offboard.adapters import paper_state_from_ned_frd
from offboard.control.controller import EXTRA_Q, EXTRA_RATES, EXTRA_SIZE, EXTRA_TAU_BODY, packed_step
from offboard.control.law import OUT_FORCE, OUT_U, OUTPUT_SIZE, STATUS_OK
from offboard.references.base import SAMPLE_SIZE
from offboard.references.compiled import sample_program
from offboard.service.config import GRAVITY_M_S2, ServiceConfig
from offboard.service.setpoints import IGNORE_BODY_RATES, min_vertical_force_n

# Statuses (negative: the datagram takes the Python path).
FRAME_NOT_HANDLED = -1   # not one unsigned, well-formed ODOMETRY frame with a good CRC
OTHER_SENDER = -2        # another system or component than the vehicle's
POSE_FRAME = -3          # a pose frame the service does not fly in (only local NED/FRD)
STATE_INVALID = -4       # non-finite state or time, degenerate attitude
LAW_FAILED = -5          # the law's update did not return a command
COMMAND_NOT_FINITE = -6  # a command the setpoint cannot be made of
SATURATED = -7           # the limits change the setpoint (tilt, minimum vertical force, thrust), or nearly do
NOT_PACKABLE = -8        # a value out of float32's range

_ODOMETRY = mavlink2.MAVLink_odometry_message
_SAT = mavlink2.MAVLink_set_attitude_target_message
# The wire layouts the kernel reads and writes (pymavlink's tables); with any other, no fused path.
_ODOMETRY_FORMAT = "<Qfff4fffffff21f21fBBBBb"
_SAT_FORMAT = "<I4fffffBBB"
LAYOUT_MATCHES = _ODOMETRY.unpacker.format == _ODOMETRY_FORMAT and _SAT.unpacker.format == _SAT_FORMAT
ODOMETRY_ID = _ODOMETRY.id
_ODOMETRY_CRC_EXTRA = _ODOMETRY.crc_extra
_ODOMETRY_SIZE = _ODOMETRY.unpacker.size  # 233
_SAT_ID = _SAT.id
_SAT_CRC_EXTRA = _SAT.crc_extra
_SAT_SIZE = _SAT.unpacker.size  # 39
# Byte offsets in ODOMETRY's payload (float32 index = offset / 4 for the floats).
_F_POS, _F_Q, _F_VEL, _F_RATES = 2, 5, 9, 12
_B_FRAME_ID, _B_CHILD_FRAME_ID = 228, 229
_LOCAL_FRAME_A, _LOCAL_FRAME_B = mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_LOCAL_FRD
_BODY_FRAME_A, _BODY_FRAME_B = mavlink2.MAV_FRAME_BODY_FRD, mavlink2.MAV_FRAME_BODY_NED
_BODY_FRAME_C = getattr(mavlink2, "MAV_FRAME_BODY_OFFSET_NED", 9)
# The shortest ODOMETRY datagram that can carry a local pose frame: its payload reaches frame_id.
MIN_DATAGRAM = 10 + _B_FRAME_ID + 1 + 2
MAX_FRAME = 10 + _SAT_SIZE + 2

# limits: the setpoint's rules as numbers (see :func:`setpoint_limits`)
L_MAX_TILT, L_MIN_UP, L_THRUST_MIN, L_THRUST_MAX, L_HOVER_MODEL, L_HOVER_THRUST, L_WEIGHT, L_MAX_THRUST = range(8)
L_AT_CURRENT_TILT, L_FEEDFORWARD, L_TARGET_SYSTEM, L_TARGET_COMPONENT, L_OWN_SYSTEM, L_OWN_COMPONENT = range(8, 14)
LIMITS_SIZE = 14
# state: what the kernel leaves for the caller's StateSample and setpoint
S_RAW, S_CONVERTED, S_IN_BODY, S_THRUST, S_TYPE_MASK, STATE_SIZE = 0, 13, 30, 31, 32, 33
# A tilt decision closer to its limit than this (relative) is left to the Python path (math.hypot's rounding).
_TILT_MARGIN = 1e-12
_FLOAT32_MAX = float(np.finfo(np.float32).max)


def setpoint_limits(cfg: ServiceConfig, own_system: int, own_component: int) -> np.ndarray:
    """The numbers :func:`odometry_to_attitude_target` applies, from the service's settings.

    Parameters
    ----------
    cfg
        The service's settings (tilt and thrust limits, thrust model, the vehicle's system id).
    own_system, own_component
        The service's own MAVLink ids (the sender of the setpoint frame).

    Returns
    -------
    ndarray (LIMITS_SIZE,)
        Indexed by the ``L_*`` constants; the target component is set per call by the caller.
    """
    limits = np.zeros(LIMITS_SIZE)
    v = cfg.vehicle
    limits[L_MAX_TILT] = cfg.max_tilt_rad
    limits[L_MIN_UP] = min_vertical_force_n(cfg)
    limits[L_THRUST_MIN] = cfg.thrust_min
    limits[L_THRUST_MAX] = cfg.thrust_max
    limits[L_HOVER_MODEL] = 1.0 if v.thrust_model == "hover" else 0.0
    limits[L_HOVER_THRUST] = v.hover_thrust
    limits[L_WEIGHT] = v.mass_kg * GRAVITY_M_S2
    limits[L_MAX_THRUST] = v.max_thrust_n
    limits[L_AT_CURRENT_TILT] = 1.0 if cfg.thrust_at_current_tilt else 0.0
    limits[L_FEEDFORWARD] = 1.0 if cfg.feedforward_rates else 0.0
    limits[L_TARGET_SYSTEM] = cfg.target_system
    limits[L_TARGET_COMPONENT] = cfg.target_component
    limits[L_OWN_SYSTEM] = own_system
    limits[L_OWN_COMPONENT] = own_component
    return limits


def peek_time_s(frame: bytes) -> float:
    """The vehicle time (s) an ODOMETRY datagram claims (``time_usec · 1e-6``), read before any check: valid only
    for a frame :func:`odometry_to_attitude_target` then accepts. ``frame`` has at least ``MIN_DATAGRAM`` bytes."""
    return int.from_bytes(frame[10:18], "little") * 1e-6


@njit(cache=True)
def _crc_accumulate(crc: int, data: np.ndarray, start: int, stop: int) -> int:
    """MAVLink's CRC-16/MCRF4XX (pymavlink's ``x25crc``) of ``data[start:stop]`` continued from ``crc``."""
    for i in range(start, stop):
        tmp = (int(data[i]) ^ (crc & 0xFF)) & 0xFF  # int: a uint8 item would overflow uncompiled (NumPy 2)
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


@njit(cache=True)
def _crc_byte(crc: int, b: int) -> int:
    tmp = (int(b) ^ (crc & 0xFF)) & 0xFF
    tmp = (tmp ^ (tmp << 4)) & 0xFF
    return ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF


@njit(cache=True)
def finite_sum(a: np.ndarray) -> bool:
    """``offboard.service.setpoints._finite_sum`` compiled: the sum in order is finite (the compiled offline flight
    uses it too)."""
    total = 0.0
    for i in range(a.shape[0]):
        total += a[i]
    return math.isfinite(total)


@njit(cache=True)
def _thrust_axis_up(q: np.ndarray) -> float:
    """``offboard.service.setpoints._thrust_axis_up``: the cosine of the tilt of ``q`` (normalized here)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    n = math.sqrt(w * w + x * x + y * y + z * z)
    x, y = x / n, y / n
    return 1.0 - 2.0 * (x * x + y * y)


@njit(cache=True)
def _put_f32(out: np.ndarray, at: int, value: float) -> bool:
    """``value`` as a little-endian float32 at ``out[at:at+4]``; False when it does not fit (struct's error)."""
    f = np.zeros(1, np.float32)
    f[0] = value
    if math.isinf(f[0]) and not math.isinf(value):
        return False
    b = f.view(np.uint8)
    for i in range(4):
        out[at + i] = b[i]
    return True


@njit(cache=True)
def odometry_to_attitude_target(frame: bytes, t_s: float, dt: float, learn: bool, program: np.ndarray,
                                packed_law: np.ndarray, work: np.ndarray, limits: np.ndarray, seq: int,
                                state: np.ndarray, out: np.ndarray) -> int:
    """ODOMETRY datagram → SET_ATTITUDE_TARGET frame, or a negative status (see the module docstring).

    Parameters
    ----------
    frame
        The datagram as received.
    t_s
        Its vehicle time as :func:`peek_time_s` read it (s); the reference is sampled there.
    dt
        The law's step (s) from its previous update (0 after a failed one).
    learn
        Whether the networks learn at this step.
    program
        The reference as a program (``offboard.references.compiled``), sampled here at ``t_s``.
    packed_law, work
        The controller's packed law and work array (``offboard.control.controller``); left as they were unless
        the result is a frame.
    limits
        (LIMITS_SIZE,) :func:`setpoint_limits`, with the target component of this step.
    seq
        The link's next sequence number.
    state
        (STATE_SIZE,) out: the sample as received (13) and converted (17), the body-velocity flag, the thrust
        and type mask sent.
    out
        (MAX_FRAME,) uint8 out: the frame.

    Returns
    -------
    int
        The frame's length in ``out``, or a negative status.
    """
    # -- frame checks (as decode_fast), the sender, the pose frame
    n = len(frame)
    if n < 12 or frame[0] != 0xFD or frame[2] != 0 or frame[1] + 12 != n or n - 12 > _ODOMETRY_SIZE:
        return FRAME_NOT_HANDLED
    if frame[7] | (frame[8] << 8) | (frame[9] << 16) != ODOMETRY_ID:
        return FRAME_NOT_HANDLED
    crc = _crc_accumulate(0xFFFF, frame, 1, n - 2)
    crc = _crc_byte(crc, _ODOMETRY_CRC_EXTRA)
    if crc != (frame[n - 2] | (frame[n - 1] << 8)):
        return FRAME_NOT_HANDLED
    if frame[5] != int(limits[L_TARGET_SYSTEM]) or frame[6] != int(limits[L_TARGET_COMPONENT]):
        return OTHER_SENDER
    payload = np.zeros(240, np.uint8)  # the payload, its trailing zeros restored, padded to whole float64s
    for i in range(n - 12):
        payload[i] = frame[10 + i]
    frame_id, child = payload[_B_FRAME_ID], payload[_B_CHILD_FRAME_ID]
    if frame_id != _LOCAL_FRAME_A and frame_id != _LOCAL_FRAME_B:
        return POSE_FRAME
    if payload.view(np.uint64)[0] * 1e-6 != t_s:
        return FRAME_NOT_HANDLED
    # -- the state, converted as the service converts it
    f = payload.view(np.float32)
    raw = state[S_RAW:S_CONVERTED]
    for i in range(3):
        raw[i] = f[_F_POS + i]
        raw[3 + i] = f[_F_VEL + i]
        raw[10 + i] = f[_F_RATES + i]
    for i in range(4):
        raw[6 + i] = f[_F_Q + i]
    in_body = child == _BODY_FRAME_A or child == _BODY_FRAME_B or child == _BODY_FRAME_C
    converted = paper_state_from_ned_frd(raw, in_body)
    if converted[0] != 1.0 or not math.isfinite(t_s):
        return STATE_INVALID
    state[S_CONVERTED:S_IN_BODY] = converted
    state[S_IN_BODY] = 1.0 if in_body else 0.0
    # -- the reference, the law
    ref = np.empty(SAMPLE_SIZE)
    if not sample_program(program, t_s, ref):
        return STATE_INVALID
    saved = work.copy()
    x = state[S_CONVERTED + 1:S_CONVERTED + 13]
    if packed_step(t_s, dt, learn, x, ref, packed_law, work) != STATUS_OK:
        work[:] = saved
        return LAW_FAILED
    status = _attitude_frame(t_s, work, state, limits, seq, out)
    if status < 0:
        work[:] = saved
    return status


@njit(cache=True)
def _attitude_frame(t_s: float, work: np.ndarray, state: np.ndarray, limits: np.ndarray, seq: int,
                    out: np.ndarray) -> int:
    """The command just computed (in ``work``) → the frame, or a negative status."""
    o_out = work.shape[0] - OUTPUT_SIZE - EXTRA_SIZE  # out, then extra, at the end of the work array
    cmd = work[o_out:o_out + OUTPUT_SIZE]
    extra = work[o_out + OUTPUT_SIZE:]
    thrust_n = cmd[OUT_U]
    q = extra[EXTRA_Q:EXTRA_Q + 4]
    force = cmd[OUT_FORCE:OUT_FORCE + 3]
    if not (math.isfinite(thrust_n) and finite_sum(q) and finite_sum(extra[EXTRA_TAU_BODY:EXTRA_TAU_BODY + 3])
            and finite_sum(force)):
        return COMMAND_NOT_FINITE
    # the limits, as attitude_setpoint applies them: any change of the setpoint is the Python path's
    max_tilt = limits[L_MAX_TILT]
    north, east, up = force[0], force[1], force[2]
    if up < limits[L_MIN_UP]:
        return SATURATED
    horizontal = math.hypot(north, east)
    h_max = up * math.tan(max_tilt)
    if horizontal > h_max * (1.0 - _TILT_MARGIN):
        return SATURATED
    if math.acos(max(-1.0, min(1.0, _thrust_axis_up(q)))) > max_tilt + 1e-9:
        return SATURATED
    if limits[L_AT_CURRENT_TILT] != 0.0:
        q_now = state[S_CONVERTED + 13:S_CONVERTED + 17]
        thrust_n = max(up, 0.0) / max(_thrust_axis_up(q_now), math.cos(max_tilt))
    if limits[L_HOVER_MODEL] != 0.0:
        raw = limits[L_HOVER_THRUST] * thrust_n / limits[L_WEIGHT]
    else:
        raw = thrust_n / limits[L_MAX_THRUST]
    if not (limits[L_THRUST_MIN] <= raw <= limits[L_THRUST_MAX]):
        return SATURATED
    rates = np.zeros(3)
    mask = IGNORE_BODY_RATES
    if limits[L_FEEDFORWARD] != 0.0:
        ff = extra[EXTRA_RATES:EXTRA_RATES + 3]
        if finite_sum(ff):
            rates[:] = ff
            mask = 0
    state[S_THRUST] = raw
    state[S_TYPE_MASK] = mask
    # -- SET_ATTITUDE_TARGET (encode_set_attitude_target's bytes)
    p = np.zeros(_SAT_SIZE, np.uint8)
    ms = np.int64(np.rint(t_s * 1e3)) & 0xFFFFFFFF
    for i in range(4):
        p[i] = (ms >> (8 * i)) & 0xFF
    values = (q[0], q[1], q[2], q[3], rates[0], rates[1], rates[2], raw)
    for i in range(8):
        if not _put_f32(p, 4 + 4 * i, values[i]):
            return NOT_PACKABLE
    p[36] = int(limits[L_TARGET_SYSTEM])
    p[37] = int(limits[L_TARGET_COMPONENT])
    p[38] = mask
    plen = _SAT_SIZE
    while plen > 1 and p[plen - 1] == 0:
        plen -= 1
    out[0] = 0xFD
    out[1] = plen
    out[2] = 0
    out[3] = 0
    out[4] = seq & 0xFF
    out[5] = int(limits[L_OWN_SYSTEM])
    out[6] = int(limits[L_OWN_COMPONENT])
    out[7] = _SAT_ID & 0xFF
    out[8] = (_SAT_ID >> 8) & 0xFF
    out[9] = _SAT_ID >> 16
    for i in range(plen):
        out[10 + i] = p[i]
    crc = _crc_accumulate(0xFFFF, out, 1, 10 + plen)
    crc = _crc_byte(crc, _SAT_CRC_EXTRA)
    out[10 + plen] = crc & 0xFF
    out[11 + plen] = crc >> 8
    return 12 + plen


class AttitudeHotPath:
    """The fused step of one service: its limits, its output buffer, and how often it answered or declined.

    Parameters
    ----------
    own_system, own_component
        The service's MAVLink ids.
    """

    def __init__(self, own_system: int, own_component: int) -> None:
        self._ids = (own_system, own_component)
        self._cfg: ServiceConfig | None = None  # the settings self.limits were made of
        self.limits = np.zeros(LIMITS_SIZE)
        self._out = np.zeros(MAX_FRAME, np.uint8)
        self.answered = 0
        self.declined = 0
        self.last_status = 0

    @staticmethod
    def applies(cfg: ServiceConfig, controller: object) -> bool:
        """Whether the fused step can fly ``controller`` with ``cfg``: attitude output, a law with a compiled update,
        and the wire layouts the kernel knows."""
        return (LAYOUT_MATCHES and cfg.output == "attitude" and hasattr(controller, "prepare_compiled_update")
                and hasattr(controller, "finish_compiled_update"))

    def run(self, cfg: ServiceConfig, controller: object, frame: bytes, t_s: float, component: int, seq: int
            ) -> tuple[bytes, np.ndarray] | None:
        """The SET_ATTITUDE_TARGET frame answering ``frame`` (an ODOMETRY datagram of vehicle time ``t_s``, from
        component ``component``, the setpoint's target) with sequence number ``seq``, and the state array (see
        :func:`odometry_to_attitude_target`); None when the datagram takes the Python path (nothing changed).

        ``cfg`` is the service's settings now (the mission replaces them with the vehicle's parameters);
        ``controller`` is the law flying (``NeuroAdaptiveBackstepping`` or ``FrozenNetworks``: anything with
        ``prepare_compiled_update`` and ``finish_compiled_update``; see :meth:`applies`). After a frame, the
        caller sends it, then calls the controller's ``finish_compiled_update(t_s)``."""
        prepared = controller.prepare_compiled_update(t_s)  # type: ignore[attr-defined]
        if prepared is None:
            self.declined += 1
            return None
        dt, learn, program, packed_law, work = prepared
        if cfg is not self._cfg:
            self.limits = setpoint_limits(cfg, *self._ids)
            self._cfg = cfg
        self.limits[L_TARGET_COMPONENT] = component
        state = np.empty(STATE_SIZE)
        n = odometry_to_attitude_target(frame, t_s, dt, learn, program, packed_law, work, self.limits, seq, state,
                                        self._out)
        self.last_status = n
        if n < 0:
            self.declined += 1
            return None
        self.answered += 1
        return self._out[:n].tobytes(), state


def warm_up(cfg: ServiceConfig, controller: object) -> None:
    """Compile :func:`odometry_to_attitude_target` now (an ODOMETRY frame at rest through ``controller``, which
    must have made one update already), so that it never compiles in flight."""
    from offboard.link.codec import encode, new_codec

    vehicle = new_codec(cfg.target_system, cfg.target_component, None)
    nan21 = [math.nan] * 21
    msg = mavlink2.MAVLink_odometry_message(
        1_000_000, mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_BODY_FRD, 0.0, 0.0, -1.0, [1.0, 0.0, 0.0, 0.0],
        0.0, 0.0, 0.0, 0.0, 0.0, 0.0, nan21, nan21, 0, 0, 100)
    frame = encode(vehicle, msg)
    hot = AttitudeHotPath(cfg.system_id, cfg.component_id)
    if hot.run(cfg, controller, frame, peek_time_s(frame), cfg.target_component, 0) is not None:
        controller.finish_compiled_update(peek_time_s(frame))  # type: ignore[attr-defined]
