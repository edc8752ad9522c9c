"""``offboard tune VEHICLE.yaml``: a controller config from a vehicle description, its poles placed at hover.

The vehicle file (``configs/vehicles/*.yaml``, the one every tool reads) gives what the design takes
(``offboard.vehicles.description_from_vehicle``): the mass and inertia the controller is told (``plant.told``, else
the plant's), what limits the loops (the bandwidth of the vehicle's own attitude loop, PX4's MC_ROLL_P and MC_PITCH_P,
for attitude output; the motors' time constant for torque output) and the control rate (the estimator's rate, at
most the service's 100 Hz). The design, all of it at hover (``offboard.analysis``):

position loop
    ``Λ1 = ω_p``, ``K_r1 = 3 m ω_p``, ``K_i1 = m ω_p²`` per axis: the poles ``−Λ1`` and the roots of
    ``m s² + (K_r1 − mΛ1) s + K_i1`` are all at ``−ω_p`` (critically damped, no overshoot from the integral);
    Theorem 1's ``K_r1 − mΛ1 = 2 m ω_p > 0``.
attitude loop
    ``Λ2 = ω_a``, ``K_r2 = 3 ω_a J₀`` and ``K_i2 = ω_a² J₀`` per angle, J₀ the hover inertia on η
    (``diag(Izz, Iyy, Ixx)``): the same triple pole at ``−ω_a``. K_r2 is raised where Theorem 1's
    ``K_r2 − J(η)Λ2 > 0`` needs it over the envelope ``|θ|, |φ| <= ENVELOPE_MAX_TILT_RAD``.
margins
    The loop the position loop drives is ``SEPARATION[output]`` times faster: with attitude output
    ``ω_p <= ω_s / 3.5``, ``ω_s = 1 / (1/ω_i + DELAY_WEIGHT τ_d)`` (ω_i the vehicle's attitude bandwidth, τ_d the
    state's delay; 3.5 and not 3 so that a vehicle 30 % lighter than told, which raises the position loop's gain by
    1/0.7, stays off the tilt limit: see ``SEPARATION`` and ``DELAY_WEIGHT``); with torque
    output ``ω_a = 1 / (4 (τ_m + 1/f_c))`` (τ_m the motor time constant, f_c the control rate: the attitude loop's
    crossover, about 3 ω_a, loses at most 3/4 rad of phase to the motors and to one control period of delay) and
    ``ω_p <= ω_a / 3``. The default ``ω_p`` is that largest one; a faster one asked for is refused. With the
    first-order attitude loop, the cascade's slowest pole is slower than ω_p: ``tune`` prints and writes those
    poles.
margins as flown
    Attitude output, ω_p not given: the written file is checked as flown (``offboard.analysis.FlownLoop``: sampled,
    late by the estimator's delay and the link's, through the vehicle's own PX4 attitude and rate loops) and must
    be stable from ``REQUIRED_MASS_RANGE[0]`` to ``[1]`` times the told mass with ``REQUIRED_DELAY_MARGIN_S`` more
    delay; where not, ω_p is lowered by ``MARGIN_STEP`` until it is.
rate source
    ``rate_source: observer``: the desired angle rates from a velocity observer's acceleration, not the model's
    (under wind and a mass error the model's biases them; docs/library.md has the measurements).
learning
    ``learning_rates: normalized`` with ``f1 = f2 = 1`` (``DEFAULT_F1``): F1 = f1·m and F2 = f2·Ī
    (Ī = trace(Σ)/3), κ and the weight bound per unit mass and inertia (``offboard.config.network_scales``), so
    that f1, f2, κ and the bound mean the same on a 30 g and a 3 kg vehicle; the networks' position input is
    relative to the reference, scaled by a length and a speed of the vehicle's motion (``LENGTH_PER_BANDWIDTH``).

The written file is read back (``offboard.config.load_controller_config``) and checked
(``offboard.analysis.check_controller``) before ``tune`` reports success. Pure but for the file I/O.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from offboard.analysis import CheckReport
from offboard.configtools import ConfigError
from offboard.vehicles import VehicleDescription, load_vehicle_description

# How many times faster than the position loop the loop it drives must be, per output. With attitude output that
# loop is the vehicle's own (PX4's, first order at MC_ROLL_P), which the law does not tune, and a vehicle lighter than
# told raises the position loop's gain by m_told / m: at 3x, 30 % lighter rode the tilt limit (figure-eight, 2 m/s
# wind, the 30 g and the 2 kg vehicles: 10.8 and 12.6 cm RMS); at 3.5x the worst of -30/0/+30 % mass is 0.93 and
# 0.91 cm (4x: 1.23, 1.21 cm), learning 37-63 % below the frozen law in each. Torque output, where tune designs the
# attitude loop too, keeps 3x (the 30 g vehicle: worst 0.84 cm at 3x, 0.91 at 3.5x).
SEPARATION = {"attitude": 3.5, "torque": 3.0}
# Attitude output: a state that arrives late slows the loop the position loop drives, which is taken as the vehicle's
# attitude loop with this many times the delay added to its time constant, 1 / (1/ω_i + DELAY_WEIGHT τ_d). Measured
# on the 2 kg vehicle with the state 40 ms late (figure-eight, 2 m/s wind, 30 % lighter than told, learning law):
# ω_p = ω_i / 4.25 rides the tilt limit (8.3 cm RMS), ω_i / 4.4 (the delay added once) flies 1.5 cm; 1.5 times the
# delay (ω_i / 4.9) leaves a margin. Torque output does not design for the delay.
DELAY_WEIGHT = 1.5
# Attitude output: the margins the design must keep as flown (``offboard.analysis.FlownLoop``: sampled, late, through
# the vehicle's own attitude and rate loops). Stable on a vehicle this much lighter and heavier than told, and with
# this much more delay than the vehicle file's estimator and the link's; where the rule above leaves less, ω_p is
# lowered by MARGIN_STEP until they hold (the project's vehicles keep them at the rule's ω_p).
REQUIRED_MASS_RANGE = (0.7, 1.3)
REQUIRED_DELAY_MARGIN_S = 0.02
MARGIN_STEP = 0.95
MAX_MARGIN_STEPS = 60  # 0.95^60: below 5 % of the rule's ω_p tune gives up (the vehicle's loops leave no margin)
DELAY_FACTOR = 4.0  # torque output: ω_a = 1 / (this · (τ_m + 1/f_c)), the motor lag and one control period
ENVELOPE_MAX_TILT_RAD = 0.7  # Theorem 1's attitude envelope in the written config (40°; the service flies ≤ 35°)
THEOREM1_RAISE = 1.1  # where Theorem 1 needs a larger K_r2, raise it to this times the smallest sufficient one
# Normalized learning rates (per kg, per kg m²). Measured on the 30 g and the 2 kg vehicles (docs/library.md): f = 1
# takes a fifth off the figure-eight's RMS under 2 m/s wind and +20 % mass; f = 5 already degrades the attitude
# output without wind (the weights run into their bound), f = 20 diverges with torque output. The paper's 0.02
# learns almost nothing (0.6 %).
DEFAULT_F1 = 1.0
DEFAULT_F2 = 1.0
DEFAULT_KAPPA = 0.01
DEFAULT_HIDDEN_UNITS = 10
LENGTH_PER_BANDWIDTH = 1.0  # network input scales: speed 1 m/s, length (1 m/s) / ω_p, at least 0.5 m
OUTPUTS = ("attitude", "torque")


class BandwidthError(ValueError):
    """A position bandwidth asked for (a flag or an argument) that the margins do not allow; one line."""


@dataclass(frozen=True)
class Design:
    """A gain set for one output (units as in the ``controller:`` section; vectors per axis).

    Attributes
    ----------
    output : str
    position_bandwidth_rad_s, attitude_bandwidth_rad_s : float
        ω_p and ω_a, rad/s.
    limit : str
        What set the largest ω_p allowed (for the file's comments).
    lambda1, k_r1, k_i1 : ndarray (3,)
        North, east, up.
    lambda2, k_r2, k_i2 : ndarray (3,)
        ψ, θ, φ.
    theorem1_raised : bool
        K_r2 was raised above ``3 ω_a J₀`` for Theorem 1 over the envelope.
    """

    output: str
    position_bandwidth_rad_s: float
    attitude_bandwidth_rad_s: float
    limit: str
    lambda1: np.ndarray
    k_r1: np.ndarray
    k_i1: np.ndarray
    lambda2: np.ndarray
    k_r2: np.ndarray
    k_i2: np.ndarray
    theorem1_raised: bool


def _bandwidths(v: VehicleDescription, output: str, wanted_rad_s: float | None, wanted_key: str) -> tuple[float, float,
                                                                                                         str]:
    if output == "attitude":
        if v.attitude_bandwidth_rad_s is None:
            raise ConfigError(v.source, "attitude_bandwidth_rad_s", "missing: attitude output needs the bandwidth of "
                                                                     "the vehicle's attitude loop (PX4: MC_ROLL_P)")
        w_a = v.attitude_bandwidth_rad_s
        w_slowest = 1.0 / (1.0 / w_a + DELAY_WEIGHT * v.state_delay_s)
        limit = f"the vehicle's attitude loop, {w_a:g} rad/s, / {SEPARATION[output]:g}"
        if v.state_delay_s > 0.0:
            limit = (f"the vehicle's attitude loop, {w_a:g} rad/s, with the state {v.state_delay_s * 1000:g} ms late: "
                     f"1/(1/{w_a:g} + {DELAY_WEIGHT:g} x {v.state_delay_s:g} s) = {w_slowest:.4g} rad/s, "
                     f"/ {SEPARATION[output]:g}")
    else:
        if v.motor_time_constant_s is None:
            raise ConfigError(v.source, "motor_time_constant_s", "missing: torque output needs the motors' time "
                                                                  "constant (0 for none)")
        period = 1.0 / v.control_rate_hz
        w_a = 1.0 / (DELAY_FACTOR * (v.motor_time_constant_s + period))
        w_slowest = w_a
        limit = (f"the attitude loop, 1/({DELAY_FACTOR:g} x ({v.motor_time_constant_s:g} s motor + {period:g} s "
                 f"control period)) = {w_a:.4g} rad/s, / {SEPARATION[output]:g}")
    w_max = w_slowest / SEPARATION[output]
    if wanted_rad_s is None:
        return w_max, w_a, limit
    problem = None
    if not (math.isfinite(wanted_rad_s) and wanted_rad_s > 0.0):
        problem = f"must be finite and > 0 rad/s, got {wanted_rad_s:g}"
    elif wanted_rad_s > w_max * (1.0 + 1e-9):
        problem = (f"{wanted_rad_s:g} rad/s is faster than {output} output allows on this vehicle: at most "
                   f"{w_max:.3g} rad/s ({limit})")
    if problem is not None:
        if wanted_key == "position_bandwidth_rad_s":
            raise ConfigError(v.source, wanted_key, problem)
        raise BandwidthError(f"{wanted_key}: {problem}")
    return wanted_rad_s, w_a, limit


def design(v: VehicleDescription, output: str = "attitude", position_bandwidth_rad_s: float | None = None,
           bandwidth_key: str = "--bandwidth") -> Design:
    """The gains of the module docstring for ``v`` flying ``output``.

    Parameters
    ----------
    v : VehicleDescription
    output : {"attitude", "torque"}
    position_bandwidth_rad_s : float, optional
        ω_p (default: the vehicle file's ``position_bandwidth_rad_s``, else the largest allowed).
    bandwidth_key : str
        How errors name ``position_bandwidth_rad_s`` when it was given here (a flag).

    Raises
    ------
    ConfigError
        A key the output needs is missing, or the file's ω_p is beyond the margin.
    BandwidthError
        ``position_bandwidth_rad_s`` given here is not > 0 or beyond the margin (the message names ``bandwidth_key``).
    """
    from offboard.config import controller_inertia, theorem1_margins

    if output not in OUTPUTS:
        raise ValueError(f"output must be one of {', '.join(OUTPUTS)}, got {output!r}")
    key = bandwidth_key
    if position_bandwidth_rad_s is None and v.position_bandwidth_rad_s is not None:
        position_bandwidth_rad_s, key = v.position_bandwidth_rad_s, "position_bandwidth_rad_s"
    w_p, w_a, limit = _bandwidths(v, output, position_bandwidth_rad_s, key)
    m = v.mass_kg
    ones = np.ones(3)
    lambda1, k_r1, k_i1 = w_p * ones, 3.0 * m * w_p * ones, m * w_p**2 * ones
    j0 = np.diag(controller_inertia(np.zeros(3), v.inertia_kg_m2))
    lambda2, k_r2, k_i2 = w_a * ones, 3.0 * w_a * j0, w_a**2 * j0
    raised = False
    margin2 = theorem1_margins(np.diag(k_r1), np.diag(lambda1), m, np.diag(k_r2), np.diag(lambda2),
                               v.inertia_kg_m2, ENVELOPE_MAX_TILT_RAD)[1]
    if margin2 <= 0.0:
        # K_r2 + c I - J(eta) Lambda2 > 0 for c > -margin2: raise every entry by that (times THEOREM1_RAISE)
        k_r2 = k_r2 + THEOREM1_RAISE * (-margin2) + 1e-12
        raised = True
    return Design(output, w_p, w_a, limit, lambda1, k_r1, k_i1, lambda2, k_r2, k_i2, raised)


def _vec(a: np.ndarray) -> str:
    return "[" + ", ".join(f"{float(x):.6g}" for x in a) + "]"


def controller_yaml(v: VehicleDescription, d: Design, f1: float = DEFAULT_F1, f2: float = DEFAULT_F2,
                    kappa: float = DEFAULT_KAPPA, rate_source: str = "observer", margins_note: str = "") -> str:
    """The ``controller:`` section of ``d`` for ``v``, with comments (units, axis orders, the rules);
    ``margins_note``: a comment line on the margins as flown (``tune``)."""
    inertia = np.diag(v.inertia_kg_m2) if np.allclose(v.inertia_kg_m2, np.diag(np.diag(v.inertia_kg_m2))) else None
    sigma = _vec(inertia) if inertia is not None else str(v.inertia_kg_m2.tolist())
    i_bar = float(np.trace(v.inertia_kg_m2) / 3.0)
    speed = 1.0
    length = max(0.5, LENGTH_PER_BANDWIDTH * speed / d.position_bandwidth_rad_s)
    raised = (" (raised for Theorem 1 over the envelope)" if d.theorem1_raised else "")
    if d.output == "attitude":
        inner = f"the vehicle's attitude loop ({v.attitude_bandwidth_rad_s:g} rad/s, first order)"
        check = f"--output attitude --vehicle {v.source}"
        delay_use = "slows the attitude loop the margin is taken from"
    else:
        inner = f"the attitude loop ({d.attitude_bandwidth_rad_s:.4g} rad/s)"
        check = "--output torque"
        delay_use = "not designed for with torque output"
    w_p, w_a = d.position_bandwidth_rad_s, d.attitude_bandwidth_rad_s
    motor_s = v.motor_time_constant_s
    return f"""\
# Generated by `offboard tune {v.source} --output {d.output}` for {v.name} (m = {v.mass_kg:g} kg).
# Check it: `offboard check <this file> {check}`.
# Assumed of the vehicle: told m = {v.mass_kg:g} kg, inertia {sigma} kg m^2;
#   attitude loop first order at {v.attitude_bandwidth_rad_s:g} rad/s; motors first order, {motor_s:g} s;
#   the law at {v.control_rate_hz:g} Hz; the state {v.state_delay_s * 1000:g} ms late ({delay_use}).
# Design at hover (offboard/tune.py):
#   position loop: Lambda1 = w_p, K_r1 = 3 m w_p, K_i1 = m w_p^2: a triple pole at -w_p = -{w_p:.4g} rad/s
#   attitude loop: Lambda2 = w_a, K_r2 = 3 w_a J0, K_i2 = w_a^2 J0 (J0 = diag(Izz, Iyy, Ixx)): a triple pole at
#   -w_a = -{w_a:.4g} rad/s
# Margins: the position loop at least {SEPARATION[d.output]:g}x slower than {inner}:
#   the largest w_p allowed: {d.limit}.
{margins_note}# Theorem 1: K_r1 - m Lambda1 = 2 m w_p > 0 and K_r2 - J(eta) Lambda2 > 0 for |theta|, |phi| <=
#   {ENVELOPE_MAX_TILT_RAD:g} rad.
# Learning rates are normalized: F1 = f1 m and F2 = f2 I_bar (I_bar = trace(Sigma)/3 = {i_bar:.4g} kg m^2), kappa
# and the weight bound per unit mass and inertia: the same numbers mean the same on any vehicle.
controller:
  # Axis orders. Position loop (Lambda1, K_r1, K_i1): north, east, up. Attitude loop (Lambda2, K_r2, K_i2): psi,
  # theta, phi (body z, y, x at hover). sigma_kg_m2: body (Ixx, Iyy, Izz), FRD. Lists are diagonals.
  mode: paper
  mass_kg: {v.mass_kg:.6g}               # kg
  gravity_m_s2: {v.gravity_m_s2:.6g}
  sigma_kg_m2: {sigma}   # body inertia (Ixx, Iyy, Izz), kg m^2
  hidden_units: {DEFAULT_HIDDEN_UNITS}
  Lambda1: {_vec(d.lambda1)}     # 1/s (north, east, up)
  K_r1: {_vec(d.k_r1)}        # N/(m/s)
  K_i1: {_vec(d.k_i1)}        # N/m
  Lambda2: {_vec(d.lambda2)}     # 1/s (psi, theta, phi)
  K_r2: {_vec(d.k_r2)}        # N m/(rad/s){raised}
  K_i2: {_vec(d.k_i2)}        # N m/rad
  learning_rates: normalized  # F1 in (N/kg)/(m/s)/s per unit mu, i.e. multiplied by m; F2 multiplied by I_bar
  F1: {f1:g}                    # 0 = off (network 1 does not learn)
  F2: {f2:g}                    # 0 = off (network 2 does not learn)
  kappa: {kappa:g}                 # e-modification, per unit mass (network 1) and inertia (network 2)
  weight_norm_max: 2.0        # ||W1||_F <= 2 m N and ||W2||_F <= 2 I_bar N m (null: unbounded)
  network_inputs:             # the sigmoids see the error to the reference, not the absolute position
    position: relative        # zeta - zeta_d (absolute: zeta, as printed)
    length_m: {length:.3g}           # position input divided by this (m)
    speed_m_s: {speed:g}            # r1 divided by this (m/s)
  input_weights:
    seed: 1                   # V = 2*rand - 1 (numpy's generator)
  rate_source: {rate_source:<14s}# e2dot's acceleration: analytic (model) | observer (velocity)
  observer:
    bandwidth_rad_s: 10.0     # rad/s, only with rate_source: observer
  attitude_envelope:
    max_tilt_rad: {ENVELOPE_MAX_TILT_RAD:g}         # Theorem 1 checked for |theta|, |phi| <= this (rad)
"""


def keeps_margins(report: CheckReport) -> bool:
    """Whether a checked attitude output keeps ``REQUIRED_MASS_RANGE`` and ``REQUIRED_DELAY_MARGIN_S`` as flown."""
    flown = report.as_flown
    if flown is None or not flown.loop.stable:
        return False
    light, heavy = flown.mass_range
    return (flown.delay_margin_s >= REQUIRED_DELAY_MARGIN_S and light <= REQUIRED_MASS_RANGE[0]
            and heavy >= REQUIRED_MASS_RANGE[1])


def tune(vehicle_path: str | Path, out_path: str | Path, output: str = "attitude",
         position_bandwidth_rad_s: float | None = None) -> tuple[Design, list[str]]:
    """Design, write ``out_path``, read it back and check it; returns the design and ``offboard check``'s lines.

    Raises
    ------
    ConfigError
        A bad vehicle file (one line naming the key).
    BandwidthError
        ``position_bandwidth_rad_s`` not allowed (the message names ``--bandwidth``).
    RuntimeError
        The written config fails its own check (a bug of the design, never expected).
    """
    from offboard.analysis import DEFAULT_LINK_DELAY_S, check_controller
    from offboard.config import load_controller_config

    v = load_vehicle_description(vehicle_path)
    out = Path(out_path)
    w_p = position_bandwidth_rad_s
    chosen = position_bandwidth_rad_s is not None or v.position_bandwidth_rad_s is not None
    rule_w_p: float | None = None
    while True:
        d = design(v, output, w_p)
        rule_w_p = d.position_bandwidth_rad_s if rule_w_p is None else rule_w_p
        note = ""
        if output == "attitude" and not chosen:
            lowered = (f"; lowered from the rule's {rule_w_p:.4g} rad/s to keep them"
                       if d.position_bandwidth_rad_s < rule_w_p else "")
            note = (f"#   As flown (through {v.inner_loop().name}, the state {v.state_delay_s * 1000:g} ms late and "
                    f"the link {DEFAULT_LINK_DELAY_S * 1000:g} ms):\n#   stable from {REQUIRED_MASS_RANGE[0]:g} to "
                    f"{REQUIRED_MASS_RANGE[1]:g} x the told mass with {REQUIRED_DELAY_MARGIN_S * 1000:g} ms more "
                    f"delay{lowered}.\n")
        text = controller_yaml(v, d, margins_note=note)
        out.write_text(text, encoding="utf-8")
        ctrl = load_controller_config(out, output=output)
        inner = v.attitude_bandwidth_rad_s if output == "attitude" else d.attitude_bandwidth_rad_s
        report = check_controller(ctrl, output, float(inner), control_rate_hz=v.control_rate_hz,
                                  loop_delay_s=v.state_delay_s + DEFAULT_LINK_DELAY_S,
                                  inner_loop=v.inner_loop() if output == "attitude" else None)
        if output != "attitude" or chosen or keeps_margins(report):
            break
        if d.position_bandwidth_rad_s < rule_w_p * MARGIN_STEP**MAX_MARGIN_STEPS:
            flown = report.as_flown.line() if report.as_flown else ""
            raise BandwidthError(f"{vehicle_path}: no position bandwidth down to {d.position_bandwidth_rad_s:.3g} "
                                 f"rad/s keeps the margins as flown ({flown}); check the vehicle's attitude and rate "
                                 "loop parameters, or give --bandwidth")
        w_p = d.position_bandwidth_rad_s * MARGIN_STEP
    if not report.ok:
        raise RuntimeError(f"the tuned config {out} fails its check: {report.verdict()}")
    lines = report.lines()
    checked = "".join(f"#   {line}\n" for line in lines)
    out.write_text(text.replace("controller:\n", f"# What `offboard check` finds at hover:\n{checked}controller:\n", 1),
                   encoding="utf-8")
    return d, lines


def _handle(args: argparse.Namespace) -> int:
    from offboard.errors import UserError

    if args.out.is_dir():
        raise UserError(f"--out: {args.out} is a directory; give the controller file to write")
    if not args.out.parent.is_dir():
        raise UserError(f"--out: directory not found: {args.out.parent}")
    try:
        d, lines = tune(args.vehicle, args.out, args.output, args.bandwidth)
    except BandwidthError as exc:
        raise UserError(str(exc)) from None
    print(f"wrote {args.out}: {d.output} output, position loop {d.position_bandwidth_rad_s:.4g} rad/s, attitude loop "
          f"{d.attitude_bandwidth_rad_s:.4g} rad/s")
    for line in lines:
        print(f"  {line}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``tune`` to the ``offboard`` command."""
    p = sub.add_parser("tune", help="write a controller config whose poles suit a vehicle file",
                       description="From a vehicle file (the told mass and inertia, the attitude loop's bandwidth "
                                   "MC_ROLL_P, the motors' time constant, the estimator's rate), write a "
                                   "controller: section whose linearized poles at "
                                   "hover are placed at the position bandwidth asked for (default: the largest that "
                                   "keeps the attitude loop 3.5x faster and, as flown through the vehicle's own "
                                   "attitude and rate loops, stable 30 % lighter and heavier than told with 20 ms "
                                   "more delay), with Theorem 1 satisfied and learning rates "
                                   "normalized by mass and inertia; the file is checked as `offboard check` does.")
    p.add_argument("vehicle", type=Path, metavar="VEHICLE", help="a vehicle file (configs/vehicles/*.yaml)")
    p.add_argument("--output", choices=OUTPUTS, default="attitude",
                   help="the setpoint the law will drive (default attitude)")
    p.add_argument("--bandwidth", type=float, default=None, metavar="RAD_S",
                   help="the position loop's bandwidth (rad/s; default: the vehicle file's, else the largest allowed)")
    p.add_argument("--out", type=Path, required=True, metavar="CONTROLLER", help="the controller config to write")
    p.set_defaults(handler=_handle)
