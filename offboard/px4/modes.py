"""PX4's flight modes on the wire: the main and sub mode numbers of ``px4_custom_mode.h`` and how
HEARTBEAT.custom_mode (and DO_SET_MODE's param2/param3) carry them."""

from __future__ import annotations

MAIN: dict[str, int] = {"MANUAL": 1, "ALTCTL": 2, "POSCTL": 3, "AUTO": 4, "ACRO": 5, "OFFBOARD": 6,
                        "STABILIZED": 7, "RATTITUDE": 8}
AUTO_SUB: dict[str, int] = {"READY": 1, "TAKEOFF": 2, "LOITER": 3, "MISSION": 4, "RTL": 5, "LAND": 6,
                            "FOLLOW_TARGET": 8, "PRECLAND": 9}


def custom_mode(main: int, sub: int = 0) -> int:
    """PX4's 32-bit custom mode: ``main << 16 | sub << 24``."""
    return (int(main) & 0xFF) << 16 | (int(sub) & 0xFF) << 24


def split_custom_mode(value: int) -> tuple[int, int]:
    """``custom_mode`` → ``(main, sub)``."""
    return (int(value) >> 16) & 0xFF, (int(value) >> 24) & 0xFF


def mode_name(value: int) -> str:
    """PX4's name of a custom_mode, e.g. ``OFFBOARD`` or ``AUTO.LOITER`` (``main9``, ``AUTO.sub7`` when unknown)."""
    main, sub = split_custom_mode(value)
    main_name = next((k for k, v in MAIN.items() if v == main), f"main{main}")
    if main != MAIN["AUTO"]:
        return main_name
    return "AUTO." + next((k for k, v in AUTO_SUB.items() if v == sub), f"sub{sub}")
