"""PX4's flight modes as they appear on the wire (HEARTBEAT.custom_mode, DO_SET_MODE)."""

from __future__ import annotations

from enum import Enum


class Mode(Enum):
    """The PX4 modes the emulator flies, as ``(main_mode, sub_mode)``."""

    POSCTL = (3, 0)
    OFFBOARD = (6, 0)
    AUTO_TAKEOFF = (4, 2)
    AUTO_LOITER = (4, 3)  # "Hold"
    AUTO_RTL = (4, 5)  # "Return"
    AUTO_LAND = (4, 6)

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


def custom_mode(main: int, sub: int = 0) -> int:
    """PX4's 32-bit custom mode: ``main << 16 | sub << 24``."""
    return (int(main) & 0xFF) << 16 | (int(sub) & 0xFF) << 24


def split_custom_mode(value: int) -> tuple[int, int]:
    """``custom_mode`` → ``(main, sub)``."""
    return (int(value) >> 16) & 0xFF, (int(value) >> 24) & 0xFF


def mode_from_main_sub(main: int, sub: int) -> Mode | None:
    """The emulated mode for a DO_SET_MODE request, or None if the emulator does not fly it.

    PX4 ignores the sub mode outside AUTO, so ``(6, x)`` is OFFBOARD and ``(3, x)`` POSCTL.
    """
    if main == 4:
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
    if main == 4:
        return "Auto " + AUTO_SUB_MODE_NAMES.get(sub, f"sub mode {sub}")
    return MAIN_MODE_NAMES.get(main, f"main mode {main}")
