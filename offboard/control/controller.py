"""``NeuroAdaptiveBackstepping``: the paper's controller as a class a user calls from any simulation loop.

Example
-------
>>> from offboard.config import load_config
>>> from offboard.control.controller import NeuroAdaptiveBackstepping
>>> from offboard.control.types import VehicleState
>>> cfg = load_config("configs/paper.yaml")
>>> ctrl = NeuroAdaptiveBackstepping.from_config(cfg)
>>> cmd = ctrl.update(0.0, VehicleState.from_array(cfg.initial_state))
>>> round(cmd.thrust_n, 2)   # hover thrust m g at rest
9.81

Each ``update(t_s, state)`` advances the controller's own states (∫r1, ∫r2, Ŵ1, Ŵ2 and, with the command filter,
η_c) from the previous call's time with a zero-order hold, then evaluates the law (see
``offboard.control.law.controller_step``). Times must not decrease; the first call only initializes.

Clock after an error: an update that raises leaves every controller state as it was, and the next successful
update advances by zero (dt = 0: no integration, no learning) and restarts the zero-order hold from its own
time. The controller never integrates across an interval whose command it did not produce.

Anti-windup: ``set_output_saturation`` tells the controller that the command of its last update could not be
applied in full; the integrals along the saturated axes and both networks then hold over the next interval.

Before flying a law on a vehicle, ``check_flyable(law, reference)`` refuses combinations that only make sense
offline (the listing's ``faithful`` mode with a desired yaw).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from offboard._jit import njit
from offboard.control.law import (
    MEM_T_OLD,
    MEMORY_SIZE,
    MODE_FAITHFUL,
    MODE_PAPER,
    MODES,
    OUT_E1,
    OUT_E2,
    OUT_ETA_D,
    OUT_ETA_D_RATE,
    OUT_FORCE,
    OUT_R1,
    OUT_R2,
    OUT_TAU,
    OUT_U,
    OUT_W1_NORM,
    OUT_W2_NORM,
    OUTPUT_SIZE,
    RATE_COMMAND_FILTER,
    STATUS_NO_UPWARD_FORCE,
    STATUS_OK,
    LawParams,
    controller_step,
    initialize_filter,
    law_offsets,
    state_size,
)
from offboard.control.types import Command, KernelState, VehicleState
from offboard.frames import body_rates_from_paper_rates, body_torque_from_generalized, quat_from_paper_angles
from offboard.references.base import SAMPLE_SIZE, SAMPLE_YAW, Reference
from offboard.references.compiled import ROW_OFFSET, reference_program, row_program, sample_program


class DegenerateDemandError(ValueError):
    """The desired force has no upward component: eq. (5) cannot produce it (inverse kinematics undefined)."""


class NonFiniteError(ValueError):
    """A NaN or Inf in the state given to the controller, or produced by it."""


EXTRA_Q = 0  # 4
EXTRA_TAU_BODY = 4  # 3
EXTRA_RATES = 7  # 3
EXTRA_SIZE = 10


STATUS_STATE_NOT_FINITE = -1

SATURATION_SIZE = 6  # force axes (north, east, up), then torque axes (ψ, θ, φ)


# The law's parameters and the controller's arrays, each packed into one float64 array for the compiled update:
# a call unboxes two arrays instead of the 25 fields of ``LawParams`` and six arrays (on a sample arriving to cold
# caches, unboxing ``LawParams`` alone costs tens of microseconds).
_PARAM_FIELDS = len(LawParams._fields)
_PARAM_HEADER = 3 * _PARAM_FIELDS  # per field: offset of its data, rows, columns (0, 0 for a scalar)


def pack_law(law: LawParams) -> np.ndarray:
    """``law`` as one float64 array (what :func:`unpack_law` reads back inside compiled code).

    Per field, in ``LawParams`` order, the header holds the offset of its data and its shape (rows, columns; 0, 0
    for a scalar); matrices follow in row-major order, each scalar as one float (modes and flags as 0/1 codes).
    """
    header: list[float] = []
    data: list[np.ndarray] = []
    offset = _PARAM_HEADER
    for name in LawParams._fields:
        value = getattr(law, name)
        if isinstance(value, np.ndarray):
            m = np.asarray(value, dtype=np.float64)
            if m.ndim != 2:
                raise ValueError(f"law parameter {name} must be a matrix, got shape {m.shape}")
            header += [offset, m.shape[0], m.shape[1]]
            data.append(m.reshape(-1))
            offset += m.size
        else:
            header += [offset, 0, 0]
            data.append(np.array([float(value)]))
            offset += 1
    return np.concatenate([np.array(header, dtype=np.float64), *data])


@njit(cache=True)
def _matrix(packed: np.ndarray, field: int) -> np.ndarray:
    o, rows, cols = int(packed[3 * field]), int(packed[3 * field + 1]), int(packed[3 * field + 2])
    return packed[o : o + rows * cols].reshape((rows, cols))


@njit(cache=True)
def _scalar(packed: np.ndarray, field: int) -> float:
    return packed[int(packed[3 * field])]


@njit(cache=True)
def unpack_law(packed: np.ndarray) -> LawParams:
    """The ``LawParams`` of :func:`pack_law`'s array (its matrices are views of ``packed``)."""
    return LawParams(
        _scalar(packed, 0), _scalar(packed, 1), _matrix(packed, 2), _matrix(packed, 3), _matrix(packed, 4),
        _matrix(packed, 5), _matrix(packed, 6), _matrix(packed, 7), _matrix(packed, 8), _matrix(packed, 9),
        _scalar(packed, 10), _matrix(packed, 11), _matrix(packed, 12), int(_scalar(packed, 13)),
        int(_scalar(packed, 14)), _scalar(packed, 15), _scalar(packed, 16), _scalar(packed, 17), _scalar(packed, 18),
        _scalar(packed, 19), _scalar(packed, 20), _scalar(packed, 21) != 0.0, _scalar(packed, 22),
        _scalar(packed, 23), _scalar(packed, 24),
    )


def work_layout(hidden_units: int) -> tuple[int, int, int, int, int, int, int]:
    """Offsets in the controller's work array of z, ż, memory, saturation flags, out and extra, and its size.

    ``out`` and ``extra`` are adjacent, so one copy takes a command's outputs."""
    n = state_size(hidden_units)
    o_z_dot = n
    o_memory = o_z_dot + n
    o_saturated = o_memory + MEMORY_SIZE
    o_out = o_saturated + SATURATION_SIZE
    o_extra = o_out + OUTPUT_SIZE
    return 0, o_z_dot, o_memory, o_saturated, o_out, o_extra, o_extra + EXTRA_SIZE


@njit(cache=True)
def packed_step(t: float, dt: float, learn: bool, x: np.ndarray, ref: np.ndarray, packed_law: np.ndarray,
          work: np.ndarray) -> int:
    """One update (see ``_advance_and_evaluate``) on the packed law (:func:`pack_law`) and the controller's work
    array (:func:`work_layout`); the saturation flags are cleared whatever the outcome.

    ``ref`` is the reference at ``t``: one (14,) row of ``Reference.sample_many`` (ψ_d at 12, ψ̇_d at 13)."""
    p = unpack_law(packed_law)
    n = 18 + 6 * p.v1.shape[1]  # state_size
    o_memory = 2 * n
    o_saturated = o_memory + MEMORY_SIZE
    o_out = o_saturated + SATURATION_SIZE
    o_extra = o_out + OUTPUT_SIZE
    saturated = work[o_saturated:o_out]
    status = _advance_and_evaluate(t, dt, x, ref, work[0:n], work[n:o_memory], work[o_memory:o_saturated], p, learn,
                                   saturated, work[o_out:o_extra], work[o_extra : o_extra + EXTRA_SIZE])
    for i in range(saturated.shape[0]):
        saturated[i] = 0.0
    return status


@njit(cache=True)
def _advance_and_evaluate(
    t: float, dt: float, x: np.ndarray, ref: np.ndarray, z: np.ndarray, z_dot: np.ndarray,
    memory: np.ndarray, p: LawParams, learn: bool, saturated: np.ndarray, out: np.ndarray, extra: np.ndarray,
) -> int:
    """Check the state, advance and evaluate; on any failure the controller state is restored."""
    for v in x:
        if not math.isfinite(v):
            return STATUS_STATE_NOT_FINITE
    saved_z, saved_z_dot, saved_memory = z.copy(), z_dot.copy(), memory.copy()
    status = controller_step(t, dt, x, ref, ref[SAMPLE_YAW], z, z_dot, memory, p, learn, saturated, out)
    if status != STATUS_OK:
        z[:] = saved_z
        z_dot[:] = saved_z_dot
        memory[:] = saved_memory
        return status
    eta_d = out[OUT_ETA_D : OUT_ETA_D + 3]
    extra[EXTRA_Q : EXTRA_Q + 4] = quat_from_paper_angles(eta_d)
    extra[EXTRA_TAU_BODY : EXTRA_TAU_BODY + 3] = body_torque_from_generalized(x[6:9], out[OUT_TAU : OUT_TAU + 3])
    extra[EXTRA_RATES : EXTRA_RATES + 3] = body_rates_from_paper_rates(eta_d, out[OUT_ETA_D_RATE : OUT_ETA_D_RATE + 3])
    return STATUS_OK


def check_flyable(law: LawParams, reference: Reference) -> None:
    """Refuse a law and reference that are meant for offline replication only, not for a vehicle.

    ``faithful`` mode keeps the listing's inverse kinematics, which ignores the desired yaw: with ψ_d ≠ 0 its
    attitude setpoint turns the horizontal part of the thrust by ψ_d away from the desired force.

    Parameters
    ----------
    law : LawParams
        The law as it would fly (``ScenarioConfig.law``).
    reference : Reference
        The reference it would follow (ψ_d sampled over its interval).

    Raises
    ------
    ValueError
        With a one-line message naming the problem and what to fly instead.
    """
    if law.mode != MODE_FAITHFUL:
        return
    n = 2001 if reference.tf_s > reference.t0_s else 1
    yaw = reference.sample_many(np.linspace(reference.t0_s, reference.tf_s, n))[:, SAMPLE_YAW]
    worst = float(yaw[np.argmax(np.abs(yaw))])
    if worst != 0.0:
        raise ValueError(
            f"faithful mode ignores the desired yaw (the reference's yaw reaches {worst:g} rad; the listing's "
            "inverse kinematics): fly with mode paper or yaw_rad: 0"
        )


class NeuroAdaptiveBackstepping:
    """The neuro-adaptive backstepping law of the paper, with its two online-tuned networks.

    Parameters
    ----------
    law : LawParams
        Gains, network weights V and mode (see ``offboard.config.load_config``).
    reference : Reference
        Position reference (paper frame) and desired yaw (any ``offboard.references`` reference).

    Attributes
    ----------
    freeze_learning : bool
        When true, Ŵ1 and Ŵ2 stop adapting (the integrals go on). The service sets it on stale or bad state.
    """

    def __init__(self, law: LawParams, reference: Reference) -> None:
        self._law = law
        self._packed_law = pack_law(law)
        self.freeze_learning = False
        self._reference = reference
        o_z, o_z_dot, o_memory, o_saturated, o_out, o_extra, size = work_layout(int(law.v1.shape[1]))
        self._work = np.zeros(size)  # z, ż, memory, saturation flags, out, extra: views below, one compiled argument
        self._z = self._work[o_z:o_z_dot]
        self._z_dot = self._work[o_z_dot:o_memory]
        self._memory = self._work[o_memory:o_saturated]
        self._saturated = self._work[o_saturated:o_out]
        self._out = self._work[o_out:o_extra]
        self._extra = self._work[o_extra:size]
        self._o_out = o_out
        self._t_one = np.zeros(1)  # the update's time as the (1,) array sample_many takes (reused)
        self._program = reference_program(reference)  # the reference compiled, or None: sampled in Python
        self._row_program = row_program()  # a Python sample carried as a program (prepare_compiled_update)
        self._ref_row = np.empty(SAMPLE_SIZE)  # the reference at the update's time (reused)
        self._t_prev: float | None = None
        self._after_failure = False

    @classmethod
    def from_config(cls, cfg: object, mode: str | None = None) -> NeuroAdaptiveBackstepping:
        """From a ``ScenarioConfig`` (``offboard.config.load_config``), optionally overriding its mode.

        Any object with ``law`` (``LawParams``), ``reference`` (a ``Reference``) and, when ``mode`` is given,
        ``with_mode(mode)`` returning such an object will do (this package does not import ``offboard.config``).
        """
        if mode is not None:
            with_mode = getattr(cfg, "with_mode", None)
            if with_mode is None:
                raise TypeError(f"from_config expects a ScenarioConfig; {type(cfg).__name__} has no with_mode")
            cfg = with_mode(mode)
        law, reference = getattr(cfg, "law", None), getattr(cfg, "reference", None)
        if not isinstance(law, LawParams) or not isinstance(reference, Reference):
            raise TypeError(f"from_config expects a ScenarioConfig (law: LawParams, reference: a Reference); "
                            f"got {type(cfg).__name__}")
        return cls(law, reference)

    @property
    def law(self) -> LawParams:
        """The law's parameters (assigning new ones of the same hidden-layer size takes effect at the next update)."""
        return self._law

    @property
    def mass_kg(self) -> float:
        """The mass the law is told (its ``m``), kg: its thrust is ``m`` times the acceleration it wants."""
        return float(self._law.mass_kg)

    @law.setter
    def law(self, law: LawParams) -> None:
        if law.v1.shape[1] != self._law.v1.shape[1]:
            raise ValueError(f"the law has {self._law.v1.shape[1]} hidden units; new parameters have "
                             f"{law.v1.shape[1]}")
        self._packed_law = pack_law(law)
        self._law = law

    @property
    def mode(self) -> str:
        return next(name for name, code in MODES.items() if code == self.law.mode)

    @property
    def reference(self) -> Reference:
        return self._reference

    def set_reference(self, reference: Reference) -> None:
        """Follow ``reference`` from the next update on (the controller's learned state is kept)."""
        self._reference = reference
        self._program = reference_program(reference)

    def _sample_reference(self, t: float) -> np.ndarray:
        """The reference at ``t`` (s): one (SAMPLE_SIZE,) row, by its compiled program when it has one."""
        program = self._program
        if program is not None and sample_program(program, t, self._ref_row):
            return self._ref_row
        t_one = self._t_one
        t_one[0] = t
        return self._reference.sample_many(t_one)[0]

    def reset(self) -> None:
        """Forget everything learned and integrated; the next update initializes again."""
        self._z[:] = 0.0
        self.restart()

    def restart(self) -> None:
        """Start again from the next update, keeping the learned weights Ŵ1, Ŵ2.

        The clock, the integrals ∫r1, ∫r2 (they belong to the interrupted flight), the held derivative, the
        backward-difference memory and the command filter start afresh. For resuming after a link loss or a
        time gap, where integrating across the gap would be wrong but what the networks learned still holds.
        """
        L = int(self.law.v1.shape[1])
        o_w1, o_f = law_offsets(L)[2], law_offsets(L)[4]
        self._z[:o_w1] = 0.0
        self._z[o_f:] = 0.0
        self._z_dot[:] = 0.0
        self._memory[:] = 0.0
        self._saturated[:] = 0.0
        self._t_prev = None
        self._after_failure = False

    def set_integral_force(self, force_paper_n: np.ndarray) -> None:
        """Start the position integral so that its term ``K_i1 ∫r1`` is ``force_paper_n`` (N, paper frame): at a
        state on its reference the law then asks ``m (ζ̈_d + g e3) + force_paper_n``. A bumpless hand-over to the
        law (lift-off: the thrust that lifted the vehicle, the part of the weight it was not told of in the
        integral). With a singular K_i1 the least-squares integral (no integral, no force, on an axis without
        gain). Call before the update that starts from it (after ``restart``, which clears the integrals)."""
        f = np.asarray(force_paper_n, dtype=float).reshape(3)
        if not np.all(np.isfinite(f)):
            raise ValueError(f"the integral's force must be finite, got {f.tolist()}")
        self._z[0:3] = np.linalg.pinv(np.asarray(self.law.k_i1, dtype=float)) @ f

    def set_output_saturation(
        self, force_axes: Sequence[bool] | None = None, torque_axes: Sequence[bool] | None = None
    ) -> None:
        """Report that the command of the last update could not be applied in full (anti-windup).

        Over the interval that follows that command (integrated at the next ``update``), ∫r1 does not integrate
        along the flagged force axes, ∫r2 not along the flagged torque axes, and Ŵ1, Ŵ2 do not learn if any axis
        is flagged. A flagged integral component is held, neither winding up nor unwinding (with the diagonal
        K_i1, K_i2 of the configs, component i of ∫r acts on output axis i only). Each ``update`` clears the
        flags; each call sets all six (``None`` = none saturated on that output).

        Parameters
        ----------
        force_axes : sequence of 3 bool, optional
            Saturated components of the desired force F̂_d, paper frame order (north, east, up): a tilt limit
            flags north and east, a thrust limit the up axis (or all three).
        torque_axes : sequence of 3 bool, optional
            Saturated components of τ, in the law's angle order (ψ, θ, φ).

        Raises
        ------
        ValueError
            An argument that is not ``None`` or three flags.
        """
        no = (False, False, False)
        try:
            north, east, up = no if force_axes is None else force_axes
        except (TypeError, ValueError):
            raise ValueError(f"force_axes must have 3 flags, got {force_axes!r}") from None
        try:
            psi, theta, phi = no if torque_axes is None else torque_axes
        except (TypeError, ValueError):
            raise ValueError(f"torque_axes must have 3 flags, got {torque_axes!r}") from None
        sat = self._saturated  # written in place: the compiled update reads it, and clears it
        sat[0] = 1.0 if north else 0.0
        sat[1] = 1.0 if east else 0.0
        sat[2] = 1.0 if up else 0.0
        sat[3] = 1.0 if psi else 0.0
        sat[4] = 1.0 if theta else 0.0
        sat[5] = 1.0 if phi else 0.0

    @property
    def weights(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of (Ŵ1, Ŵ2), each (L, 3)."""
        L = int(self.law.v1.shape[1])
        _, _, o_w1, o_w2, o_f = law_offsets(L)
        return (self._z[o_w1:o_w2].reshape(3, L).T.copy(), self._z[o_w2:o_f].reshape(3, L).T.copy())

    @property
    def integrals(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of (∫r1 dt, ∫r2 dt), each (3,)."""
        return self._z[0:3].copy(), self._z[3:6].copy()

    def update(self, t_s: float, state: VehicleState | np.ndarray) -> Command:
        """Advance to ``t_s`` (s) and return the command for ``state`` (paper frame).

        Raises
        ------
        NonFiniteError
            NaN/Inf in the state or the time (the controller's own state is left untouched).
        DegenerateDemandError
            The desired force points nowhere up; the controller's state is left as it was before the call.
        ValueError
            Time went backwards, or a state of the wrong shape.

        After any of these, the controller's state is as before the call and the next successful update
        advances by zero (see the module docstring).
        """
        try:
            return self._update(t_s, state)
        except ValueError:
            self._saturated[:] = 0.0
            if self._t_prev is not None:
                self._after_failure = True
            raise

    def _update(self, t_s: float, state: VehicleState | np.ndarray) -> Command:
        if type(state) is np.ndarray and state.dtype == np.float64:  # the service's packed state: no conversion
            x = state
        else:
            x = state.as_array() if isinstance(state, VehicleState) else np.asarray(state, dtype=float)
        t = float(t_s)
        if x.shape != (12,):
            raise ValueError(f"state must have 12 elements, got shape {x.shape}")
        if not math.isfinite(t):
            raise NonFiniteError(f"non-finite time {t_s}: controller state kept, no command")
        ref = self._sample_reference(t)
        if self._t_prev is None:
            dt = 0.0
            self._memory[MEM_T_OLD] = t
            if self.law.mode == MODE_PAPER and self.law.rate_source == RATE_COMMAND_FILTER:
                status = initialize_filter(t, x, ref, ref[SAMPLE_YAW], self._z, self.law)
                self._raise_for(status, t)
        else:
            dt = t - self._t_prev
            if dt < 0.0:
                raise ValueError(f"time went backwards: {t:.6f} s after {self._t_prev:.6f} s")
            if self._after_failure:
                dt = 0.0  # the interval since the last good update had no command of ours: integrate nothing
        status = packed_step(t, dt, not self.freeze_learning, x, ref, self._packed_law, self._work)
        if status != STATUS_OK:
            self._raise_for(status, t)
        return self.finish_compiled_update(t)

    def prepare_compiled_update(self, t_s: float) -> tuple[float, bool, np.ndarray, np.ndarray, np.ndarray] | None:
        """What a caller running the compiled update itself needs for an update at ``t_s`` (s), as ``update``
        would pass it: ``(dt, learn, reference program, packed law, work array)``; None when this update must go
        through ``update`` (the first one, which initializes; a time that is not finite or goes backwards).

        The program is the reference's (``offboard.references.compiled.reference_program``: the caller samples
        it at ``t_s`` with ``sample_program``), or, for a reference without one, a row program carrying its sample
        at ``t_s``. Nothing changes until :meth:`finish_compiled_update`, called after the compiled update
        succeeded."""
        t = float(t_s)
        if self._t_prev is None or not math.isfinite(t) or t < self._t_prev:
            return None
        program = self._program
        if program is None:
            program = self._row_program
            t_one = self._t_one
            t_one[0] = t
            program[ROW_OFFSET:ROW_OFFSET + SAMPLE_SIZE] = self._reference.sample_many(t_one)[0]
        dt = 0.0 if self._after_failure else t - self._t_prev
        return dt, not self.freeze_learning, program, self._packed_law, self._work

    def finish_compiled_update(self, t_s: float) -> Command:
        """After a successful compiled update at ``t_s`` (s) on this controller's arrays: the clock advanced and
        the command, as ``update`` returns it."""
        t = float(t_s)
        self._t_prev = t
        self._after_failure = False
        o = self._work[self._o_out : self._o_out + OUTPUT_SIZE + EXTRA_SIZE].copy()  # out, then extra
        e = OUTPUT_SIZE
        return Command(  # positional, in the field order (one tuple built, no keyword matching)
            t,
            o.item(OUT_U),
            o[OUT_TAU : OUT_TAU + 3],
            o[e + EXTRA_TAU_BODY : e + EXTRA_TAU_BODY + 3],
            o[e + EXTRA_Q : e + EXTRA_Q + 4],
            o[OUT_ETA_D : OUT_ETA_D + 3],
            o[OUT_FORCE : OUT_FORCE + 3],
            o[OUT_E1 : OUT_E1 + 3],
            o[OUT_R1 : OUT_R1 + 3],
            o[OUT_R2 : OUT_R2 + 3],
            o[OUT_E2 : OUT_E2 + 3],
            o.item(OUT_W1_NORM),
            o.item(OUT_W2_NORM),
            o[OUT_ETA_D_RATE : OUT_ETA_D_RATE + 3],
            o[e + EXTRA_RATES : e + EXTRA_RATES + 3],
        )

    def kernel_state(self) -> KernelState:
        """The law's state as :func:`packed_step` takes it: ``(packed law, work, z, memory, saturation flags)``, the
        work array written (z, memory and the flags are views of it), and the clock."""
        return KernelState((self._packed_law, self._work, self._z, self._memory, self._saturated), (self._work,),
                           self._t_prev, self._after_failure)

    def set_clock(self, t_prev_s: float | None, after_failure: bool) -> None:
        """Take the clock a compiled loop left (``offboard.control.types.KernelState``)."""
        self._t_prev = None if t_prev_s is None else float(t_prev_s)
        self._after_failure = bool(after_failure)

    def _raise_for(self, status: int, t: float) -> None:
        if status == STATUS_OK:
            return
        if status == STATUS_STATE_NOT_FINITE:
            raise NonFiniteError(f"non-finite state at t={t:.3f} s: controller state kept, no command")
        if status == STATUS_NO_UPWARD_FORCE:
            f = self._out[OUT_FORCE : OUT_FORCE + 3]
            raise DegenerateDemandError(
                f"desired force ({f[0]:.3g}, {f[1]:.3g}, {f[2]:.3g}) N at t={t:.3f} s has no upward component "
                f"(> {self.law.min_vertical_force_n:g} N): eq. (5) cannot produce it"
            )
        raise NonFiniteError(f"the law produced a non-finite command at t={t:.3f} s")


__all__ = [
    "MODE_FAITHFUL",
    "MODE_PAPER",
    "DegenerateDemandError",
    "NeuroAdaptiveBackstepping",
    "NonFiniteError",
    "check_flyable",
]
