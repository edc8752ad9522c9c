"""Build a service from config files and run one flight in the current event loop (used by the CLI and tests)."""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import signal
from collections.abc import Callable
from pathlib import Path

import numpy as np

from offboard.config import ScenarioConfig, load_config
from offboard.configtools import ConfigError
from offboard.control.controller import NeuroAdaptiveBackstepping, check_flyable
from offboard.control.types import VehicleState
from offboard.link import Endpoint
from offboard.missions import check_tilt, load_mission
from offboard.references import hover
from offboard.service.config import ServiceConfig
from offboard.service.service import Controller, FlightResult, OffboardService
from offboard.service.step import warm_up

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_SERVICE_CONFIG = REPO_ROOT / "configs" / "service.yaml"


def controller_factory(scenario: ScenarioConfig, mode: str | None = None) -> Callable[[], Controller]:
    """A factory of fresh controllers for ``scenario``; compiles (or loads) the law's kernels once, now."""
    warm = NeuroAdaptiveBackstepping.from_config(scenario, mode)
    warm.set_reference(hover(np.zeros(3)))
    rest = VehicleState(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
    warm.update(0.0, rest)
    warm.update(0.01, rest)
    return lambda: NeuroAdaptiveBackstepping.from_config(scenario, mode)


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

    Raises
    ------
    ConfigError
        A bad mission file, or a reference whose acceleration needs more tilt than the service's
        ``safety.max_tilt_deg`` (naming the file the reference came from).
    """
    if scenario is None:
        scenario = load_config(cfg.controller_config, output=cfg.output)
    scenario, ref_source, ref_key = with_mission(scenario, mission)
    check_tilt(scenario.reference, cfg.max_tilt_rad, scenario.law.gravity_m_s2, ref_source, ref_key,
               f"safety.max_tilt_deg of {cfg.source}:")
    flown = scenario.with_mode(mode) if mode is not None else scenario
    try:
        check_flyable(flown.law, flown.reference)
    except ValueError as exc:
        if mode is not None:  # the flag chose the mode: name the flag
            raise ConfigError("--mode", "", str(exc)) from None
        raise ConfigError(scenario.source, "controller.mode", str(exc)) from None
    # The hover thrust model scales the law's thrust by the weight the law itself assumes.
    cfg = cfg.with_overrides(vehicle=dataclasses.replace(cfg.vehicle, mass_kg=scenario.law.mass_kg))
    factory = controller_factory(scenario, mode)
    warm_up(cfg, factory())  # every compiled path of the step, now rather than in flight
    return OffboardService(cfg, scenario.reference, factory, log_dir, say)


async def run_flight(service: OffboardService, endpoint: str | Endpoint, *,
                     handle_signals: bool = False) -> FlightResult:
    """Open the link, fly, close (logs flushed). With ``handle_signals``, SIGINT/SIGTERM end the flight
    cleanly (vehicle left in the configured exit action, acknowledged)."""
    await service.open(endpoint)
    loop = asyncio.get_running_loop()
    task = loop.create_task(service.fly())
    installed: list[int] = []
    if handle_signals:
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError):
                loop.add_signal_handler(sig, task.cancel)
                installed.append(sig)
    try:
        return await task
    except asyncio.CancelledError:
        return service.result
    finally:
        for sig in installed:
            loop.remove_signal_handler(sig)
        await service.close()
