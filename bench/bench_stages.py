"""Where a state sample's time goes: each stage of the service's path, timed alone, paced and back to back.

The stages of ``offboard run`` between a datagram's receipt and its answer's ``sendto``, run in this process on
the same ODOMETRY datagrams as the latency harness: decode (the link's fast path, and pymavlink's for
comparison), state conversion (``sample_from_odometry``), the law and its setpoint (``control_step``), the
SET_ATTITUDE_TARGET's fields (``attitude_target_fields``) and their frame (``encode_set_attitude_target``, as the
link sends the service's setpoints; pymavlink's message object and ``pack`` for comparison), ``sendto``; and the
.tlog write of the received frame, which the link does after the answer is sent. The service's hot case takes
none of the decoded path's stages: the fused step (``offboard.service.hot_path``: one compiled call from the
datagram's bytes to the answer's frame, the reference sampled inside it), timed on a second controller fed the
same samples, then ``sendto``; both controllers fly the reference the mission would fly from the first sample;
the share of samples it answered is reported (the others take the decoded path).
Paced: one sample per period at 250 Hz, the process idle in between, as in flight (caches and branch predictors
cool down between samples); back to back: the same code in a hot loop. The event loop's wake-up and the sockets'
cost are the latency harness' ``raw`` row (an asyncio echo that decodes nothing). The figures go to
``out/bench/stages.json`` (``python -m bench.tables`` puts them in docs/service.md).

The emulator's side of the same loop, on the default vehicle (configs/vehicles/default.yaml) flying SET_ATTITUDE_TARGET
in Offboard, back to back: a vehicle step (4 ms: inner loops, 1 kHz physics, wind, sensors) with the compiled
inner loops and with their Python composition, building and encoding the ODOMETRY of a state sample (fast path and
pymavlink), decoding the answer (fast path and pymavlink) and handing it to the vehicle; with the cost of one
simulated second at 250 steps and 100 samples (``emulator`` in the same file).
"""

from __future__ import annotations

import datetime as dt
import json
import socket
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from bench._common import NAN21, REPO

RATE_HZ = 250.0
N_PACED = 1500
N_HOT = 5000
RESULTS = REPO / "out" / "bench" / "stages.json"
FUSED = "fused step (reference + kernel)"


def _frames(n: int) -> list[bytes]:
    from bench.latency import _service_reference

    ref = _service_reference()
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    out = []
    for k in range(n):
        p, v = ref.sample(min(k / RATE_HZ, 60.0))[:2]
        msg = mavlink2.MAVLink_odometry_message(
            int(round(k * 1e6 / RATE_HZ)), mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_LOCAL_NED, float(p[0]),
            float(p[1]), -float(p[2]), [1.0, 0.0, 0.0, 0.0], float(v[0]), float(v[1]), -float(v[2]), 0.0, 0.0, 0.0,
            NAN21, NAN21, 0, 0, 100)
        out.append(bytes(msg.pack(mav)))
        mav.seq = (mav.seq + 1) % 256
    return out


def measure_stages(n: int, paced: bool) -> dict[str, dict[str, float]]:
    """Median and p99 (µs) of each stage over ``n`` samples."""
    from offboard.link.codec import CodecStats, FrameParser, encode_set_attitude_target, new_codec
    from offboard.link.tlog import TlogWriter
    from offboard.service.config import DEFAULT_SERVICE_CONFIG, load_service_config
    from offboard.service.hot_path import AttitudeHotPath, peek_time_s
    from offboard.service.mission import START_WITHIN_M, join_into
    from offboard.service.phases import Phase
    from offboard.service.runner import build_service
    from offboard.service.state import sample_from_odometry
    from offboard.service.step import attitude_target_fields, control_step

    service = build_service(load_service_config(DEFAULT_SERVICE_CONFIG), None, say=lambda _: None)
    fast = FrameParser(new_codec(255, 190), CodecStats())
    frames = _frames(n)
    # the reference the mission flies from the first sample (the trajectory moved to it, or a join into it)
    template = service.reference_template
    flown = join_into(template, template.t0_s, sample_from_odometry(fast.feed_datagram(frames[0])[0], 0.0),
                      START_WITHIN_M)
    cfg, controller = service.cfg, service.make_controller()
    controller.set_reference(flown)
    fused_controller = service.make_controller()
    fused_controller.set_reference(flown)
    hot = AttitudeHotPath(255, 190)
    slow = FrameParser(new_codec(255, 190), CodecStats(), fast=False)
    tx = new_codec(255, 190)
    ref_tx = new_codec(255, 190)
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.setblocking(False)
    out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    addr = sink.getsockname()
    names = ("decode (fast path)", "decode (pymavlink)", "state conversion", "law + setpoint (control_step)",
             "SET_ATTITUDE_TARGET fields", "encode (from the fields)", "message + encode (pymavlink)",
             "sendto", "tlog write of the received frame", FUSED)
    tlog_dir = tempfile.TemporaryDirectory(prefix="bench_stages_")
    tlog = TlogWriter(Path(tlog_dir.name) / "stages.tlog")
    times = {name: np.empty(n) for name in names}
    clock = time.perf_counter
    period = 1.0 / RATE_HZ
    next_t = clock()

    def timed(name: str, k: int, fn: Callable[[], object]) -> object:
        t = clock()
        result = fn()
        times[name][k] = (clock() - t) * 1e6
        return result

    answered = np.zeros(n, dtype=bool)

    def fused(k: int, frame: bytes) -> None:
        t_s = peek_time_s(frame)
        answer = timed(FUSED, k, lambda: hot.run(cfg, fused_controller, frame, t_s, 1, tx.seq))
        answered[k] = answer is not None
        if answer is not None:
            fused_controller.finish_compiled_update(t_s)
        else:  # the decoded path (the first sample initializes the law)
            s = sample_from_odometry(fast.feed_datagram(frame)[0], 0.0)
            control_step(Phase.TRAJECTORY, cfg, s, fused_controller, airborne=True, learning=True)

    for k, frame in enumerate(frames):
        if paced:
            next_t += period
            time.sleep(max(0.0, next_t - clock()))
        if k % 2 == 0:  # the fused step and the decoded path take turns at going first
            fused(k, frame)
        # our path and pymavlink's take turns at going first (the first meets the caches as the idle left them)
        decoders = [("decode (fast path)", fast), ("decode (pymavlink)", slow)][::1 if k % 2 == 0 else -1]
        got = {name: timed(name, k, lambda p=parser, f=frame: p.feed_datagram(f)) for name, parser in decoders}
        msg = got["decode (fast path)"][0]
        s = timed("state conversion", k, lambda m=msg: sample_from_odometry(m, 0.0))
        step = timed("law + setpoint (control_step)", k, lambda s=s: control_step(
            Phase.TRAJECTORY, cfg, s, controller, airborne=True, learning=True))
        fields = timed("SET_ATTITUDE_TARGET fields", k, lambda s=s, sp=step.setpoint:
                       attitude_target_fields(sp, s.t_s, 1, 1))
        encoders = [("encode (from the fields)", lambda f=fields: encode_set_attitude_target(tx, *f)),
                    ("message + encode (pymavlink)",
                     lambda f=fields: mavlink2.MAVLink_set_attitude_target_message(*f).pack(ref_tx))
                    ][::1 if k % 2 == 0 else -1]
        packed = {name: timed(name, k, fn) for name, fn in encoders}
        timed("sendto", k, lambda b=packed["encode (from the fields)"]: out.sendto(b, addr))
        timed("tlog write of the received frame", k, lambda m=msg: tlog.write(m.get_msgbuf(), 0.0))
        if k % 2 == 1:
            fused(k, frame)
        try:
            while True:
                sink.recv(4096)
        except BlockingIOError:
            pass
    sink.close()
    out.close()
    tlog.close()
    tlog_dir.cleanup()
    times[FUSED] = times[FUSED][answered]  # the samples it answered (the others are the decoded path's)
    out = {name: {"p50": float(np.median(v)), "p99": float(np.percentile(v, 99))} for name, v in times.items()}
    out[FUSED]["answered"] = float(np.mean(answered))
    return out


STEP_HZ = 250.0     # the default vehicle's inner-loop steps per simulated second
SAMPLE_HZ = 100.0   # its state samples (ODOMETRY answered one by one in lockstep)
N_EMULATOR = 3000


def _flying_vehicle(fused: bool):
    """The default vehicle armed in Offboard on attitude setpoints, 1 s into its climb."""
    from sim_bridge.config import load_sim_config
    from sim_bridge.vehicle import Vehicle

    v = Vehicle(load_sim_config(REPO / "configs" / "vehicles" / "default.yaml",
                                {"vehicle": {"estimator_init_s": 0.0}}))
    v.loops.fused = fused and v.loops.fused
    for msg in (mavlink2.MAVLink_command_long_message(1, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0,
                                                      0, 0),
                _attitude_target(0, 0.6),
                mavlink2.MAVLink_command_long_message(1, 1, mavlink2.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0)):
        msg._header = mavlink2.MAVLink_header(msg.id, srcSystem=255, srcComponent=190)  # from a ground station
        v.handle(msg)
    for k in range(round(1.0 / v.dt_s)):
        if k % 5 in (0, 2):
            v.handle(_attitude_target(k, 0.6))
        v.step()
    v.poll()
    return v


def _attitude_target(k: int, thrust: float) -> mavlink2.MAVLink_set_attitude_target_message:
    roll = 0.05 * np.sin(0.01 * k)
    msg = mavlink2.MAVLink_set_attitude_target_message(
        4 * k, 1, 1, 7, [float(np.cos(roll / 2)), float(np.sin(roll / 2)), 0.0, 0.0], 0.0, 0.0, 0.0, thrust)
    msg._header = mavlink2.MAVLink_header(msg.id, srcSystem=255, srcComponent=190)
    return msg


def measure_emulator(n: int = N_EMULATOR) -> dict[str, dict[str, float]]:
    """Median and p99 (µs) of the emulator's stages over ``n`` steps of two identical flights (compiled and Python
    inner loops, taking turns), and the cost of a simulated second (ms) from the medians."""
    from offboard.link.codec import CodecStats, FrameParser, encode, new_codec
    from sim_bridge import telemetry as tm

    fast_v, slow_v = _flying_vehicle(True), _flying_vehicle(False)
    tx, ref_tx = new_codec(1, 1), new_codec(1, 1)
    service_tx = new_codec(255, 190)
    fast = FrameParser(new_codec(1, 1), CodecStats())
    slow = FrameParser(new_codec(1, 1), CodecStats(), fast=False)
    names = ("vehicle step (compiled inner loops)", "vehicle step (Python inner loops)", "ODOMETRY build",
             "ODOMETRY encode (fast path)", "ODOMETRY encode (pymavlink)", "SET_ATTITUDE_TARGET decode (fast path)",
             "SET_ATTITUDE_TARGET decode (pymavlink)", "SET_ATTITUDE_TARGET into the vehicle")
    times = {name: np.empty(n) for name in names}
    clock = time.perf_counter
    for k in range(n):
        frame = encode(service_tx, _attitude_target(250 + k, 0.56))
        for v, label in ((fast_v, names[0]), (slow_v, names[1]))[::1 if k % 2 == 0 else -1]:
            t = clock()
            v.step()
            times[label][k] = (clock() - t) * 1e6
        t = clock()
        odometry = tm.odometry(fast_v.published())
        times["ODOMETRY build"][k] = (clock() - t) * 1e6
        encoders = [("ODOMETRY encode (fast path)", lambda m=odometry: encode(tx, m)),
                    ("ODOMETRY encode (pymavlink)", lambda m=odometry: m.pack(ref_tx))][::1 if k % 2 == 0 else -1]
        for label, fn in encoders:
            t = clock()
            fn()
            times[label][k] = (clock() - t) * 1e6
        decoded = {}
        for label, parser in [("SET_ATTITUDE_TARGET decode (fast path)", fast),
                              ("SET_ATTITUDE_TARGET decode (pymavlink)", slow)][::1 if k % 2 == 0 else -1]:
            t = clock()
            decoded[label] = parser.feed_datagram(frame)
            times[label][k] = (clock() - t) * 1e6
        msg = decoded["SET_ATTITUDE_TARGET decode (fast path)"][0]
        t = clock()
        fast_v.handle(msg)
        times["SET_ATTITUDE_TARGET into the vehicle"][k] = (clock() - t) * 1e6
        slow_v.handle(decoded["SET_ATTITUDE_TARGET decode (pymavlink)"][0])
        fast_v.poll()
        slow_v.poll()
    if not np.array_equal(fast_v.true_state().position_ned_m, slow_v.true_state().position_ned_m):
        raise RuntimeError("the compiled and the Python inner loops flew different flights")
    out = {name: {"p50": float(np.median(v)), "p99": float(np.percentile(v, 99))} for name, v in times.items()}
    per_sample = sum(out[name]["p50"] for name in ("ODOMETRY build", "ODOMETRY encode (fast path)",
                                                   "SET_ATTITUDE_TARGET decode (fast path)",
                                                   "SET_ATTITUDE_TARGET into the vehicle"))
    out["per simulated second, compiled + fast paths"] = {
        "ms": (STEP_HZ * out[names[0]]["p50"] + SAMPLE_HZ * per_sample) / 1e3}
    per_sample_slow = sum(out[name]["p50"] for name in ("ODOMETRY build", "ODOMETRY encode (pymavlink)",
                                                        "SET_ATTITUDE_TARGET decode (pymavlink)",
                                                        "SET_ATTITUDE_TARGET into the vehicle"))
    out["per simulated second, Python loops + pymavlink"] = {
        "ms": (STEP_HZ * out[names[1]]["p50"] + SAMPLE_HZ * per_sample_slow) / 1e3}
    return out


def _print_emulator(stages: dict[str, dict[str, float]]) -> None:
    print(f"  emulator, default vehicle in Offboard (attitude setpoints), back to back, {N_EMULATOR} steps:")
    for name, s in stages.items():
        if "ms" in s:
            print(f"    {name:46s} {s['ms']:6.2f} ms ({STEP_HZ:g} steps, {SAMPLE_HZ:g} samples)")
        else:
            print(f"    {name:46s} p50 {s['p50']:7.1f} us   p99 {s['p99']:7.1f} us")


def _print(title: str, stages: dict[str, dict[str, float]]) -> None:
    print(f"  {title}")
    for name, s in stages.items():
        print(f"    {name:32s} p50 {s['p50']:7.1f} us   p99 {s['p99']:7.1f} us")
    on_path = [n for n in stages if "pymavlink" not in n and "tlog" not in n and n != FUSED]
    print(f"    {'sum on the path (fast paths)':32s} p50 {sum(stages[n]['p50'] for n in on_path):7.1f} us")
    if FUSED in stages:
        print(f"    {'sum on the path (fused step)':32s} p50 {stages[FUSED]['p50'] + stages['sendto']['p50']:7.1f} us"
              f"   ({stages[FUSED]['answered']:.0%} of the samples answered by the fused step)")


def main(run: Callable[[int, bool], dict[str, dict[str, float]]] = measure_stages,
         emulator: Callable[[], dict[str, dict[str, float]]] = measure_emulator) -> None:
    paced, hot = run(N_PACED, True), run(N_HOT, False)
    _print(f"paced at {RATE_HZ:g} Hz (idle between samples), {N_PACED} samples:", paced)
    _print(f"back to back, {N_HOT} samples:", hot)
    emu = emulator()
    _print_emulator(emu)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps({"date": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
                                   "rate_hz": RATE_HZ, "paced": paced, "hot": hot, "emulator": emu}, indent=1)
                       + "\n")
    print(f"  figures in {RESULTS}")


if __name__ == "__main__":
    main()
