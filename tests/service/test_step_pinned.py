"""The control step's outputs pinned: the same ODOMETRY stream gives the same setpoints and commands as recorded.

``data/step_pinned.json`` holds what the service's step produced for a deterministic stream (the reference as
configured, the vehicle off it by a growing and turning offset so that tilt and thrust saturate part of the time,
the twist in body axes every third sample), for both outputs. Regenerate it only for an intended change of the
law or the setpoints: ``python -m tests.service.test_step_pinned``.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from offboard.service.config import DEFAULT_SERVICE_CONFIG, load_service_config
from offboard.service.phases import Phase
from offboard.service.runner import build_service
from offboard.service.state import sample_from_odometry
from offboard.service.step import control_step

PINNED = Path(__file__).parent / "data" / "step_pinned.json"
N_STEPS = 120
RATE_HZ = 100.0
NAN21 = [math.nan] * 21


def _odometry(k: int, ref) -> mavlink2.MAVLink_odometry_message:
    t = k / RATE_HZ
    row = ref.sample_many(np.array([t]))[0]
    amp = 0.05 * k  # m: grows to 6 m, far enough to saturate the tilt
    off = (amp * math.cos(0.05 * k), amp * math.sin(0.07 * k), -0.3 * math.sin(0.03 * k))
    yaw, roll = 0.2 * math.sin(0.02 * k), 0.1 * math.sin(0.11 * k)
    q = [math.cos(roll / 2) * math.cos(yaw / 2), math.sin(roll / 2) * math.cos(yaw / 2),
         math.sin(roll / 2) * math.sin(yaw / 2), math.cos(roll / 2) * math.sin(yaw / 2)]
    child = mavlink2.MAV_FRAME_BODY_FRD if k % 3 == 0 else mavlink2.MAV_FRAME_LOCAL_NED
    return mavlink2.MAVLink_odometry_message(
        int(round(t * 1e6)), mavlink2.MAV_FRAME_LOCAL_NED, child, float(row[0] + off[0]), float(row[1] + off[1]),
        -float(row[2] + off[2]), q, float(row[3]), float(row[4]), -float(row[5]), 0.1 * math.sin(0.1 * k),
        -0.05, 0.02, NAN21, NAN21, 0, 0, 100)


def _flight(output: str) -> list[list[float]]:
    """One row per step: the sample's paper state, the setpoint's fields, the command's fields."""
    service = build_service(load_service_config(DEFAULT_SERVICE_CONFIG), None, say=lambda _: None)
    cfg = replace(service.cfg, output=output)
    controller = service.make_controller()
    ref = service.reference_template
    controller.set_reference(ref)
    rows = []
    for k in range(N_STEPS):
        s = sample_from_odometry(_odometry(k, ref), 0.0)
        assert s is not None
        out = control_step(Phase.TRAJECTORY, cfg, s, controller, airborne=True, learning=k % 40 < 30)
        sp, cmd = out.setpoint, out.command
        row = [*s.paper_state.tolist(), *s.velocity_ned_m_s.tolist(), float(out.saturated),
               float(out.law_error is not None), sp.thrust, *(float(f) for f in sp.force_axes_saturated)]
        if output == "attitude":
            row += [*sp.q_ned_frd.tolist(), *sp.body_rates_frd_rad_s.tolist(), float(sp.type_mask)]
        else:
            row += [*sp.torque.tolist(), *(float(f) for f in sp.torque_axes_saturated)]
        if cmd is not None:
            row += [cmd.thrust_n, *cmd.tau_body_frd_nm.tolist(), *cmd.force_desired_n.tolist(),
                    *cmd.position_error_m.tolist(), cmd.w1_norm, cmd.w2_norm]
        rows.append(row)
    return rows


def _check(output: str) -> None:
    pinned = json.loads(PINNED.read_text())[output]
    got = _flight(output)
    assert [len(r) for r in got] == [len(r) for r in pinned]
    saturated = sum(r[15] for r in pinned)
    assert 0 < saturated < N_STEPS, "the pinned stream must saturate part of the time"
    np.testing.assert_allclose(np.array(got), np.array(pinned), rtol=1e-12, atol=1e-12)


def test_attitude_steps_match_the_pinned_outputs() -> None:
    _check("attitude")


def test_torque_steps_match_the_pinned_outputs() -> None:
    _check("torque")


if __name__ == "__main__":
    PINNED.write_text(json.dumps({o: _flight(o) for o in ("attitude", "torque")}) + "\n")
    print(f"wrote {PINNED}")
