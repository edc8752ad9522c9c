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
        description="PX4-like MAVLink vehicle emulator. By default it behaves like PX4 SITL's offboard link: "
                    "it sends to 127.0.0.1:14540 from local port 14580 and answers whichever address talks "
                    "to it. With only --udp-in it listens there and answers whoever sends last.")
    p.add_argument("--config", type=Path, help="emulator YAML (configs/sim/*.yaml); default: built-in defaults")
    p.add_argument("--udp-out", metavar="HOST:PORT", help=f"send to HOST:PORT (default {DEFAULT_UDP_OUT})")
    p.add_argument("--udp-in", metavar="[HOST]:PORT",
                   help=f"local address to bind (default {DEFAULT_UDP_IN}); alone: listen only")
    clock = p.add_mutually_exclusive_group()
    clock.add_argument("--lockstep", action="store_true",
                       help="advance simulated time one step per received setpoint (or after a timeout)")
    clock.add_argument("--realtime", action="store_true", help="pace by the wall clock (default)")
    p.add_argument("--speed", type=float, help="real-time speed factor (default 1.0; only with --realtime)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S simulated seconds")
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


def _with_host(text: str, default_host: str) -> str:
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = "", text
    return f"{host or default_host}:{port}"


def run(args: argparse.Namespace) -> int:
    from offboard.cli import UserError
    from offboard.link import EndpointError, LinkError
    from sim_bridge.config import load_sim_config
    from sim_bridge.emulator import Emulator

    if args.speed is not None and args.lockstep:
        raise UserError("--speed applies to --realtime only")
    if args.speed is not None and not (math.isfinite(args.speed) and args.speed > 0.0):
        raise UserError(f"--speed must be > 0 and finite, got {args.speed:g}")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0.0):
        raise UserError(f"--duration must be > 0 and finite, got {args.duration:g}")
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
    from offboard.cli import signing_key_option

    key = signing_key_option(args.signing_key)

    async def main() -> dict[str, object]:
        emu = Emulator(cfg, link_url=url, clock=clock, speed=args.speed, tlog_path=args.tlog, signing_key=key)
        await emu.start()
        loop = asyncio.get_running_loop()
        stop = asyncio.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)
        start = (f", airborne at {cfg.vehicle.start_altitude_m:g} m in {emu.vehicle.mode.label}"
                 if cfg.vehicle.airborne else "")
        print(f"offboard sim: {emu.clock} {cfg.plant.model} vehicle on {url} (local {emu.local_address}){start}; "
              "Ctrl-C stops", flush=True)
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
