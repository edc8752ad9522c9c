"""The law as a library in a simulation loop of your own, whose state is ENU/FLU (z up, as ROS and most simulators).

The simulator here is a plain rigid body written in ENU/FLU (world east-north-up, body forward-left-up, thrust
along +z of the body), integrated with RK4 at 1 kHz; the law runs at 100 Hz and its command is held in between.
Only the ``controller:`` section of the config is read. Run::

    python examples/own_simulator.py [--config configs/paper.yaml] [--duration 14]

It prints the RMS position error and exits 0 (docs/library.md walks through it).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from offboard.adapters import state_from_enu_flu, torque_setpoint_flu
from offboard.config import load_controller_config
from offboard.control.controller import NeuroAdaptiveBackstepping
from offboard.frames import paper_to_enu
from offboard.references import MinimumJerk

REPO = Path(__file__).resolve().parents[1]
GRAVITY_M_S2 = 9.81


# ------------------------------------------------------------------------------ the user's simulator (ENU/FLU)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (w, x, y, z) quaternions."""
    return np.array([a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
                     a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
                     a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
                     a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]])


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``v`` (body FLU) rotated into the world (ENU) by the attitude ``q`` (w, x, y, z)."""
    return quat_mul(quat_mul(q, np.concatenate([[0.0], v])), q * np.array([1.0, -1.0, -1.0, -1.0]))[1:]


def derivative(s: np.ndarray, thrust_n: float, torque_flu_nm: np.ndarray, mass_kg: float,
               inertia_flu_kg_m2: np.ndarray) -> np.ndarray:
    """d/dt of ``s`` = (position ENU (3), velocity ENU (3), q_enu_flu (4), body rates FLU (3))."""
    v, q, w = s[3:6], s[6:10], s[10:13]
    acc = rotate(q, np.array([0.0, 0.0, thrust_n / mass_kg])) - np.array([0.0, 0.0, GRAVITY_M_S2])
    q_dot = 0.5 * quat_mul(q, np.concatenate([[0.0], w]))
    w_dot = np.linalg.solve(inertia_flu_kg_m2, torque_flu_nm - np.cross(w, inertia_flu_kg_m2 @ w))
    return np.concatenate([v, acc, q_dot, w_dot])


def rk4(s: np.ndarray, h: float, *args: object) -> np.ndarray:
    k1 = derivative(s, *args)
    k2 = derivative(s + 0.5 * h * k1, *args)
    k3 = derivative(s + 0.5 * h * k2, *args)
    k4 = derivative(s + h * k3, *args)
    out = s + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    out[6:10] /= np.linalg.norm(out[6:10])
    return out


# ------------------------------------------------------------------------------ the law in that loop


def fly(config: Path, duration_s: float, control_hz: float = 100.0, physics_hz: float = 1000.0) -> float:
    """Fly a 2 m north, 1 m east, 1.5 m up minimum-jerk move (and turn to 30 degrees of heading); RMS error, m."""
    ctrl = load_controller_config(config, output="torque")
    for line in ctrl.switched_off:
        print(f"note: {line}")
    mass_kg = ctrl.law.mass_kg
    inertia = np.diag(np.diag(ctrl.sigma_kg_m2))  # Ixx, Iyy, Izz: the same numbers on FLU as on FRD axes
    # the reference is in the paper frame (north, east, up); psi_d is the heading from north towards east
    reference = MinimumJerk([0.0, 0.0, 0.0], [2.0, 1.0, 1.5], 1.0, 9.0, yaw_rad=math.radians(30.0))
    law = NeuroAdaptiveBackstepping(ctrl.law, reference)

    # at rest at the origin, level, pointing north: in ENU that is a +90 degree turn about up from east
    s = np.zeros(13)
    s[6:10] = [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]
    n_sub = int(round(physics_hz / control_hz))
    h = 1.0 / physics_hz
    errors = []
    t = 0.0
    for _ in range(int(round(duration_s * control_hz))):
        state = state_from_enu_flu(s[0:3], s[3:6], s[6:10], s[10:13])
        cmd = law.update(t, state)
        setpoint = torque_setpoint_flu(cmd)
        errors.append(np.linalg.norm(paper_to_enu(reference.sample(t).position_m) - s[0:3]))
        for _ in range(n_sub):
            s = rk4(s, h, setpoint.thrust_n, setpoint.torque_nm, mass_kg, inertia)
        t += 1.0 / control_hz
    return float(np.sqrt(np.mean(np.square(errors))))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, default=REPO / "configs" / "paper.yaml",
                        help="a YAML file with a controller: section (default configs/paper.yaml)")
    parser.add_argument("--duration", type=float, default=14.0, help="simulated seconds (default 14)")
    args = parser.parse_args()
    rms = fly(args.config, args.duration)
    print(f"RMS position error {rms * 100:.3f} cm over {args.duration:g} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
