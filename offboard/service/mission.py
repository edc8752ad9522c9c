"""The mission: the steps of one flight, as a coroutine over the service's runtime.

discover → streams → (an armed vehicle: only with ``--takeover`` or ``--arm``) → prestream → arm → take-off
(a vehicle on the ground: the law's, ``offboard.service.ground``, or the vehicle's own AUTO.TAKEOFF) or engage
(a vehicle in the air: the law first, then OFFBOARD) → settle → trajectory (rejoined after an outage) → hold →
landing (the law's, or the vehicle's AUTO.LAND) or Hold. Each step waits on conditions that the service's
receive path resolves (``OffboardService.until``); it never polls. The phases it moves through are the table of
``offboard.service.phases``; the failsafe rules it consults are ``offboard.service.failsafe``. One controller
flies from the hand-over (lift-off, or OFFBOARD in the air) to the touchdown: its integrals are what the flight
learned of the vehicle (its weight), and a new reference never restarts it.

The reference flown (any ``offboard.references`` reference, the scenario's or a ``--mission`` file's):

- ``trajectory_start: current``: the reference translated so that it starts where the vehicle is, when it is
  (after the take-off: at the take-off altitude above where it stood);
- ``trajectory_start: config``: as written, after a join (a quintic from where the vehicle is, at its velocity,
  to the reference's start: position, velocity and acceleration) of ``join_duration_s`` at ``JOIN_SPEED_M_S``
  (none when the vehicle is within ``START_WITHIN_M`` of the start). A vehicle on the ground climbs first to
  the start's height, or to the take-off altitude when the reference starts on the ground, and then joins the
  reference where it first reaches that height (``offboard.service.ground.entry_time_s``);
- after an offboard loss, the flight rejoins the reference where it was left: the reference's clock stops over
  the outage (it is delayed by the time lost), and a join takes the vehicle from where it is to the reference's
  state at the point of the loss. The whole path is flown (a figure-eight is not cut short, a waypoint not
  skipped), and the join ends on the reference's own velocity and acceleration, so the law sees no step;
- at the reference's end the vehicle holds its end point (``hold_s``), then the end action.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from offboard.references import Chain, LinearYaw, hover, join_duration_s, quintic_join
from offboard.references.core import ReferenceBase
from offboard.service.autopilot import ARDUPILOT, GUID_OPTIONS_THRUST_AS_THRUST, result_name
from offboard.service.commands import wait_future
from offboard.service.config import PX4_POSITION, published_param_names
from offboard.service.failsafe import RESUME_MAX_SPEED_M_S
from offboard.service.ground import (
    GROUND_CLEARANCE_M,
    GROUND_PARAMS,
    climb_reference,
    descent_reference,
    entry_time_s,
    takeoff_height_up_m,
)
from offboard.service.outcome import FlightResult, ServiceError
from offboard.service.phases import Phase
from offboard.service.state import StateSample
from offboard.service.vehicle_params import set_vehicle_params

if TYPE_CHECKING:
    from offboard.service.service import OffboardService

_ACCEPTED = mavlink2.MAV_RESULT_ACCEPTED
STATE_TIMEOUT_S = 10.0
JOIN_SPEED_M_S = 1.0  # peak speed of a rest-to-rest join (to the reference's start, or back into it)
JOIN_MIN_S = 2.0  # the shortest join
DISARM_TEXT_S = 5.0  # a vehicle message this recent when the disarm is seen is quoted as its reason
START_WITHIN_M = 0.1  # trajectory_start config: a vehicle this close to the reference's start needs no join


def join_into(reference: ReferenceBase, at_s: float, s: StateSample, skip_within_m: float = 0.0) -> ReferenceBase:
    """From the vehicle's sample ``s`` (position, velocity; at ``s.t_s``) a quintic join to ``reference``'s state at
    its time ``at_s``, then ``reference`` from there on, delayed so that it reaches ``at_s`` at the join's end.

    The join lasts ``join_duration_s(distance, JOIN_SPEED_M_S, JOIN_MIN_S)``; its heading turns (the shorter
    way) from the vehicle's to the reference's at ``at_s`` at a constant rate. A vehicle within
    ``skip_within_m`` of that point gets no join: the reference goes on from ``at_s`` at once."""
    target = reference.sample(at_s)
    distance = float(np.linalg.norm(target.position_m - s.position_m))
    if distance < skip_within_m:
        return reference.moved(delay_s=s.t_s - at_s)
    t_end = s.t_s + join_duration_s(distance, JOIN_SPEED_M_S, JOIN_MIN_S)
    yaw_now = float(s.eta_rad[0])
    turn = (target.yaw_rad - yaw_now + math.pi) % (2.0 * math.pi) - math.pi
    join = quintic_join(s.t_s, np.array([s.position_m, s.velocity_m_s, np.zeros(3)]), t_end,
                        np.array([target.position_m, target.velocity_m_s, target.acceleration_m_s2]),
                        LinearYaw(yaw_now, yaw_now + turn))
    return Chain([join, reference.moved(delay_s=t_end - at_s)], [t_end])


class Mission:
    """One flight of ``service``'s vehicle (see the module docstring); ``await Mission(service).fly()``."""

    def __init__(self, service: OffboardService) -> None:
        self.svc = service
        self._trajectory: ReferenceBase | None = None  # the reference of the trajectory phase (not the engage hover)
        self._climbed_to_up_m: float | None = None  # where the take-off from the ground climbed (up, m)
        self._mission_start: tuple[float, float] | None = None  # (vehicle s, wall s) when the trajectory started

    async def _vehicle_params(self) -> None:
        """Normalize outputs with the vehicle's own constants when it publishes them
        (``VehicleModel.with_published``: MPC_THR_HOVER for attitude output, SIM_THR_MAX_N / SIM_TAU_MAX_R/P/Y for
        torque output)."""
        svc = self.svc
        v = svc.cfg.vehicle
        names = published_param_names(svc.cfg.output, v.thrust_model)
        if not names:
            return
        try:
            found = {n: await svc.read_param(n, 1.0, 1) for n in names}
        except ServiceError:
            svc.say(f"vehicle does not publish its limits; using {v.name} from the configuration")
            return
        published = v.with_published(found, svc.cfg.output)
        if published is v:
            svc.say(f"vehicle publishes limits out of range ({found}); using {v.name} from the configuration")
            return
        if svc.cfg.output == "torque":
            t = published.max_torque_nm
            svc.say(f"actuator limits from the vehicle: thrust {published.max_thrust_n:g} N, torques "
                    f"{t[0]:g}, {t[1]:g}, {t[2]:g} N·m")
        else:
            svc.say(f"hover thrust from the vehicle: MPC_THR_HOVER = {published.hover_thrust:.3f}")
        svc.cfg = dataclasses.replace(svc.cfg, vehicle=published)
        svc.failsafe.cfg = svc.cfg

    async def _ground_params(self) -> None:
        """The take-off and landing parameters (``offboard.service.ground.GROUND_PARAMS``) from the vehicle, each
        PX4's default when it does not publish it."""
        svc = self.svc
        found: dict[str, float] = {}
        for name in GROUND_PARAMS:
            with contextlib.suppress(ServiceError):
                found[name] = await svc.read_param(name, 1.0, 1)
        missing = [n for n in GROUND_PARAMS if n not in found]
        if missing:
            svc.say(f"vehicle does not publish {', '.join(missing)}: PX4's defaults for the take-off and landing")
        svc.set_ground_settings(found)

    async def fly(self) -> FlightResult:
        """Discover, stream, arm (if asked), take off (or engage in the air), fly the trajectory, hold, then land
        (or the end action).

        Cancelling the task (Ctrl-C, SIGTERM) leaves the vehicle in ``exit_action`` (acknowledged) when it was
        ours. Returns the result and the flight's metrics; never raises for mission failures.
        """
        svc = self.svc
        cfg = svc.cfg
        ok, message = False, ""
        interrupted = False
        try:
            await self._discover()
            await svc.streams.request(svc.command, cfg.state_source, cfg.stream_rate, cfg.quiet_streams,
                                      svc.say, (ServiceError,))
            await svc.until(lambda: svc.last_sample is not None, STATE_TIMEOUT_S,
                            "a state sample (ODOMETRY, or LOCAL_POSITION_NED + ATTITUDE_QUATERNION)")
            await self._wait_for_a_vehicle_to_fly()
            svc.phases.to(Phase.PRESTREAM)
            t_stream = svc.vehicle_time()
            await svc.until(lambda: svc.vehicle_time() >= t_stream + cfg.prestream_s, STATE_TIMEOUT_S
                            + cfg.prestream_s * 20.0, f"{cfg.prestream_s:g} s of setpoint streaming")
            if cfg.arm:
                await self._arm()
            elif not svc.armed:
                svc.say("waiting for the vehicle to be armed (pass --arm to arm from here)")
                await svc.until(lambda: svc.armed, None, "arming")
            # One controller for the whole flight in the air (module docstring).
            svc.controller = svc.make_controller()
            if svc.airborne():
                await self._engage_in_air()
            elif cfg.takeoff == "px4":
                await self._px4_takeoff()
                await self._engage_in_air()
            elif cfg.takeoff == "reference":
                await self._reference_takeoff()
            else:
                await self._law_takeoff()
            await self._fly_trajectory()
            await self._hold_then_end()
            ok, message = True, "flight complete"
        except asyncio.CancelledError:
            interrupted = True
            message = "stopped by the user"
            raise
        except ServiceError as exc:
            message = str(exc)
        finally:
            if not ok:
                await self._leave_vehicle(cfg.exit_action, "stopped by the user" if interrupted
                                          else f"mission failed ({message})")
            svc.phases.finish()
            svc.result = FlightResult(ok, message, svc.metrics())
        return svc.result

    async def _wait_for_a_vehicle_to_fly(self) -> None:
        """A vehicle armed by someone else is taken over only with ``--takeover`` (or ``--arm``: the user asked
        to fly from here); otherwise wait, saying so, until it is disarmed (then it may be armed for us)."""
        svc = self.svc
        if not svc.view.armed_at_discovery or not svc.armed:
            return
        where = "in the air" if svc.airborne() else "on the ground"
        if svc.cfg.takeover or svc.cfg.arm:
            svc.say(f"vehicle already armed ({svc.view.describe()}): taking it over from where it is "
                    f"({'--takeover' if svc.cfg.takeover else '--arm'})")
            return
        svc.say(f"vehicle already armed {where} in {svc.view.mode_name()}: not taking it over without "
                "--takeover; waiting for it to be disarmed")
        await svc.until(lambda: not svc.armed, None, "the vehicle to be disarmed")
        svc.say("vehicle disarmed")

    async def _discover(self) -> None:
        svc = self.svc
        assert svc.link is not None
        try:
            await svc.until(lambda: svc.flavor is not None, svc.cfg.discovery_timeout_s,
                            f"a PX4 or ArduPilot heartbeat from system {svc.cfg.target_system} on "
                            f"{svc.link.endpoint.url}")
        except ServiceError as exc:
            raise ServiceError(svc.with_signing_diagnosis(str(exc))) from None
        assert svc.flavor is not None
        svc.say(f"autopilot: {svc.flavor.name}, system {svc.cfg.target_system} component "
                f"{svc.vehicle_component}")
        if svc.flavor is ARDUPILOT and svc.cfg.output == "attitude":
            options = int(await svc.read_param("GUID_OPTIONS"))
            if not options & GUID_OPTIONS_THRUST_AS_THRUST:
                raise ServiceError("ArduPilot GUID_OPTIONS bit 3 (8) is not set: SET_ATTITUDE_TARGET thrust would "
                                   "be read as a climb rate; set GUID_OPTIONS |= 8 and retry")
        if svc.cfg.read_vehicle_params:
            await self._vehicle_params()
            await self._ground_params()
        else:
            svc.set_ground_settings({})
        await set_vehicle_params(svc)  # before arming and OFFBOARD (px4-position's gains)

    async def _arm(self) -> None:
        svc = self.svc
        if svc.armed:
            return
        first_s = time.perf_counter()
        for attempt in range(1, svc.cfg.command_retries + 1):
            asked_s = time.perf_counter()
            result = await svc.command_until(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), lambda: svc.armed,
                                              "the vehicle armed")
            if result == _ACCEPTED:
                await svc.until(lambda: svc.armed, 10.0, "the heartbeat to show the vehicle armed")
                svc.say("armed")
                return
            said = svc.text_since(asked_s)
            svc.say(f"arming refused ({result_name(result)}, try {attempt}/{svc.cfg.command_retries})"
                    + (f": {said}" if said else ""))
            await asyncio.sleep(1.0)
        said = svc.text_since(first_s)
        raise ServiceError("arming refused; check the vehicle's pre-arm checks" +
                           (f" (last message: {said})" if said else ""))

    async def _engage_offboard(self, phase: Phase, build: Callable[[StateSample], ReferenceBase] | None) -> None:
        """Move to ``phase`` (ENGAGING: the law holds the vehicle where it is, ``build``; GROUND: level at zero
        thrust, no law) and request OFFBOARD once the phase's first setpoint is on the wire (a flying vehicle never
        gets a stale proof-of-life setpoint after the switch); retried on refusal."""
        svc = self.svc
        assert svc.flavor is not None
        request = svc.flavor.offboard
        # A failsafe Hold/Land still being retried (its ACK and heartbeat lost in the outage) must not land
        # after this switch and take the vehicle out of OFFBOARD again.
        if await svc.abandon_failsafe():
            svc.say("failsafe command abandoned: state is back and the flight resumes")
        if build is not None:
            sent = svc.law_setpoints_sent
            await self._start(build, phase)
            await svc.until(lambda: svc.law_setpoints_sent > sent, STATE_TIMEOUT_S, "the law's first setpoint")
        else:
            steps = svc.stats.steps
            svc.phases.to(phase)
            await svc.until(lambda: svc.stats.steps > steps, STATE_TIMEOUT_S, "the first ground setpoint")
        first_s = time.perf_counter()
        for attempt in range(1, svc.cfg.offboard_retries + 1):
            asked_s = time.perf_counter()
            result = await svc.command_until(mavlink2.MAV_CMD_DO_SET_MODE, request.params,
                                              lambda: svc.in_mode(request), request.name)
            if result == _ACCEPTED:
                svc.engaged = True
                svc.offboard_lost = False
                svc.failsafe.engaged_again()
                svc.commanded_mode = None
                svc.say(f"{request.name} engaged")
                return
            said = svc.text_since(asked_s)
            svc.say(f"{request.name} refused ({result_name(result)}, try {attempt}/{svc.cfg.offboard_retries}):"
                    f" setpoints are streaming at up to {svc.cfg.max_rate_hz:g} Hz"
                    + (f"; vehicle says: {said}" if said else "") + "; retrying in 1 s")
            await asyncio.sleep(1.0)
        said = svc.text_since(first_s)
        raise ServiceError(f"{request.name} refused {svc.cfg.offboard_retries} times"
                           + (f" (last vehicle message: {said})" if said else "")
                           + "; is the setpoint stream reaching the vehicle?")

    async def _start(self, build: Callable[[StateSample], ReferenceBase], phase: Phase,
                     on_start: Callable[[StateSample], None] | None = None) -> float:
        """Move to ``phase`` (when not in it) and install a reference on the next sample (``on_start(sample)`` then,
        before the law runs on it); return that sample's time."""
        svc = self.svc
        started = svc.next_reference(build, on_start)
        if svc.phase is not phase:
            svc.phases.to(phase)
        try:
            return await wait_future(started, STATE_TIMEOUT_S)
        except asyncio.TimeoutError:
            raise ServiceError(f"no state sample for {STATE_TIMEOUT_S:g} s to start from") from None

    async def _engage_in_air(self) -> None:
        """A vehicle in the air: the law holds it where it is, OFFBOARD, then ``settle_s`` of hover from a fresh
        start of the law (what it integrated before OFFBOARD was not flown)."""
        svc = self.svc
        yaw = svc.reference_template.start_yaw_rad
        await self._engage_offboard(Phase.ENGAGING, lambda s: hover(s.position_m, yaw))
        assert svc.controller is not None
        svc.controller.restart()
        t0 = await self._start(lambda s: hover(s.position_m, yaw), Phase.ENGAGING)
        await self._wait_in_flight(lambda: svc.vehicle_time() >= t0 + svc.cfg.settle_s, "the settling hover")

    async def _wait_in_flight(self, done: Callable[[], bool], what: str, timeout_s: float | None = None) -> None:
        """Until ``done()``; the flight fails when the vehicle disarms or leaves OFFBOARD first."""
        svc = self.svc
        await svc.until(lambda: done() or svc.offboard_lost or not svc.armed, timeout_s, what)
        self._raise_if_disarmed()
        if svc.offboard_lost:
            await self._raise_if_taken_by_pilot()
            raise ServiceError(f"the vehicle left {svc.flavor.offboard.name if svc.flavor else 'OFFBOARD'} during "
                               f"{what}: the flight ends (only the trajectory is resumed after an outage)")

    async def _law_takeoff(self) -> None:
        """The law takes off (``offboard.service.ground``): OFFBOARD on the ground at zero thrust, the spool-up and
        the thrust ramp until lift-off, then the law's climb to the take-off altitude and ``settle_s`` there."""
        svc = self.svc
        g = svc.ground_settings
        await self._engage_offboard(Phase.GROUND, None)
        await svc.start_takeoff_ramp()
        target_up = self._climbed_to_up_m = self._takeoff_height_m()
        yaw = svc.reference_template.start_yaw_rad
        own = svc.cfg.controller == PX4_POSITION
        who = ("the vehicle's own take-off handling, towards a position target above" if own
               else f"a thrust ramp to {g.ramp_end_thrust:.2f} over {g.ramp_s:g} s (MPC_TKO_RAMP_T)")
        svc.say(f"take-off: {g.spoolup_s:g} s spool-up (COM_SPOOLUP_TIME), then {who}")
        await self._wait_in_flight(lambda: svc.liftoff is not None, "the lift-off",
                                   STATE_TIMEOUT_S + 3.0 * (g.spoolup_s + g.ramp_s))
        lift = svc.liftoff
        assert lift is not None
        what = "lift-off" if lift.lifted else "the thrust ramp ended on the ground (the vehicle is heavier than it)"
        svc.say(f"{what} at t = {lift.t_s:.2f} s" + ("" if own else f", thrust {lift.thrust:.3f}")
                + f": the climb to {target_up - svc.ground_up_m:.2f} m at {g.takeoff_speed_m_s:g} m/s (MPC_TKO_SPEED)")
        preset = np.array([0.0, 0.0, lift.integral_force_n])
        t0 = await self._start(lambda s: climb_reference(s.t_s, s.position_m, s.velocity_m_s,
                                                         lift.acceleration_up_m_s2, target_up,
                                                         g.takeoff_speed_m_s, yaw),
                               Phase.TAKEOFF, lambda s: svc.controller.set_integral_force(preset))
        climb = svc.active_reference
        assert climb is not None
        end_s = climb.tf_s + svc.cfg.settle_s
        await self._wait_in_flight(lambda: svc.vehicle_time() >= end_s, "the take-off climb",
                                   STATE_TIMEOUT_S + 20.0 * (end_s - t0))
        svc.say(f"take-off done at t = {svc.vehicle_time():.2f} s")

    async def _reference_takeoff(self) -> None:
        """The reference is the take-off (the paper's Section V, which climbs from rest on the ground): OFFBOARD on
        the ground at zero thrust for the spool-up (COM_SPOOLUP_TIME), then the trajectory from its start with the
        law running on the ground: no thrust ramp, no lift-off detection, no climb of the service's own, and the
        law's integrators are not held until it lifts off (a vehicle heavier than the law is told sits on the ground
        while they wind up)."""
        svc = self.svc
        if svc.cfg.controller == PX4_POSITION:
            raise ServiceError(f"mission.takeoff reference is a law's take-off; {PX4_POSITION} takes off by the "
                               "vehicle's own take-off handling (takeoff law) or AUTO.TAKEOFF (takeoff px4)")
        await self._engage_offboard(Phase.GROUND, None)
        t0 = svc.vehicle_time()
        spool = svc.ground_settings.spoolup_s
        svc.ground_up_m = float(svc.last_sample.position_m[2]) if svc.last_sample is not None else 0.0
        svc.say(f"take-off by the reference: {spool:g} s spool-up (COM_SPOOLUP_TIME), then the law flies the "
                "reference from the ground")
        await self._wait_in_flight(lambda: svc.vehicle_time() >= t0 + spool, "the spool-up")

    def _takeoff_height_m(self) -> float:
        """Where the take-off climbs (up, m): ``offboard.service.ground.takeoff_height_up_m``."""
        svc = self.svc
        return takeoff_height_up_m(svc.reference_template, svc.ground_up_m, svc.ground_settings.takeoff_altitude_m,
                                   svc.cfg.trajectory_start == "config")

    async def _px4_takeoff(self) -> None:
        """The vehicle takes off itself: MAV_CMD_NAV_TAKEOFF (param7 NaN: MIS_TAKEOFF_ALT, which
        ``mission.takeoff_altitude_m`` sets first, as MAVSDK's ``set_takeoff_altitude`` does), until it holds at
        the altitude in AUTO.LOITER."""
        svc = self.svc
        assert svc.flavor is not None
        if svc.flavor is ARDUPILOT:
            raise ServiceError("mission.takeoff px4: the take-off by the autopilot is PX4's AUTO.TAKEOFF; this is an "
                               "ArduPilot vehicle (use takeoff: law)")
        altitude = svc.cfg.takeoff_altitude_m
        if altitude is not None:
            echoed = await svc.write_param("MIS_TAKEOFF_ALT", altitude)
            if abs(echoed - altitude) > 1e-3:
                raise ServiceError(f"the vehicle kept MIS_TAKEOFF_ALT = {echoed:g} m (asked {altitude:g} m)")
        svc.phases.to(Phase.PX4_TAKEOFF)
        result = await svc.command(mavlink2.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7))
        if result != _ACCEPTED:
            raise ServiceError(f"NAV_TAKEOFF refused ({result_name(result)})")
        hold = svc.flavor.mode("hold")
        svc.say("take-off by the vehicle (AUTO.TAKEOFF)")
        await svc.until(lambda: (svc.in_mode(hold) and svc.airborne()) or not svc.armed, 60.0,
                        "the vehicle's take-off to end in Hold")
        self._raise_if_disarmed()
        svc.say(f"the vehicle took off and holds at t = {svc.vehicle_time():.2f} s")

    async def _fly_trajectory(self) -> None:
        svc = self.svc
        template = svc.reference_template
        if svc.cfg.trajectory_start == "current":
            build = lambda s: template.starting_at(s.position_m, s.t_s)  # noqa: E731
        else:
            entry = template.t0_s
            if self._climbed_to_up_m is not None and float(template.start_m[2]) <= svc.ground_up_m + GROUND_CLEARANCE_M:
                entry = entry_time_s(template, self._climbed_to_up_m)  # the part below the climb was the take-off's
            build = lambda s: join_into(template, entry, s, START_WITHIN_M)  # noqa: E731
        t0 = await self._start(build, Phase.TRAJECTORY)
        active = self._trajectory = svc.active_reference
        assert active is not None
        end_m = active.end_m
        svc.trajectory_end_t = active.tf_s
        svc.say(f"trajectory started at t = {t0:.2f} s: {active.tf_s - t0:g} s to N,E,Up = "
                f"({end_m[0]:.2f}, {end_m[1]:.2f}, {end_m[2]:.2f}) m")
        wall0 = time.perf_counter()
        while True:
            await svc.until(lambda: svc.vehicle_time() >= svc.trajectory_end_t or svc.offboard_lost
                            or not svc.armed, None, "the end of the trajectory")
            self._raise_if_disarmed()
            if not svc.offboard_lost:
                self._mission_start = (t0, wall0)
                svc.trajectory_timing = (svc.vehicle_time() - t0, time.perf_counter() - wall0)
                return
            await self._resume()

    async def _resume(self) -> None:
        svc = self.svc
        # where the reference was left: its time at the last control step before the loss
        flown = self._trajectory
        assert flown is not None
        left_t = svc.left_offboard[1] if svc.left_offboard is not None else svc.vehicle_time()
        at_s = min(max(left_t, flown.t0_s), flown.tf_s)
        await self._raise_if_taken_by_pilot()
        refusal = svc.failsafe.resume_refused(svc.resumes)
        if refusal is not None:
            raise ServiceError(refusal)
        svc.resumes += 1
        svc.say(f"waiting for fresh state and the vehicle below {RESUME_MAX_SPEED_M_S:g} m/s to resume")
        await svc.until(lambda: self._fresh_for_resume() or not svc.armed, None, "fresh state")
        self._raise_if_disarmed()
        # The law restarts: its clock and integrals would otherwise jump over the gap in one step; what the
        # networks learned still holds for this vehicle, so the weights are kept.
        assert svc.controller is not None
        svc.controller.restart()
        yaw = svc.reference_template.start_yaw_rad
        await self._engage_offboard(Phase.ENGAGING, lambda s: hover(s.position_m, yaw))
        svc.controller.restart()
        t0 = await self._start(lambda s: join_into(flown, at_s, s), Phase.TRAJECTORY)
        active = self._trajectory = svc.active_reference
        assert active is not None
        svc.trajectory_end_t = active.tf_s
        svc.say(f"resumed at t = {t0:.2f} s: rejoining the reference where it was left (at its t = {at_s:.2f} s), "
                f"{svc.trajectory_end_t - t0:.1f} s to its end")

    def _raise_if_disarmed(self) -> None:
        """A vehicle that disarms in flight (PX4's land detector, a kill switch, a pilot) ends the flight."""
        svc = self.svc
        if not svc.armed:
            text = svc.text_since(time.perf_counter() - DISARM_TEXT_S)
            said = f" (vehicle says: {text})" if text else ""
            raise ServiceError(f"the vehicle disarmed during the flight{said}")

    async def _raise_if_taken_by_pilot(self) -> None:
        """After the vehicle left OFFBOARD: once a newer state sample shows whether an outage came first, end
        the flight when a pilot or a ground station took the vehicle (it is theirs: no resumption, no mode
        command)."""
        svc = self.svc
        if svc.left_offboard is None or svc.left_by_us:
            return
        left_t = svc.left_offboard[1]
        with contextlib.suppress(ServiceError):  # no state at all is an outage: the resumption waits for it
            await svc.until(lambda: svc.vehicle_time() > left_t, STATE_TIMEOUT_S, "a state sample")
        mode = svc.taken_by_pilot()
        if mode is not None:
            raise ServiceError(f"a pilot or a ground station switched the vehicle to {mode} while the setpoints "
                               "were flowing: it is theirs, the flight ends here")
        svc.say("the vehicle's offboard-loss failsafe (an outage came first): the flight will resume")

    def _fresh_for_resume(self) -> bool:
        svc = self.svc
        s = svc.last_sample
        return (s is not None and svc.custom_mode is not None
                and svc.failsafe.fresh_for_resume(time.perf_counter(), float(np.linalg.norm(s.velocity_m_s))))

    async def _hold_then_end(self) -> None:
        svc = self.svc
        assert svc.active_reference is not None
        end = svc.active_reference.end_m
        yaw = svc.active_reference.end_yaw_rad
        t_hold = await self._start(lambda s: hover(end, yaw), Phase.HOLD)
        svc.say(f"holding at the end point for {svc.cfg.hold_s:g} s")
        await svc.until(lambda: svc.vehicle_time() >= t_hold + svc.cfg.hold_s or svc.offboard_lost
                        or not svc.armed, None, "the end of the hold")
        self._raise_if_disarmed()
        if svc.offboard_lost:
            await self._raise_if_taken_by_pilot()
        if self._mission_start is not None:  # the mission's window: the trajectory and the hold
            t0, wall0 = self._mission_start
            svc.trajectory_timing = (svc.vehicle_time() - t0, time.perf_counter() - wall0)
        s = svc.last_sample
        miss_m = float(np.linalg.norm(s.position_m - end)) if s is not None else math.inf
        if miss_m > svc.cfg.end_tolerance_m:
            raise ServiceError(f"the vehicle ended the hold {miss_m:.2f} m from the end point "
                               f"(mission.end_tolerance_m = {svc.cfg.end_tolerance_m:g}): not a completed flight")
        action = svc.cfg.end_action
        if action == "land" and svc.cfg.landing == "law" and not svc.offboard_lost:
            await self._law_landing(end, yaw)
            return
        svc.ending = True
        await svc.set_mode(action, "the mission's end action")
        svc.phases.to(Phase.ENDING)
        svc.engaged = False
        svc.say(f"{svc.flavor.mode(action).name if svc.flavor else action} acknowledged")
        if action == "land":
            await svc.until(lambda: not svc.armed or svc.landed_state == mavlink2.MAV_LANDED_STATE_ON_GROUND,
                            120.0, "landing")
            with contextlib.suppress(ServiceError):
                await svc.until(lambda: not svc.armed, 10.0, "auto-disarm")
            svc.say("landed and disarmed" if not svc.armed else "landed (still armed: auto-disarm is off)")

    async def _law_landing(self, end_m: np.ndarray, yaw_rad: float) -> None:
        """The law lands (``offboard.service.ground``): down from the end point at MPC_LAND_SPEED until touchdown,
        then level at zero thrust until the vehicle says it is landed, and disarm (its own auto-disarm may come
        first)."""
        svc = self.svc
        g = svc.ground_settings
        ground_up = svc.ground_up_m
        height = float(end_m[2]) - ground_up
        svc.say(f"landing: descent at {g.land_speed_m_s:g} m/s (MPC_LAND_SPEED) from {height:.2f} m")
        await self._start(lambda s: descent_reference(s.t_s, end_m, g.land_speed_m_s, ground_up, yaw_rad),
                          Phase.LANDING)
        await self._wait_in_flight(lambda: svc.phase is Phase.LANDED, "the landing",
                                   STATE_TIMEOUT_S + 20.0 * (max(height, 0.0) / g.land_speed_m_s + 5.0))
        svc.say(f"touchdown at t = {svc.touchdown_s:.2f} s: thrust cut")
        await svc.until(lambda: not svc.armed or svc.landed_state == mavlink2.MAV_LANDED_STATE_ON_GROUND, 30.0,
                        "the vehicle to detect its landing")
        if svc.armed:
            result = await svc.command_until(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, (0.0,), lambda: not svc.armed,
                                              "the vehicle disarmed")
            if result != _ACCEPTED:
                said = svc.text_since(time.perf_counter() - DISARM_TEXT_S)
                raise ServiceError(f"disarm refused after touchdown ({result_name(result)})"
                                   + (f": {said}" if said else ""))
            await svc.until(lambda: not svc.armed, 10.0, "the heartbeat to show the vehicle disarmed")
        svc.ending = True
        svc.engaged = False
        svc.say("landed and disarmed")

    async def _leave_vehicle(self, action: str, why: str) -> None:
        """On failure or interruption: if the vehicle is (or may be) ours, command ``action`` and report."""
        svc = self.svc
        if svc.flavor is None or not (svc.engaged or svc.in_mode(svc.flavor.offboard)):
            return
        svc.ending = True
        try:
            await svc.set_mode(action, why)
            svc.say(f"{why}: vehicle left in {svc.flavor.mode(action).name} (acknowledged)")
        except ServiceError as exc:
            svc.say(f"{why}: could not leave the vehicle in {action}: {exc}; it falls back to its own "
                    "offboard-loss action when setpoints stop")
        svc.engaged = False
