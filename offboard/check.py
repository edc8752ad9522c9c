"""``offboard check CONFIG``: Theorem 1's margins and the law's poles at hover, with a one-line verdict.

Exit status 0 when every output checked passes (Theorem 1 holds and every loop it flies is stable at hover), 1 when
one fails, 2 for a bad file or option. The math is ``offboard.analysis``. ``--sweep N`` flies N seeded variants of
the file on the vehicle and compares each flight with check's verdict (``offboard.evaluation.agreement``); its exit
status is 1 when they agree on fewer than ``--min-agreement`` of them.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path


def _handle(args: argparse.Namespace) -> int:
    from offboard.analysis import DEFAULT_INNER_BANDWIDTH_RAD_S, DEFAULT_LINK_DELAY_S, check_controller
    from offboard.config import load_controller_config
    from offboard.errors import UserError
    from offboard.vehicles import DEFAULT_CONTROL_RATE_HZ

    if args.sweep is not None:
        _sweep_args(args)
    bandwidth = args.inner_bandwidth
    if bandwidth is not None:
        if not (math.isfinite(bandwidth) and bandwidth > 0.0):
            raise UserError(f"--inner-bandwidth must be finite and > 0 rad/s, got {bandwidth:g}")
        if args.output == "torque":
            raise UserError("--inner-bandwidth models the vehicle's attitude loop: it goes with --output attitude")
        if args.vehicle is not None:
            raise UserError("--inner-bandwidth and --vehicle both give the attitude loop's bandwidth: give one")
    link_delay_s = DEFAULT_LINK_DELAY_S if args.link_delay_ms is None else args.link_delay_ms / 1000.0
    if not (math.isfinite(link_delay_s) and 0.0 <= link_delay_s <= 1.0):
        raise UserError(f"--link-delay-ms must be between 0 and 1000 ms, got {args.link_delay_ms:g}")
    rate_hz, state_delay_s = DEFAULT_CONTROL_RATE_HZ, 0.0
    source = "PX4's default MC_ROLL_P"
    flown_through = None
    if args.vehicle is not None:
        from offboard.vehicles import load_vehicle_description

        try:
            described = load_vehicle_description(args.vehicle)
        except ValueError as exc:  # ConfigError: one line naming the file and the key
            raise UserError(f"--vehicle: {exc}") from None
        bandwidth = described.attitude_bandwidth_rad_s
        rate_hz, state_delay_s = described.control_rate_hz, described.state_delay_s
        source = f"MC_ROLL_P, MC_PITCH_P of {args.vehicle}"
        flown_through = described.inner_loop()
    elif bandwidth is not None:
        source = "--inner-bandwidth"
    outputs = [args.output] if args.output else ["attitude", "torque"]
    ok = True
    for output in outputs:
        ctrl = load_controller_config(args.config, output=output, check_theorem=False)
        w = DEFAULT_INNER_BANDWIDTH_RAD_S if bandwidth is None else bandwidth
        report = check_controller(ctrl, output, w, control_rate_hz=rate_hz, loop_delay_s=state_delay_s + link_delay_s,
                                  inner_loop=flown_through)
        inner = (f", the vehicle's attitude loop modelled as first order at {w:g} rad/s ({source})"
                 + (f" and, as flown, as {flown_through.name}" if flown_through is not None else "")
                 if output == "attitude" else "")
        print(f"{args.config}: {output} output{inner}; linearized at hover at the origin")
        for line in report.lines():
            print(f"  {line}")
        ok = ok and report.ok
    if args.sweep is not None:
        return _sweep(args)
    return 0 if ok else 1


def _sweep_args(args: argparse.Namespace) -> None:
    """Refuse sweep options that cannot go together, before anything is printed or flown."""
    from offboard.errors import UserError

    if args.vehicle is None:
        raise UserError("--sweep flies the vehicle of --vehicle: give one")
    if args.sweep < 1 or args.workers < 1:
        raise UserError(f"--sweep and --workers must be >= 1, got {args.sweep} and {args.workers}")
    if args.link_delay_ms is not None or args.output is not None:
        raise UserError("--sweep flies the output the vehicle takes with the emulator's link delay: leave out "
                        "--output and --link-delay-ms")


def _sweep(args: argparse.Namespace) -> int:
    from offboard.evaluation.agreement import agreement, draw_cases, run_sweep, summary, wind_applies

    cases = draw_cases(args.sweep, args.seed, wind=wind_applies(args.vehicle))
    print(f"sweep: {len(cases)} cases from seed {args.seed}, each predicted as flown and flown offline on "
          f"{args.vehicle}")
    results = run_sweep(args.config, args.vehicle, cases, workers=args.workers)
    for r in results:
        print(f"  {r.line()}")
    print(summary(results))
    return 0 if agreement(results) >= args.min_agreement else 1


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``check`` to the ``offboard`` command."""
    p = sub.add_parser("check", help="Theorem 1's margins and the law's poles at hover for a controller config",
                       description="Print Theorem 1's margins (K_r1 - m Lambda1, K_r2 - J(eta) Lambda2 over the "
                                   "attitude envelope) and the poles of the law linearized at hover: the position "
                                   "loop, the attitude loop and the whole loop of the output, with a one-line "
                                   "verdict. Exit status 0: passes; 1: fails.")
    p.add_argument("config", type=Path, metavar="CONFIG", help="a YAML file with a controller: section")
    p.add_argument("--output", choices=("attitude", "torque"), default=None,
                   help="the setpoint the law drives (default: check both)")
    p.add_argument("--inner-bandwidth", type=float, default=None, metavar="RAD_S",
                   help="bandwidth of the vehicle's attitude loop, modelled as first order, for --output attitude "
                        "(default 6.5 rad/s, PX4's MC_ROLL_P)")
    p.add_argument("--vehicle", type=Path, default=None, metavar="FILE",
                   help="the vehicle file (configs/vehicles/*.yaml) whose attitude loop the law drives, for "
                        "--output attitude: as flown, its PX4 attitude and rate loops (MC_*_P, MC_*RATE_*) on its "
                        "airframe and motors; its estimator's rate and delay are the sampled loop's (default 100 Hz, "
                        "no delay)")
    p.add_argument("--link-delay-ms", type=float, default=None, metavar="MS",
                   help="how much later than the state's delay the setpoint acts (link and compute), for the "
                        "attitude output as flown (default 4 ms)")
    p.add_argument("--sweep", type=int, default=None, metavar="N",
                   help="also fly N seeded variants of CONFIG on --vehicle (the position loop sped up or slowed "
                        "down, the vehicle lighter or heavier than told, the state later, a steady wind) and "
                        "print whether check's verdict as flown agrees with each flight")
    p.add_argument("--seed", type=int, default=1, help="the sweep's seed (default 1)")
    p.add_argument("--workers", type=int, default=1, help="processes the sweep flies in (default 1)")
    p.add_argument("--min-agreement", type=float, default=0.0, metavar="FRACTION",
                   help="with --sweep: exit 1 when check and flight agree on fewer cases than this (default 0)")
    p.set_defaults(handler=_handle)
