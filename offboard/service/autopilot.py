"""Autopilot flavors (PX4, ArduPilot copter): how their modes read in HEARTBEAT and are set by DO_SET_MODE."""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from offboard.px4 import modes as px4_modes

CUSTOM_MODE_ENABLED = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED

# ArduCopter modes (custom_mode is the mode number)
ARDUCOPTER = {"STABILIZE": 0, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6, "LAND": 9,
              "BRAKE": 17, "GUIDED_NOGPS": 20}
# ArduPilot GUID_OPTIONS bit 3: SET_ATTITUDE_TARGET's thrust field is thrust, not a climb rate.
GUID_OPTIONS_THRUST_AS_THRUST = 1 << 3


@dataclass(frozen=True)
class ModeRequest:
    """DO_SET_MODE parameters (param1..3) and the custom_mode a HEARTBEAT shows once the mode is in."""

    name: str
    params: tuple[float, float, float]
    custom_mode: int


@dataclass(frozen=True)
class Flavor:
    """One autopilot family: the modes the service uses."""

    name: str
    autopilot: int
    offboard: ModeRequest
    hold: ModeRequest
    land: ModeRequest

    def mode(self, action: str) -> ModeRequest:
        """``"hold"`` or ``"land"`` → its mode request."""
        return self.hold if action == "hold" else self.land

    def is_mode(self, custom_mode: int, request: ModeRequest) -> bool:
        return custom_mode == request.custom_mode

    def mode_name(self, custom_mode: int) -> str:
        """Human name of a HEARTBEAT custom_mode."""
        if self.autopilot == mavlink2.MAV_AUTOPILOT_PX4:
            return px4_modes.mode_name(custom_mode)
        return next((k for k, v in ARDUCOPTER.items() if v == custom_mode), f"mode{custom_mode}")


def _px4(main: str, sub: str | None = None) -> ModeRequest:
    m = px4_modes.MAIN[main]
    s = px4_modes.AUTO_SUB[sub] if sub else 0
    return ModeRequest(f"{main}.{sub}" if sub else main, (float(CUSTOM_MODE_ENABLED), float(m), float(s)),
                       px4_modes.custom_mode(m, s))


def _apm(name: str) -> ModeRequest:
    n = ARDUCOPTER[name]
    return ModeRequest(name, (float(CUSTOM_MODE_ENABLED), float(n), 0.0), n)


PX4 = Flavor("PX4", mavlink2.MAV_AUTOPILOT_PX4, _px4("OFFBOARD"), _px4("AUTO", "LOITER"), _px4("AUTO", "LAND"))
ARDUPILOT = Flavor("ArduPilot", mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA, _apm("GUIDED"), _apm("LOITER"), _apm("LAND"))


def flavor_of(autopilot: int) -> Flavor | None:
    """The flavor for a HEARTBEAT autopilot field, or None when it is no autopilot the service knows."""
    if autopilot == mavlink2.MAV_AUTOPILOT_PX4:
        return PX4
    if autopilot == mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return ARDUPILOT
    return None


def result_name(result: int) -> str:
    """MAV_RESULT value → its name without prefix."""
    entry = mavlink2.enums["MAV_RESULT"].get(result)
    return entry.name.removeprefix("MAV_RESULT_") if entry is not None else str(result)


def command_name(command: int) -> str:
    entry = mavlink2.enums["MAV_CMD"].get(command)
    return entry.name.removeprefix("MAV_CMD_") if entry is not None else str(command)
