"""``offboard sim``: run the PX4-like emulator on a UDP socket until interrupted."""

from __future__ import annotations

import argparse
import asyncio
import logging
import math
import signal
from pathlib import Path

DEFAULT_UDP_OUT = "127.0.0.1:14540"
DEFAULT_UDP_IN = ":14580"


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "sim", help="run the PX4-like MAVLink vehicle emulator",
        description="PX4-like MAVLink vehicle emulator. By default it behaves like PX4 SITL: the offboard link "
                    "sends to 127.0.0.1:14540 from local port 14580 and answers whichever address talks "
                    "to it (with only --udp-in it listens there and answers whoever sends last), and a ground "
                    "station link sends to 127.0.0.1:14550 (QGroundControl's port) with its own streams.")
    p.add_argument("--vehicle", dest="config", type=Path, metavar="FILE",
                   help="the vehicle file (configs/vehicles/*.yaml); default: the emulator's built-in vehicle, "
                        "configs/vehicles/ideal.yaml's with the estimator at PX4's 100 Hz (offboard demo flies "
                        "configs/vehicles/default.yaml)")
    p.add_argument("--udp-out", metavar="HOST:PORT", help=f"send to HOST:PORT (default {DEFAULT_UDP_OUT})")
    p.add_argument("--udp-in", metavar="[HOST]:PORT",
                   help=f"local address to bind (default {DEFAULT_UDP_IN}); alone: listen only")
    clock = p.add_mutually_exclusive_group()
    clock.add_argument("--lockstep", action="store_true",
                       help="virtual time as fast as the machine allows, waiting at each state sample for the "
                            "controller's answer (deterministic)")
    clock.add_argument("--realtime", action="store_true", help="pace by the wall clock (default)")
    p.add_argument("--speed", type=float, help="real-time speed factor (default 1.0; only with --realtime)")
    p.add_argument("--controller-latency", type=float, metavar="S",
                   help="lockstep: virtual seconds from a state sample to its answer's effect "
                        "(default clock.controller_latency_s, 0.004)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S simulated seconds")
    gcs = p.add_mutually_exclusive_group()
    gcs.add_argument("--gcs-udp-out", metavar="HOST:PORT",
                     help="ground station link: send to HOST:PORT (default gcs.udp_out, 127.0.0.1:14550)")
    gcs.add_argument("--no-gcs", action="store_true", help="no ground station link")
    p.add_argument("--airborne", type=float, metavar="ALT_M",
                   help="start armed and hovering ALT_M metres above the ground, as if a pilot had taken off "
                        "(in vehicle.start_mode of the config: position by default, or hold)")
    p.add_argument("--tlog", type=Path, help="write every sent and received message to this .tlog")
    p.add_argument("--signing-key", type=Path, metavar="FILE",
                   help="MAVLink 2 signing key (32 bytes, chmod 600): sign, and reject unsigned frames")
    p.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    p.set_defaults(handler=run)


def link_url_from_flags(udp_out: str | None, udp_in: str | None) -> str:
    """The offboard.link URL for ``--udp-out`` / ``--udp-in`` (see ``offboard sim --help``)."""
    if udp_in is not None and udp_out is None:
        return f"udpin://{_with_host(udp_in, '0.0.0.0')}"
    local = _with_host(udp_in if udp_in is not None else DEFAULT_UDP_IN, "0.0.0.0")
    return f"udpout://{udp_out or DEFAULT_UDP_OUT}?local={local}&follow=1"


def gcs_link_url(udp_out: str | None) -> str | None:
    """The offboard.link URL of the ground station link sending to ``udp_out`` (HOST:PORT), None for none.

    As PX4 SITL's: it sends to the ground station's port and answers whoever talks to it (any free local port)."""
    return None if udp_out is None else f"udpout://{udp_out}?local=0.0.0.0:0&follow=1"


def _host_port(text: str, flag: str) -> None:
    from offboard.errors import UserError

    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise UserError(f"{flag} must be HOST:PORT, got {text!r}")


def _with_host(text: str, default_host: str) -> str:
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = "", text
    return f"{host or default_host}:{port}"


def run(args: argparse.Namespace) -> int:
    from offboard.errors import UserError
    from offboard.link import EndpointError, LinkError
    from sim_bridge.config import load_sim_config
    from sim_bridge.emulator import Emulator

    if args.speed is not None and args.lockstep:
        raise UserError("--speed applies to --realtime only")
    if args.speed is not None and not (math.isfinite(args.speed) and args.speed > 0.0):
        raise UserError(f"--speed must be > 0 and finite, got {args.speed:g}")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0.0):
        raise UserError(f"--duration must be > 0 and finite, got {args.duration:g}")
    if args.controller_latency is not None:
        if args.realtime:
            raise UserError("--controller-latency applies to --lockstep only")
        if not (math.isfinite(args.controller_latency) and 0.0 <= args.controller_latency <= 1.0):
            raise UserError(f"--controller-latency must be between 0 and 1 s, got {args.controller_latency:g}")
    if args.gcs_udp_out is not None:
        _host_port(args.gcs_udp_out, "--gcs-udp-out")
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(asctime)s %(levelname)s %(message)s")
    cfg = load_sim_config(args.config)
    if args.airborne is not None:
        try:
            cfg = cfg.with_airborne_start(args.airborne)
        except ValueError as exc:
            raise UserError(f"--airborne: {exc}") from None
    clock = "lockstep" if args.lockstep else ("realtime" if args.realtime else None)
    url = link_url_from_flags(args.udp_out, args.udp_in)
    gcs_url = gcs_link_url(None if args.no_gcs or (not cfg.gcs.enabled and args.gcs_udp_out is None)
                           else args.gcs_udp_out or cfg.gcs.udp_out)
    from offboard.link.signing import signing_key_option

    key = signing_key_option(args.signing_key)
    from sim_bridge.warm import warm_up_emulator  # before the clock and the first heartbeat

    warm_up_emulator(cfg, lambda text: print(f"offboard sim: {text}", flush=True))

    async def main() -> dict[str, object]:
        emu = Emulator(cfg, link_url=url, clock=clock, speed=args.speed, tlog_path=args.tlog, signing_key=key,
                       controller_latency_s=args.controller_latency, gcs_link_url=gcs_url)
        await emu.start()
        loop = asyncio.get_running_loop()
        stop = asyncio.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)
        start = (f", airborne at {cfg.vehicle.start_altitude_m:g} m in {emu.vehicle.mode.label}"
                 if cfg.vehicle.airborne else "")
        gcs_text = f"; ground station link to {gcs_url.split('://')[1].split('?')[0]}" if gcs_url else ""
        clock_text = (f"lockstep (controller latency {emu.controller_latency_s * 1e3:g} ms)"
                      if emu.clock == "lockstep" else f"realtime (speed {emu.speed:g})")
        print(f"offboard sim: {clock_text} {cfg.plant.model} vehicle on {url} (local {emu.local_address}){start}"
              f"{gcs_text}; Ctrl-C stops", flush=True)
        try:
            if args.duration is not None:
                waiter = asyncio.ensure_future(emu.wait_for(lambda v: v.time_s >= args.duration, float("inf")))
                stopper = asyncio.ensure_future(stop.wait())
                await asyncio.wait({waiter, stopper}, return_when=asyncio.FIRST_COMPLETED)
                waiter.cancel()
                stopper.cancel()
            else:
                await stop.wait()
        finally:
            counters = emu.counters()
            await emu.stop()
        return counters

    try:
        counters = asyncio.run(main())
    except (LinkError, EndpointError) as exc:
        raise UserError(str(exc)) from None
    summary = ", ".join(f"{k}={v}" for k, v in sorted(counters.items()) if v)
    print(f"offboard sim: stopped; {summary}", flush=True)
    return 0
