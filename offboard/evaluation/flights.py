"""The flight behind each campaign run: its scenario applied to the vehicle file, its mission, its controller.

Runs that need no link fly offline (``offboard.evaluation.flight.fly``: the emulator's vehicle in process, the
service's step; PX4's position controller is the vehicle's own, sent the same position targets); runs with a link
factor fly the service against the emulator over loopback MAVLink on its lockstep clock
(``offboard.evaluation.sitl``). Everything a run reads is loaded in the process that flies it (a worker process or a
Ray worker: the files must be at the same path there).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any

from offboard.configtools import load_yaml
from offboard.evaluation.campaign import CampaignSpec, Run
from offboard.evaluation.scenario import start_offset_m, vehicle_overrides


@lru_cache(maxsize=8)
def _law_config(path: str) -> Any:
    from offboard.config import load_config

    return load_config(path)


@lru_cache(maxsize=32)
def _mission(path: str) -> Any:
    from offboard.missions import load_mission

    return load_mission(path)[0]


@lru_cache(maxsize=4)
def _gains(path: str) -> dict[str, Any]:
    from offboard.baselines.factory import load_gains

    return load_gains(path)


def mission_path(spec: CampaignSpec, run: Run) -> Path:
    return Path(spec.source).parent / run.mission


def check_scenarios(spec: CampaignSpec, runs: Sequence[Run]) -> None:
    """Apply every scenario of ``runs`` to the campaign's vehicle file and read the result, before anything flies.

    Raises
    ------
    ValueError
        One line naming the scenario and what is wrong with it (a factor the vehicle cannot take, such as wind on
        the paper's plant, or a vehicle file the scenario makes invalid).
    """
    from sim_bridge.config import load_sim_config

    vehicle = load_yaml(spec.vehicle_config)
    first_of = {run.scenario: run for run in reversed(runs)}
    for run in first_of.values():
        try:
            load_sim_config(spec.vehicle_config, overrides=vehicle_overrides(vehicle, run.factors, 0))
        except ValueError as exc:
            raise ValueError(f"{spec.source}: scenario {run.scenario_label or '(nominal)'}: {exc}") from None


def fly_campaign_run(spec: CampaignSpec, run: Run) -> Mapping[str, Any]:
    """Fly ``run`` of ``spec``; the mapping has the campaign table's outcome and metric keys."""
    reference = _mission(str(mission_path(spec, run)))
    overrides = vehicle_overrides(load_yaml(spec.vehicle_config), run.factors, run.seed)
    offset = start_offset_m(run.factors, run.seed)
    if run.needs_link:
        from offboard.evaluation.sitl import fly_over_link

        return fly_over_link(spec, run, reference, overrides, offset)
    from offboard.evaluation.flight import flight_controller, fly

    cfg = _law_config(str(spec.controller_config))
    gains = _gains(str(spec.gains)).get(run.controller) if spec.gains is not None else None
    controller = flight_controller(run.controller, cfg, reference, gains)
    result = fly(controller, reference, sim_config=spec.vehicle_config, sim_overrides=overrides,
                 output=spec.output, control_rate_hz=spec.rate_hz, hold_s=spec.hold_s, start_offset_m=offset,
                 max_error_m=spec.max_error_m)
    return result.metrics()
