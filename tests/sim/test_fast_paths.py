"""The emulator's compiled fast paths fly the same flight, to the bit, as the Python code they stand in for."""

from __future__ import annotations

import pytest

from .flight_trace import flight_trace


@pytest.mark.parametrize("config", ["configs/sim/default.yaml", "configs/sim/ideal.yaml"])
def test_compiled_inner_loops_fly_the_python_loops_flight_to_the_bit(config):
    # attitude (with rates and thrust), position and actuator setpoints, takeoff and hold: same bytes, same truth
    assert flight_trace(config, seconds=24.0, fused=True) == flight_trace(config, seconds=24.0, fused=False)
