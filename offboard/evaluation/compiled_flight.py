"""The offline flight's engaged phase as one compiled loop, for the compiled controllers on the paper's plant with
torque output.

:func:`offboard.evaluation.flight.fly` flies every controller through Python objects: the emulator's
``Vehicle`` (commander, inner loops, plant, estimator), the service's step (``law_setpoint``) and MAVLink
setpoints on an uplink queue, about 115 µs per 10 ms control step. When the flight allows it, :func:`fly_engaged`
flies the same engaged phase (from OFFBOARD to the end) in one numba call that repeats those units' arithmetic
in their order, on the same compiled kernels (the law's ``packed_step`` and ``initialize_filter``, ``se3_step``, the
plant's ``paper_step``, the noise's ``add_sensor_noise``, the wire conversions, ``paper_state_from_ned_frd``), so that
it gives the same flight to the last bit. The controllers hand their state over through
``offboard.control.types.CompiledController`` (``kernel_state``, ``set_clock``), the estimator through its public
``history``, ``sensors`` and ``next_sample_s``. The Python flight is the reference; ``tests/evaluation`` holds both
to it.

What the compiled loop flies:

* the controller is a :class:`~offboard.control.controller.NeuroAdaptiveBackstepping` (``nab``), a
  :class:`~offboard.baselines.frozen.FrozenNetworks` (``nab-frozen``) or a
  :class:`~offboard.baselines.se3.Se3Controller` (``se3``, ``se3-integral``);
* the vehicle is the paper's plant (``plant.model: paper``, no mixer) with torque output
  (SET_ACTUATOR_CONTROL_TARGET), armed in OFFBOARD, in the air and not landed at the engagement;
* per control step: the estimator's delayed, noisy sample (the vehicle's own history and noise draws), the
  service's rate gate, the law's update with its clock and failure rules, the service's torque and thrust
  saturation and anti-windup flags, the hover setpoint when the law gives no usable command, the setpoint's
  decoding by the vehicle ``controller_latency_s`` later; per vehicle step: the plant's RK4 step and the truth in
  NED/FRD; the flight's error, tilt and saturation bookkeeping.

What it does not fly it hands back: the loop stops with ``BAIL`` when the vehicle touches the ground (the land
detector and the auto-disarm would act), the offboard watchdog would fire, the physics diverges, a sample is not
valid, the vehicle would reject a setpoint, or the controller fails for ``failsafe_after_s`` in a row. Then
:func:`fly_engaged` restores the controller and returns None, and ``fly`` flies the whole flight in Python.
Vehicle state that no metric reads in this phase (the hover thrust estimator, the IMU's noise, the battery, the
telemetry) is not kept; the vehicle object is left behind at the engagement.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from offboard._jit import njit
from offboard.adapters import paper_state_from_ned_frd
from offboard.baselines.frozen import FrozenNetworks
from offboard.baselines.se3 import OUT_EX as SE3_OUT_EX
from offboard.baselines.se3 import OUT_FORCE_PAPER as SE3_OUT_FORCE_PAPER
from offboard.baselines.se3 import OUT_INTEGRAL as SE3_OUT_INTEGRAL
from offboard.baselines.se3 import OUT_Q as SE3_OUT_Q
from offboard.baselines.se3 import OUT_THRUST as SE3_OUT_THRUST
from offboard.baselines.se3 import OUT_TORQUE_FRD as SE3_OUT_TORQUE_FRD
from offboard.baselines.se3 import STATUS_OK as SE3_STATUS_OK
from offboard.baselines.se3 import Se3Controller, se3_step
from offboard.control.controller import EXTRA_Q, EXTRA_TAU_BODY, NeuroAdaptiveBackstepping, packed_step, unpack_law
from offboard.control.law import (
    MEM_T_OLD,
    MODE_PAPER,
    OUT_FORCE,
    OUT_U,
    OUTPUT_SIZE,
    RATE_COMMAND_FILTER,
    STATUS_OK,
    initialize_filter,
)
from offboard.control.types import CompiledController
from offboard.frames import thrust_axis_ned
from offboard.references.base import SAMPLE_YAW, Reference
from offboard.service.config import ServiceConfig
from offboard.service.hot_path import finite_sum
from offboard.service.setpoints import level_hover_torque
from sim_bridge import wire
from sim_bridge.plants import PaperPlant, add_sensor_noise, pack_paper_params, paper_step
from sim_bridge.px4 import Mode
from sim_bridge.setpoints import ActuatorSetpoint, decode_actuator_target
from sim_bridge.vehicle import Vehicle

END = 0  # flown to the end
BEYOND_BOUND = 1  # the error norm exceeded max_error_m
BAIL = 2  # something the compiled loop does not fly: fly it in Python

# scalars out of the kernel (``stats``)
_MAX_NORM, _MAX_TILT, _COUNT, _SATURATED_S, _STEPS, _CONTROLLER_ERRORS, _NOW, _T_REF = range(8)
STATS_SIZE = 8
LAW, SE3 = 0, 1  # the controller kinds
_USABLE, _NO_COMMAND, _BAIL_UPDATE = 0, 1, 2  # what an update gave
_CMD_THRUST, _CMD_TAU, _CMD_Q, _CMD_FORCE, _CMD_SIZE = 0, 1, 4, 8, 11  # thrust N, τ FRD N·m, q_ned_frd, F̂_d N


@njit(cache=True)
def _py_max(a: float, b: float) -> float:
    """Python's ``max(a, b)`` for floats (the first unless the second is larger; NaN as Python orders it)."""
    return b if b > a else a


@njit(cache=True)
def _py_min(a: float, b: float) -> float:
    """Python's ``min(a, b)`` for floats."""
    return b if b < a else a


@njit(cache=True)
def _clip1(v: float, lo: float, hi: float) -> float:
    """``np.clip`` of one finite value."""
    return lo if v < lo else (hi if v > hi else v)


@njit(cache=True)
def _truth_of(x: np.ndarray, truth: np.ndarray) -> None:
    """``PaperPlant.true_state``'s position, velocity (NED), ``q_ned_frd`` and body rates (FRD) into ``truth``
    (13,), the layout of a state sample's raw array."""
    eta = x[6:9].copy()
    eta_dot = x[9:12].copy()
    truth[0:3] = wire.paper_to_ned(x[0:3].copy())
    truth[3:6] = wire.paper_to_ned(x[3:6].copy())
    truth[6:10] = wire.quat_from_paper_angles(eta)
    truth[10:13] = wire.body_rates_from_paper_rates(eta, eta_dot)


@njit(cache=True)
def _usable(cmd: np.ndarray) -> bool:
    """``offboard.service.setpoints.command_is_finite`` of the command in ``cmd``."""
    return (math.isfinite(cmd[_CMD_THRUST]) and finite_sum(cmd[_CMD_Q:_CMD_Q + 4])
            and finite_sum(cmd[_CMD_TAU:_CMD_TAU + 3]) and finite_sum(cmd[_CMD_FORCE:_CMD_FORCE + 3]))


@njit(cache=True)
def _law_update(t: float, xs: np.ndarray, ref: np.ndarray, learn: bool, packed_law: np.ndarray, work: np.ndarray,
                z: np.ndarray, memory: np.ndarray, saturated: np.ndarray, clock: np.ndarray, cmd: np.ndarray) -> int:
    """``NeuroAdaptiveBackstepping.update`` (and the service's ``command_is_finite``): ``_USABLE`` with the
    command in ``cmd``, ``_NO_COMMAND`` (it raised, or its command is not finite) or ``_BAIL_UPDATE``."""
    has_prev = clock[0] != 0.0
    good = True
    if not has_prev:
        dt = 0.0
        memory[MEM_T_OLD] = t
        law = unpack_law(packed_law)
        if law.mode == MODE_PAPER and law.rate_source == RATE_COMMAND_FILTER:
            if initialize_filter(t, xs, ref, ref[SAMPLE_YAW], z, law) != STATUS_OK:
                good = False
    else:
        dt = t - clock[1]
        if dt < 0.0:
            return _BAIL_UPDATE
        if clock[2] != 0.0:
            dt = 0.0  # the interval since the last good update had no command of ours
    if good and packed_step(t, dt, learn, xs, ref, packed_law, work) != STATUS_OK:
        good = False
    if not good:
        saturated[:] = 0.0
        if has_prev:
            clock[2] = 1.0
        return _NO_COMMAND
    clock[0] = 1.0
    clock[1] = t
    clock[2] = 0.0
    out = work[saturated.shape[0] + (memory.shape[0] + 2 * z.shape[0]):]
    cmd[_CMD_THRUST] = out[OUT_U]
    extra = out[OUTPUT_SIZE:]
    cmd[_CMD_TAU:_CMD_TAU + 3] = extra[EXTRA_TAU_BODY:EXTRA_TAU_BODY + 3]
    cmd[_CMD_Q:_CMD_Q + 4] = extra[EXTRA_Q:EXTRA_Q + 4]
    cmd[_CMD_FORCE:_CMD_FORCE + 3] = out[OUT_FORCE:OUT_FORCE + 3]
    return _USABLE if _usable(cmd) else _NO_COMMAND


@njit(cache=True)
def _se3_update(t: float, xs: np.ndarray, ref: np.ndarray, integral: np.ndarray, e_prev: np.ndarray,
                hold: np.ndarray, gains: np.ndarray, model: np.ndarray, inertia: np.ndarray, out: np.ndarray,
                clock: np.ndarray, cmd: np.ndarray) -> int:
    """``Se3Controller.update`` (and ``command_is_finite``), as :func:`_law_update`."""
    if not math.isfinite(np.sum(xs)):
        return _BAIL_UPDATE
    if clock[0] == 0.0 or clock[2] != 0.0:
        dt = 0.0
    else:
        dt = t - clock[1]
        if dt < 0.0:
            return _BAIL_UPDATE
    status = se3_step(xs, ref, dt, integral, e_prev, hold, gains, model, inertia, out)
    hold[:] = 0.0  # cleared after every update
    if status != SE3_STATUS_OK:
        if clock[0] != 0.0:
            clock[2] = 1.0
        return _NO_COMMAND
    integral[:] = out[SE3_OUT_INTEGRAL:SE3_OUT_INTEGRAL + 3]
    e_prev[:] = out[SE3_OUT_EX:SE3_OUT_EX + 3]
    clock[0] = 1.0
    clock[1] = t
    clock[2] = 0.0
    cmd[_CMD_THRUST] = out[SE3_OUT_THRUST]
    cmd[_CMD_TAU:_CMD_TAU + 3] = out[SE3_OUT_TORQUE_FRD:SE3_OUT_TORQUE_FRD + 3]
    cmd[_CMD_Q:_CMD_Q + 4] = out[SE3_OUT_Q:SE3_OUT_Q + 4]
    cmd[_CMD_FORCE:_CMD_FORCE + 3] = out[SE3_OUT_FORCE_PAPER:SE3_OUT_FORCE_PAPER + 3]
    return _USABLE if _usable(cmd) else _NO_COMMAND


@njit(cache=True)
def _engaged_torque_flight(
    grid_s: np.ndarray, ref_table: np.ndarray, now_i: int, end_s: float, t0_s: float, engaged_s: float,
    x: np.ndarray, packed_plant: np.ndarray, plant_max_thrust_n: float, plant_max_torque_nm: np.ndarray,
    ground_contact: bool, dt_s: float, truth: np.ndarray,
    hist_i: np.ndarray, hist_state: np.ndarray, hist_head: int, hist_count: int,
    sample: np.ndarray, sample_i: int, sample_ready: bool, next_s: float, interval_s: float,
    noise_rows: np.ndarray, noise_stds: np.ndarray, noisy: bool,
    queue_due: np.ndarray, queue_wrench: np.ndarray, queue_head: int, queue_tail: int,
    wrench: np.ndarray, last_setpoint_s: float, loss_s: float, latency_s: float,
    thrust_scale_n: float, torque_scale_nm: np.ndarray,
    kind: int, learn: bool, packed_law: np.ndarray, work: np.ndarray, z: np.ndarray, memory: np.ndarray,
    saturated: np.ndarray, se3_integral: np.ndarray, se3_e_prev: np.ndarray, se3_hold: np.ndarray,
    se3_gains: np.ndarray, se3_model: np.ndarray, se3_inertia: np.ndarray, se3_out: np.ndarray, clock: np.ndarray,
    svc_max_torque_nm: np.ndarray, svc_max_thrust_n: float, thrust_min: float, thrust_max: float,
    hover_thrust: float, period_s: float, failsafe_after_s: float, max_error_m: float,
    sum_sq: np.ndarray, max_abs: np.ndarray, stats: np.ndarray,
) -> int:
    """The engaged phase of ``fly`` (see the module docstring); returns ``END``, ``BEYOND_BOUND`` or ``BAIL``.

    Time is the vehicle's grid: ``grid_s[i]`` is the vehicle time after ``i`` steps (``round(i dt, 12)`` as the
    vehicle computes it) and ``ref_table[i]`` the reference at ``t0_s + (grid_s[i] - engaged_s)``; ``now_i``
    indexes the engagement. The estimator's history is a ring (``hist_i`` grid indices, ``hist_state`` (13,) rows,
    newest at ``hist_head``), its latest sample ``sample`` (13,) of grid index ``sample_i``. Setpoints on their
    way: ``queue_due`` and ``queue_wrench`` (thrust N, torque FRD N·m) from ``queue_head`` to ``queue_tail``;
    ``wrench`` is the vehicle's current one. The controller (``kind``: ``LAW`` or ``SE3``) is updated in place:
    the law's work array (``z``, ``memory`` and ``saturated`` are views of it) or the SE(3) controller's arrays;
    ``clock`` holds (has a previous update, its time, after a failure). Written: ``sum_sq``, ``max_abs`` and ``stats``.
    """
    gate_due = -math.inf
    failing = False
    failing_since = 0.0
    noise_i = 0
    cap = hist_i.shape[0]
    q_cap = queue_due.shape[0]
    n_grid = grid_s.shape[0]
    raw = np.empty(13)
    e = np.empty(3)
    cmd = np.empty(_CMD_SIZE)
    tau = np.empty(3)
    raw_tau = np.empty(3)
    clipped = np.zeros(3, dtype=np.bool_)
    now = grid_s[now_i]
    code = END
    while now < end_s - 1e-9:
        if sample_ready:
            st = grid_s[sample_i]
            admit = not st < gate_due - 0.25 * period_s  # offboard.service.state.RateGate
            if admit:
                gate_due = _py_max(gate_due + period_s, st + 0.5 * period_s)
                t = t0_s + (st - engaged_s)
                # -- the sample as the service receives it (make_sample)
                raw[:] = sample
                c = paper_state_from_ned_frd(raw, False)
                if not (c[0] == 1.0 and math.isfinite(t)):
                    code = BAIL
                    break
                xs = c[1:13]
                ref = ref_table[sample_i]
                # -- the controller's update (NeuroAdaptiveBackstepping.update or Se3Controller.update)
                if kind == LAW:
                    got = _law_update(t, xs, ref, learn, packed_law, work, z, memory, saturated, clock, cmd)
                else:
                    got = _se3_update(t, xs, ref, se3_integral, se3_e_prev, se3_hold, se3_gains, se3_model,
                                      se3_inertia, se3_out, clock, cmd)
                if got == _BAIL_UPDATE:
                    code = BAIL
                    break
                usable = got == _USABLE
                sat = False
                # -- the service's setpoint (torque_setpoint, or level_hover_torque without a usable command)
                if usable:
                    for k in range(3):
                        raw_tau[k] = cmd[_CMD_TAU + k] / svc_max_torque_nm[k]
                        tau[k] = _clip1(raw_tau[k], -1.0, 1.0)
                        clipped[k] = tau[k] != raw_tau[k]
                    raw_thrust = cmd[_CMD_THRUST] / svc_max_thrust_n
                    thrust = _py_min(thrust_max, _py_max(thrust_min, raw_thrust))
                    thrust_sat = thrust != raw_thrust
                    torque_sat = clipped[0] or clipped[1] or clipped[2]
                    sat = torque_sat or thrust_sat
                    if thrust_sat or torque_sat:  # set_output_saturation (anti-windup)
                        f = 1.0 if thrust_sat else 0.0
                        if kind == LAW:
                            saturated[0] = f
                            saturated[1] = f
                            saturated[2] = f
                            saturated[3] = 1.0 if torque_sat and clipped[2] else 0.0
                            saturated[4] = 1.0 if torque_sat and clipped[1] else 0.0
                            saturated[5] = 1.0 if torque_sat and clipped[0] else 0.0
                        else:  # the SE(3) integral holds on the force axes; torque axes have no integral
                            se3_hold[0] = f
                            se3_hold[1] = f
                            se3_hold[2] = f
                else:
                    tau[:] = 0.0
                    thrust = hover_thrust
                # -- SET_ACTUATOR_CONTROL_TARGET as the vehicle decodes it (decode_actuator_target)
                if not (math.isfinite(tau[0] + tau[1] + tau[2] + thrust) and abs(tau[0]) <= 1.0 + 1e-6
                        and abs(tau[1]) <= 1.0 + 1e-6 and abs(tau[2]) <= 1.0 + 1e-6
                        and -1e-6 <= thrust <= 1.0 + 1e-6):
                    code = BAIL
                    break
                if queue_tail >= q_cap:
                    code = BAIL
                    break
                queue_due[queue_tail] = now + latency_s
                queue_wrench[queue_tail, 0] = _py_min(_clip1(thrust, 0.0, 1.0) * thrust_scale_n, plant_max_thrust_n)
                for k in range(3):
                    queue_wrench[queue_tail, 1 + k] = _clip1(tau[k], -1.0, 1.0) * torque_scale_nm[k]
                queue_tail += 1
                # -- the flight's bookkeeping
                stats[_STEPS] += 1.0
                if sat:
                    stats[_SATURATED_S] += period_s
                if not usable:
                    stats[_CONTROLLER_ERRORS] += 1.0
                    if not failing:
                        failing = True
                        failing_since = now
                    if now - failing_since >= failsafe_after_s:
                        code = BAIL  # the controller failure's message is the Python flight's
                        break
                else:
                    failing = False
                r = ref_table[now_i]
                e[0] = r[0] - truth[0]
                e[1] = r[1] - truth[1]
                e[2] = r[2] + truth[2]
                for k in range(3):
                    sum_sq[k] += e[k] * e[k]
                    a = abs(e[k])
                    m = max_abs[k]
                    max_abs[k] = a if math.isnan(a) else (m if math.isnan(m) or m >= a else a)
                norm = math.sqrt(np.dot(e, e))
                stats[_MAX_NORM] = _py_max(stats[_MAX_NORM], norm)
                tilt = math.acos(_py_max(-1.0, _py_min(1.0, -thrust_axis_ned(truth[6:10].copy())[2])))
                stats[_MAX_TILT] = _py_max(stats[_MAX_TILT], tilt)
                stats[_COUNT] += 1.0
                if norm > max_error_m:
                    stats[_T_REF] = t
                    code = BEYOND_BOUND
                    break
        # -- the uplink, then Vehicle.step
        while queue_head < queue_tail and queue_due[queue_head] <= now + 1e-9:
            wrench[:] = queue_wrench[queue_head]
            last_setpoint_s = now
            queue_head += 1
        if not now - last_setpoint_s <= loss_s:  # the offboard watchdog would fire
            code = BAIL
            break
        thrust_n = _py_min(_py_max(wrench[0], 0.0), plant_max_thrust_n)
        x, _, _ = paper_step(x, dt_s, thrust_n, wrench[1:4].copy(), plant_max_torque_nm, packed_plant,
                              ground_contact)
        now_i += 1
        if now_i >= n_grid:
            code = BAIL
            break
        now = grid_s[now_i]
        _truth_of(x, truth)
        if not math.isfinite(truth[0] + truth[1] + truth[2] + truth[6] + truth[7] + truth[8] + truth[9]):
            code = BAIL  # diverged: the Python flight names it
            break
        # -- Estimator.update
        hist_head = (hist_head + 1) % cap
        hist_i[hist_head] = now_i
        hist_state[hist_head] = truth
        hist_count = min(hist_count + 1, cap)
        sample_ready = True
        if interval_s > 0.0 and now < next_s - 1e-9:
            sample_ready = False
        else:
            if interval_s > 0.0:
                next_s += interval_s
                if next_s <= now:
                    next_s = now + interval_s
            oldest = (hist_head - hist_count + 1) % cap
            sample_i = hist_i[oldest]
            if noisy:
                if noise_i >= noise_rows.shape[0]:
                    code = BAIL
                    break
                s = hist_state[oldest]
                noisy_out = add_sensor_noise(s[0:3].copy(), s[3:6].copy(), s[6:10].copy(), s[10:13].copy(), np.zeros(3),
                                       noise_rows[noise_i], noise_stds)
                noise_i += 1
                sample[:] = noisy_out[0:13]
            else:
                sample[:] = hist_state[oldest]
        if ground_contact and x[2] <= 1e-9:  # on the ground: the land detector's business
            code = BAIL
            break
    stats[_NOW] = now
    return code


def _grid_index(time_s: float, grid_s: np.ndarray, dt_s: float) -> int:
    """The grid index of a vehicle time (−1 when it is not on the grid)."""
    i = round(time_s / dt_s)
    return i if 0 <= i < grid_s.size and grid_s[i] == time_s else -1


def _kind_of(controller: Any) -> tuple[int, bool] | None:
    """The controller kind the compiled loop flies (its kernel state: ``CompiledController.kernel_state``) and
    whether it learns; None for any other controller."""
    if type(controller) is NeuroAdaptiveBackstepping:
        return LAW, True
    if type(controller) is FrozenNetworks:
        return LAW, False
    if type(controller) is Se3Controller:
        return SE3, False
    return None


def applies(controller: Any, vehicle: Vehicle, cfg: ServiceConfig) -> bool:
    """The engaged phase of this flight can be the compiled loop (see the module docstring)."""
    return (_kind_of(controller) is not None and cfg.output == "torque" and isinstance(vehicle.plant, PaperPlant)
            and vehicle.loops.geometry is None and vehicle.armed and vehicle.mode is Mode.OFFBOARD
            and not vehicle.landed and not vehicle.plant.on_ground() and isinstance(vehicle.setpoint, ActuatorSetpoint))


def fly_engaged(controller: Any, reference: Reference, vehicle: Vehicle, cfg: ServiceConfig,
                pending: list[tuple[float, int, Any]], *, engaged_s: float, end_s: float, latency_s: float,
                max_error_m: float) -> tuple[int, dict[str, Any]] | None:
    """Fly the engaged phase compiled; ``(code, outcome)`` or None when it bailed (the controller restored).

    ``vehicle`` is at the engagement (OFFBOARD just accepted), ``pending`` the uplink's queue (due time, order,
    message). ``outcome`` holds ``sum_sq``, ``max_abs``, ``max_norm``, ``max_tilt_rad``, ``n``, ``saturated_s``,
    ``steps``, ``controller_errors``, ``flown_s`` and, for ``BEYOND_BOUND``, ``t_ref`` (the sample's time).
    """
    kind_of = _kind_of(controller)
    assert kind_of is not None
    kind, learn = kind_of
    ctl: CompiledController = controller
    plant = vehicle.plant
    assert isinstance(plant, PaperPlant)
    dt = vehicle.dt_s
    n_end = vehicle.step_count + math.ceil((end_s - vehicle.time_s) / dt) + 2
    grid = np.array([round(i * dt, 12) for i in range(n_end + 1)])
    grid[0] = 0.0
    now_i = _grid_index(vehicle.time_s, grid, dt)
    t0 = float(reference.t0_s)
    est = vehicle.estimator
    history = est.history
    hist_idx = [_grid_index(t, grid, dt) for t, _ in history]
    sample_i = _grid_index(est.sample_time_s, grid, dt)
    if now_i < 0 or sample_i < 0 or min(hist_idx) < 0 or vehicle.step_count != now_i:
        return None
    ref_table = np.ascontiguousarray(reference.sample_many(t0 + (grid - engaged_s)), dtype=float)
    cap = est.history_capacity
    hist_i = np.zeros(cap, dtype=np.int64)
    hist_state = np.zeros((cap, 13))
    for j, (i, (_, s)) in enumerate(zip(hist_idx, history, strict=True)):
        hist_i[j] = i
        hist_state[j] = np.concatenate([s.position_ned_m, s.velocity_ned_m_s, s.q_ned_frd, s.omega_frd_rad_s])
    e = est.sample
    sample = np.concatenate([e.position_ned_m, e.velocity_ned_m_s, e.q_ned_frd, e.omega_frd_rad_s]).astype(float)
    sensors = est.sensors
    noisy = sensors.active
    n_rows = (n_end - now_i + 2) if noisy else 0
    noise_rows = np.array([sensors.next_draws().copy() for _ in range(n_rows)]).reshape(n_rows, 15)
    p = vehicle.params
    tau_scale = np.array([p["SIM_TAU_MAX_R"], p["SIM_TAU_MAX_P"], p["SIM_TAU_MAX_Y"]], dtype=float)
    queue_due = np.zeros(len(pending) + n_end - now_i + 2)
    queue_wrench = np.zeros((queue_due.size, 4))
    for j, (due, _, msg) in enumerate(sorted(pending, key=lambda item: item[:2])):
        sp = decode_actuator_target(msg, plant.limits.max_thrust_n, p["SIM_THR_MAX_N"], tau_scale) \
            if msg.get_type() == "SET_ACTUATOR_CONTROL_TARGET" else None
        if not isinstance(sp, ActuatorSetpoint):
            return None
        queue_due[j] = due
        queue_wrench[j] = (sp.thrust_n, *sp.torque_frd_nm)
    current = vehicle.setpoint
    assert isinstance(current, ActuatorSetpoint)
    wrench = np.array([current.thrust_n, *current.torque_frd_nm], dtype=float)
    truth = np.concatenate([vehicle.truth.position_ned_m, vehicle.truth.velocity_ned_m_s, vehicle.truth.q_ned_frd,
                            vehicle.truth.omega_frd_rad_s]).astype(float)
    state = ctl.kernel_state()
    if kind == LAW:
        law_arrays = state.arrays
        se3_arrays: tuple[np.ndarray, ...] = (np.zeros(3), np.zeros(3), np.zeros(3), np.zeros((5, 3)), np.zeros(4),
                                              np.zeros(3), np.zeros(1))
    else:
        law_arrays = (np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1))
        se3_arrays = state.arrays
    saved = ([a.copy() for a in state.written], state.t_prev_s, state.after_failure, ctl.freeze_learning)
    clock = np.array([0.0 if state.t_prev_s is None else 1.0, 0.0 if state.t_prev_s is None else state.t_prev_s,
                      1.0 if state.after_failure else 0.0])
    sum_sq, max_abs, stats = np.zeros(3), np.zeros(3), np.zeros(STATS_SIZE)
    v = cfg.vehicle
    code = _engaged_torque_flight(
        grid, ref_table, now_i, end_s, t0, engaged_s, plant.x.copy(), pack_paper_params(plant.params),
        float(plant.limits.max_thrust_n), np.asarray(plant.limits.max_torque_nm, dtype=float), plant.ground_contact,
        dt, truth, hist_i, hist_state, len(history) - 1, len(history), sample, sample_i,
        bool(vehicle.state_sample_ready), float(est.next_sample_s), float(est.interval_s), noise_rows,
        np.asarray(sensors.stds, dtype=float), noisy, queue_due, queue_wrench, 0, len(pending), wrench,
        float(vehicle.last_setpoint_s), float(p["COM_OF_LOSS_T"]), float(latency_s), float(p["SIM_THR_MAX_N"]),
        tau_scale, kind, learn, *law_arrays, *se3_arrays, clock,
        np.asarray(v.max_torque_nm, dtype=float), float(v.max_thrust_n), float(cfg.thrust_min),
        float(cfg.thrust_max), float(level_hover_torque(cfg).thrust), 1.0 / cfg.max_rate_hz,
        float(cfg.failsafe_after_s), float(max_error_m), sum_sq, max_abs, stats)
    if code == BAIL:
        for array, copy in zip(state.written, saved[0], strict=True):
            array[:] = copy
        ctl.set_clock(saved[1], saved[2])
        ctl.freeze_learning = saved[3]
        return None
    ctl.set_clock(float(clock[1]) if clock[0] != 0.0 else None, bool(clock[2] != 0.0))
    ctl.freeze_learning = not learn if kind == LAW else False
    return code, {"sum_sq": sum_sq, "max_abs": max_abs, "max_norm": float(stats[_MAX_NORM]),
                  "max_tilt_rad": float(stats[_MAX_TILT]), "n": int(stats[_COUNT]),
                  "saturated_s": float(stats[_SATURATED_S]), "steps": int(stats[_STEPS]),
                  "controller_errors": int(stats[_CONTROLLER_ERRORS]), "flown_s": float(stats[_NOW]) - engaged_s,
                  "t_ref": float(stats[_T_REF])}
