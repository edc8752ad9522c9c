from __future__ import annotations

from pathlib import Path

import pytest

from offboard.configtools import ConfigError
from offboard.service.config import load_service_config
from offboard.service.runner import DEFAULT_SERVICE_CONFIG


def test_shipped_service_config_loads() -> None:
    cfg = load_service_config(DEFAULT_SERVICE_CONFIG)
    assert cfg.output == "attitude" and cfg.max_rate_hz == 100.0 and cfg.vehicle.hover_thrust == 0.5
    assert cfg.controller_config is not None and cfg.controller_config.is_file()


def test_unknown_key_is_a_one_line_error(tmp_path: Path) -> None:
    (tmp_path / "vehicles").mkdir()
    (tmp_path / "vehicles" / "v.yaml").write_text("mass_kg: 1\nmax_thrust_n: 20\nmax_torque_nm: [1, 1, 1]\n")
    p = tmp_path / "s.yaml"
    p.write_text("vehicle: vehicles/v.yaml\nloop:\n  max_rate: 100\n")
    with pytest.raises(ConfigError) as info:
        load_service_config(p)
    assert str(info.value) == f"{p}: loop.max_rate: unknown key"


def test_vehicle_that_cannot_hover_is_rejected(tmp_path: Path) -> None:
    (tmp_path / "v.yaml").write_text("mass_kg: 3\nmax_thrust_n: 20\nmax_torque_nm: [1, 1, 1]\n")
    (tmp_path / "s.yaml").write_text("vehicle: v.yaml\n")
    with pytest.raises(ConfigError, match="max_thrust_n: must exceed the weight"):
        load_service_config(tmp_path / "s.yaml")
