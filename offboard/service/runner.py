"""Build a service from config files and run one flight in the current event loop (used by the CLI and tests)."""

from __future__ import annotations

import asyncio
import contextlib
import signal
from collections.abc import Callable
from pathlib import Path

import numpy as np

from offboard._jit import warm_up as jit_warm_up
from offboard.baselines.factory import Gains, load_gains, make_controller
from offboard.baselines.px4_position import Px4PositionGains
from offboard.config import ScenarioConfig, load_config
from offboard.configtools import ConfigError
from offboard.control.controller import NeuroAdaptiveBackstepping, check_flyable
from offboard.control.types import VehicleState
from offboard.link import Endpoint
from offboard.missions import check_tilt, load_mission
from offboard.references import hover
from offboard.service.config import PX4_POSITION, ServiceConfig
from offboard.service.position_target import PositionTargetStreamer
from offboard.service.service import Controller, FlightResult, OffboardService
from offboard.service.step import warm_up


def controller_gains(name: str, gains_file: Path | None) -> Gains | None:
    """The gains of controller ``name`` in ``gains_file`` (None without a file: the controller's defaults).

    ``px4-position``'s gains are MPC_* parameters (``Px4PositionGains``): the service sets them on the vehicle.

    Raises
    ------
    ConfigError
        A bad gains file (naming its key) or a file that lists no gains for ``name``.
    """
    if gains_file is None:
        return None
    table = load_gains(gains_file)
    if name not in table:
        raise ConfigError(str(gains_file), "controllers", f"lists no gains for {name} (it has "
                                                           f"{', '.join(table)})")
    return table[name]


def controller_factory(scenario: ScenarioConfig, mode: str | None = None, name: str = "nab",
                       gains: Gains | None = None) -> Callable[[], Controller]:
    """A factory of fresh controllers ``name`` (``offboard.service.config.CONTROLLERS``) for ``scenario`` (the
    law's mode ``mode``); compiles (or loads) the controller's kernels once, now.

    ``nab`` without gains is the law exactly as configured (``NeuroAdaptiveBackstepping.from_config``); with
    gains, or any other controller, ``offboard.baselines.make_controller`` builds it (``px4-position``: the
    reference streamed as position targets, ``offboard.service.position_target``).
    """
    flown = scenario.with_mode(mode) if mode is not None else scenario
    make: Callable[[], Controller]
    if name == PX4_POSITION:
        return PositionTargetStreamer
    if name == "nab" and gains is None:
        make = lambda: NeuroAdaptiveBackstepping.from_config(scenario, mode)  # noqa: E731
    else:
        start = hover(np.zeros(3))
        make = lambda: make_controller(name, flown, start, gains)  # noqa: E731
    warm = make()
    warm.set_reference(hover(np.zeros(3)))
    rest = VehicleState(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
    warm.update(0.0, rest)
    warm.update(0.01, rest)
    return make


def with_mission(scenario: ScenarioConfig, mission: Path | None) -> tuple[ScenarioConfig, str, str]:
    """``scenario`` flying the reference of the mission file ``mission`` (None: its own), and the file and key
    that reference came from (for messages)."""
    if mission is None:
        return scenario, scenario.source, "reference"
    reference, source = load_mission(mission)
    return scenario.with_reference(reference, source), source, "reference"


def build_service(cfg: ServiceConfig, log_dir: Path | None, say: Callable[[str], None] = print,
                  scenario: ScenarioConfig | None = None, mode: str | None = None,
                  mission: Path | None = None) -> OffboardService:
    """The service for ``cfg``, its controller from ``cfg.controller_config`` (or ``scenario``), flying the
    scenario's reference or that of the ``mission`` file.

    The controller is ``cfg.controller`` with the gains of ``cfg.gains`` (``controller_factory``);
    ``px4-position``'s gains become the service's ``vehicle_params``, set on the vehicle with PARAM_SET before it
    arms and switches to OFFBOARD (``offboard.service.vehicle_params``).

    Every kernel the flight runs (the controller's, the step's) is compiled, or loaded from Numba's cache, here,
    before any link or clock; when the cache is cold for ``cfg.controller``, ``say`` gets one line first
    (``offboard._jit.COMPILING_LINE``).

    Raises
    ------
    ConfigError
        A bad mission file, or a reference whose acceleration needs more tilt than the service's
        ``safety.max_tilt_deg`` (naming the file the reference came from); a bad gains file; ``px4-position``
        with torque output.
    """
    if scenario is None:
        scenario = load_config(cfg.controller_config, output=cfg.output)
    scenario, ref_source, ref_key = with_mission(scenario, mission)
    check_tilt(scenario.reference, cfg.max_tilt_rad, scenario.law.gravity_m_s2, ref_source, ref_key,
               f"safety.max_tilt_deg of {cfg.source}:")
    flown = scenario.with_mode(mode) if mode is not None else scenario
    if cfg.controller == PX4_POSITION and cfg.output == "torque":
        raise ConfigError(cfg.source, "loop.output", f"{PX4_POSITION} sends position targets (the vehicle's own "
                                                     "controller makes attitude and thrust): torque output does "
                                                     "not apply; use output attitude")
    if cfg.controller in ("nab", "nab-frozen"):
        try:
            check_flyable(flown.law, flown.reference)
        except ValueError as exc:
            if mode is not None:  # the flag chose the mode: name the flag
                raise ConfigError("--mode", "", str(exc)) from None
            raise ConfigError(scenario.source, "controller.mode", str(exc)) from None
    gains = controller_gains(cfg.controller, cfg.gains)
    cfg = cfg.normalizing_for(scenario.law.mass_kg)  # every controller here is told the law's mass
    compiled: list[Callable[[], Controller]] = []

    def compile_kernels() -> None:  # every compiled path of the controller and the step, now rather than in flight
        compiled.append(controller_factory(scenario, mode, cfg.controller, gains))
        warm_up(cfg, compiled[0]())

    try:
        # one line (offboard._jit.COMPILING_LINE) when the cache is cold for this controller
        jit_warm_up(compile_kernels, f"service-{cfg.controller}", say)
        factory = compiled[0] if compiled else controller_factory(scenario, mode, cfg.controller, gains)
    except ValueError as exc:  # gains that break Theorem 1
        raise ConfigError(str(cfg.gains), f"controllers.{cfg.controller}.gains", str(exc)) from None
    service = OffboardService(cfg, scenario.reference, factory, log_dir, say)
    if isinstance(gains, Px4PositionGains):
        service.vehicle_params = gains.as_dict()
    return service


async def run_flight(service: OffboardService, endpoint: str | Endpoint, *, handle_signals: bool = False,
                     signals_received: list[int] | None = None) -> FlightResult:
    """Open the link, fly, close (logs flushed). With ``handle_signals``, SIGINT/SIGTERM end the flight
    cleanly (vehicle left in the configured exit action, acknowledged); the signal's number is appended to
    ``signals_received`` (a shell's exit status for it is 128 + the number)."""
    await service.open(endpoint)
    loop = asyncio.get_running_loop()
    task = loop.create_task(service.fly())
    installed: list[int] = []

    def stop(sig: int) -> None:
        if signals_received is not None:
            signals_received.append(int(sig))
        task.cancel()

    if handle_signals:
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError):
                loop.add_signal_handler(sig, stop, sig)
                installed.append(sig)
    try:
        return await task
    except asyncio.CancelledError:
        return service.result
    finally:
        for sig in installed:
            loop.remove_signal_handler(sig)
        await service.close()
