"""Closed-loop simulation of the law on the paper's plant: the offline replication's compiled core.

The closed-loop state is ``(x (12), z (state_size(L)))`` — plant then controller, the listing's layout without its
constant V — integrated with the project's RK4 on a given time grid.

Any reference (``offboard.references``) flies here: ``reference_table(reference, t_grid)`` samples it once, with
``sample_many``, at every time the RK4 stages evaluate the law (each grid time and each step's midpoint), and the
compiled loop reads that table: row ``2i`` is ``t_grid[i]``, row ``2i + 1`` the midpoint of step ``i → i + 1``.
:func:`run_replication` flies a whole scenario (``offboard.config.ScenarioConfig``) so.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from offboard._jit import njit
from offboard.config import ScenarioConfig
from offboard.control.law import (
    MEMORY_SIZE,
    OUT_TAU,
    OUT_U,
    OUTPUT_SIZE,
    STATUS_NO_UPWARD_FORCE,
    STATUS_NOT_FINITE,
    STATUS_OK,
    LawParams,
    evaluate,
    initialize_filter,
    state_size,
    uses_backward_difference,
)
from offboard.dynamics.paper_plant import STATE_SIZE, PaperPlantParams, plant_derivative
from offboard.dynamics.rk4 import RK4_STAGES, rk4_combine, rk4_stage_state, rk4_stage_time
from offboard.references.base import SAMPLE_SIZE, SAMPLE_YAW, Reference
from offboard.references.segment import min_jerk_sample


def reference_times(t_grid: np.ndarray) -> np.ndarray:
    """(2N − 1,): the grid times interleaved with each step's RK4 midpoint ``t + h/2`` (as the stages compute it)."""
    h = t_grid[1:] - t_grid[:-1]
    times = np.empty(2 * t_grid.size - 1)
    times[0::2] = t_grid
    times[1::2] = t_grid[:-1] + 0.5 * h
    return times


def reference_table(reference: Reference, t_grid: np.ndarray) -> np.ndarray:
    """``reference`` sampled at ``reference_times(t_grid)``: (2N − 1, SAMPLE_SIZE), the table ``simulate`` and
    ``controls_on_grid`` read."""
    return np.ascontiguousarray(reference.sample_many(reference_times(t_grid)), dtype=float)


@njit(cache=True)
def closed_loop_derivative(t: float, xz: np.ndarray, params: tuple) -> np.ndarray:
    """``d/dt (x, z)`` of plant + law along a minimum-jerk segment: ``params = (plant, law, segment (9,) packed
    as ``MinimumJerk.packed``, memory, status (2,))`` (for linearizations about a hover or Section V's segment;
    ``closed_loop_derivative_at`` takes any reference's row)."""
    plant, law, segment, memory, status = params
    ref = np.zeros(SAMPLE_SIZE)
    ref[:12] = min_jerk_sample(segment, t)
    ref[SAMPLE_YAW] = segment[8]
    return closed_loop_derivative_at(t, xz, ref, (plant, law, memory, status))


@njit(cache=True)
def closed_loop_derivative_at(t: float, xz: np.ndarray, ref: np.ndarray, params: tuple) -> np.ndarray:
    """``d/dt (x, z)`` of plant + law at time ``t`` with the reference ``ref`` at ``t`` (a (14,) row of
    ``sample_many``). ``params = (plant, law, memory, status (2,))``.

    A failed law evaluation (degenerate force, non-finite value) is recorded in ``status[0]`` and yields a zero
    derivative; the caller stops at the end of that step.
    """
    plant, law, memory, status = params
    x = xz[:STATE_SIZE]
    z = xz[STATE_SIZE:]
    out = np.empty(OUTPUT_SIZE)
    xz_dot = np.zeros(xz.shape[0])
    z_dot = np.empty(z.shape[0])
    s = evaluate(t, x, ref, ref[SAMPLE_YAW], z, memory, law, out, z_dot, True)
    if s != STATUS_OK:
        if status[0] == STATUS_OK:
            status[0] = s
            status[1] = t
        return xz_dot
    xz_dot[:STATE_SIZE] = plant_derivative(x, out[OUT_U], out[OUT_TAU : OUT_TAU + 3], plant)
    xz_dot[STATE_SIZE:] = z_dot
    return xz_dot


@njit(cache=True)
def simulate(
    t_grid: np.ndarray, xz0: np.ndarray, plant: PaperPlantParams, law: LawParams, ref_table: np.ndarray,
    status: np.ndarray,
) -> tuple[np.ndarray, int]:
    """Integrate ``closed_loop_derivative_at`` on ``t_grid`` with RK4; returns ``(XZ (N, n), steps_done)``.

    ``ref_table`` is ``reference_table(reference, t_grid)`` (or its first ``2N − 1`` rows for a shorter grid).


    With the listing's backward difference (faithful mode, or paper mode's ``backward_difference`` rate source) the
    derivative is first called once at ``(t0, xz0)`` — the File Exchange ``ode4``'s size check — because the
    listing's derivative keeps state between calls. Otherwise the command filter starts
    at rest on the initial command. Integration stops after the first step whose state is not finite or whose
    law evaluation failed (``status = (code, t)``).
    """
    n_t = t_grid.shape[0]
    XZ = np.full((n_t, xz0.shape[0]), np.nan)
    memory = np.zeros(MEMORY_SIZE)
    xz = xz0.copy()
    params = (plant, law, memory, status)
    if uses_backward_difference(law):
        closed_loop_derivative_at(t_grid[0], xz, ref_table[0], params)
    else:
        s = initialize_filter(t_grid[0], xz[:STATE_SIZE], ref_table[0], ref_table[0, SAMPLE_YAW],
                              xz[STATE_SIZE:], law)
        if s != STATUS_OK:
            status[0] = s
            status[1] = t_grid[0]
            XZ[0] = xz
            return XZ, 0
    XZ[0] = xz
    for i in range(1, n_t):
        h = t_grid[i] - t_grid[i - 1]
        t = t_grid[i - 1]
        k = np.empty((RK4_STAGES, xz.size))
        for s in range(RK4_STAGES):
            ts = t_grid[i] if s == RK4_STAGES - 1 else rk4_stage_time(t, h, s)  # the grid's own end time
            row = 2 * i if s == RK4_STAGES - 1 else 2 * (i - 1) + (0 if s == 0 else 1)
            k[s] = closed_loop_derivative_at(ts, rk4_stage_state(xz, h, k[s - 1], s), ref_table[row], params)
        xz = rk4_combine(xz, h, k[0], k[1], k[2], k[3])
        XZ[i] = xz
        finite = True
        for v in xz:
            if not math.isfinite(v):
                finite = False
                break
        if not finite and status[0] == STATUS_OK:
            status[0] = STATUS_NOT_FINITE
            status[1] = t_grid[i]
        if status[0] != STATUS_OK:
            return XZ, i
    return XZ, n_t - 1


@njit(cache=True)
def controls_on_grid(
    t_grid: np.ndarray, XZ: np.ndarray, n_valid: int, law: LawParams, ref_table: np.ndarray
) -> np.ndarray:
    """The law re-evaluated on the output grid, as the listing's main script does (``calculateControl``).

    Returns (N, OUTPUT_SIZE). With the backward difference, its memory starts from zero at ``t0``, so ė2
    is the difference over one output step (the first row uses ė2 = 0).
    """
    n_t = t_grid.shape[0]
    outputs = np.full((n_t, OUTPUT_SIZE), np.nan)
    memory = np.zeros(MEMORY_SIZE)
    z_dot = np.empty(XZ.shape[1] - STATE_SIZE)
    out = np.empty(OUTPUT_SIZE)
    for i in range(min(n_valid + 1, n_t)):
        x = XZ[i, :STATE_SIZE]
        z = XZ[i, STATE_SIZE:].copy()
        ref = ref_table[2 * i]
        evaluate(t_grid[i], x, ref, ref[SAMPLE_YAW], z, memory, law, out, z_dot, True)
        outputs[i] = out
    return outputs


STATUS_TEXT = {STATUS_NO_UPWARD_FORCE: "desired force with no upward component (inverse kinematics degenerate)",
               STATUS_NOT_FINITE: "state or command became non-finite (diverged)"}


@dataclass(frozen=True)
class ReplicationResult:
    """Histories on the output grid (rows past a failure are NaN).

    Attributes
    ----------
    t_s : ndarray (N,)
    state : ndarray (N, 12 + state_size(L))
        Plant state then controller state (``offboard.simulation``).
    outputs : ndarray (N, OUTPUT_SIZE)
        The law re-evaluated on the grid (``offboard.control.law`` ``OUT_*`` columns).
    desired_m : ndarray (N, 3)
    steps_done : int
    failure : str | None
        Why the run stopped early, with the time, or None.
    wall_s : float
        Wall time of the simulation proper (integration + control recomputation), s.
    """

    t_s: np.ndarray
    state: np.ndarray
    outputs: np.ndarray
    desired_m: np.ndarray
    steps_done: int
    failure: str | None
    failure_t_s: float | None
    wall_s: float

    def table(self) -> np.ndarray:
        """(N, 17) array in ``TRAJECTORY_COLUMNS`` order."""
        return np.column_stack([
            self.t_s, self.state[:, 0:9], self.desired_m, self.outputs[:, OUT_U], self.outputs[:, OUT_TAU:OUT_TAU + 3]
        ])


def run_replication(cfg: ScenarioConfig) -> ReplicationResult:
    """Simulate ``cfg`` (plant, law and reference) over its grid; compiled, a fraction of a second for 60 s.

    The reference (any ``offboard.references`` reference) is sampled once on the RK4 stage times
    (``offboard.simulation.reference_table``); ``wall_s`` includes that sampling."""
    t_grid = cfg.time_grid()
    xz0 = np.zeros(STATE_SIZE + state_size(cfg.hidden_units))
    xz0[:STATE_SIZE] = cfg.initial_state
    status = np.zeros(2)
    # compile (or load from Numba's cache) outside the timed section
    warm_table = reference_table(cfg.reference, t_grid[:2])
    warm, warm_done = simulate(t_grid[:2], xz0, cfg.plant, cfg.law, warm_table, np.zeros(2))
    controls_on_grid(t_grid[:2], warm, warm_done, cfg.law, warm_table)
    start = time.perf_counter()
    table = reference_table(cfg.reference, t_grid)
    XZ, n_done = simulate(t_grid, xz0, cfg.plant, cfg.law, table, status)
    outputs = controls_on_grid(t_grid, XZ, n_done, cfg.law, table)
    wall = time.perf_counter() - start
    desired = table[0::2, 0:3].copy()
    code = int(status[0])
    failure = None if code == STATUS_OK else f"{STATUS_TEXT.get(code, 'failed')} at t = {status[1]:.3f} s"
    return ReplicationResult(t_grid, XZ, outputs, desired, n_done, failure,
                             None if code == STATUS_OK else float(status[1]), wall)
