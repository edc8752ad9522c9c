"""PX4's parameter table, the store's rules for a set, and the bytewise INT32 encoding on the wire."""

from __future__ import annotations

import math

from offboard.px4.params import (
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
    ParamStore,
    decode_value,
    encode_value,
    px4_specs,
)


def test_px4_specs_are_unique_short_names_with_defaults_inside_their_ranges() -> None:
    specs = px4_specs()
    assert len({s.name for s in specs}) == len(specs)
    for s in specs:
        assert len(s.name) <= 16 and s.min_value <= s.value <= s.max_value, s.name
        assert not s.name.startswith("SIM_"), s.name


def test_a_set_outside_the_rules_is_refused_with_its_reason_and_changes_nothing() -> None:
    store = ParamStore(px4_specs())
    before = store["MPC_XY_P"]
    assert store.set("NO_SUCH", 1.0) == "unknown parameter NO_SUCH"
    assert "finite" in (store.set("MPC_XY_P", math.nan) or "")
    assert "outside" in (store.set("MPC_XY_P", 99.0) or "")
    assert "integer" in (store.set("COM_OBL_RC_ACT", 1.5) or "")
    assert store["MPC_XY_P"] == before and store.version == 0
    assert store.set("MPC_XY_P", 1.2) is None and store["MPC_XY_P"] == 1.2 and store.version == 1


def test_int32_values_travel_bytewise_and_real32_as_numbers() -> None:
    store = ParamStore(px4_specs())
    spec = store.spec("COM_OBL_RC_ACT")
    store.set("COM_OBL_RC_ACT", 5)
    wire = encode_value(spec)
    assert wire != 5.0  # the int32's bits read as a float32, as PX4 sends it
    assert decode_value(spec, wire, MAV_PARAM_TYPE_INT32) == 5.0
    assert decode_value(spec, 4.0, MAV_PARAM_TYPE_REAL32) == 4.0  # a REAL32-typed set of an int is a number
    real = store.spec("MPC_XY_P")
    assert decode_value(real, encode_value(real), MAV_PARAM_TYPE_REAL32) == real.value
