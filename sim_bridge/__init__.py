"""sim_bridge: a PX4-like MAVLink vehicle emulator (sysid 1, compid 1, MAVLink 2, common dialect).

Command line::

    offboard sim [--vehicle configs/vehicles/default.yaml] [--udp-out HOST:PORT] [--udp-in [HOST]:PORT]
                 [--lockstep [--controller-latency S] | --realtime [--speed X]] [--duration S] [--airborne ALT_M]
                 [--gcs-udp-out HOST:PORT | --no-gcs] [--tlog PATH]

In-process API (tests, ``offboard demo``)::

    from sim_bridge import Emulator, load_sim_config

    cfg = load_sim_config("configs/vehicles/paper.yaml")            # or None for defaults; overrides={...} merges
    async with Emulator(cfg, link_url="udpin://127.0.0.1:0", clock="lockstep") as emu:
        host, port = emu.local_address                          # the ephemeral port it bound
        # ... point the service at udpout://127.0.0.1:{port} (it must talk first: udpin answers the
        #     last sender), or give the emulator link_url="udpout://127.0.0.1:{client_port}?follow=1"
        state = emu.true_state()       # TrueState: position_ned_m, velocity_ned_m_s, q_ned_frd,
                                       #   omega_frd_rad_s, specific_force_frd_m_s2, thrust_n, torque_frd_nm
        emu.vehicle.plant.x            # the plant's own state (paper plant: (12,) in the paper frame)
        emu.time_s                     # simulated seconds since boot (all time fields follow it)
        emu.vehicle.mode, emu.vehicle.armed, emu.vehicle.landed
        emu.counters()                 # link.*, vehicle (rx_bad_setpoint, rx_other_target, ...), faults
        emu.on_step(lambda v: ...)     # called after every simulated step
        await emu.wait_for(lambda v: v.armed, timeout_s=10)     # wall-clock bounded wait
    # leaving the block stops the clock and closes the socket (also on exceptions)

``Emulator(config=None, *, link_url=DEFAULT_LINK_URL, clock=None|"realtime"|"lockstep", speed=None,
lockstep_timeout_s=None, controller_latency_s=None, tlog_path=None, faults=True, signing_key=None,
airborne_altitude_m=None, gcs_link_url=None)``: arguments
left None come from the config's ``clock`` section; ``airborne_altitude_m`` starts the vehicle armed and hovering
that high (``vehicle.start: airborne``), as if a pilot had taken off. ``DEFAULT_LINK_URL`` is PX4 SITL's offboard link
(``udpout://127.0.0.1:14540?local=0.0.0.0:14580&follow=1``).

Lockstep: the vehicle's clock runs as fast as the machine allows and waits (up to ``lockstep_timeout_s`` of wall
time) at each state sample for the controller's answer, a setpoint stamped with the sample's time, applied at the
sample + ``controller_latency_s``; a lost sample or answer costs no wait and leaves the last setpoint in force.
The pure core (:class:`Vehicle`) can be driven without sockets:
``replies = vehicle.handle(msg); vehicle.step(); out = vehicle.poll()``.

See ``docs/emulator.md`` for the wire behaviour, the configuration keys and the actuator normalization.
"""

from sim_bridge.config import SimConfig, load_sim_config
from sim_bridge.emulator import DEFAULT_LINK_URL, Emulator, run_emulator
from sim_bridge.plants import TrueState
from sim_bridge.vehicle import Vehicle

__all__ = ["DEFAULT_LINK_URL", "Emulator", "SimConfig", "TrueState", "Vehicle", "load_sim_config", "run_emulator"]
