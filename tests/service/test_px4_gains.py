"""``offboard run --controller px4-position --gains FILE``: the gains set on the vehicle with PARAM_SET (each echo
checked) before it arms and switches to OFFBOARD, as a PX4 user tunes PX4's position controller; through the
installed console script against ``offboard sim --lockstep`` over loopback; a vehicle that refuses them or does not
answer (a scripted PX4 peer) stops the flight before it arms."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

from offboard.baselines.px4_position import Px4PositionGains
from offboard.service.position_target import PositionTargetStreamer
from tests.cli.conftest import fly

from .conftest import new_service, quick_config, run
from .fake_vehicle import FakePx4

pytestmark = pytest.mark.sitl

MISSION = Path(__file__).resolve().parent / "data" / "little_square.yaml"  # climb to 1.5 m, a 1.5 m square
GAINS = Px4PositionGains(1.7, 1.3, 3.3, 1.1, 5.5, 1.4)  # none of them PX4's default


def _tlog(tlog: Path) -> list:
    conn = mavutil.mavlink_connection(str(tlog), dialect="common")
    out = []
    try:
        while (m := conn.recv_match()) is not None:
            if m.get_type() != "BAD_DATA":
                out.append(m)
    finally:
        conn.close()
    return out


def test_run_px4_position_with_gains_sets_them_on_the_vehicle_before_offboard_and_flies(tmp_path: Path) -> None:
    gains_file = tmp_path / "px4_gains.yaml"
    gains_file.write_text(yaml.safe_dump({"controllers": {"px4-position": {"gains": GAINS.as_dict()}}}))
    f = fly(tmp_path, ["--arm", "--controller", "px4-position", "--gains", gains_file, "--mission", MISSION])
    assert f.run.returncode == 0, f.output
    assert "flight complete" in f.output
    assert "vehicle parameters set: MPC_XY_P = 1.7, MPC_Z_P = 1.3" in f.output, f.output
    msgs = _tlog(f.sim_tlog)
    # what the vehicle said its parameters are: the last PARAM_VALUE of each, sent by the vehicle (1/1)
    echoed = {}
    for m in msgs:
        if m.get_type() == "PARAM_VALUE" and (m.get_srcSystem(), m.get_srcComponent()) == (1, 1):
            echoed[m.param_id] = m.param_value
    for name, value in GAINS.as_dict().items():
        assert echoed.get(name) == pytest.approx(value, rel=1e-6), (name, echoed.get(name))
    # each PARAM_SET before arming and before the switch to OFFBOARD
    kinds = [(i, m) for i, m in enumerate(msgs) if m.get_srcComponent() == 191]
    sets = [i for i, m in kinds if m.get_type() == "PARAM_SET"]
    assert {m.param_id for i, m in kinds if m.get_type() == "PARAM_SET"} == set(GAINS.as_dict())
    first_command = min(i for i, m in kinds if m.get_type() == "COMMAND_LONG" and m.command in (
        mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavutil.mavlink.MAV_CMD_DO_SET_MODE))
    assert max(sets) < first_command
    # the flight: the square flown
    north = np.array([p[0] for p in _positions(msgs)])
    assert np.max(north) == pytest.approx(1.5, abs=0.15)


def _positions(msgs: list) -> list[tuple[float, float, float]]:
    return [(float(m.x), float(m.y), float(m.z)) for m in msgs if m.get_type() == "ODOMETRY"
            and m.get_srcComponent() == 1]


class _RefusingPx4(FakePx4):
    """A PX4 peer that answers every PARAM_SET with the value it keeps (PX4's answer to a refused set)."""

    KEPT = 0.95

    def _on_message(self, msg: mav.MAVLink_message, link: object) -> None:
        if msg.get_msgId() == mav.MAVLINK_MSG_ID_PARAM_SET:
            self.link.send(mav.MAVLink_statustext_message(mav.MAV_SEVERITY_WARNING, b"param rejected"))
            self.link.send(mav.MAVLink_param_value_message(msg.param_id.encode(), self.KEPT,
                                                           mav.MAV_PARAM_TYPE_REAL32, 1, 0))
            return
        super()._on_message(msg, link)


async def _fly_against(fake: FakePx4, tmp_path: Path, messages: list[str]):
    service = new_service(quick_config(controller="px4-position"), PositionTargetStreamer, tmp_path, messages)
    service.vehicle_params = GAINS.as_dict()
    await service.open("udpin://127.0.0.1:0")
    try:
        await fake.start(service.link.local_address[1])
        return await service.fly()
    finally:
        await service.close()
        await fake.stop()


@pytest.mark.parametrize(("fake", "words"), [
    (_RefusingPx4, "PARAM_SET MPC_XY_P = 1.7 refused: the vehicle kept 0.95 (vehicle says: param rejected)"),
    (FakePx4, "parameter MPC_XY_P: no PARAM_VALUE answering PARAM_SET after 3 tries"),
], ids=["refused", "not answered"])
def test_gains_the_vehicle_refuses_or_does_not_answer_stop_the_flight_before_it_arms(fake, words, tmp_path):
    vehicle = fake()
    messages: list[str] = []
    result = run(_fly_against(vehicle, tmp_path, messages))
    assert not result.ok and words in result.message, result.message
    assert "\n" not in result.message
    assert not vehicle.armed and not any(c == mav.MAV_CMD_COMPONENT_ARM_DISARM or c == mav.MAV_CMD_DO_SET_MODE
                                         for c, _ in vehicle.commands)
    assert not any(m.startswith("vehicle parameters set") for m in messages)
