"""Parameters the flight sets on the vehicle before it flies (``px4-position``'s MPC_* gains from ``--gains``).

A PX4 user tunes PX4's position controller by setting its parameters: PARAM_SET, then the PARAM_VALUE the
vehicle answers with is the value it now has (PX4 echoes every set; a refused value is answered with the value
it kept). :func:`set_vehicle_params` sets each of ``OffboardService.vehicle_params`` in turn and checks each echo,
before arming and before the switch to OFFBOARD; a refusal or no answer stops the flight with one line naming the
parameter.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from offboard.service.outcome import ServiceError

if TYPE_CHECKING:
    from offboard.service.service import OffboardService

PARAM_TIMEOUT_S = 1.0  # per PARAM_SET try
PARAM_TRIES = 3


def echo_matches(requested: float, echoed: float) -> bool:
    """The echoed value is the requested one as the wire carries it (float32)."""
    want = float(np.float32(requested))
    return abs(float(echoed) - want) <= 1e-6 * max(1.0, abs(want))


async def set_vehicle_params(svc: OffboardService) -> dict[str, float]:
    """PARAM_SET each of ``svc.vehicle_params`` and check its echo; say what was set. Returns what the vehicle
    now has.

    Raises
    ------
    ServiceError
        A parameter the vehicle does not answer for (unknown to it, or the link is down) or whose echo is not the
        value set (refused), naming it and the vehicle's last message.
    """
    if not svc.vehicle_params:
        return {}
    now: dict[str, float] = {}
    for name, value in svc.vehicle_params.items():
        asked_s = time.perf_counter()
        echoed = await svc.write_param(name, value, PARAM_TIMEOUT_S, PARAM_TRIES)
        if not echo_matches(value, echoed):
            text = svc.text_since(asked_s)
            said = f" (vehicle says: {text})" if text else ""
            raise ServiceError(f"PARAM_SET {name} = {value:g} refused: the vehicle kept {echoed:g}{said}")
        now[name] = echoed
    svc.say("vehicle parameters set: " + ", ".join(f"{k} = {v:.4g}" for k, v in now.items()))
    return now
