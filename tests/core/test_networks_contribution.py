"""What the networks add: the tuned law (``nab``) against the same law with its networks frozen (``nab-frozen``) on the
emulator, offline, under a steady 2 m/s wind and a vehicle 20 % heavier than told. ``pytest -s`` prints the table
docs/library.md quotes."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from offboard.baselines.frozen import FrozenNetworks
from offboard.config import load_controller_config
from offboard.control.controller import NeuroAdaptiveBackstepping
from offboard.evaluation.flight import fly
from offboard.missions import load_mission
from offboard.service.config import DEFAULT_SERVICE_CONFIG, load_service_config
from offboard.tune import tune
from offboard.vehicles import load_vehicle_file, service_vehicle

ROOT = Path(__file__).resolve().parents[2]
VEHICLES = {"micro_30g": (0.03, [1.43e-5, 1.43e-5, 2.89e-5]), "x500_2kg": (2.0, [0.0217, 0.0217, 0.040])}


def _flight(tmp_path: Path, vehicle: str, output: str, frozen: bool, inputs: str = "relative",
            offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0), mass_factor: float = 1.2,
            yaw_rad: float = 0.0) -> float:
    path = tmp_path / f"{vehicle}_{output}.yaml"
    if not path.exists():
        tune(ROOT / "configs" / "vehicles" / f"{vehicle}.yaml", path, output)
    data = yaml.safe_load(path.read_text())
    data["controller"]["network_inputs"]["position"] = inputs
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(data))
    law = load_controller_config(tmp_path / "c.yaml", output=output).law
    mission = yaml.safe_load((ROOT / "configs" / "missions" / "figure8.yaml").read_text())
    mission["reference"]["yaw"] = yaw_rad
    (tmp_path / "mission.yaml").write_text(yaml.safe_dump(mission))
    reference = load_mission(tmp_path / "mission.yaml")[0].moved(list(offset_m))
    mass, inertia = VEHICLES[vehicle]
    wind_and_mass = {"plant": {"wind": {"constant_ned_m_s": [2.0, 0.0, 0.0]},
                               "rigid_body": {"mass_kg": mass_factor * mass},
                               "told": {"mass_kg": mass, "inertia_kg_m2": inertia}}}
    svc = load_service_config(DEFAULT_SERVICE_CONFIG).with_overrides(
        vehicle=service_vehicle(load_vehicle_file(ROOT / "configs" / "vehicles" / f"{vehicle}.yaml")))
    controller = FrozenNetworks(law, reference) if frozen else NeuroAdaptiveBackstepping(law, reference)
    m = fly(controller, reference, sim_config=ROOT / "configs" / "vehicles" / f"{vehicle}.yaml",
            sim_overrides=wind_and_mass, output=output, hold_s=2.0, service_config=svc).metrics()
    assert m["ok"], m["failure"]
    return float(m["rms_m"])


# Measured (cm RMS, figure-eight): attitude output nab 0.61 / frozen 1.53 on the 2 kg vehicle, 0.63 / 1.56 on the
# 30 g one (60 % and 59 %: the same design, bandwidths and normalized rates); torque output 0.67 / 0.92 (27 %) and
# 0.44 / 0.54 (19 %; its attitude loop is set by the motors).
@pytest.mark.parametrize("output, same_within", [("attitude", 0.02), ("torque", 0.15)])
def test_the_networks_lower_the_rms_under_wind_and_mass_error_on_30_g_and_2_kg(tmp_path, output, same_within):
    gains = {}
    for vehicle in VEHICLES:
        learning = _flight(tmp_path, vehicle, output, frozen=False)
        frozen = _flight(tmp_path, vehicle, output, frozen=True)
        gains[vehicle] = 1.0 - learning / frozen
        print(f"| {vehicle} | {output} | {learning * 100:.2f} | {frozen * 100:.2f} | {gains[vehicle] * 100:.0f} % |")
        assert learning < 0.96 * frozen
    # the same normalized setting does the same on both vehicles
    assert gains["micro_30g"] == pytest.approx(gains["x500_2kg"], abs=same_within)


# Measured (2 kg, attitude output, the figure-eight 36 m from the origin): relative inputs 0.61 cm, absolute 0.48 cm:
# the saturated sigmoids of absolute inputs act as a constant, which is what a steady wind needs; relative inputs
# give the same flight wherever it is flown (0.61 cm at the origin too).
def test_relative_inputs_fly_the_same_far_from_the_origin_and_absolute_ones_do_not(tmp_path):
    far = (30.0, 20.0, 0.0)
    rel_here = _flight(tmp_path, "x500_2kg", "attitude", False)
    rel_far = _flight(tmp_path, "x500_2kg", "attitude", False, offset_m=far)
    abs_here = _flight(tmp_path, "x500_2kg", "attitude", False, inputs="absolute")
    abs_far = _flight(tmp_path, "x500_2kg", "attitude", False, inputs="absolute", offset_m=far)
    print(f"relative: {rel_here * 100:.2f} cm here, {rel_far * 100:.2f} cm far; absolute: {abs_here * 100:.2f} cm "
          f"here, {abs_far * 100:.2f} cm far")
    assert rel_far == pytest.approx(rel_here, rel=1e-3)
    assert abs(abs_far - abs_here) > 0.05 * abs_here


# Measured (cm RMS, figure-eight, 2 m/s wind, attitude output, tune's gains): 30 % lighter than told, learning
# 0.93 / frozen 2.27 on the 30 g vehicle, 0.91 / 2.24 on the 2 kg one; 30 % heavier 0.85 / 2.26 and 0.83 / 2.23.
@pytest.mark.parametrize("mass_factor", [0.7, 1.3])
def test_the_networks_take_a_third_off_the_rms_on_a_vehicle_30_percent_lighter_or_heavier(tmp_path, mass_factor):
    for vehicle in VEHICLES:
        learning = _flight(tmp_path, vehicle, "attitude", frozen=False, mass_factor=mass_factor)
        frozen = _flight(tmp_path, vehicle, "attitude", frozen=True, mass_factor=mass_factor)
        print(f"| {vehicle} | mass x{mass_factor:g} | {learning * 100:.2f} | {frozen * 100:.2f} | "
              f"{(1.0 - learning / frozen) * 100:.0f} % |")
        assert learning < 0.7 * frozen


# Measured (2 kg, attitude output, +20 % mass, 2 m/s wind): heading north 0.613 cm, south 0.608 cm RMS.
def test_heading_south_flies_like_heading_north(tmp_path):
    north = _flight(tmp_path, "x500_2kg", "attitude", frozen=False, yaw_rad=0.0)
    south = _flight(tmp_path, "x500_2kg", "attitude", frozen=False, yaw_rad=3.141592653589793)
    print(f"heading north {north * 100:.3f} cm, south {south * 100:.3f} cm RMS")
    assert south == pytest.approx(north, rel=0.05)
