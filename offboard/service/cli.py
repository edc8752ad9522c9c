"""``offboard run`` (fly a vehicle over MAVLink) and ``offboard demo`` (emulator + service, end to end)."""

from __future__ import annotations

import argparse
import json
import math
import signal
import time
from pathlib import Path

from offboard.control.names import CONTROLLERS, PX4_POSITION
from offboard.service.names import LANDING_BY, TAKEOFF_BY


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``run`` and ``demo`` to the ``offboard`` command."""
    run = sub.add_parser("run", help="fly the neuro-adaptive backstepping law over a MAVLink link",
                         description="Fly the paper's law on a PX4/ArduPilot vehicle (or the emulator) over MAVLink."
                                     " Default link: --udp :14540 (PX4 SITL's offboard port).")
    link = run.add_mutually_exclusive_group()
    link.add_argument("--udp", metavar="[HOST]:PORT", help="listen on UDP (like MAVSDK udpin), default :14540")
    link.add_argument("--udp-out", metavar="HOST:PORT", help="send to HOST:PORT over UDP")
    link.add_argument("--tcp", metavar="HOST:PORT", help="connect over TCP (reconnects)")
    link.add_argument("--serial", metavar="DEVICE[:BAUD]", help="serial port (raw termios)")
    run.add_argument("--config", type=Path, default=None, help="service settings (default configs/service.yaml)")
    run.add_argument("--controller-config", type=Path, default=None,
                     help="the law's scenario file (default: controller_config of the service settings)")
    run.add_argument("--vehicle", type=Path, default=None, metavar="FILE",
                     help="the vehicle file (configs/vehicles/*.yaml): the mass, hover thrust and actuator limits "
                          "the outputs are normalized with until the vehicle publishes its own (default: the "
                          "paper's 1 kg vehicle)")
    run.add_argument("--mode", choices=("paper", "faithful"), default=None, help="the law's mode")
    run.add_argument("--controller", choices=CONTROLLERS, default=None,
                     help="what flies the vehicle (default loop.controller of the service settings, nab): the law"
                          " (nab), the law with frozen networks (nab-frozen), geometric SE(3) (se3, se3-integral),"
                          " or the vehicle's own position controller fed the reference as SET_POSITION_TARGET_LOCAL_NED"
                          " (px4-position)")
    run.add_argument("--gains", type=Path, default=None, metavar="FILE",
                     help="the controller's gains from this file (configs/baselines/gains.yaml; default loop.gains,"
                          " else the controller's defaults); px4-position: MPC_* parameters set on the vehicle"
                          " with PARAM_SET before arming")
    run.add_argument("--output", choices=("attitude", "torque"), default=None, help="setpoint type")
    run.add_argument("--rate", type=float, default=None, metavar="HZ", help="maximum control rate")
    run.add_argument("--arm", action="store_true", help="arm the vehicle from here")
    run.add_argument("--takeover", action="store_true",
                     help="take over a vehicle that is already armed (flying in Position or Hold): the law flies it"
                          " from where it is; without this flag (or --arm) an armed vehicle is left alone")
    run.add_argument("--end", choices=("hold", "land"), default=None, help="what to do after the hold")
    run.add_argument("--trajectory-start", choices=("current", "config"), default=None,
                     help="fly the reference moved to where the vehicle is when the trajectory starts (current; after"
                          " a take-off from the ground: at the take-off altitude) or as written (config: joined in the"
                          " air); default mission.trajectory_start")
    run.add_argument("--takeoff", choices=TAKEOFF_BY, default=None,
                     help="who takes off a vehicle on the ground: law (spool-up, thrust ramp, lift-off, the law's"
                          " climb; default mission.takeoff), px4 (AUTO.TAKEOFF, then OFFBOARD in the air) or reference"
                          " (the law flies the reference from the ground as written after the spool-up: the paper's"
                          " climb)")
    run.add_argument("--landing", choices=LANDING_BY, default=None,
                     help="who lands at the end (--end land): law (descent at MPC_LAND_SPEED, touchdown, thrust cut,"
                          " disarm; default mission.landing) or px4 (AUTO.LAND)")
    run.add_argument("--target-system", type=int, default=None, help="system id of the vehicle to fly")
    run.add_argument("--log-dir", type=Path, default=None, help="logs directory (default out/logs/run-<time>)")
    run.add_argument("--mission", type=Path, default=None, metavar="FILE",
                     help="fly the reference of this mission file (a reference: section, e.g. configs/missions/"
                          "figure8.yaml) instead of the controller config's")
    run.add_argument("--signing-key", type=Path, default=None, metavar="FILE",
                     help="MAVLink 2 signing key (32 bytes, chmod 600): sign, and reject unsigned frames")
    run.add_argument("--force", action="store_true",
                     help="fly even when the law linearized at hover is unstable for this output (offboard check)")
    run.set_defaults(handler=_run)

    demo = sub.add_parser("demo", help="emulator + service over loopback UDP: the paper's flight, end to end",
                          description="Start the PX4-like emulator and the service over loopback UDP in lockstep,"
                                      " fly arm -> take-off -> trajectory -> hold -> landing, write figures,"
                                      " metrics.json and the logs.")
    demo.add_argument("--out", type=Path, default=Path("out/demo"), help="output directory (default out/demo)")
    demo.add_argument("--output", choices=("attitude", "torque"), default="attitude",
                      help="setpoint type (attitude: the rigid-body vehicle with its PX4-like inner loop;"
                           " torque: the paper's plant)")
    demo.add_argument("--realtime", action="store_true", help="pace by the wall clock instead of lockstep")
    demo.add_argument("--controller", choices=CONTROLLERS, default="nab",
                      help="what flies the vehicle (as offboard run --controller; default nab)")
    demo.add_argument("--no-figures", action="store_true", help="skip the figures")
    demo.add_argument("--takeoff", choices=TAKEOFF_BY, default="law",
                      help="who takes off: law (default), px4 (AUTO.TAKEOFF) or reference, as offboard run --takeoff")
    demo.add_argument("--landing", choices=LANDING_BY, default="law",
                      help="who lands: law (default) or px4 (AUTO.LAND), as offboard run --landing")
    demo.add_argument("--mission", type=Path, default=None, metavar="FILE",
                      help="fly the reference of this mission file (configs/missions/*.yaml) instead of the paper's"
                           " segment")
    demo.add_argument("--vehicle", type=Path, default=None, metavar="FILE",
                      help="the vehicle file (configs/vehicles/*.yaml; default configs/vehicles/default.yaml)")
    demo.add_argument("--controller-config", type=Path, default=None, metavar="FILE",
                      help="the law's file (e.g. written by offboard tune for that vehicle), flown with its own "
                           "gains instead of the demo's tuned ones")
    demo.set_defaults(handler=_demo)


def _service_config(args: argparse.Namespace):  # -> ServiceConfig
    from offboard.service.config import DEFAULT_SERVICE_CONFIG, load_service_config

    cfg = load_service_config(args.config or DEFAULT_SERVICE_CONFIG)
    changes: dict[str, object] = {}
    if args.vehicle is not None:
        changes["vehicle"] = _vehicle_model(args.vehicle)
    if args.controller_config is not None:
        changes["controller_config"] = args.controller_config
    if args.output is not None:
        changes["output"] = args.output
    if args.rate is not None:
        changes["max_rate_hz"] = float(args.rate)
    if args.arm:
        changes["arm"] = True
    if args.takeover:
        changes["takeover"] = True
    if args.end is not None:
        changes["end_action"] = args.end
    if args.trajectory_start is not None:
        changes["trajectory_start"] = args.trajectory_start
    if args.takeoff is not None:
        changes["takeoff"] = args.takeoff
    if args.landing is not None:
        changes["landing"] = args.landing
    if args.controller is not None:
        changes["controller"] = args.controller
    if args.gains is not None:
        changes["gains"] = args.gains
    if args.target_system is not None:
        changes["target_system"] = args.target_system
    return cfg.with_overrides(**changes)


def _vehicle_model(path: Path):  # -> VehicleModel
    """``--vehicle FILE``: what the service normalizes with (``offboard.vehicles.service_vehicle``)."""
    from offboard.errors import UserError
    from offboard.vehicles import load_vehicle_file, service_vehicle

    try:
        return service_vehicle(load_vehicle_file(path))
    except ValueError as exc:  # a ConfigError (one line naming the file and key) or a parameter out of range
        raise UserError(f"--vehicle: {exc}") from None


def _run(args: argparse.Namespace) -> int:
    import asyncio
    import sys

    from offboard.link import EndpointError, LinkError, endpoint_from_flags
    from offboard.service.runner import build_service, run_flight
    from offboard.service.summary import estimate_summary_lines

    def user_error(exc: Exception) -> int:
        # Printed here rather than raised: the link's errors are one line already, exit status 2 like the CLI's.
        print(f"offboard run: error: {exc}", file=sys.stderr)
        return 2

    try:
        endpoint = endpoint_from_flags(udp=args.udp if any((args.udp, args.udp_out, args.tcp, args.serial))
                                       else ":14540", udp_out=args.udp_out, tcp=args.tcp, serial=args.serial)
    except EndpointError as exc:
        return user_error(exc)
    if args.rate is not None and not (math.isfinite(args.rate) and args.rate > 0):
        return user_error(ValueError(f"--rate must be > 0 and finite, got {args.rate:g}"))
    if args.target_system is not None and not 1 <= args.target_system <= 255:
        return user_error(ValueError(f"--target-system must be a MAVLink system id, 1..255, got {args.target_system}"))
    from offboard.config import load_config
    from offboard.configtools import ConfigError
    from offboard.errors import UserError
    from offboard.link.signing import signing_key_option

    key = signing_key_option(args.signing_key)
    if args.gains is not None and not args.gains.is_file():
        raise UserError(f"--gains: file not found: {args.gains}")
    cfg = _service_config(args)
    if args.mode is not None and cfg.controller not in ("nab", "nab-frozen"):
        raise UserError(f"--mode {args.mode}: a mode of the law (nab, nab-frozen); controller {cfg.controller} has "
                        "none")
    try:
        scenario = load_config(cfg.controller_config, output=cfg.output)
    except ConfigError as exc:
        if args.controller_config is None:
            raise
        raise UserError(f"--controller-config: {exc}") from None
    if not args.force and cfg.controller in ("nab", "nab-frozen"):
        message = _unstable(scenario, cfg.output, args.mode, cfg.controller, cfg.gains)
        if message is not None:
            raise UserError(message)
    log_dir = args.log_dir or Path("out") / "logs" / time.strftime("run-%Y%m%d-%H%M%S")
    service = build_service(cfg, log_dir, scenario=scenario, mode=args.mode, mission=args.mission)
    service.signing_key = key
    sends = "position targets" if cfg.controller == PX4_POSITION else f"output {cfg.output}"
    print(f"offboard run: {endpoint.url}{' (signed)' if key is not None else ''}, {sends}, up to "
          f"{cfg.max_rate_hz:g} Hz, system {cfg.target_system}; {_flown_by(service, cfg, scenario.source)}; "
          f"logs in {log_dir}")
    if args.mission is not None:
        from offboard.missions import describe

        print(f"offboard run: mission {args.mission}: {describe(service.reference_template)} "
              f"(trajectory_start: {cfg.trajectory_start})")
    signals: list[int] = []
    try:
        result = asyncio.run(run_flight(service, endpoint, handle_signals=True, signals_received=signals))
    except LinkError as exc:
        return user_error(exc)
    (log_dir / "metrics.json").write_text(json.dumps(result.metrics, indent=2, default=str) + "\n")
    if signals:
        name = signal.Signals(signals[0]).name
        print(f"offboard run: stopped by {name}: {result.message}; logs and metrics.json in {log_dir}")
        return 128 + signals[0]  # 130 for Ctrl-C, as a shell reports it
    print(f"offboard run: {result.message}; logs and metrics.json in {log_dir}")
    for line in estimate_summary_lines(result.metrics):
        print(f"  {line}")
    return 0 if result.ok else 1


def _flown_by(service, cfg, source: str) -> str:  # service: OffboardService, cfg: ServiceConfig
    """What flies: the controller, the law's mode and file, the gains' file."""
    gains = f", gains {cfg.gains}" if cfg.gains is not None else ""
    if cfg.controller == PX4_POSITION:
        return f"controller {PX4_POSITION} (the vehicle's own position controller flies the reference)"
    if cfg.controller in ("nab", "nab-frozen"):
        from offboard.control.law import MODES

        law = service.make_controller().law  # LawParams (the law's and the frozen law's)
        mode = next(name for name, code in MODES.items() if code == law.mode)
        return f"controller {cfg.controller} (law in {mode} mode from {source}{gains})"
    return f"controller {cfg.controller} (the vehicle of {source}{gains})"


def _unstable(scenario, output: str, mode: str | None, controller: str = "nab",
              gains_file: Path | None = None) -> str | None:  # scenario: ScenarioConfig
    """The one-line refusal of a law (``nab``, ``nab-frozen``, with the position gains of ``gains_file`` when
    given) that is unstable at hover with ``output``, or None (``offboard.analysis``)."""
    import dataclasses

    from offboard.analysis import check_controller, refusal
    from offboard.service.runner import controller_gains

    if scenario.controller is None:
        return None
    law = scenario.with_mode(mode).law if mode is not None else scenario.law
    gains = controller_gains(controller, gains_file)
    if gains is not None:
        try:
            law = gains.applied_to(law)
        except ValueError as exc:
            return f"{gains_file}: controllers.{controller}.gains: {exc}"
    return refusal(check_controller(dataclasses.replace(scenario.controller, law=law), output), scenario.source)


def _demo(args: argparse.Namespace) -> int:
    from offboard.service.demo import run_demo

    return run_demo(args.out, output=args.output, lockstep=not args.realtime, figures=not args.no_figures,
                    mission=args.mission, controller=args.controller, takeoff=args.takeoff, landing=args.landing,
                    vehicle=args.vehicle, controller_config=args.controller_config)
