"""Where a state sample's time goes: each stage of the service's path, timed alone, paced and back to back.

The stages of ``offboard run`` between a datagram's receipt and its answer's ``sendto``, run in this process on
the same ODOMETRY datagrams as the latency harness: decode (the link's fast path, and pymavlink's for
comparison), state conversion (``sample_from_odometry``), the law and its setpoint (``control_step``), building
the SET_ATTITUDE_TARGET, encoding it (fast path and pymavlink), ``sendto``; and the .tlog write of the received
frame, which the link now does after the answer is sent. Paced: one sample per period at
250 Hz, the process idle in between, as in flight (caches and branch predictors cool down between samples);
back to back: the same code in a hot loop. The event loop's wake-up and the sockets' cost are the latency
harness' ``raw`` row (an asyncio echo that decodes nothing). The figures go to ``out/bench/stages.json``
(``python -m bench.tables`` puts them in docs/service.md).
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


def _frames(n: int) -> list[bytes]:
    from bench.latency import _service_reference

    ref = _service_reference()
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    out = []
    for k in range(n):
        p, v, _, _ = ref.sample(min(k / RATE_HZ, 60.0))
        msg = mavlink2.MAVLink_odometry_message(
            int(round(k * 1e6 / RATE_HZ)), mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_LOCAL_NED, float(p[0]),
            float(p[1]), -float(p[2]), [1.0, 0.0, 0.0, 0.0], float(v[0]), float(v[1]), -float(v[2]), 0.0, 0.0, 0.0,
            NAN21, NAN21, 0, 0, 100)
        out.append(bytes(msg.pack(mav)))
        mav.seq = (mav.seq + 1) % 256
    return out


def measure_stages(n: int, paced: bool) -> dict[str, dict[str, float]]:
    """Median and p99 (µs) of each stage over ``n`` samples."""
    from offboard.link.codec import FrameParser, LinkStats, encode, new_codec
    from offboard.link.tlog import TlogWriter
    from offboard.service.config import load_service_config
    from offboard.service.phases import Phase
    from offboard.service.runner import DEFAULT_SERVICE_CONFIG, build_service
    from offboard.service.state import sample_from_odometry
    from offboard.service.step import control_step

    service = build_service(load_service_config(DEFAULT_SERVICE_CONFIG), None, say=lambda _: None)
    cfg, controller = service.cfg, service.make_controller()
    controller.set_reference(service.reference_template)
    fast = FrameParser(new_codec(255, 190), LinkStats())
    slow = FrameParser(new_codec(255, 190), LinkStats(), fast=False)
    tx = new_codec(255, 190)
    ref_tx = new_codec(255, 190)
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.setblocking(False)
    out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    addr = sink.getsockname()
    frames = _frames(n)
    names = ("decode (fast path)", "decode (pymavlink)", "state conversion", "law + setpoint (control_step)",
             "SET_ATTITUDE_TARGET object", "encode (fast path)", "encode (pymavlink)", "sendto",
             "tlog write of the received frame")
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

    for k, frame in enumerate(frames):
        if paced:
            next_t += period
            time.sleep(max(0.0, next_t - clock()))
        # our path and pymavlink's take turns at going first (the first meets the caches as the idle left them)
        decoders = [("decode (fast path)", fast), ("decode (pymavlink)", slow)][::1 if k % 2 == 0 else -1]
        got = {name: timed(name, k, lambda p=parser, f=frame: p.feed_datagram(f)) for name, parser in decoders}
        msg = got["decode (fast path)"][0]
        s = timed("state conversion", k, lambda m=msg: sample_from_odometry(m, 0.0))
        step = timed("law + setpoint (control_step)", k, lambda s=s: control_step(
            Phase.TRAJECTORY, cfg, s, controller, airborne=True, learning=True))
        sp = step.setpoint
        q, r = sp.q_ned_frd, sp.body_rates_frd_rad_s
        sat = timed("SET_ATTITUDE_TARGET object", k, lambda s=s, sp=sp, q=q, r=r:
                    mavlink2.MAVLink_set_attitude_target_message(
                        int(round(s.t_s * 1e3)) & 0xFFFFFFFF, 1, 1, sp.type_mask,
                        [float(q[0]), float(q[1]), float(q[2]), float(q[3])], float(r[0]), float(r[1]),
                        float(r[2]), float(sp.thrust)))
        encoders = [("encode (fast path)", lambda m=sat: encode(tx, m)),
                    ("encode (pymavlink)", lambda m=sat: m.pack(ref_tx))][::1 if k % 2 == 0 else -1]
        packed = {name: timed(name, k, fn) for name, fn in encoders}
        timed("sendto", k, lambda b=packed["encode (fast path)"]: out.sendto(b, addr))
        timed("tlog write of the received frame", k, lambda m=msg: tlog.write(m.get_msgbuf(), 0.0))
        try:
            while True:
                sink.recv(4096)
        except BlockingIOError:
            pass
    sink.close()
    out.close()
    tlog.close()
    tlog_dir.cleanup()
    return {name: {"p50": float(np.median(v)), "p99": float(np.percentile(v, 99))} for name, v in times.items()}


def _print(title: str, stages: dict[str, dict[str, float]]) -> None:
    print(f"  {title}")
    for name, s in stages.items():
        print(f"    {name:32s} p50 {s['p50']:7.1f} us   p99 {s['p99']:7.1f} us")
    on_path = [n for n in stages if "pymavlink" not in n and "tlog" not in n]
    print(f"    {'sum on the path (fast paths)':32s} p50 {sum(stages[n]['p50'] for n in on_path):7.1f} us")


def main(run: Callable[[int, bool], dict[str, dict[str, float]]] = measure_stages) -> None:
    paced, hot = run(N_PACED, True), run(N_HOT, False)
    _print(f"paced at {RATE_HZ:g} Hz (idle between samples), {N_PACED} samples:", paced)
    _print(f"back to back, {N_HOT} samples:", hot)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps({"date": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
                                   "rate_hz": RATE_HZ, "paced": paced, "hot": hot}, indent=1) + "\n")
    print(f"  figures in {RESULTS}")


if __name__ == "__main__":
    main()
