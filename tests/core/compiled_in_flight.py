"""Fly ``offboard run``'s service against the in-process lockstep emulator, then print (JSON) every compiled
signature that a Numba kernel of the project gained after both had warmed up and the emulator's clock started.

Run it in a fresh process (``python tests/core/compiled_in_flight.py [CONTROLLER [OUTPUT]]``): a kernel's
signatures then are those the warm-ups compiled or loaded from the disk cache, plus those the flight added,
whatever the cache held before.
"""

from __future__ import annotations

import asyncio
import json
import sys
from pathlib import Path

from numba.core.dispatcher import Dispatcher

from offboard.service.config import load_service_config
from offboard.service.runner import build_service
from sim_bridge import Emulator, load_sim_config

REPO = Path(__file__).resolve().parents[2]
CLI_DATA = REPO / "tests" / "cli" / "data"
FLIGHT_TIMEOUT_S = 240.0


def compiled_signatures() -> dict[str, set[str]]:
    """Every project kernel (a Numba dispatcher in a loaded ``offboard``/``sim_bridge`` module) and the
    signatures it has compiled or loaded so far, by qualified name."""
    out: dict[str, set[str]] = {}
    for name, module in list(sys.modules.items()):
        if module is None or not name.startswith(("offboard", "sim_bridge")):
            continue
        for value in list(vars(module).values()):
            if isinstance(value, Dispatcher):
                key = f"{value.py_func.__module__}.{value.py_func.__qualname__}"
                out.setdefault(key, set()).update(str(s) for s in value.signatures)
    return out


async def fly(controller: str = "nab", output: str = "attitude") -> dict[str, object]:
    """``build_service`` (its warm-up) for ``controller`` and ``output``, the emulator started (its warm-up, then
    its clock), one lockstep flight of the CLI tests' short leg (torque: on the paper's plant, as ``offboard demo
    --output torque`` flies); the flight's outcome and the signatures added after the emulator's clock started."""
    cfg = load_service_config(CLI_DATA / "service.yaml").with_overrides(arm=True, controller=controller,
                                                                          output=output)
    if output == "torque":
        sim = load_sim_config(REPO / "configs" / "vehicles" / "paper.yaml", overrides={
            "clock": {"controller_latency_s": 0.0}})
    else:
        sim = load_sim_config(CLI_DATA / "sim.yaml")
    service = build_service(cfg, None, say=lambda _m: None)
    async with Emulator(sim, link_url="udpin://127.0.0.1:0", clock="lockstep") as emu:
        before = compiled_signatures()  # no await since start(): the clock has not run yet
        await service.open(f"udpout://127.0.0.1:{emu.local_address[1]}")
        try:
            result = await asyncio.wait_for(service.fly(), FLIGHT_TIMEOUT_S)
        finally:
            await service.close()
    after = compiled_signatures()
    added = {k: sorted(v - before.get(k, set())) for k, v in after.items() if v - before.get(k, set())}
    return dict(ok=result.ok, message=result.message, law_setpoints=service.law_setpoints_sent, added=added)


if __name__ == "__main__":
    print(json.dumps(asyncio.run(fly(*sys.argv[1:3]))))
