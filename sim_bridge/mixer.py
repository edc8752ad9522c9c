"""A quad-X control allocator as PX4's ``control_allocator`` (multirotor, airmode off) and the motors' thrust curve.

Geometry and normalization follow PX4's ``ActuatorEffectivenessMultirotor`` and
``ControlAllocationPseudoInverse``: the effectiveness matrix ``E`` (body torque and thrust per unit motor thrust)
is pseudo-inverted, roll and pitch columns scaled by the same factor so that a unit roll or pitch command moves
each motor by ``1/sqrt(2)``, yaw by its largest entry, thrust so that a collective command ``T`` puts every motor
at ``T``. Allocation is PX4's ``ControlAllocationSequentialDesaturation::mixAirmodeDisabled``: mix roll, pitch and
thrust; lower the thrust (never raise it) to bring saturated motors back into ``[0, 1]``; reduce roll, then pitch;
then add yaw, which may use 15 % beyond the top and is reduced to fit, and lower the thrust again. Each
desaturation takes PX4's two passes (the second with half the gain). Motor commands are finally clipped to
``[0, 1]``.

Thrust curve: a motor's thrust as a fraction of its maximum is ``(1 - f) u + f u²`` for the command ``u``
(PX4's THR_MDL_FAC model); PX4 inverts its parameter's curve before the output, so the vehicle flies linear in
thrust when its THR_MDL_FAC equals the motors' true factor.

Motor numbering and signs (FRD body axes, positions in m): 0 front right, 1 rear left (both spinning
counter-clockwise seen from above), 2 front left, 3 rear right (clockwise); a CCW rotor's reaction torque is
along +z_frd (yaw right). Roll torque of motor i is ``-y_i T_i``, pitch ``x_i T_i``, yaw ``s_i k_m T_i``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from offboard._jit import njit
from offboard.mat3 import mv

MINIMUM_YAW_MARGIN = 0.15  # PX4: yaw may push a motor this far (fraction of the range) above its maximum


@dataclass(frozen=True)
class QuadXGeometry:
    """The airframe as the allocator and the plant see it.

    ``arm_m``: distance of each rotor from the centre (rotors at ±45°); ``moment_ratio_m``: yaw torque per unit
    thrust (PX4's CA_ROTOR_KM); ``max_thrust_n``: all four motors at full command.
    """

    arm_m: float
    moment_ratio_m: float
    max_thrust_n: float

    def rotor_positions_frd_m(self) -> np.ndarray:
        a = self.arm_m / math.sqrt(2.0)
        return np.array([[a, a], [-a, -a], [a, -a], [-a, a]])

    def spin_signs(self) -> np.ndarray:
        """+1 for a counter-clockwise rotor (its reaction torque yaws the body right, +z_frd)."""
        return np.array([1.0, 1.0, -1.0, -1.0])

    def effectiveness(self) -> np.ndarray:
        """``E`` (4×4): rows roll, pitch, yaw torque (N·m) and collective thrust (N) per motor command at full
        thrust (each column is one motor at its maximum, ``max_thrust_n / 4``)."""
        t_max = self.max_thrust_n / 4.0
        p = self.rotor_positions_frd_m()
        e = np.empty((4, 4))
        e[0] = -p[:, 1] * t_max
        e[1] = p[:, 0] * t_max
        e[2] = self.spin_signs() * self.moment_ratio_m * t_max
        e[3] = t_max
        return e


def normalized_mix(effectiveness: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(mix, unit_wrench)``: PX4's normalized allocation matrix (4 motors × roll, pitch, yaw, thrust) and the
    body wrench (N·m, N·m, N·m, N) that a unit command on each axis produces with unsaturated linear motors."""
    mix = np.linalg.pinv(effectiveness)
    n = mix.shape[0]
    scale = np.ones(4)
    rp = max(math.sqrt(float(mix[:, 0] @ mix[:, 0]) / (n / 2.0)), math.sqrt(float(mix[:, 1] @ mix[:, 1]) / (n / 2.0)))
    scale[0] = scale[1] = rp
    scale[2] = float(np.max(mix[:, 2]))
    scale[3] = float(np.sum(np.abs(mix[:, 3]))) / n
    mix = mix / scale
    mix[np.abs(mix) < 1e-6] = 0.0
    unit = np.array([effectiveness[k] @ mix[:, k] for k in range(4)])
    return mix, unit


@njit(cache=True)
def _desaturation_gain(vector: np.ndarray, sp: np.ndarray, lo: float, hi: float) -> float:
    k_min = 0.0
    k_max = 0.0
    for i in range(sp.size):
        if abs(vector[i]) < 1e-7:
            continue
        if sp[i] < lo:
            k = (lo - sp[i]) / vector[i]
            k_min = min(k_min, k)
            k_max = max(k_max, k)
        if sp[i] > hi:
            k = (hi - sp[i]) / vector[i]
            k_min = min(k_min, k)
            k_max = max(k_max, k)
    return k_min + k_max


@njit(cache=True)
def _desaturate(sp: np.ndarray, vector: np.ndarray, lo: float, hi: float, increase_only: bool) -> None:
    gain = _desaturation_gain(vector, sp, lo, hi)
    if increase_only and gain < 0.0:
        return
    for i in range(sp.size):
        sp[i] += gain * vector[i]
    gain = 0.5 * _desaturation_gain(vector, sp, lo, hi)
    for i in range(sp.size):
        sp[i] += gain * vector[i]


@njit(cache=True)
def allocate(mix: np.ndarray, control: np.ndarray) -> np.ndarray:
    """Motor thrust fractions in [0, 1] for ``control`` = (roll, pitch, yaw torque normalized, thrust 0..1)."""
    n = mix.shape[0]
    sp = np.empty(n)
    thrust_dir = np.empty(n)
    for i in range(n):
        sp[i] = mix[i, 0] * control[0] + mix[i, 1] * control[1] + mix[i, 3] * control[3]
        thrust_dir[i] = -mix[i, 3]  # the z thrust axis points up: "increase only" along it lowers the thrust
    _desaturate(sp, thrust_dir, 0.0, 1.0, True)
    _desaturate(sp, mix[:, 0].copy(), 0.0, 1.0, False)
    _desaturate(sp, mix[:, 1].copy(), 0.0, 1.0, False)
    for i in range(n):
        sp[i] += mix[i, 2] * control[2]
    _desaturate(sp, mix[:, 2].copy(), 0.0, 1.0 + MINIMUM_YAW_MARGIN, False)
    _desaturate(sp, thrust_dir, 0.0, 1.0, True)
    for i in range(n):
        sp[i] = min(max(sp[i], 0.0), 1.0)
    return sp


@njit(cache=True)
def command_from_thrust(thrust_fraction: float, factor: float) -> float:
    """PX4's output linearization: the command ``u`` with ``(1 - f) u + f u² = thrust_fraction``."""
    if factor <= 0.0:
        return thrust_fraction
    a = 1.0 - factor
    return (-a + math.sqrt(a * a + 4.0 * factor * thrust_fraction)) / (2.0 * factor)


@njit(cache=True)
def thrust_from_command(command: float, factor: float) -> float:
    """The motor's thrust fraction for command ``u``: ``(1 - f) u + f u²``."""
    return (1.0 - factor) * command + factor * command * command


@njit(cache=True)
def motors_to_wrench(mix: np.ndarray, unmix: np.ndarray, effectiveness: np.ndarray, control: np.ndarray,
                     model_factor: float, true_factor: float) -> tuple[np.ndarray, np.ndarray]:
    """``(wrench, unallocated)``: the body wrench (τx, τy, τz N·m, thrust N) the motors produce for ``control``
    (allocated, linearized with the vehicle's THR_MDL_FAC ``model_factor``, through the true curve), and the part
    of the normalized command the allocation could not give (for the rate loop's anti-windup); ``unmix`` is the
    pseudo-inverse of ``mix``."""
    t = allocate(mix, control)
    fractions = np.empty(t.size)
    for i in range(t.size):
        fractions[i] = thrust_from_command(command_from_thrust(t[i], model_factor), true_factor)
    wrench = mv(effectiveness, fractions)
    achieved = mv(unmix, t)
    return wrench, control - achieved
