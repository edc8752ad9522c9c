"""What the service knows of the vehicle from its HEARTBEAT and EXTENDED_SYS_STATE, pure (no I/O).

Discovery: the first HEARTBEAT of the target system from a component that is an autopilot the service knows
(PX4 or ArduPilot; not a GCS or another onboard computer), and the configured component when one is set, fixes
the vehicle's component and flavor. From then on only that component's heartbeats update the view.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from offboard.service.autopilot import Flavor, ModeRequest, flavor_of

_ARMED = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
_NOT_AUTOPILOTS = (mavlink2.MAV_TYPE_GCS, mavlink2.MAV_TYPE_ONBOARD_CONTROLLER)
# Without EXTENDED_SYS_STATE, an armed vehicle this far above its local origin (PX4: where the estimator
# started, normally the take-off point) counts as flying.
AIRBORNE_HEIGHT_M = 0.5


@dataclass(frozen=True, slots=True)
class HeartbeatEvent:
    """What a heartbeat changed: ``accepted`` (it is the vehicle's), ``discovered`` (the first one),
    ``previous_mode`` (the custom_mode before, when the mode changed; None otherwise)."""

    accepted: bool
    discovered: bool = False
    previous_mode: int | None = None
    mode_changed: bool = False


class VehicleView:
    """The vehicle as its heartbeats show it.

    Attributes
    ----------
    flavor, component
        Set at discovery (None before).
    armed, custom_mode, landed_state
        From the newest heartbeat / EXTENDED_SYS_STATE (``landed_state`` MAV_LANDED_STATE_*, UNDEFINED until
        the vehicle reports it).
    armed_at_discovery
        Whether the vehicle was already armed when the service first saw it (someone else armed it).
    heartbeats
        Heartbeats accepted.
    """

    def __init__(self, wanted_component: int) -> None:
        self.wanted_component = wanted_component
        self.flavor: Flavor | None = None
        self.component: int | None = None
        self.armed = False
        self.armed_at_discovery = False
        self.custom_mode: int | None = None
        self.landed_state = mavlink2.MAV_LANDED_STATE_UNDEFINED
        self.heartbeats = 0

    def on_heartbeat(self, msg: mavlink2.MAVLink_heartbeat_message, component: int) -> HeartbeatEvent:
        """Take a heartbeat of the target system from ``component``."""
        discovered = False
        if self.component is None:
            flavor = flavor_of(msg.autopilot)
            wanted = self.wanted_component
            if flavor is None or (wanted != 0 and component != wanted) or msg.type in _NOT_AUTOPILOTS:
                return HeartbeatEvent(False)
            self.component = component
            self.flavor = flavor
            self.armed_at_discovery = bool(msg.base_mode & _ARMED)
            discovered = True
        elif component != self.component:
            return HeartbeatEvent(False)
        self.heartbeats += 1
        self.armed = bool(msg.base_mode & _ARMED)
        previous = self.custom_mode
        changed = msg.custom_mode != previous
        self.custom_mode = msg.custom_mode
        return HeartbeatEvent(True, discovered, previous, changed)

    def on_extended_state(self, msg: mavlink2.MAVLink_extended_sys_state_message) -> None:
        self.landed_state = int(msg.landed_state)

    def in_mode(self, request: ModeRequest) -> bool:
        return self.custom_mode is not None and self.custom_mode == request.custom_mode

    def mode_name(self, custom_mode: int | None = None) -> str:
        """PX4's (or ArduPilot's) name of ``custom_mode`` (default: the current mode), e.g. ``AUTO.LOITER``."""
        mode = self.custom_mode if custom_mode is None else custom_mode
        if self.flavor is None or mode is None:
            return "unknown"
        return self.flavor.mode_name(mode)

    def airborne(self, height_m: float) -> bool:
        """Whether the vehicle is flying: EXTENDED_SYS_STATE says so when the vehicle reports it; otherwise
        armed and more than ``AIRBORNE_HEIGHT_M`` above its local origin (``height_m`` = −z_NED)."""
        ls = self.landed_state
        if ls != mavlink2.MAV_LANDED_STATE_UNDEFINED:
            return self.armed and ls in (mavlink2.MAV_LANDED_STATE_IN_AIR, mavlink2.MAV_LANDED_STATE_TAKEOFF,
                                         mavlink2.MAV_LANDED_STATE_LANDING)
        return self.armed and height_m > AIRBORNE_HEIGHT_M

    def describe(self) -> str:
        """One phrase: ``armed, in the air, POSCTL``."""
        air = {mavlink2.MAV_LANDED_STATE_IN_AIR: "in the air", mavlink2.MAV_LANDED_STATE_ON_GROUND: "on the ground",
               mavlink2.MAV_LANDED_STATE_TAKEOFF: "taking off", mavlink2.MAV_LANDED_STATE_LANDING: "landing"}
        where = air.get(self.landed_state)
        parts = ["armed" if self.armed else "disarmed"] + ([where] if where else []) + [self.mode_name()]
        return ", ".join(parts)
