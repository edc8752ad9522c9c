"""The emulator's YAML configuration (``configs/vehicles/*.yaml``) → typed, validated dataclasses.

Every key is optional (defaults: the 1.5 kg rigid body, PX4's parameter defaults, real-time clock); an
unknown or misspelt key, a wrong type or a bad value raises ``ConfigError`` naming file and dotted key.
See ``docs/emulator.md`` for every key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from offboard.configtools import ConfigError, Section, load_yaml
from offboard.dynamics import ground, paper_plant, rigid_body
from offboard.dynamics.plant_params import read_paper_plant
from offboard.px4.params import ParamStore
from sim_bridge import wire
from sim_bridge.control import AXES
from sim_bridge.estimator import EstimatorConfig
from sim_bridge.mixer import QuadXGeometry
from sim_bridge.params import default_specs
from sim_bridge.plants import (
    NoisySensors,
    NominalModel,
    PaperPlant,
    Plant,
    RigidBodyPlant,
    SensorNoise,
    VehicleLimits,
    WindModel,
)

# Default stream rates (Hz) of PX4's mavlink module per link mode (``Mavlink::configure_streams_to_default``), for
# the streams the emulator publishes; 0 = not streamed on such a link until SET_MESSAGE_INTERVAL asks for it.
# PX4 SITL's offboard link (UDP 14540) runs in ``onboard`` mode, a ground station link in ``normal`` mode.
# HEARTBEAT is not a configurable stream in PX4: always 1 Hz. GPS_RAW_INT is "unlimited" on an onboard link in
# PX4 (every GPS fix); the emulator's GPS has 5 fixes per second.
LINK_MODE_STREAMS_HZ: dict[str, dict[str, float]] = {
    "onboard": {
        "HEARTBEAT": 1.0,
        "SYS_STATUS": 5.0,
        "EXTENDED_SYS_STATE": 5.0,
        "ATTITUDE": 100.0,
        "ATTITUDE_QUATERNION": 50.0,
        "LOCAL_POSITION_NED": 30.0,
        "ODOMETRY": 30.0,
        "HIGHRES_IMU": 50.0,
        "GLOBAL_POSITION_INT": 50.0,
        "GPS_RAW_INT": 5.0,
        "HOME_POSITION": 0.5,
        "BATTERY_STATUS": 0.5,
        "ATTITUDE_TARGET": 10.0,
    },
    "normal": {
        "HEARTBEAT": 1.0,
        "SYS_STATUS": 1.0,
        "EXTENDED_SYS_STATE": 1.0,
        "ATTITUDE": 15.0,
        "ATTITUDE_QUATERNION": 10.0,
        "LOCAL_POSITION_NED": 1.0,
        "ODOMETRY": 0.0,
        "HIGHRES_IMU": 0.0,
        "GLOBAL_POSITION_INT": 5.0,
        "GPS_RAW_INT": 5.0,
        "HOME_POSITION": 0.5,
        "BATTERY_STATUS": 0.5,
        "ATTITUDE_TARGET": 2.0,
    },
}
LINK_MODES = tuple(LINK_MODE_STREAMS_HZ)
# The emulator's link is PX4 SITL's offboard link.
DEFAULT_STREAMS_HZ: dict[str, float] = LINK_MODE_STREAMS_HZ["onboard"]
START_STATES = ("ground", "airborne")
START_MODES = ("position", "hold")
MAX_START_ALTITUDE_M = 10_000.0
# The rigid body's landing gear, from its arm length when not given: feet under the arms' inner part, 0.6 arm from
# the centre along each body axis, 0.4 arm below the centre of mass (the x500-like vehicle: 0.15 m and 0.1 m).
GEAR_HALF_SPAN_PER_ARM = 0.6
GEAR_HEIGHT_PER_ARM = 0.4
# Leaning this far while touching the ground is a crash: with its feet 0.15 m out and 0.1 m down the default
# vehicle's propellers touch the ground at about 13° on two feet, and it falls over past about 56°.
DEFAULT_CRASH_TILT_DEG = 30.0


@dataclass(frozen=True)
class Home:
    latitude_deg: float = 47.397742
    longitude_deg: float = 8.545594
    altitude_m: float = 488.0  # AMSL of the ground below the start position


@dataclass(frozen=True)
class Battery:
    cells: int = 4
    full_v_per_cell: float = 4.2
    empty_v_per_cell: float = 3.5
    capacity_mah: float = 5000.0
    idle_current_a: float = 0.5
    max_current_a: float = 40.0  # at full thrust


@dataclass(frozen=True)
class DirectionFaults:
    """Faults on one direction of the link (all off by default)."""

    drop_probability: float = 0.0
    delay_s: float = 0.0
    jitter_s: float = 0.0
    duplicate_probability: float = 0.0
    reorder_probability: float = 0.0
    reorder_delay_s: float = 0.05
    corrupt_probability: float = 0.0
    corrupt_bytes: int = 1
    outages_s: tuple[tuple[float, float], ...] = ()

    @property
    def active(self) -> bool:
        return bool(self.drop_probability or self.delay_s or self.jitter_s or self.duplicate_probability
                    or self.reorder_probability or self.corrupt_probability or self.outages_s)


@dataclass(frozen=True)
class FaultConfig:
    seed: int = 0
    uplink: DirectionFaults = field(default_factory=DirectionFaults)  # to the vehicle (rx_filter)
    downlink: DirectionFaults = field(default_factory=DirectionFaults)  # from the vehicle (tx_filter)


@dataclass(frozen=True)
class ClockConfig:
    """The vehicle's clock (see ``sim_bridge.emulator``): realtime (wall clock × speed) or lockstep."""

    mode: str = "realtime"  # or "lockstep"
    speed: float = 1.0
    lockstep_timeout_s: float = 0.05  # lockstep: wall time a state sample waits for the controller's answer
    controller_latency_s: float = 0.004  # lockstep: virtual time from a sample's delivery to its answer's effect


@dataclass(frozen=True)
class GcsConfig:
    """The ground station link ``offboard sim`` opens beside the offboard link (PX4 SITL: UDP 14550)."""

    enabled: bool = True
    udp_out: str = "127.0.0.1:14550"


@dataclass(frozen=True)
class PlantConfig:
    model: str
    dt_s: float
    ground_contact: bool
    initial_position_ned_m: np.ndarray
    initial_yaw_rad: float
    limits: VehicleLimits
    nominal: NominalModel
    rigid_body: rigid_body.RigidBodyParams
    paper: paper_plant.PaperPlantParams
    wind: WindModel
    physics_dt_s: float = 0.0  # the rigid body's RK4 step (dt_s / physics_dt_s steps per vehicle step)
    mixer: QuadXGeometry | None = None  # quad-X allocation to four motors (None: torques straight to the plant)
    thrust_curve_factor: float = 0.0  # the motors' true thrust curve (PX4's THR_MDL_FAC model)
    gear: ground.GearParams | None = None  # the rigid body's landing gear on the ground (None: no ground contact)
    crash_tilt_rad: float = math.radians(DEFAULT_CRASH_TILT_DEG)  # leaning this far on the ground is a crash


@dataclass(frozen=True)
class VehicleConfig:
    system_id: int = 1
    component_id: int = 1
    home: Home = field(default_factory=Home)
    estimator_init_s: float = 1.0
    params: dict[str, float] = field(default_factory=dict)
    streams_hz: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_STREAMS_HZ))
    battery: Battery = field(default_factory=Battery)
    link_mode: str = "onboard"  # the PX4 mavlink mode whose default stream rates the link has
    start: str = "ground"  # or "airborne": armed, in the air, holding, as if a pilot had taken off
    start_altitude_m: float = 0.0  # airborne: height above the ground plane (down = 0)
    start_mode: str = "position"  # airborne: "position" (POSCTL) or "hold" (AUTO.LOITER)
    manual_control: bool = False  # a pilot's RC is present (Position mode can run)

    @property
    def airborne(self) -> bool:
        return self.start == "airborne"


@dataclass(frozen=True)
class SimConfig:
    source: str
    plant: PlantConfig
    sensors: SensorNoise
    vehicle: VehicleConfig
    clock: ClockConfig
    faults: FaultConfig
    gcs: GcsConfig = field(default_factory=GcsConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    name: str = "vehicle"  # the file's ``name:`` (default: the file's stem)

    def build_plant(self) -> Plant:
        """A fresh plant at the configured initial state (in the air, at hover thrust, when started airborne)."""
        return build_plant(self.plant, self.vehicle.start_altitude_m if self.vehicle.airborne else None)

    def with_airborne_start(self, altitude_m: float, mode: str | None = None) -> SimConfig:
        """A copy that starts armed and hovering ``altitude_m`` above the ground (``vehicle.start: airborne``)."""
        v = self.vehicle
        mode = v.start_mode if mode is None else mode
        check_airborne_start(altitude_m, mode, self.plant)
        vehicle = replace(v, start="airborne", start_altitude_m=float(altitude_m), start_mode=mode,
                          manual_control=v.manual_control or mode == "position")
        return replace(self, vehicle=vehicle)

    def build_sensors(self) -> NoisySensors:
        return NoisySensors(self.sensors)

    def build_params(self) -> ParamStore:
        """The parameters the vehicle publishes: PX4's defaults, the ones ``vehicle.params`` sets and those derived
        from the plant (SIM_*, MPC_THR_HOVER, ...). Raises ValueError naming the file and the parameter."""
        store = ParamStore(default_specs())
        for name, value in self.vehicle.params.items():
            problem = store.set(name, value)
            if problem:
                raise ValueError(f"{self.source}: vehicle.params.{name}: {problem}")
        return store


def check_airborne_start(altitude_m: float, mode: str, plant: PlantConfig) -> None:
    """Raise ValueError naming the problem when an airborne start at ``altitude_m`` in ``mode`` is not possible."""
    if not (math.isfinite(altitude_m) and 0.0 < altitude_m <= MAX_START_ALTITUDE_M):
        raise ValueError(f"the start altitude must be > 0 and <= {MAX_START_ALTITUDE_M:g} m, got {altitude_m:g}")
    if mode not in START_MODES:
        raise ValueError(f"the airborne start mode must be one of {', '.join(START_MODES)}, got {mode!r}")
    if plant.initial_position_ned_m[2] != 0.0:
        raise ValueError("an airborne start puts the vehicle start_altitude_m above the ground below "
                         "plant.initial_position_ned_m, whose down component must then be 0")


def load_sim_config(path: str | Path | None = None, overrides: dict[str, Any] | None = None) -> SimConfig:
    """Read ``path`` (None: all defaults) and apply ``overrides`` (nested dict merged over the file)."""
    data: dict[str, Any] = {} if path is None else load_yaml(path)
    if overrides:
        data = _merge(data, overrides)
    return parse_sim_config(data, str(path) if path is not None else "<defaults>")


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def parse_sim_config(data: dict[str, Any], source: str) -> SimConfig:
    root = Section(data, source)
    plant = _plant(root.section("plant"))
    sensors = _sensors(root.section("sensors"))
    estimator = _estimator(root.section("estimator"), plant)
    vehicle = _vehicle(root.section("vehicle"), plant)
    clock = _clock(root.section("clock"))
    faults = _faults(root.section("faults"))
    gcs = _gcs(root.section("gcs"))
    name = root.string("name", Path(source).stem if source != "<defaults>" else "vehicle")
    root.close()
    return SimConfig(source, plant, sensors, vehicle, clock, faults, gcs, estimator, name)


def _plant(s: Section) -> PlantConfig:
    model = s.string("model", "rigid_body", choices=("rigid_body", "paper"))
    dt = s.number("dt_s", 0.004 if model == "rigid_body" else 0.01, positive=True, max_value=0.1)
    contact = s.boolean("ground_contact", True)
    p0 = s.vector("initial_position_ned_m", 3, [0.0, 0.0, 0.0])
    yaw0 = s.number("initial_yaw_rad", 0.0, min_value=-math.pi, max_value=math.pi)
    rb = s.section("rigid_body")
    d = rigid_body.default_params()
    rb_params = rigid_body.RigidBodyParams(
        mass_kg=rb.number("mass_kg", d.mass_kg, positive=True),
        inertia_kg_m2=rb.matrix("inertia_kg_m2", 3, d.inertia_kg_m2.tolist(), positive_definite=True),
        gravity_m_s2=rb.number("gravity_m_s2", d.gravity_m_s2, positive=True),
        drag_linear_n_s_m=_nonneg(rb, "drag_linear_n_s_m", d.drag_linear_n_s_m),
        drag_quadratic_n_s2_m2=_nonneg(rb, "drag_quadratic_n_s2_m2", d.drag_quadratic_n_s2_m2),
        drag_angular_nm_s=_nonneg(rb, "drag_angular_nm_s", d.drag_angular_nm_s),
        motor_time_constant_s=rb.number("motor_time_constant_s", d.motor_time_constant_s, min_value=0.0),
    )
    arm_m = rb.number("arm_m", 0.25, positive=True)
    moment_ratio_m = rb.number("moment_ratio_m", 0.05, positive=True)
    thrust_curve = rb.number("thrust_curve_factor", 0.0, min_value=0.0, max_value=1.0)
    rb.close()
    ps = s.section("paper")
    pp = read_paper_plant(ps, defaults=paper_plant.default_params())
    ps.close()
    if model == "rigid_body":
        mass, inertia, g = rb_params.mass_kg, rb_params.inertia_kg_m2, rb_params.gravity_m_s2
        thr_default, tau_default = 30.0, [1.0, 1.0, 0.3]
    else:
        mass, inertia, g = pp.mass_kg, pp.sigma_kg_m2, pp.gravity_m_s2
        thr_default, tau_default = 30.0, [20.0, 20.0, 20.0]
    max_thrust = s.number("max_thrust_n", thr_default, positive=True)
    max_torque = s.vector("max_torque_nm", 3, tau_default)
    if np.any(max_torque <= 0.0):
        raise s.error("max_torque_nm", "must be > 0 on every axis")
    if max_thrust <= mass * g:
        raise s.error("max_thrust_n", f"must exceed the weight {mass * g:g} N to fly")
    mixer_kind = s.string("mixer", "quad_x" if model == "rigid_body" else "none", choices=("quad_x", "none"))
    if mixer_kind == "quad_x" and model != "rigid_body":
        raise s.error("mixer", "quad_x needs model rigid_body (the paper's plant takes generalized torques)")
    mixer = QuadXGeometry(arm_m, moment_ratio_m, max_thrust) if mixer_kind == "quad_x" else None
    gear, crash_tilt = _ground(s.section("ground"), model, contact, rb_params, arm_m)
    physics_dt = s.number("physics_dt_s", min(0.001, dt) if model == "rigid_body" else dt, positive=True,
                          max_value=dt)
    if model == "paper" and physics_dt != dt:
        raise s.error("physics_dt_s", "the paper's plant steps at dt_s")
    if abs(dt / physics_dt - round(dt / physics_dt)) > 1e-6:
        raise s.error("physics_dt_s", f"must divide dt_s = {dt:g} s into whole steps")
    told = s.section("told")
    nominal = NominalModel(
        mass_kg=told.number("mass_kg", mass, positive=True),
        inertia_kg_m2=told.matrix("inertia_kg_m2", 3, np.asarray(inertia).tolist(), positive_definite=True),
        gravity_m_s2=g,
    )
    told.close()
    w = s.section("wind")
    wind = WindModel(
        constant_ned_m_s=w.vector("constant_ned_m_s", 3, [0.0, 0.0, 0.0]),
        gust_std_m_s=w.number("gust_std_m_s", 0.0, min_value=0.0),
        gust_time_constant_s=w.number("gust_time_constant_s", 2.0, positive=True),
        seed=w.integer("seed", 0, min_value=0),
    )
    w.close()
    s.close()
    return PlantConfig(model, dt, contact, p0, yaw0, VehicleLimits(max_thrust, max_torque), nominal, rb_params,
                       pp, wind, physics_dt, mixer, thrust_curve, gear, crash_tilt)


def _ground(g: Section, model: str, contact: bool, rb: rigid_body.RigidBodyParams,
            arm_m: float) -> tuple[ground.GearParams | None, float]:
    """``plant.ground``: the rigid body's landing gear (feet, stiffness, damping, friction) and the crash tilt."""
    half_span = g.number("gear_half_span_m", GEAR_HALF_SPAN_PER_ARM * arm_m, positive=True)
    height = g.number("gear_height_m", GEAR_HEIGHT_PER_ARM * arm_m, positive=True)
    compression = g.number("static_compression_m", ground.STATIC_COMPRESSION_M, positive=True, max_value=0.1)
    damping = g.number("damping_ratio", 0.7, min_value=0.0, max_value=5.0)
    friction = g.number("friction_coefficient", 0.6, min_value=0.0, max_value=5.0)
    crash_tilt = g.number("crash_tilt_deg", DEFAULT_CRASH_TILT_DEG, positive=True, max_value=90.0)
    g.close()
    if model != "rigid_body" or not contact:
        return None, math.radians(crash_tilt)
    gear = ground.gear_params(rb.mass_kg, rb.gravity_m_s2, half_span, height, damping_ratio=damping,
                              friction=friction, static_compression_m=compression)
    return gear, math.radians(crash_tilt)


def _nonneg(s: Section, name: str, default: np.ndarray) -> np.ndarray:
    v = s.vector(name, 3, default.tolist())
    if np.any(v < 0.0):
        raise s.error(name, "must be >= 0 on every axis")
    return v


def _estimator(s: Section, plant: PlantConfig) -> EstimatorConfig:
    rate = s.number("rate_hz", 100.0, min_value=0.0, max_value=10_000.0)
    delay = s.number("delay_s", 0.0, min_value=0.0, max_value=1.0)
    s.close()
    if 0.0 < rate and 1.0 / rate < plant.dt_s - 1e-12:
        rate = 1.0 / plant.dt_s  # at most one sample per vehicle step
    return EstimatorConfig(rate, delay)


def _sensors(s: Section) -> SensorNoise:
    out = SensorNoise(
        position_m=s.number("position_m", 0.0, min_value=0.0),
        velocity_m_s=s.number("velocity_m_s", 0.0, min_value=0.0),
        attitude_rad=s.number("attitude_rad", 0.0, min_value=0.0),
        gyro_rad_s=s.number("gyro_rad_s", 0.0, min_value=0.0),
        accel_m_s2=s.number("accel_m_s2", 0.0, min_value=0.0),
        seed=s.integer("seed", 0, min_value=0),
    )
    s.close()
    return out


def _vehicle(s: Section, plant: PlantConfig) -> VehicleConfig:
    sysid = s.integer("system_id", 1, min_value=1)
    compid = s.integer("component_id", 1, min_value=1)
    if sysid > 250:
        raise s.error("system_id", "must be <= 250")
    if compid > 255:
        raise s.error("component_id", "must be <= 255")
    h = s.section("home")
    home = Home(h.number("latitude_deg", Home.latitude_deg, min_value=-89.0, max_value=89.0),
                h.number("longitude_deg", Home.longitude_deg, min_value=-180.0, max_value=180.0),
                h.number("altitude_m", Home.altitude_m, min_value=-500.0, max_value=9000.0))
    h.close()
    est = s.number("estimator_init_s", 1.0, min_value=0.0)
    specs = {p.name: p for p in default_specs()}
    params: dict[str, float] = {}
    ps = s.section("params")
    for name in list(ps.data):
        if name not in specs:
            raise ps.error(str(name), "unknown parameter")
        spec = specs[name]
        value = ps.number(name, min_value=spec.min_value, max_value=spec.max_value)
        if spec.is_int and value != int(value):
            raise ps.error(name, "must be an integer")
        params[name] = value
    ps.close()
    link_mode = s.string("link_mode", "onboard", choices=LINK_MODES)
    streams = dict(LINK_MODE_STREAMS_HZ[link_mode])
    ss = s.section("streams_hz")
    for name in list(ss.data):
        if name not in streams:
            raise ss.error(str(name), f"unknown stream (known: {', '.join(streams)})")
        if name == "HEARTBEAT":
            raise ss.error(name, "HEARTBEAT is always 1 Hz (as in PX4)")
        streams[name] = ss.number(name, min_value=0.0, max_value=1000.0)
    ss.close()
    start = s.string("start", "ground", choices=START_STATES)
    start_altitude = s.number("start_altitude_m", 10.0 if start == "airborne" else 0.0, min_value=0.0,
                              max_value=MAX_START_ALTITUDE_M)
    start_mode = s.string("start_mode", "position", choices=START_MODES)
    manual_control = s.boolean("manual_control", start == "airborne" and start_mode == "position")
    if start == "airborne":
        try:
            check_airborne_start(start_altitude, start_mode, plant)
        except ValueError as exc:
            raise s.error("start_altitude_m" if start_altitude <= 0.0 else "start", str(exc)) from None
    b = s.section("battery")
    bd = Battery()
    battery = Battery(
        cells=b.integer("cells", bd.cells, min_value=1),
        full_v_per_cell=b.number("full_v_per_cell", bd.full_v_per_cell, positive=True),
        empty_v_per_cell=b.number("empty_v_per_cell", bd.empty_v_per_cell, positive=True),
        capacity_mah=b.number("capacity_mah", bd.capacity_mah, positive=True),
        idle_current_a=b.number("idle_current_a", bd.idle_current_a, min_value=0.0),
        max_current_a=b.number("max_current_a", bd.max_current_a, min_value=0.0),
    )
    b.close()
    s.close()
    # Parameters that describe the vehicle follow the plant section unless given explicitly.
    told = plant.nominal
    derived = {
        "SIM_MASS_KG": told.mass_kg,
        "SIM_THR_MAX_N": plant.limits.max_thrust_n,
        "SIM_TAU_MAX_R": float(plant.limits.max_torque_nm[0]),
        "SIM_TAU_MAX_P": float(plant.limits.max_torque_nm[1]),
        "SIM_TAU_MAX_Y": float(plant.limits.max_torque_nm[2]),
        "MPC_THR_HOVER": min(max(told.mass_kg * told.gravity_m_s2 / plant.limits.max_thrust_n, 0.1), 0.8),
        "MAV_SYS_ID": float(sysid),
        "MAV_COMP_ID": float(compid),
    }
    if plant.mixer is None:
        derived.update(_rate_gains_without_mixer(plant))
    for k, v in derived.items():
        params.setdefault(k, v)
    return VehicleConfig(sysid, compid, home, est, params, streams, battery, link_mode, start, start_altitude,
                         start_mode, manual_control)


# Without a mixer a normalized torque is scaled by plant.max_torque_nm; the rate gains' defaults then keep the
# angular-acceleration response PX4's defaults give the x500-like quadrotor (P 18 rad/s² per rad/s, I 8, D 0.05),
# for the told inertia: a tuning as a user would make it, no part of the loop itself.
_RATE_RESPONSE = {"P": 18.0, "I": 8.0, "D": 0.05}


def _rate_gains_without_mixer(plant: PlantConfig) -> dict[str, float]:
    inertia = np.diag(np.asarray(plant.nominal.inertia_kg_m2, float))
    out: dict[str, float] = {}
    for k, axis in enumerate(AXES):
        scale = float(inertia[k] / plant.limits.max_torque_nm[k])
        for term, response in _RATE_RESPONSE.items():
            out[f"MC_{axis}RATE_{term}"] = min(response * scale, 20.0 if term != "D" else 1.0)
    return out


def _clock(s: Section) -> ClockConfig:
    out = ClockConfig(
        mode=s.string("mode", "realtime", choices=("realtime", "lockstep")),
        speed=s.number("speed", 1.0, positive=True, max_value=1000.0),
        lockstep_timeout_s=s.number("lockstep_timeout_s", ClockConfig.lockstep_timeout_s, positive=True,
                                    max_value=3600.0),
        controller_latency_s=s.number("controller_latency_s", ClockConfig.controller_latency_s, min_value=0.0,
                                      max_value=1.0),
    )
    s.close()
    return out


def _gcs(s: Section) -> GcsConfig:
    out = GcsConfig(enabled=s.boolean("enabled", GcsConfig.enabled), udp_out=s.string("udp_out", GcsConfig.udp_out))
    host, sep, port = out.udp_out.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise s.error("udp_out", f"must be HOST:PORT, got {out.udp_out!r}")
    s.close()
    return out


def _direction(s: Section) -> DirectionFaults:
    outages = s.raw("outages_s", [])
    windows: list[tuple[float, float]] = []
    if not isinstance(outages, list):
        raise s.error("outages_s", "must be a list of [start_s, end_s] pairs")
    for i, w in enumerate(outages):
        ok = (isinstance(w, list) and len(w) == 2 and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                           and math.isfinite(v) for v in w))
        if not ok or w[1] <= w[0]:
            raise ConfigError(s.source, f"{s.key('outages_s')}[{i}]", "must be [start_s, end_s] with end > start")
        windows.append((float(w[0]), float(w[1])))
    prob = dict(min_value=0.0, max_value=1.0)
    out = DirectionFaults(
        drop_probability=s.number("drop_probability", 0.0, **prob),
        delay_s=s.number("delay_s", 0.0, min_value=0.0, max_value=10.0),
        jitter_s=s.number("jitter_s", 0.0, min_value=0.0, max_value=10.0),
        duplicate_probability=s.number("duplicate_probability", 0.0, **prob),
        reorder_probability=s.number("reorder_probability", 0.0, **prob),
        reorder_delay_s=s.number("reorder_delay_s", 0.05, min_value=0.0, max_value=10.0),
        corrupt_probability=s.number("corrupt_probability", 0.0, **prob),
        corrupt_bytes=s.integer("corrupt_bytes", 1, min_value=1),
        outages_s=tuple(windows),
    )
    s.close()
    return out


def _faults(s: Section) -> FaultConfig:
    out = FaultConfig(seed=s.integer("seed", 0, min_value=0), uplink=_direction(s.section("uplink")),
                      downlink=_direction(s.section("downlink")))
    s.close()
    return out


def build_plant(pc: PlantConfig, airborne_altitude_m: float | None = None) -> Plant:
    """The configured plant at its initial state: at rest, level, heading ``initial_yaw_rad``.

    With ``airborne_altitude_m`` it starts that high above the ground below ``initial_position_ned_m``, at rest,
    its motors at the plant's hover thrust (weight), so that it does not drop while the inner loops take over.
    """
    p0 = np.array(pc.initial_position_ned_m, dtype=float)
    if airborne_altitude_m is not None:
        p0[2] = -float(airborne_altitude_m)
    if pc.model == "paper":
        x0 = np.zeros(paper_plant.STATE_SIZE)
        x0[0:3] = wire.ned_to_paper(p0)
        x0[6] = pc.initial_yaw_rad
        return PaperPlant(pc.paper, pc.limits, pc.nominal, x0, ground_contact=pc.ground_contact)
    x0 = rigid_body.initial_state(p0, wire.quat_from_euler_zyx(0.0, 0.0, pc.initial_yaw_rad))
    if airborne_altitude_m is not None:
        x0[13] = min(pc.rigid_body.mass_kg * pc.rigid_body.gravity_m_s2, pc.limits.max_thrust_n)  # motor thrust
    return RigidBodyPlant(pc.rigid_body, pc.limits, pc.nominal, pc.wind, x0, ground_contact=pc.ground_contact,
                          physics_dt_s=pc.physics_dt_s, clip_torque=pc.mixer is None, gear=pc.gear)
