"""References as flat programs that one compiled function samples: the same rows as ``sample_many``, to the bit.

The control step samples its reference once per update. Through ``sample_many`` that is a chain of Python calls
and small numpy operations (tens of µs for the service's usual join-then-trajectory), while the law itself is one
compiled call. :func:`reference_program` turns a reference made of the common pieces into a float64 array, and
:func:`sample_program` (compiled) evaluates it at one time with the very arithmetic of the Python classes, so a
compiled caller samples its reference without leaving compiled code.

Handled: ``MinimumJerk``, ``PiecewiseQuintic``, ``Circle`` and ``Lemniscate`` with a ``ConstantYaw`` or
``LinearYaw`` profile (``hover``, Section V's segment, joins, waypoints, the closed curves), and any nesting of
``Moved`` and ``Chain`` over them. Anything else (tables, ``TravelYaw``) has no program: :func:`reference_program`
returns None and the caller samples in Python (:func:`row_program` carries such a sample into code that expects
a program).

Layout (all float64): ``[n_leaves, offset of leaf 0, ..., offset of leaf n-1, leaves...]``; a leaf is
``[n_ops, ops (n_ops × OP_SIZE), path kind, path data..., yaw kind, yaw data...]``. The ops of a leaf are the
compositions above it, outermost first: a ``Moved`` (time ``t − delay``; the offset added to the position on the
way back, innermost first) or a ``Chain`` window (the leaf is selected only when ``lo <= t < hi`` at that level).
The windows of a chain partition time, so exactly one leaf is selected at any finite time.
"""

from __future__ import annotations

import math

import numpy as np

from offboard._jit import njit
from offboard.references.base import SAMPLE_SIZE, SAMPLE_YAW, SAMPLE_YAW_RATE
from offboard.references.core import Chain, Moved
from offboard.references.periodic import Circle, Lemniscate
from offboard.references.segment import MinimumJerk, PiecewiseQuintic, min_jerk_sample
from offboard.references.yaw import ConstantYaw, LinearYaw

OP_WINDOW, OP_MOVED = 0.0, 1.0
OP_SIZE = 6  # kind, lo | delay, hi, offset north, east, up
PATH_MIN_JERK, PATH_QUINTIC, PATH_ROW, PATH_PERIODIC = 1.0, 2.0, 3.0, 4.0
SHAPE_CIRCLE, SHAPE_LEMNISCATE = 1.0, 2.0
YAW_NONE, YAW_CONSTANT, YAW_LINEAR = 0.0, 1.0, 2.0
ROW_OFFSET = 4  # where row_program's row is: after the leaf count, its offset, its op count and its path kind
ROW_PROGRAM_SIZE = ROW_OFFSET + SAMPLE_SIZE + 1  # one leaf, no ops, the row, no yaw


def _yaw_spec(yaw: object) -> list[float] | None:
    """The yaw part of a leaf (None for a profile without a compiled form)."""
    if isinstance(yaw, ConstantYaw):
        return [YAW_CONSTANT, float(yaw.yaw_rad)]
    if isinstance(yaw, LinearYaw):
        return [YAW_LINEAR, float(yaw.start_rad), float(yaw.turn_rate_rad_s), float(yaw.t0_s), float(yaw.tf_s)]
    return None


def _leaf(ref: object) -> list[float] | None:
    if isinstance(ref, MinimumJerk):
        yaw = _yaw_spec(ref.yaw)
        return None if yaw is None else [PATH_MIN_JERK, *ref.packed.tolist(), *yaw]
    if isinstance(ref, PiecewiseQuintic):
        yaw = _yaw_spec(ref.yaw)
        if yaw is None:
            return None
        k = ref.coefficients.shape[0]
        return [PATH_QUINTIC, float(k), *ref.knots_s.tolist(), *ref.coefficients.reshape(-1).tolist(), *yaw]
    if type(ref) in (Circle, Lemniscate):  # exactly: a subclass may have another shape
        yaw = _yaw_spec(ref.yaw)
        if yaw is None:
            return None
        circle = isinstance(ref, Circle)
        return [PATH_PERIODIC, SHAPE_CIRCLE if circle else SHAPE_LEMNISCATE, *ref.center_m.tolist(), ref.radius_m,
                ref.period_s, ref.laps, ref.ramp_s, ref.t0_s, ref.tf_s,
                ref.start_angle_rad if circle else 0.0, ref.direction if circle else 0.0, *yaw]
    return None


def _flatten(ref: object) -> list[tuple[list[list[float]], list[float]]] | None:
    """``ref`` as leaves, each with the ops above it (outermost first); None when a piece has no program."""
    if isinstance(ref, Moved):
        inner = _flatten(ref.base)
        op = [OP_MOVED, ref.delay_s, 0.0, *ref.offset_m.tolist()]
        return None if inner is None else [([op, *ops], leaf) for ops, leaf in inner]
    if isinstance(ref, Chain):
        starts = [-math.inf, *ref.switch_s.tolist(), math.inf]
        leaves: list[tuple[list[list[float]], list[float]]] = []
        for i, part in enumerate(ref.parts):
            inner = _flatten(part)
            if inner is None:
                return None
            op = [OP_WINDOW, starts[i], starts[i + 1], 0.0, 0.0, 0.0]
            leaves += [([op, *ops], leaf) for ops, leaf in inner]
        return leaves
    leaf = _leaf(ref)
    return None if leaf is None else [([], leaf)]


def reference_program(reference: object) -> np.ndarray | None:
    """``reference`` as a program for :func:`sample_program` (see the module docstring), or None when one of its
    pieces has none (then sample it with ``sample_many``)."""
    leaves = _flatten(reference)
    if leaves is None:
        return None
    body: list[float] = []
    offsets: list[float] = []
    head = 1 + len(leaves)
    for ops, leaf in leaves:
        offsets.append(float(head + len(body)))
        body.append(float(len(ops)))
        for op in ops:
            body += op
        body += leaf
    return np.array([float(len(leaves)), *offsets, *body])


def row_program() -> np.ndarray:
    """A (ROW_PROGRAM_SIZE,) program whose every sample is one row: fill ``program[ROW_OFFSET:ROW_OFFSET +
    SAMPLE_SIZE]`` with a ``sample_many`` row (for a reference :func:`reference_program` cannot compile)."""
    program = np.zeros(ROW_PROGRAM_SIZE)
    program[0] = 1.0  # one leaf
    program[1] = 2.0  # at 2
    program[2] = 0.0  # no ops
    program[3] = PATH_ROW
    program[ROW_PROGRAM_SIZE - 1] = YAW_NONE
    return program


@njit(cache=True)
def _wrap_rad(a: float) -> float:
    """``offboard.references.yaw.wrap_rad`` at one angle (rad), the same arithmetic."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True)
def _quintic(p: np.ndarray, at: int, t: float, row: np.ndarray) -> int:
    """``PiecewiseQuintic._path_many`` at one time; returns where the yaw spec starts."""
    k_count = int(p[at])
    knots = p[at + 1:at + 2 + k_count]
    c_at = at + 2 + k_count
    t0, tf = knots[0], knots[k_count]
    tc = min(max(t, t0), tf)
    k = 0
    for i in range(k_count + 1):  # searchsorted(knots, tc, "right") - 1, clipped to a piece
        if knots[i] <= tc:
            k = i
    if k > k_count - 1:
        k = k_count - 1
    tau = tc - knots[k]
    base = c_at + 18 * k
    for a in range(3):
        c0, c1, c2 = p[base + a], p[base + 3 + a], p[base + 6 + a]
        c3, c4, c5 = p[base + 9 + a], p[base + 12 + a], p[base + 15 + a]
        row[a] = c0 + tau * (c1 + tau * (c2 + tau * (c3 + tau * (c4 + tau * c5))))
        row[3 + a] = c1 + tau * (2 * c2 + tau * (3 * c3 + tau * (4 * c4 + tau * 5 * c5)))
        row[6 + a] = 2 * c2 + tau * (6 * c3 + tau * (12 * c4 + tau * 20 * c5))
        row[9 + a] = 6 * c3 + tau * (24 * c4 + tau * 60 * c5)
    if t < t0 or t > tf:
        for i in range(3, 12):
            row[i] = 0.0
    return c_at + 18 * k_count


@njit(cache=True)
def _smoothstep(u: float) -> tuple[float, float, float]:
    """``offboard.references.yaw.smoothstep``'s S, S', S'' at one ``u``."""
    u = min(max(u, 0.0), 1.0)
    u2 = u * u
    return (u2 * u * (10.0 - 15.0 * u + 6.0 * u2), 30.0 * u2 * (1.0 - u) ** 2,
            60.0 * u * (1.0 - 3.0 * u + 2.0 * u2))


@njit(cache=True)
def _periodic(p: np.ndarray, at: int, t: float, row: np.ndarray) -> int:
    """``PhaseReference._path_many`` (circle or lemniscate) at one time; returns where the yaw spec starts."""
    shape, cn, ce, cu = p[at], p[at + 1], p[at + 2], p[at + 3]
    R, period, laps, r, t0, tf = p[at + 4], p[at + 5], p[at + 6], p[at + 7], p[at + 8], p[at + 9]
    start_angle, direction = p[at + 10], p[at + 11]
    # the phase (PhaseReference.phase)
    w = 2.0 * math.pi / period
    u = min(max(t - t0, 0.0), tf - t0)
    D = tf - t0
    th = w * (r / 2.0 + (u - r))
    d1, d2, d3 = w, 0.0, 0.0
    if u < r:
        s = u / r
        S, dS, ddS = _smoothstep(s)
        s2 = s * s
        th = w * r * (s2 * s2) * (2.5 - 3.0 * s + s * s)
        d1, d2, d3 = w * S, w * dS / r, w * ddS / (r * r)
    if u > D - r:
        s = (D - u) / r
        S, dS, ddS = _smoothstep(s)
        s2 = s * s
        th = 2.0 * math.pi * laps - w * r * (s2 * s2) * (2.5 - 3.0 * s + s * s)
        d1, d2, d3 = w * S, -w * dS / r, w * ddS / (r * r)
    # the shape and its θ-derivatives (Circle.shape, Lemniscate.shape), north and east; up is flat
    if shape == SHAPE_CIRCLE:
        k = direction
        ang = start_angle + k * th
        c, sn = math.cos(ang), math.sin(ang)
        f = (R * c, R * sn)
        f1 = (-R * k * sn, R * k * c)
        f2 = (-R * c, -R * sn)
        f3 = (R * k * sn, -R * k * c)
    else:
        s1, c1, s2_, c2 = math.sin(th), math.cos(th), math.sin(2 * th), math.cos(2 * th)
        f = (R * s1, 0.5 * R * s2_)
        f1 = (R * c1, R * c2)
        f2 = (-R * s1, -2.0 * R * s2_)
        f3 = (-R * c1, -4.0 * R * c2)
    a, b, cc = d1, d2, d3
    center = (cn, ce, cu)
    for i in range(3):
        fi, f1i, f2i, f3i = (f[i], f1[i], f2[i], f3[i]) if i < 2 else (0.0, 0.0, 0.0, 0.0)
        row[i] = center[i] + fi
        row[3 + i] = f1i * a
        row[6 + i] = f2i * a * a + f1i * b
        row[9 + i] = f3i * (a * a * a) + 3.0 * f2i * a * b + f1i * cc
    if t < t0 or t > tf:
        for i in range(3, 12):
            row[i] = 0.0
    return at + 12


@njit(cache=True)
def _yaw(p: np.ndarray, at: int, t: float, row: np.ndarray) -> None:
    kind = p[at]
    if kind == YAW_CONSTANT:
        row[SAMPLE_YAW] = p[at + 1]
        row[SAMPLE_YAW_RATE] = 0.0
    elif kind == YAW_LINEAR:
        start, rate, t0, tf = p[at + 1], p[at + 2], p[at + 3], p[at + 4]
        tc = min(max(t, t0), tf)
        row[SAMPLE_YAW] = _wrap_rad(start + rate * (tc - t0))
        row[SAMPLE_YAW_RATE] = rate if (t >= t0 and t <= tf and tf - t0 > 0.0) else 0.0


@njit(cache=True)
def sample_program(program: np.ndarray, t_s: float, row: np.ndarray) -> bool:
    """The reference of ``program`` (:func:`reference_program`) at ``t_s`` (s) into ``row`` (SAMPLE_SIZE,), the
    numbers of its ``sample_many``; False (``row`` unspecified) when no leaf holds ``t_s`` (a time that is not
    finite)."""
    n_leaves = int(program[0])
    for leaf in range(n_leaves):
        at = int(program[1 + leaf])
        n_ops = int(program[at])
        t = t_s
        selected = True
        for j in range(n_ops):
            o = at + 1 + OP_SIZE * j
            if program[o] == OP_MOVED:
                t = t - program[o + 1]
            elif not (program[o + 1] <= t < program[o + 2]):
                selected = False
                break
        if not selected:
            continue
        path_at = at + 1 + OP_SIZE * n_ops
        kind = program[path_at]
        for i in range(SAMPLE_SIZE):
            row[i] = 0.0
        if kind == PATH_MIN_JERK:
            packed = program[path_at + 1:path_at + 10]
            row[:12] = min_jerk_sample(packed, t)
            _yaw(program, path_at + 10, t, row)
        elif kind == PATH_QUINTIC:
            _yaw(program, _quintic(program, path_at + 1, t, row), t, row)
        elif kind == PATH_PERIODIC:
            _yaw(program, _periodic(program, path_at + 1, t, row), t, row)
        else:  # PATH_ROW
            row[:] = program[path_at + 1:path_at + 1 + SAMPLE_SIZE]
        for j in range(n_ops - 1, -1, -1):  # offsets on the way back, innermost first
            o = at + 1 + OP_SIZE * j
            if program[o] == OP_MOVED:
                for i in range(3):
                    row[i] = row[i] + program[o + 3 + i]
        return True
    return False


__all__ = ["ROW_OFFSET", "ROW_PROGRAM_SIZE", "reference_program", "row_program", "sample_program"]
