"""Flights over the link: the service in process against the emulator, over loopback UDP, on its lockstep clock.

The campaign's runs that need the MAVLink path (``px4-position``, whose controller is the vehicle's own; link delay
and loss) fly here, :func:`fly_over_link`; ``offboard faults`` (``offboard.faults``) flies its fault scenarios with
the same pieces: :func:`open_emulator`, :func:`link_service` and :class:`TrueTrack`.

A link flight is the service a user runs (``offboard.service``: discovery, streams, arm, prestream, OFFBOARD,
trajectory, hold, end action) against the emulator's vehicle (``sim_bridge``) with the run's scenario applied to
the vehicle file (mass, wind, noise, estimator delay; the link faults are switched on when the trajectory starts, as
``offboard faults`` does: the handshake runs on a clean link, so that a lossy one does not lengthen the hover
before the flight, which lets the vehicle's integrators settle and would make the flight look better than a clean
one). The vehicle starts at the reference's start plus the run's offset, as offline
(``offboard.evaluation.flight.flight_sim_config``). The service flies the reference as written
(``trajectory_start: config``): a vehicle more than 10 cm from the start is first joined to it (the offline
flight starts the reference at once).

Metrics are those of ``offboard.evaluation.flight``, on the emulator's *true* state: the error is the reference
the service flies (the join, the reference, the hold at its end point) minus the true position, at each state
sample of the estimator from the start of the trajectory to the end of the hold; the tilt is the true thrust
axis's. ``saturated_s`` counts the service's saturated setpoints (none for ``px4-position``: the vehicle's own
controller saturates unseen). The emulator's clock waits for the service's answer to each state sample (up to
``LOCKSTEP_TIMEOUT_S`` of wall time), so that a flight is the same for the same seed on a loaded machine.
"""

from __future__ import annotations

import asyncio
import dataclasses
import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from offboard.configtools import REPO_ROOT
from offboard.frames import ned_to_paper, thrust_axis_ned
from sim_bridge.px4 import Mode

# In lockstep a busy machine may pause the vehicle's clock for a while: wall-clock staleness is judged loosely by
# every service flown against the lockstep emulator (the demo, the campaigns' link runs, offboard faults).
LOCKSTEP_SAFETY = {"max_state_age_s": 1.0, "failsafe_after_s": 1.0}
# A state sample waits this long (wall s) for the service's answer before the vehicle's clock goes on without it.
LOCKSTEP_TIMEOUT_S = 2.0
# The vehicle on the ground while the reference is higher than this (after it left the ground): crashed.
GROUND_CLEARANCE_M = 0.3
PRESTREAM_S = 0.2  # as the offline flight

# The demo's flight per output (``offboard demo``, and ``offboard faults`` on the attitude one): the vehicle file,
# the law's configuration, the baselines' gains, the state rate and the emulator's clock.
DEMO_VEHICLES = {"attitude": REPO_ROOT / "configs" / "vehicles" / "default.yaml",
               "torque": REPO_ROOT / "configs" / "vehicles" / "paper.yaml"}
# The law's configuration per demo vehicle: the rigid body flies PX4's default attitude loop (MC_*_P = 6.5/s) with
# the service's default (configs/airframe.yaml) and the tuned position gains below; the paper's plant takes
# torques, and flies the paper's own gains (configs/paper.yaml).
DEMO_CONTROLLER_CONFIGS = {"attitude": None, "torque": REPO_ROOT / "configs" / "paper.yaml"}
# The rigid body's controllers fly the gains the one tuning procedure gave each of them on this vehicle
# (configs/baselines/gains.yaml, offboard.baselines.tuning); the paper's plant flies the paper's own.
DEMO_GAINS = {"attitude": REPO_ROOT / "configs" / "baselines" / "gains.yaml", "torque": None}
# The state stream the service asks for and answers sample by sample: PX4's estimator output rate (EKF2, 100 Hz).
STATE_RATE_HZ = 100.0
# The emulator's clock per demo vehicle. The paper's plant is simulated as the paper does (its torque applied at
# the sample, no compute or link latency): it steps at 10 ms, so the default 4 ms latency would take effect one
# whole step later, and with the paper's gains that delay makes the hold at the end point diverge.
DEMO_SIM_CLOCK = {"attitude": {}, "torque": {"controller_latency_s": 0.0}}


class ErrorWindow:
    """The position error (paper frame, m) over one window of a flight: sums of squares, maxima, samples."""

    def __init__(self) -> None:
        self.sum_sq_m2 = 0.0
        self.sum_sq_axes_m2 = np.zeros(3)
        self.max_abs_axes_m = np.zeros(3)
        self.max_error_m = 0.0
        self.samples = 0

    def add(self, error_m: np.ndarray) -> None:
        err = float(np.linalg.norm(error_m))
        self.max_error_m = max(self.max_error_m, err)
        self.sum_sq_m2 += err * err
        self.sum_sq_axes_m2 += error_m * error_m
        np.maximum(self.max_abs_axes_m, np.abs(error_m), out=self.max_abs_axes_m)
        self.samples += 1

    @property
    def rms_axes_m(self) -> np.ndarray:
        """RMS error per axis (north, east, up), m (NaN without samples)."""
        return np.sqrt(self.sum_sq_axes_m2 / self.samples) if self.samples else np.full(3, math.nan)

    @property
    def rms_error_m(self) -> float:
        """RMS of the error norm, m (NaN without samples)."""
        return math.sqrt(self.sum_sq_m2 / self.samples) if self.samples else math.nan

    def summary(self) -> dict[str, float | int]:
        """``rms_m``, ``rms_north_m``/``east``/``up``, ``max_error_m`` and ``samples`` (empty without samples)."""
        if not self.samples:
            return {}
        r = self.rms_axes_m
        return {"rms_m": self.rms_error_m, "rms_north_m": float(r[0]), "rms_east_m": float(r[1]),
                "rms_up_m": float(r[2]), "max_error_m": self.max_error_m, "samples": self.samples}


class TrueTrack:
    """At every physics step (or, with ``at_samples``, every step that made a state sample): the vehicle's true
    position against the reference the service flies; the scenario's actions at virtual times.

    The errors (paper frame, ``ζ_d − ζ``, m) are kept per window of the flight, each while the service flies a
    reference in it (installed, not about to change): ``mission`` (phases TRAJECTORY and HOLD, up to the end of the
    hold; the attributes ``max_error_m``, ``rms_error_m``, ``samples``... are this window's), ``takeoff`` (the
    law's climb after lift-off), ``landing`` (the descent until touchdown), and ``flight``, all three: from lift-off
    (or the engagement in the air) to touchdown. A failsafe the service has not noticed yet counts. The lowest
    altitude margin is ``up − up_path``, where the path altitude is the reference's while the service flies the
    mission and, while the vehicle flies itself, the altitude at which it left the path. On the ground (a foot
    touching it, armed): the largest tilt of the attitude setpoint the vehicle flies and of the body itself, before
    the vehicle first flew (``ground_*``) and after (``touchdown_*``: the landing).

    Attributes
    ----------
    service : OffboardService or None
        The service whose reference is measured (None: nothing is measured).
    on_trajectory : callable or None
        Called once with the vehicle at the first step the service flies its trajectory.
    at_times : list of (float, callable)
        ``(vehicle time s, action(vehicle))``, in time order, each run once.
    """

    def __init__(self, at_samples: bool = False) -> None:
        self.service: Any = None
        self.on_trajectory: Callable[[Any], None] | None = None
        self.at_times: list[tuple[float, Callable[[Any], None]]] = []
        self.at_samples = at_samples
        self.mission = ErrorWindow()
        self.takeoff = ErrorWindow()
        self.landing = ErrorWindow()
        self.flight = ErrorWindow()
        self.max_tilt_rad = 0.0
        self.min_margin_m = math.inf
        self.left_ground = False
        self.crashed_at_s: float | None = None  # on the ground, after leaving it, with the reference above it
        # on the ground, armed, before the take-off and at the landing: the attitude setpoint's largest tilt, and
        # the body's
        self.ground_setpoint_tilt_rad = 0.0
        self.ground_tilt_rad = 0.0
        self.touchdown_setpoint_tilt_rad = 0.0
        self.touchdown_tilt_rad = 0.0
        self.failsafe_s = 0.0  # mission time the vehicle flew itself (out of OFFBOARD), s
        self._flown = False  # the service has flown a reference in the air
        self._hold_up_m: float | None = None

    # the mission window's figures, by their former names
    @property
    def max_error_m(self) -> float:
        return self.mission.max_error_m

    @property
    def samples(self) -> int:
        return self.mission.samples

    @property
    def max_abs_axes_m(self) -> np.ndarray:
        return self.mission.max_abs_axes_m

    @property
    def rms_axes_m(self) -> np.ndarray:
        """RMS error per axis over the mission (north, east, up), m (NaN without samples)."""
        return self.mission.rms_axes_m

    @property
    def rms_error_m(self) -> float:
        """RMS of the error norm over the mission, m (NaN without samples)."""
        return self.mission.rms_error_m

    def __call__(self, vehicle: Any) -> None:
        from offboard.service.phases import FLYING_PHASES, Phase

        svc = self.service
        if self.at_times and vehicle.time_s >= self.at_times[0][0] - 1e-9:
            self.at_times.pop(0)[1](vehicle)
        if svc is None or not vehicle.armed:
            return
        on_ground = vehicle.plant.on_ground()
        self._flown = self._flown or (svc.phase in FLYING_PHASES and not on_ground)
        if on_ground:
            sp, body = _tilt_rad(vehicle.q_sp), _tilt_rad(vehicle.true_state().q_ned_frd)
            if self._flown:
                self.touchdown_setpoint_tilt_rad = max(self.touchdown_setpoint_tilt_rad, sp)
                self.touchdown_tilt_rad = max(self.touchdown_tilt_rad, body)
            else:
                self.ground_setpoint_tilt_rad = max(self.ground_setpoint_tilt_rad, sp)
                self.ground_tilt_rad = max(self.ground_tilt_rad, body)
        if (self.on_trajectory is not None and svc.phase == Phase.TRAJECTORY
                and svc.active_reference is not None):
            action, self.on_trajectory = self.on_trajectory, None
            action(vehicle)
        if self.at_samples and not vehicle.state_sample_ready:
            return
        truth = vehicle.true_state()
        p = ned_to_paper(truth.position_ned_m)
        phase = svc.phase
        installed = svc.active_reference is not None and not svc.reference_pending
        # The service flies a reference up to the end of its hold: not while its end command waits for an
        # acknowledgement (wall time, longer in virtual time the more is lost).
        mission_time = (phase in (Phase.TRAJECTORY, Phase.HOLD) and installed
                        and vehicle.time_s <= svc.trajectory_end_t + svc.cfg.hold_s + 1e-9)
        # The vehicle flies the service's setpoints only in OFFBOARD (the last one in force until COM_OF_LOSS_T
        # counts); in its failsafe it flies itself, timed and measured by its drop below the path.
        offboard = vehicle.mode is Mode.OFFBOARD
        in_mission = mission_time and offboard
        if mission_time and not offboard:
            self.failsafe_s += vehicle.dt_s
        window = self.mission if in_mission else (
            self.takeoff if phase is Phase.TAKEOFF and installed else (
                self.landing if phase is Phase.LANDING and installed else None))
        if window is not None:
            ref = svc.active_reference.sample(vehicle.time_s).position_m
            e = ref - p
            window.add(e)
            self.flight.add(e)
        if in_mission:
            tilt = _tilt_rad(truth.q_ned_frd)
            self.max_tilt_rad = max(self.max_tilt_rad, tilt)
            self.min_margin_m = min(self.min_margin_m, float(p[2] - ref[2]))
            self._hold_up_m = None
            self.left_ground = self.left_ground or not on_ground
            if (self.crashed_at_s is None and self.left_ground and on_ground
                    and float(ref[2]) > GROUND_CLEARANCE_M):
                self.crashed_at_s = float(vehicle.time_s)
        elif self._hold_up_m is not None or self.mission.samples:
            if self._hold_up_m is None:
                self._hold_up_m = float(p[2])
            self.min_margin_m = min(self.min_margin_m, float(p[2]) - self._hold_up_m)


def _tilt_rad(q_ned_frd: np.ndarray) -> float:
    """The angle (rad) between the thrust axis of ``q_ned_frd`` and straight up."""
    return math.acos(max(-1.0, min(1.0, -float(thrust_axis_ned(q_ned_frd)[2]))))


async def open_emulator(sim_cfg: Any, tlog_path: Path | None, track: Callable[[Any], None], *, port: int = 0,
                        clock: str = "lockstep", lockstep_timeout_s: float | None = None,
                        vehicle: Any = None) -> tuple[Any, int]:
    """Start the emulator for ``sim_cfg`` on loopback UDP (``udpin://127.0.0.1:port``; 0: any free port), with
    ``track`` called at every physics step; ``vehicle``: fly this vehicle on (a restart). Returns
    ``(emulator, port)``; the caller stops it (``await emulator.stop()``)."""
    from sim_bridge import Emulator

    emu = Emulator(sim_cfg, link_url=f"udpin://127.0.0.1:{port}", clock=clock, tlog_path=tlog_path,
                   lockstep_timeout_s=lockstep_timeout_s)
    if vehicle is not None:
        emu.vehicle = vehicle
    emu.on_step(track)
    await emu.start()
    return emu, int(emu.local_address[1])


# An injector that exists (so that faults can be switched on later) and does nothing until then.
DORMANT_FAULTS_KW = {"outages_s": ((1e9, 1e9 + 1.0),)}


def faults_at_trajectory(sim_cfg: Any) -> tuple[Any, Callable[[Any], None]]:
    """``sim_cfg`` with dormant link-fault injectors, and ``switch_on(emulator)``: its faults, from now on."""
    from sim_bridge.config import DirectionFaults

    faults = sim_cfg.faults
    dormant = DirectionFaults(**DORMANT_FAULTS_KW)
    quiet = dataclasses.replace(sim_cfg, faults=dataclasses.replace(faults, uplink=dormant, downlink=dormant))

    def switch_on(emu: Any) -> None:
        for inj, real in ((emu.uplink_faults, faults.uplink), (emu.downlink_faults, faults.downlink)):
            if inj is not None:
                inj.faults = real

    return quiet, switch_on


def link_service(cfg: Any, reference: Any, log_dir: Path | None, say: Callable[[str], None],
                 scenario: Any = None) -> Any:
    """The service of ``cfg`` flying ``reference`` (its controller from ``cfg.controller``, ``cfg.gains`` and the
    law's configuration ``scenario``, default ``cfg.controller_config``), logging into ``log_dir``."""
    from offboard.config import load_config
    from offboard.service.runner import build_service

    base = load_config(cfg.controller_config) if scenario is None else scenario
    return build_service(cfg, log_dir, say, scenario=dataclasses.replace(base, reference=reference))


def _link_service_config(spec: Any, controller: str) -> Any:
    from offboard.baselines.factory import load_gains
    from offboard.service.config import DEFAULT_SERVICE_CONFIG, load_service_config

    gains = None
    if spec.gains is not None and controller in load_gains(spec.gains):  # the controllers it lists (as offline)
        gains = spec.gains
    return load_service_config(DEFAULT_SERVICE_CONFIG).with_overrides(
        controller_config=spec.controller_config, controller=controller, gains=gains, output=spec.output,
        arm=True, end_action="hold", hold_s=float(spec.hold_s), max_rate_hz=float(spec.rate_hz),
        prestream_s=PRESTREAM_S, trajectory_start="config", discovery_timeout_s=20.0, command_timeout_s=1.0,
        command_retries=5, status_period_s=0.0, end_tolerance_m=float(spec.max_error_m), **LOCKSTEP_SAFETY)


def _outcome(ok: bool, failure: str, track: TrueTrack, saturated_s: float) -> dict[str, Any]:
    rms = track.rms_axes_m
    return {"ok": ok, "failure": failure, "rms_north_m": float(rms[0]), "rms_east_m": float(rms[1]),
            "rms_up_m": float(rms[2]), "rms_m": track.rms_error_m,
            "max_error_m": track.max_error_m if track.samples else math.nan,
            "max_north_m": float(track.max_abs_axes_m[0]), "max_east_m": float(track.max_abs_axes_m[1]),
            "max_up_m": float(track.max_abs_axes_m[2]),
            "max_tilt_deg": math.degrees(track.max_tilt_rad) if track.samples else math.nan,
            "saturated_s": saturated_s, "samples": track.samples}


async def _fly_link(spec: Any, run: Any, reference: Any, overrides: Mapping[str, Any],
                    start_offset_m: np.ndarray) -> dict[str, Any]:
    from offboard.evaluation.flight import flight_sim_config

    sim_cfg, switch_on = faults_at_trajectory(flight_sim_config(reference, spec.vehicle_config, overrides,
                                                                  start_offset_m))
    cfg = _link_service_config(spec, run.controller)
    track = TrueTrack(at_samples=True)
    svc = link_service(cfg, reference, None, lambda _m: None)
    track.service = svc
    duration_s = float(reference.tf_s - reference.t0_s) + float(spec.hold_s)
    emu, port = await open_emulator(sim_cfg, None, track, lockstep_timeout_s=LOCKSTEP_TIMEOUT_S)
    track.on_trajectory = lambda _vehicle: switch_on(emu)
    diverged = None
    try:
        await svc.open(f"udpout://127.0.0.1:{port}")
        try:
            result = await asyncio.wait_for(svc.fly(), 120.0 + 20.0 * duration_s)
        finally:
            await svc.close()
        diverged = getattr(emu, "diverged", None)
    finally:
        await emu.stop()
    saturated_s = svc.stats.saturated_steps / cfg.max_rate_hz
    if diverged:
        return _outcome(False, f"diverged: {diverged}", track, saturated_s)
    if not track.samples:
        return _outcome(False, f"not engaged: {result.message}", track, saturated_s)
    if track.max_error_m > spec.max_error_m:
        return _outcome(False, f"error beyond bound: {track.max_error_m:.2f} m > {spec.max_error_m:g} m", track,
                        saturated_s)
    if track.crashed_at_s is not None:
        return _outcome(False, f"crashed: on the ground at t = {track.crashed_at_s:.2f} s", track, saturated_s)
    if not result.ok:
        return _outcome(False, f"service: {result.message}", track, saturated_s)
    return _outcome(True, "", track, saturated_s)


def fly_over_link(spec: Any, run: Any, reference: Any, overrides: Mapping[str, Any],
                  start_offset_m: np.ndarray) -> dict[str, Any]:
    """Fly campaign run ``run`` of ``spec`` over the link (see the module docstring), in a fresh event loop.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign (vehicle file, law configuration, gains file, rate, hold, error bound).
    run : Run
        The run (its controller: any of ``offboard.service.config.CONTROLLERS``).
    reference : Reference
        The mission's reference (paper frame).
    overrides : Mapping
        The scenario's changes to the vehicle file (``offboard.evaluation.scenario.vehicle_overrides``).
    start_offset_m : ndarray (3,)
        Where the vehicle starts relative to the reference's start (paper frame), m.

    Returns
    -------
    dict
        The campaign table's ``OUTCOME`` and ``METRICS`` keys (``offboard.evaluation.execute``), per-axis maxima and
        the number of samples.
    """
    return asyncio.run(_fly_link(spec, run, reference, overrides, np.asarray(start_offset_m, dtype=float)))

