"""MAVLink 2 signing on both sides and target filtering, over real loopback sockets."""

from __future__ import annotations

import asyncio
import os
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mav

from offboard.link import open_link
from offboard.link.codec import new_codec
from offboard.link.signing import load_signing_key
from sim_bridge import Emulator, load_sim_config
from tests.reliability.hostile import encode

KEY = bytes(range(1, 33))
OTHER_KEY = bytes(range(101, 133))


def _run(coro):
    return asyncio.run(asyncio.wait_for(coro, 60.0))


async def _until(cond, timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while not cond() and time.monotonic() < deadline:
        await asyncio.sleep(0.01)
    return bool(cond())


def _key_file(tmp_path: Path, data: bytes = KEY, mode: int = 0o600) -> Path:
    p = tmp_path / "key.bin"
    p.write_bytes(data)
    os.chmod(p, mode)
    return p


def test_key_file_readable_by_others_is_refused(tmp_path: Path) -> None:
    with pytest.raises(PermissionError, match="chmod 600"):
        load_signing_key(_key_file(tmp_path, mode=0o644))


def test_key_file_of_wrong_length_is_refused_without_showing_it(tmp_path: Path) -> None:
    with pytest.raises(ValueError) as err:
        load_signing_key(_key_file(tmp_path, data=b"secret-but-short"))
    assert "secret" not in str(err.value) and "16 bytes" in str(err.value)


def test_key_file_raw_and_hex_forms_give_the_same_key(tmp_path: Path) -> None:
    assert load_signing_key(_key_file(tmp_path)) == KEY
    (tmp_path / "hex").write_text(KEY.hex() + "\n")
    os.chmod(tmp_path / "hex", 0o600)
    assert load_signing_key(tmp_path / "hex") == KEY


def _signed(msg, key: bytes, system_id: int = 1, component_id: int = 191, timestamp: int | None = None) -> bytes:
    m = new_codec(system_id, component_id, key)
    if timestamp is not None:
        m.signing.timestamp = timestamp
    return bytes(msg.pack(m))


def _sp(thrust: float = 0.6):
    return mav.MAVLink_set_attitude_target_message(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, thrust)


def test_emulator_with_a_key_rejects_unsigned_wrongly_signed_and_replayed_setpoints(tmp_path: Path) -> None:
    async def main() -> None:
        tlog = tmp_path / "emu.tlog"
        async with Emulator(load_sim_config(None, {}), link_url="udpin://127.0.0.1:0", clock="lockstep",
                            lockstep_timeout_s=3600.0, signing_key=KEY, tlog_path=tlog) as emu:
            port = emu.local_address[1]
            raw = await open_link(f"udpout://127.0.0.1:{port}", system_id=1, component_id=191)
            stats, v = emu.link.stats, emu.vehicle
            good = _signed(_sp(), KEY)
            raw.send_bytes(good)
            assert await _until(lambda: v.counters["rx_setpoints"] == 1)
            raw.send_bytes(encode(_sp(), 1, 191, seq=1))                   # unsigned
            raw.send_bytes(_signed(_sp(), OTHER_KEY))                      # wrongly signed
            raw.send_bytes(good)                                           # replayed (same timestamp)
            assert await _until(lambda: stats.rx_bad_signature == 3)
            assert v.counters["rx_setpoints"] == 1
            # a forged frame with a far-future timestamp does not lock the genuine sender out
            raw.send_bytes(_signed(_sp(), OTHER_KEY, timestamp=(1 << 47)))
            raw.send_bytes(_signed(_sp(), KEY))
            assert await _until(lambda: v.counters["rx_setpoints"] == 2)
            assert stats.rx_bad_signature == 4
            await raw.close()
        assert KEY not in tlog.read_bytes() and KEY.hex().encode() not in tlog.read_bytes()

    _run(main())


def test_service_and_emulator_with_the_same_key_talk_and_count_strangers(tmp_path: Path) -> None:
    from offboard.config import load_config
    from offboard.configtools import REPO_ROOT
    from offboard.control.trajectory import hover
    from offboard.service.config import ServiceConfig
    from offboard.service.runner import controller_factory
    from offboard.service.service import OffboardService

    make = controller_factory(load_config(REPO_ROOT / "configs" / "paper.yaml"))
    said: list[str] = []

    async def main() -> None:
        async with Emulator(load_sim_config(None, {}), link_url="udpin://127.0.0.1:0", clock="realtime",
                            signing_key=KEY) as emu:
            port = emu.local_address[1]
            svc = OffboardService(ServiceConfig(read_vehicle_params=False), hover([0, 0, 0]), make, tmp_path,
                                  said.append)
            svc.signing_key = KEY
            await svc.open(f"udpout://127.0.0.1:{port}")
            try:
                assert await _until(lambda: svc.flavor is not None and svc.last_sample is not None)
                assert emu.link.stats.rx_bad_signature == 0 and svc.link.stats.rx_bad_signature == 0
                # a stranger on the service's link: unsigned, and another system id
                stranger = await open_link(f"udpout://127.0.0.1:{svc.link.local_address[1]}", system_id=7,
                                           component_id=1)
                stranger.send(mav.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3))
                assert await _until(lambda: svc.link.stats.rx_bad_signature >= 1)
                # ... signed with the right key but another system: ignored and counted
                signed_stranger = await open_link(f"udpout://127.0.0.1:{svc.link.local_address[1]}", system_id=7,
                                                  component_id=1, signing_key=KEY)
                before = svc.ignored_other_system
                signed_stranger.send(mav.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3))
                assert await _until(lambda: svc.ignored_other_system == before + 1)
                assert svc.flavor is not None and svc.vehicle_component == 1
                await stranger.close()
                await signed_stranger.close()
            finally:
                await svc.close()
        logs = b"".join(p.read_bytes() for p in tmp_path.iterdir() if p.is_file())
        assert KEY not in logs and KEY.hex().encode() not in logs
        assert not any(KEY.hex() in m for m in said)

    _run(main())


def test_emulator_ignores_and_counts_setpoints_and_commands_for_another_target() -> None:
    async def main() -> None:
        async with Emulator(load_sim_config(None, {}), link_url="udpin://127.0.0.1:0", clock="lockstep",
                            lockstep_timeout_s=3600.0) as emu:
            raw = await open_link(f"udpout://127.0.0.1:{emu.local_address[1]}", system_id=1, component_id=191)
            v = emu.vehicle
            raw.send(mav.MAVLink_set_attitude_target_message(0, 2, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.6))
            raw.send(mav.MAVLink_set_attitude_target_message(0, 1, 5, 7, [1, 0, 0, 0], 0, 0, 0, 0.6))
            raw.send(mav.MAVLink_command_long_message(2, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196, 0, 0, 0,
                                                      0, 0))
            assert await _until(lambda: v.counters["rx_other_target"] == 3)
            assert v.counters["rx_setpoints"] == 0 and not v.armed
            await raw.close()

    _run(main())
