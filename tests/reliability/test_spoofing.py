"""A foreign sender on the service's udpin port spoofing the vehicle's ids during a flight (loopback SITL).

The service listens (``udpin``, like MAVSDK) and the emulator talks to it. Once the trajectory flies, another
socket sends frames that claim the vehicle's system and component id: heartbeats with odd modes (PX4 main
mode 255; AUTO.LAND), a COMMAND_ACK and ODOMETRY far from the vehicle, stamped ahead of its clock. Unsigned
MAVLink cannot tell them from the vehicle's own; the link's peer lock drops them because they come from
another address than the vehicle's heartbeat did. Nothing of them may reach the service's view of the vehicle.
"""

from __future__ import annotations

import asyncio
import csv
import dataclasses
import math
import socket
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from offboard.config import load_config
from offboard.control.trajectory import MinimumJerk
from offboard.evaluation.sitl import DEMO_VEHICLES, LOCKSTEP_SAFETY
from offboard.px4.modes import AUTO_SUB, MAIN, custom_mode
from offboard.service.config import DEFAULT_SERVICE_CONFIG, load_service_config
from offboard.service.runner import build_service
from offboard.service.service import Phase
from sim_bridge import Emulator, load_sim_config

pytestmark = pytest.mark.sitl

MAIN_255 = 255 << 16
AUTO_LAND = custom_mode(MAIN["AUTO"], AUTO_SUB["LAND"])
MOVE = MinimumJerk(np.zeros(3), np.array([3.0, 1.0, 1.5]), 0.0, 9.0, 0.0)  # the paper's mean speed, shorter
SPOOF_PERIOD_S = 0.01  # wall clock between bursts (one frame of each kind per burst)


class _Spoofer:
    """A plain UDP socket on another port sending frames with the vehicle's ids to the service."""

    def __init__(self, target: tuple[str, int], system_id: int, component_id: int, our_ids: tuple[int, int]) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.target = target
        self.codec = mav.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.our_ids = our_ids
        self.sent = 0

    def _send(self, msg: mav.MAVLink_message) -> None:
        self.sock.sendto(bytes(msg.pack(self.codec)), self.target)
        self.codec.seq = (self.codec.seq + 1) % 256
        self.sent += 1

    def burst(self, vehicle_time_s: float) -> None:
        armed = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_SAFETY_ARMED
        for mode in (MAIN_255, AUTO_LAND):
            self._send(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, armed, mode,
                                                     mav.MAV_STATE_ACTIVE, 3))
        self._send(mav.MAVLink_command_ack_message(mav.MAV_CMD_DO_SET_MODE, mav.MAV_RESULT_ACCEPTED, 0, 0,
                                                   *self.our_ids))
        nan21 = [math.nan] * 21
        t_usec = int((vehicle_time_s + 0.5) * 1e6)  # ahead of the vehicle: the genuine samples would look old
        self._send(mav.MAVLink_odometry_message(t_usec, mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_BODY_FRD,
                                                50.0, -40.0, 30.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                                0.0, 0.0, 0.0, nan21, nan21))

    def close(self) -> None:
        self.sock.close()


async def _fly_with_spoofer(tmp_path: Path, say) -> dict[str, Any]:
    # the ideal vehicle: the bound below is about the spoofer, not the default vehicle's wind and noise
    sim_cfg = load_sim_config(DEMO_VEHICLES["attitude"].with_name("ideal.yaml"), overrides={
        "clock": {"lockstep_timeout_s": 0.005}, "vehicle": {"estimator_init_s": 0.0}})
    cfg = load_service_config(DEFAULT_SERVICE_CONFIG).with_overrides(
        arm=True, output="attitude", end_action="hold", hold_s=1.0, max_rate_hz=1.0 / sim_cfg.plant.dt_s,
        prestream_s=0.5, discovery_timeout_s=20.0, command_timeout_s=1.0, command_retries=5, **LOCKSTEP_SAFETY)
    scenario = dataclasses.replace(load_config(cfg.controller_config), reference=MOVE)
    service = build_service(cfg, tmp_path / "logs", say, scenario=scenario)
    await service.open("udpin://127.0.0.1:0")
    assert service.link is not None
    port = service.link.local_address[1]
    spoofer: _Spoofer | None = None
    try:
        async with Emulator(sim_cfg, link_url=f"udpout://127.0.0.1:{port}", clock="lockstep") as emu:
            loop = asyncio.get_running_loop()
            flight = loop.create_task(service.fly())
            while service.phase != Phase.TRAJECTORY and not flight.done():
                await asyncio.sleep(0.005)
            vehicle_address = service.link.peer
            spoofer = _Spoofer(("127.0.0.1", port), emu.vehicle.system_id, emu.vehicle.component_id,
                               (cfg.system_id, cfg.component_id))
            end_s = emu.time_s + MOVE.tf_s  # vehicle time: spoof for as long as the trajectory lasts
            while emu.time_s < end_s and not flight.done():
                spoofer.burst(emu.time_s)
                await asyncio.sleep(SPOOF_PERIOD_S)
            result = await asyncio.wait_for(flight, 120.0)
            return dict(ok=result.ok, message=result.message, spoofed=spoofer.sent,
                        link=service.link.stats.as_dict(), peer_at_end=service.link.peer,
                        vehicle_address=vehicle_address, spoofer_address=spoofer.sock.getsockname(),
                        vehicle_losses=int(emu.vehicle.offboard_loss_events), final_mode=str(emu.vehicle.mode))
    finally:
        await service.close()
        if spoofer is not None:
            spoofer.close()


def test_foreign_sender_spoofing_the_vehicle_changes_nothing(tmp_path: Path) -> None:
    messages: list[str] = []
    out = asyncio.run(asyncio.wait_for(_fly_with_spoofer(tmp_path, messages.append), 240.0))
    text = "\n".join(messages)
    detail = f"{out}; last messages {messages[-10:]}"
    assert out["spoofed"] >= 40, detail  # the trajectory lasted at least ten bursts
    assert out["ok"], detail
    # the service never believed the spoofed modes: it never reported the vehicle leaving OFFBOARD
    assert "main255" not in text and "AUTO.LAND" not in text and "left OFFBOARD" not in text, detail
    assert out["vehicle_losses"] == 0, detail  # the real vehicle stayed in OFFBOARD as well
    # every spoofed frame was dropped by the link and counted, and replies still went to the vehicle
    assert out["link"]["rx_foreign_address"] == out["spoofed"], detail
    assert out["peer_at_end"] == out["vehicle_address"] != out["spoofer_address"], detail
    # no spoofed state sample was flown on: the logged positions follow the reference (measured: within 6 cm),
    # nowhere near the spoofed 50 m
    with (tmp_path / "logs" / "trajectory.csv").open() as f:
        rows = list(csv.DictReader(f))
    p = np.array([[float(r["x"]), float(r["y"]), float(r["z"])] for r in rows])
    ref = np.array([[float(r["xd"]), float(r["yd"]), float(r["zd"])] for r in rows])
    err = np.linalg.norm(p - ref, axis=1)
    assert len(rows) > 100 and err.max() <= 0.25, f"max error {err.max():.3f} m; {detail}"
