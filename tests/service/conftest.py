"""Fixtures of the service tests: a test configuration, the paper's scenario, a service wired to a fake PX4."""

from __future__ import annotations

import asyncio
from collections.abc import Coroutine
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from offboard.config import load_config
from offboard.configtools import REPO_ROOT
from offboard.control.trajectory import MinimumJerk
from offboard.service.config import ServiceConfig
from offboard.service.position_target import PositionTargetStreamer
from offboard.service.runner import controller_factory
from offboard.service.service import OffboardService
from offboard.service.step import warm_up

TIMEOUT_S = 60.0


def run(coro: Coroutine[Any, Any, Any], timeout_s: float = TIMEOUT_S) -> Any:
    return asyncio.run(asyncio.wait_for(coro, timeout_s))


async def until(cond, timeout_s: float = 20.0) -> bool:
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    while not cond() and loop.time() < deadline:
        await asyncio.sleep(0.01)
    return bool(cond())


@pytest.fixture(scope="session")
def scenario():
    return load_config(REPO_ROOT / "configs" / "paper.yaml")


@pytest.fixture(scope="session")
def make_controller(scenario):
    return controller_factory(scenario)


@pytest.fixture(scope="session", autouse=True)
def compiled_service_step(make_controller) -> None:
    """The service's compiled step, warmed once before any test flies, as ``build_service`` warms it before
    ``offboard run`` opens its link: these tests build ``OffboardService`` directly, and on a cold Numba cache a
    kernel compiling mid-flight stalls the loop for seconds (stale samples, failsafes the test did not cause)."""
    warm_up(quick_config(), make_controller())
    warm_up(quick_config(controller="px4-position"), PositionTargetStreamer())


def quick_config(**changes: object) -> ServiceConfig:
    """Settings for flights of a few seconds against the fake vehicle."""
    base = ServiceConfig(prestream_s=0.2, hold_s=0.3, end_action="hold", arm=True, max_state_age_s=0.15,
                         failsafe_after_s=0.3, discovery_timeout_s=10.0, command_timeout_s=1.0,
                         offboard_retries=4, settle_s=0.2)
    return base.with_overrides(**changes)


SHORT_MOVE = MinimumJerk(np.zeros(3), np.array([0.5, 0.0, 0.5]), 0.0, 1.5, 0.0)


def new_service(cfg: ServiceConfig, make_controller, log_dir: Path | None = None,
                messages: list[str] | None = None) -> OffboardService:
    sink = messages.append if messages is not None else (lambda _m: None)
    return OffboardService(cfg, SHORT_MOVE, make_controller, log_dir, sink)
