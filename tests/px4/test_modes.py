"""PX4's mode numbers and their packing into HEARTBEAT.custom_mode."""

from __future__ import annotations

from offboard.px4.modes import AUTO_SUB, MAIN, custom_mode, mode_name, split_custom_mode


def test_custom_mode_packs_main_into_byte_2_and_sub_into_byte_3() -> None:
    assert custom_mode(MAIN["OFFBOARD"]) == 6 << 16
    assert custom_mode(MAIN["AUTO"], AUTO_SUB["LAND"]) == (4 << 16) | (6 << 24)


def test_split_custom_mode_round_trips_every_known_mode() -> None:
    for main in MAIN.values():
        for sub in (0, *AUTO_SUB.values()):
            assert split_custom_mode(custom_mode(main, sub)) == (main, sub)


def test_mode_name_reads_auto_sub_modes_and_names_unknown_numbers() -> None:
    assert mode_name(custom_mode(MAIN["OFFBOARD"])) == "OFFBOARD"
    assert mode_name(custom_mode(MAIN["AUTO"], AUTO_SUB["LOITER"])) == "AUTO.LOITER"
    assert mode_name(custom_mode(42)) == "main42"
    assert mode_name(custom_mode(MAIN["AUTO"], 7)) == "AUTO.sub7"
