"""Does ``offboard check`` predict the flight? A seeded sweep of gain sets on both sides of the stability boundary.

For a controller file and a vehicle file, ``draw_cases`` draws cases from one seed: the file's position loop sped
up or slowed down by a factor ``s`` (``Λ1 s``, ``K_r1 s``, ``K_i1 s²``: the loop's poles times ``s``, its damping
kept), a vehicle lighter or heavier than the controller is told, more estimator delay, and a steady wind. Each
case is

- **predicted** by the check as flown (``offboard.analysis.FlownLoop``): the law sampled at the vehicle's control
  rate, the loop late by the vehicle's estimator delay, the case's extra delay and the link's
  (``offboard.analysis.DEFAULT_LINK_DELAY_S``), through the vehicle's own attitude and rate loops
  (``offboard.vehicles.attitude_loop``; attitude output) or on the vehicle's paper plant (torque output), on a
  vehicle the case's mass times what the controller is told; and
- **flown** offline (``offboard.evaluation.flight.fly``, the emulator's vehicle and the service's loop) along the
  mission with those changes. The flight **fails** when it is not ok (an error beyond its bound, a crash, a
  failsafe) or its setpoint rides a limit (the tilt limit or a thrust limit) for more than ``FAIL_SATURATED_S``:
  an unstable linear loop on a vehicle ends in a limit cycle on its tilt limit, not in a divergence.

They agree when check says stable and the flight does not fail, or check says unstable and it fails.
``run_sweep`` runs the cases (in parallel with ``workers``); ``offboard check CONFIG --vehicle FILE --sweep N``
prints them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from offboard.analysis import DEFAULT_LINK_DELAY_S, FlownLoop, linearizable
from offboard.config import ControllerConfig, load_controller_config
from offboard.configtools import REPO_ROOT
from offboard.control.controller import NeuroAdaptiveBackstepping
from offboard.control.law import LawParams
from offboard.evaluation.flight import FlightMetrics, fly
from offboard.missions import load_mission
from offboard.service.config import DEFAULT_SERVICE_CONFIG, load_service_config
from offboard.vehicles import description_from_vehicle, load_vehicle_file, service_vehicle
from sim_bridge.config import SimConfig

DEFAULT_MISSION = REPO_ROOT / "configs" / "missions" / "figure8.yaml"
FAIL_SATURATED_S = 0.5  # a flight whose setpoint rides a limit longer than this has failed, s
SCALE_RANGE = (0.6, 2.5)  # the position loop's speed-up factor s, drawn log-uniform
MASS_RANGE = (0.7, 1.3)  # the vehicle's mass over what the controller is told, drawn uniform
EXTRA_DELAYS_S = (0.0, 0.01, 0.02, 0.03, 0.04)  # estimator delay added to the vehicle file's, drawn uniform
WIND_M_S = 2.0  # steady wind speed (rigid bodies), from a direction drawn uniform
HOLD_S = 2.0  # flown at the mission's end point, s


@dataclass(frozen=True)
class SweepCase:
    """One case: a gain set and a day.

    Attributes
    ----------
    index : int
    scale : float
        The position loop's poles times this (``scaled_position_loop``).
    mass_factor : float
        The vehicle's mass over the mass the controller is told (on top of the vehicle file's own mismatch).
    extra_delay_s : float
        Estimator delay added to the vehicle file's, s.
    wind_ned_m_s : tuple of float
        Steady wind (north, east, down), m/s (rigid bodies only: the paper's plant has none).
    """

    index: int
    scale: float
    mass_factor: float
    extra_delay_s: float
    wind_ned_m_s: tuple[float, float, float]


@dataclass(frozen=True)
class CaseResult:
    """A case, check's verdict and the flight.

    Attributes
    ----------
    case : SweepCase
    predicted_stable : bool
        Check's verdict as flown.
    spectral_radius : float
        Of the loop's one-sample map (stable below 1).
    flight : dict
        ``FlightMetrics.metrics()``.
    """

    case: SweepCase
    predicted_stable: bool
    spectral_radius: float
    flight: dict[str, Any]

    @property
    def flies(self) -> bool:
        """The flight did not fail (ok, and on a limit at most ``FAIL_SATURATED_S``)."""
        return bool(self.flight["ok"]) and float(self.flight["saturated_s"]) <= FAIL_SATURATED_S

    @property
    def agrees(self) -> bool:
        return self.predicted_stable == self.flies

    def line(self) -> str:
        c, f = self.case, self.flight
        verdict = "stable" if self.predicted_stable else "UNSTABLE"
        outcome = "flies" if self.flies else "FAILS"
        return (f"case {c.index:3d}: s = {c.scale:.2f}, mass x{c.mass_factor:.2f}, +{c.extra_delay_s * 1000:.0f} ms: "
                f"check {verdict} (radius {self.spectral_radius:.4f}), flight {outcome} (RMS {f['rms_m'] * 100:.2f} cm,"
                f" {f['saturated_s']:.1f} s on a limit, tilt {f['max_tilt_deg']:.0f} deg)"
                + ("" if self.agrees else "  <- disagree"))


def draw_cases(n: int, seed: int, wind: bool = True) -> list[SweepCase]:
    """``n`` cases from ``seed`` (``SCALE_RANGE``, ``MASS_RANGE``, ``EXTRA_DELAYS_S``, ``WIND_M_S``)."""
    if n < 1:
        raise ValueError(f"a sweep needs at least one case, got {n}")
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        scale = math.exp(rng.uniform(math.log(SCALE_RANGE[0]), math.log(SCALE_RANGE[1])))
        mass = float(rng.uniform(*MASS_RANGE))
        delay = float(EXTRA_DELAYS_S[int(rng.integers(len(EXTRA_DELAYS_S)))])
        heading = float(rng.uniform(0.0, 2.0 * math.pi))
        speed = WIND_M_S if wind else 0.0
        out.append(SweepCase(i, scale, mass, delay, (speed * math.cos(heading), speed * math.sin(heading), 0.0)))
    return out


def scaled_position_loop(law: LawParams, scale: float) -> LawParams:
    """The law with its position loop ``scale`` times faster: ``Λ1 s``, ``K_r1 s``, ``K_i1 s²`` (with the told mass,
    every pole of ``m s² + (K_r1 − mΛ1) s + K_i1`` and ``−Λ1`` times ``s``)."""
    if not (math.isfinite(scale) and scale > 0.0):
        raise ValueError(f"scale must be finite and > 0, got {scale:g}")
    return law._replace(lambda1=law.lambda1 * scale, k_r1=law.k_r1 * scale, k_i1=law.k_i1 * scale * scale)


def _output_of(vehicle: SimConfig) -> str:
    return "attitude" if vehicle.plant.mixer is not None else "torque"


def _true_mass_kg(vehicle: SimConfig) -> float:
    plant = vehicle.plant
    return float(plant.rigid_body.mass_kg if plant.model == "rigid_body" else plant.paper.mass_kg)


def _mass_factor(vehicle: SimConfig, law: LawParams, case: SweepCase) -> float:
    """The vehicle's mass over the mass its thrust is scaled for: with attitude output the service scales the law's
    thrust by the hover thrust the vehicle publishes for its told mass (``plant.told``), so the law's own mass
    cancels; with torque output the thrust is in newtons, for the law's mass."""
    true_kg = _true_mass_kg(vehicle) * case.mass_factor
    if _output_of(vehicle) == "attitude":
        return true_kg / float(vehicle.plant.nominal.mass_kg)
    return true_kg / float(law.mass_kg)


def flown_loop(ctrl: ControllerConfig, vehicle: SimConfig, law: LawParams | None = None) -> FlownLoop:
    """The loop check predicts ``vehicle``'s flight with: its own attitude loop (attitude output) or its paper
    plant at the told mass (torque output), at its control rate."""
    d = description_from_vehicle(vehicle)
    law = linearizable(ctrl.law if law is None else law)
    if _output_of(vehicle) == "attitude":
        return FlownLoop(law, d.control_rate_hz, inner=d.inner_loop())
    return FlownLoop(law, d.control_rate_hz, plant=vehicle.plant.paper._replace(mass_kg=float(law.mass_kg)))


def _overrides(vehicle: SimConfig, case: SweepCase) -> dict[str, Any]:
    plant = vehicle.plant
    told = plant.nominal
    over: dict[str, Any] = {"estimator": {"delay_s": float(vehicle.estimator.delay_s) + case.extra_delay_s}}
    mass = _true_mass_kg(vehicle) * case.mass_factor
    if plant.model == "rigid_body":
        over["plant"] = {"rigid_body": {"mass_kg": mass},
                         # what the vehicle is told stays (it publishes the hover thrust of the told mass)
                         "told": {"mass_kg": float(told.mass_kg),
                                  "inertia_kg_m2": np.asarray(told.inertia_kg_m2, dtype=float).tolist()},
                         "wind": {"constant_ned_m_s": list(case.wind_ned_m_s)}}
    else:
        over["plant"] = {"paper": {"mass_kg": mass}}
    return over


def run_case(config: str | Path, vehicle_path: str | Path, case: SweepCase,
             mission: str | Path = DEFAULT_MISSION) -> CaseResult:
    """Predict and fly one case (``output``: the vehicle's, attitude with a mixer, torque without)."""
    vehicle = load_vehicle_file(vehicle_path)
    output = _output_of(vehicle)
    ctrl = load_controller_config(config, output=output, check_theorem=False)
    law = scaled_position_loop(ctrl.law, case.scale)
    d = description_from_vehicle(vehicle)
    delay_s = d.state_delay_s + case.extra_delay_s + DEFAULT_LINK_DELAY_S
    loop = flown_loop(ctrl, vehicle, law).at(delay_s, _mass_factor(vehicle, law, case))
    reference = load_mission(mission)[0]
    svc = load_service_config(DEFAULT_SERVICE_CONFIG).with_overrides(vehicle=service_vehicle(vehicle))
    flight: FlightMetrics = fly(NeuroAdaptiveBackstepping(law, reference), reference, sim_config=vehicle_path,
                                sim_overrides=_overrides(vehicle, case), output=output, hold_s=HOLD_S,
                                service_config=svc)
    return CaseResult(case, loop.stable, loop.spectral_radius, flight.metrics())


def _run_case_args(args: tuple[str, str, SweepCase, str]) -> CaseResult:
    return run_case(*args)


def run_sweep(config: str | Path, vehicle_path: str | Path, cases: Sequence[SweepCase], workers: int = 1,
              mission: str | Path = DEFAULT_MISSION) -> list[CaseResult]:
    """Every case of ``cases``, in order; ``workers`` > 1 flies them in that many processes."""
    jobs = [(str(config), str(vehicle_path), c, str(mission)) for c in cases]
    if workers > 1 and len(jobs) > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            return list(pool.map(_run_case_args, jobs))
    return [_run_case_args(j) for j in jobs]


def agreement(results: Sequence[CaseResult]) -> float:
    """The fraction of cases where check's verdict and the flight agree."""
    return sum(r.agrees for r in results) / len(results) if results else math.nan


def summary(results: Sequence[CaseResult]) -> str:
    """One line: agreement, and the two kinds of disagreement."""
    optimistic = sum(r.predicted_stable and not r.flies for r in results)
    pessimistic = sum(not r.predicted_stable and r.flies for r in results)
    fails = sum(not r.flies for r in results)
    return (f"check and flight agree on {sum(r.agrees for r in results)} of {len(results)} cases "
            f"({100.0 * agreement(results):.0f} %); {fails} flights fail; check said stable where the flight "
            f"failed {optimistic} times, unstable where it flew {pessimistic} times")


def wind_applies(vehicle_path: str | Path) -> bool:
    """Whether the vehicle file's plant takes wind (the rigid body; the paper's plant has none)."""
    return load_vehicle_file(vehicle_path).plant.model == "rigid_body"


__all__ = ["CaseResult", "SweepCase", "agreement", "draw_cases", "flown_loop", "run_case", "run_sweep",
           "scaled_position_loop", "summary", "wind_applies"]
