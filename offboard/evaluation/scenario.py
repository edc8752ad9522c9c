"""A campaign scenario as changes to the emulator's vehicle file: factor values and a seed → sim-config overrides.

Pure: a mapping (the vehicle file as read) in, a nested mapping out (``sim_bridge.config.load_sim_config``'s
``overrides``). Every random choice (wind direction, start offset direction, noise and gust streams) is drawn from
the run's seed, so that seed k sets the same day for every controller (common random numbers).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

SENSOR_KEYS = ("position_m", "velocity_m_s", "attitude_rad", "gyro_rad_s", "accel_m_s2")

# Sub-streams of a run's seed (one per random thing a scenario sets).
_WIND_DIRECTION, _START_DIRECTION, _GUSTS, _NOISE, _LINK = range(5)

# Section V's plant (offboard.dynamics.paper_plant.default_params), the nominal vehicle when the file says nothing.
PAPER_MASS_KG = 1.0
PAPER_SIGMA_KG_M2 = (5.0, 5.0, 5.0)


def _rng(seed: int, stream: int) -> np.random.Generator:
    return np.random.default_rng([seed, stream])


def _seed_for(seed: int, stream: int) -> int:
    return int(_rng(seed, stream).integers(0, 2**31 - 1))


def vehicle_overrides(vehicle: Mapping[str, Any], factors: Mapping[str, float], seed: int) -> dict[str, Any]:
    """The overrides that make ``vehicle`` (a vehicle file's mapping) fly the scenario ``factors`` with ``seed``.

    Parameters
    ----------
    vehicle : Mapping
        The emulator's vehicle file as read (``plant``, ``sensors``, ``estimator`` sections; missing ones default).
    factors : Mapping[str, float]
        ``offboard.evaluation.campaign.FACTORS`` values; NaN means "as in the vehicle file".
    seed : int
        The run's seed.

    Raises
    ------
    ValueError
        ``mass_error`` on a rigid body whose file gives no mass and inertia; wind or gusts on the paper's plant
        (it has no wind model).

    Returns
    -------
    dict
        Nested overrides: plant mass and inertia (``mass_error`` × what the controller is told, ``plant.told``;
        on the paper's plant its ``mass_kg`` and ``sigma_kg_m2``),
        wind (``wind_m_s`` from a seeded azimuth, ``gust_std_m_s``, the gust seed), sensor noise (each standard
        deviation × ``noise_scale``, the noise seed), estimator delay, link faults (``link_delay_s`` and
        ``link_loss`` on both directions).
    """
    plant = dict(vehicle.get("plant") or {})
    paper_model = plant.get("model", "rigid_body") == "paper"
    over: dict[str, Any] = {"plant": {}, "sensors": {}, "estimator": {}}
    mass_error = float(factors.get("mass_error", math.nan))
    if not math.isnan(mass_error):
        over["plant"].update(_mass_overrides(plant, mass_error, paper_model))
    if paper_model:
        for name in ("wind_m_s", "gust_std_m_s"):
            value = float(factors.get(name, math.nan))
            if not math.isnan(value) and value != 0.0:
                raise ValueError(f"{name} = {value:g}: the paper's plant (plant.model: paper) has no wind model; "
                                 "vary the wind on a rigid-body vehicle")
    wind: dict[str, Any] = {"seed": _seed_for(seed, _GUSTS)}
    speed = float(factors.get("wind_m_s", math.nan))
    if not math.isnan(speed):
        azimuth = float(_rng(seed, _WIND_DIRECTION).uniform(0.0, 2.0 * math.pi))
        wind["constant_ned_m_s"] = [speed * math.cos(azimuth), speed * math.sin(azimuth), 0.0]
    gust = float(factors.get("gust_std_m_s", math.nan))
    if not math.isnan(gust):
        wind["gust_std_m_s"] = gust
    over["plant"]["wind"] = wind
    sensors = dict(vehicle.get("sensors") or {})
    scale = float(factors.get("noise_scale", 1.0))
    if scale != 1.0 and not any(float(sensors.get(key) or 0.0) != 0.0 for key in SENSOR_KEYS):
        raise ValueError(f"noise_scale={scale:g} would do nothing: the vehicle file has no sensor noise to scale "
                         f"(sensors: {', '.join(SENSOR_KEYS)} all 0 or absent)")
    for key in SENSOR_KEYS:
        if key in sensors:
            over["sensors"][key] = float(sensors[key]) * scale
    over["sensors"]["seed"] = _seed_for(seed, _NOISE)
    delay = float(factors.get("estimator_delay_s", math.nan))
    if not math.isnan(delay):
        over["estimator"]["delay_s"] = delay
    link_delay = float(factors.get("link_delay_s", 0.0))
    link_loss = float(factors.get("link_loss", 0.0))
    if link_delay or link_loss:
        direction = {"delay_s": link_delay, "drop_probability": link_loss}
        over["faults"] = {"seed": _seed_for(seed, _LINK), "uplink": dict(direction), "downlink": dict(direction)}
    return {k: v for k, v in over.items() if v}


def _mass_overrides(plant: Mapping[str, Any], mass_error: float, paper_model: bool) -> dict[str, Any]:
    """The plant's mass and inertia ``1 + mass_error`` times what the controllers are told (``plant.told``, else
    the plant's own nominal values: ``plant.rigid_body``, or ``plant.paper`` and Section V's defaults for the
    paper's plant), with ``plant.told`` kept at the nominal vehicle. An inertia is a scalar, a diagonal or a
    matrix, as in the vehicle file; each form scales the same way."""
    told = dict(plant.get("told") or {})
    if paper_model:
        body = dict(plant.get("paper") or {})
        section, inertia_key = "paper", "sigma_kg_m2"
        nominal_mass = float(told.get("mass_kg", body.get("mass_kg", PAPER_MASS_KG)))
        nominal_inertia = np.asarray(told.get("inertia_kg_m2", body.get("sigma_kg_m2", PAPER_SIGMA_KG_M2)), float)
    else:
        ref = told or dict(plant.get("rigid_body") or {})
        if "mass_kg" not in ref or "inertia_kg_m2" not in ref:
            raise ValueError("mass_error needs the vehicle file's plant.told (or plant.rigid_body) mass_kg and "
                             "inertia_kg_m2")
        section, inertia_key = "rigid_body", "inertia_kg_m2"
        nominal_mass, nominal_inertia = float(ref["mass_kg"]), np.asarray(ref["inertia_kg_m2"], float)
    out: dict[str, Any] = {section: {"mass_kg": nominal_mass * (1.0 + mass_error),
                                     inertia_key: (nominal_inertia * (1.0 + mass_error)).tolist()}}
    if "told" not in plant:  # keep telling the controllers the nominal vehicle
        out["told"] = {"mass_kg": nominal_mass, "inertia_kg_m2": nominal_inertia.tolist()}
    return out


def start_offset_m(factors: Mapping[str, float], seed: int) -> np.ndarray:
    """(3,) paper frame (north, east, up), m: where the vehicle starts relative to the reference's start —
    ``initial_error_m`` horizontally, in a direction drawn from the seed."""
    distance = float(factors.get("initial_error_m", 0.0))
    azimuth = float(_rng(seed, _START_DIRECTION).uniform(0.0, 2.0 * math.pi))
    return np.array([distance * math.cos(azimuth), distance * math.sin(azimuth), 0.0])
