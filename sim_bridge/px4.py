"""The PX4 flight modes the emulator flies, and the names its status texts give modes (the numbers and their
packing into HEARTBEAT.custom_mode are ``offboard.px4.modes``)."""

from __future__ import annotations

from enum import Enum

from offboard.px4.modes import AUTO_SUB, MAIN, custom_mode


class Mode(Enum):
    """The PX4 modes the emulator flies, as ``(main_mode, sub_mode)``."""

    POSCTL = (MAIN["POSCTL"], 0)
    OFFBOARD = (MAIN["OFFBOARD"], 0)
    AUTO_TAKEOFF = (MAIN["AUTO"], AUTO_SUB["TAKEOFF"])
    AUTO_LOITER = (MAIN["AUTO"], AUTO_SUB["LOITER"])  # "Hold"
    AUTO_RTL = (MAIN["AUTO"], AUTO_SUB["RTL"])  # "Return"
    AUTO_LAND = (MAIN["AUTO"], AUTO_SUB["LAND"])

    @property
    def main(self) -> int:
        return self.value[0]

    @property
    def sub(self) -> int:
        return self.value[1]

    @property
    def custom_mode(self) -> int:
        """HEARTBEAT.custom_mode: ``main << 16 | sub << 24``."""
        return custom_mode(self.main, self.sub)

    @property
    def label(self) -> str:
        return _LABELS[self]


_LABELS = {
    Mode.POSCTL: "Position",
    Mode.OFFBOARD: "Offboard",
    Mode.AUTO_TAKEOFF: "Takeoff",
    Mode.AUTO_LOITER: "Hold",
    Mode.AUTO_RTL: "Return",
    Mode.AUTO_LAND: "Land",
}

# PX4 main modes (px4_custom_mode.h) that exist but need a pilot or a mission, which the emulator has not.
MAIN_MODE_NAMES = {1: "Manual", 2: "Altitude", 3: "Position", 4: "Auto", 5: "Acro", 6: "Offboard",
                   7: "Stabilized", 8: "Rattitude"}
AUTO_SUB_MODE_NAMES = {1: "Ready", 2: "Takeoff", 3: "Hold", 4: "Mission", 5: "Return", 6: "Land",
                       8: "Follow target", 9: "Precision land"}


def mode_from_main_sub(main: int, sub: int) -> Mode | None:
    """The emulated mode for a DO_SET_MODE request, or None if the emulator does not fly it.

    PX4 ignores the sub mode outside AUTO, so ``(6, x)`` is OFFBOARD and ``(3, x)`` POSCTL.
    """
    if main == MAIN["AUTO"]:
        for m in (Mode.AUTO_TAKEOFF, Mode.AUTO_LOITER, Mode.AUTO_RTL, Mode.AUTO_LAND):
            if m.sub == sub:
                return m
        return None
    if main == Mode.POSCTL.main:
        return Mode.POSCTL
    if main == Mode.OFFBOARD.main:
        return Mode.OFFBOARD
    return None


def mode_name(main: int, sub: int) -> str:
    """A readable name for any PX4 (main, sub) pair, for status texts."""
    if main == MAIN["AUTO"]:
        return "Auto " + AUTO_SUB_MODE_NAMES.get(sub, f"sub mode {sub}")
    return MAIN_MODE_NAMES.get(main, f"main mode {main}")
