"""Scenario configuration: YAML → validated ``ScenarioConfig`` (plant, law, reference, simulation).

``load_config(path)`` reads a file such as ``configs/paper.yaml``. ``load_controller_config(path)`` reads only its
``controller:`` section, which is all a library user needs to build ``NeuroAdaptiveBackstepping`` (the plant and
the simulation are needed only where a simulation runs). Every problem raises ``ConfigError`` with one line naming
the file and the dotted key: unknown keys, wrong shapes, gains that are not positive (semi)definite, and Theorem
1's conditions (``K_r1 − mΛ1 > 0``; ``K_r2 − J(η)Λ2 > 0`` over the configured attitude envelope, with the
``J(η) = T(η)ᵀ Σ T(η)`` of the project's angle convention, ``offboard.frames.paper_rate_matrix``).

Axis orders: vectors and matrices of the position loop (``Lambda1, K_r1, K_i1``) are in the paper frame's order
(north, east, up); those of the attitude loop (``Lambda2, K_r2, K_i2``) in the angle order (ψ, θ, φ), which at
hover is body z, y, x; ``sigma_kg_m2`` is the body inertia in body order (Ixx, Iyy, Izz), FRD axes.
The networks (``offboard.control.law``'s module docstring): ``learning_rates: absolute | normalized`` (F1·m,
F2·trace(Σ)/3, κ and the bound per unit mass and inertia: ``network_scales``), ``network_inputs: {position:
absolute | relative, length_m, speed_m_s}``, ``weight_norm_max`` (absent: ``DEFAULT_WEIGHT_NORM_MAX``; null: off).
The desired angle rates: ``rate_source`` (``analytic``, ``observer`` with ``observer.bandwidth_rad_s``,
``command_filter``, ``backward_difference``). Absent, every one of these keys leaves the law as printed, but for
the weight bound.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from offboard.configtools import REPO_ROOT, ConfigError, Section, load_yaml
from offboard.control.law import MODES, NN1_INPUTS, NN2_INPUTS, OUTPUT_SIZE, RATE_SOURCES, LawParams, state_size
from offboard.dynamics.paper_plant import STATE_SIZE, PaperPlantParams
from offboard.dynamics.plant_params import read_paper_plant
from offboard.frames import paper_rate_matrix
from offboard.missions import check_tilt, read_reference
from offboard.references.base import SAMPLE_SIZE
from offboard.references.core import ReferenceBase

DEFAULT_CONFIG = REPO_ROOT / "configs" / "paper.yaml"
OUTPUTS = ("attitude", "torque")
POSITION_GAINS = ("Lambda1", "K_r1", "K_i1")
LEARNING_RATE_UNITS = ("absolute", "normalized")
NETWORK_POSITION_INPUTS = ("absolute", "relative")
# The bound on each ||W||_F when weight_norm_max is not given (null turns it off), in the networks' units
# (LawParams.weight_scale1/2: N and N m with absolute learning rates, m/s^2 and rad/s^2 normalized). With
# mu in (0, 1)^L the network's output is at most this times sqrt(L): 0.65 g for L = 10 when normalized.
DEFAULT_WEIGHT_NORM_MAX = 2.0

# What a zero (or singular) gain turns off, one line each.
SWITCHED_OFF = {
    "K_i1": "no integral of r1: a steady force the law does not model (wind, a mass error) leaves a position error",
    "K_i2": "no integral of r2: a steady torque disturbance leaves an attitude error (torque output)",
    "F1": "network 1 does not learn: W1 stays 0 and F_d has no estimate of A_xyz",
    "F2": "network 2 does not learn: W2 stays 0 and tau has no estimate of nu_NN2",
}


@dataclass(frozen=True)
class ControllerConfig:
    """A validated ``controller:`` section: everything ``NeuroAdaptiveBackstepping`` needs but the reference.

    Attributes
    ----------
    source : str
        The file it came from (for messages).
    law : LawParams
        The law's parameters, with the position gains of ``output`` (see ``output_gains``).
    output : str or None
        ``"attitude"`` or ``"torque"``: the output whose position gains were chosen; None = the section's own.
    sigma_kg_m2 : ndarray (3, 3)
        Nominal body inertia Σ, body order (Ixx, Iyy, Izz) on the FRD axes, kg m².
    envelope_max_tilt_rad : float
        |θ| and |φ| bound over which Theorem 1's attitude condition is checked, rad.
    switched_off : tuple of str
        One line for each of K_i1, K_i2, F1, F2 that is zero (or singular): what that disables.
    """

    source: str
    law: LawParams
    output: str | None
    sigma_kg_m2: np.ndarray
    envelope_max_tilt_rad: float
    switched_off: tuple[str, ...]


def network_scales(mass_kg: float, sigma_kg_m2: np.ndarray) -> tuple[float, float]:
    """The networks' natural units for normalized learning rates: ``(m, Ī)`` with ``Ī = trace(Σ)/3`` (kg, kg m²).

    ``learning_rates: normalized`` multiplies F1 by m and F2 by Ī (and divides κ by them, and multiplies the weight
    bound by them, network by network): Ŵ1ᵀμ1/m and Ŵ2ᵀμ2/Ī, the accelerations the networks estimate, then evolve
    at the same rate for the same sliding errors on any vehicle.
    """
    return float(mass_kg), float(np.trace(np.asarray(sigma_kg_m2, dtype=float)) / 3.0)


@dataclass(frozen=True)
class ScenarioConfig:
    """A validated scenario.

    Attributes
    ----------
    source : str
        The file it came from (for messages).
    plant : PaperPlantParams
        The simulated plant.
    law : LawParams
        The controller's parameters, mode included.
    reference : ReferenceBase
        The reference (``offboard.references``): position and desired yaw, from the ``reference:`` (or older
        ``trajectory:``) section, or a mission file (``with_reference``).
    duration_s, dt_s : float
        Simulated duration and the fixed step (also the output grid).
    initial_state : ndarray (12,)
        Plant state at t = 0 (layout of ``offboard.dynamics.paper_plant``).
    envelope_max_tilt_rad : float
        The tilt bound over which Theorem 1's condition was checked.
    controller : ControllerConfig
        The controller section as read (its nominal inertia, the output its gains were chosen for).
    """

    source: str
    plant: PaperPlantParams
    law: LawParams
    reference: ReferenceBase
    duration_s: float
    dt_s: float
    initial_state: np.ndarray
    envelope_max_tilt_rad: float
    controller: ControllerConfig | None = None

    @property
    def mode(self) -> str:
        """``"faithful"`` or ``"paper"``."""
        return next(name for name, code in MODES.items() if code == self.law.mode)

    @property
    def hidden_units(self) -> int:
        return int(self.law.v1.shape[1])

    def with_mode(self, mode: str) -> ScenarioConfig:
        """The same scenario with the law in ``mode`` (``faithful`` or ``paper``)."""
        if mode not in MODES:
            raise ConfigError(self.source, "controller.mode", f"must be one of {', '.join(MODES)}, got {mode!r}")
        return dataclasses.replace(self, law=self.law._replace(mode=MODES[mode]))

    def with_input_weights(self, v1: np.ndarray, v2: np.ndarray) -> ScenarioConfig:
        """The same scenario with fixed input weights ``v1`` (12, L) and ``v2`` (9, L)."""
        L = self.hidden_units
        if v1.shape != (NN1_INPUTS, L) or v2.shape != (NN2_INPUTS, L):
            raise ConfigError(self.source, "controller.input_weights", f"V1 must be 12x{L} and V2 9x{L}")
        return dataclasses.replace(self, law=self.law._replace(v1=v1, v2=v2))

    def with_timing(self, dt_s: float | None = None, duration_s: float | None = None) -> ScenarioConfig:
        """The same scenario with another step or duration (validated as in the file: ``ConfigError`` naming
        ``simulation.dt_s`` or ``simulation.duration_s``)."""
        dt = self.dt_s if dt_s is None else float(dt_s)
        duration = self.duration_s if duration_s is None else float(duration_s)
        check_timing(self.source, dt, duration, self.reference.tf_s - self.reference.t0_s, self.hidden_units)
        return dataclasses.replace(self, dt_s=dt, duration_s=duration)

    def with_reference(self, reference: ReferenceBase, source: str, key: str = "reference") -> ScenarioConfig:
        """The same scenario flying ``reference`` (from ``source``, e.g. a mission file; errors name it and
        ``key``): refused when its acceleration needs more tilt than ``controller.attitude_envelope.max_tilt_rad``
        of this scenario (``offboard.missions.check_tilt``) or when ``simulation.dt_s`` is too long for it."""
        check_tilt(reference, self.envelope_max_tilt_rad, self.law.gravity_m_s2, source, key,
                   f"controller.attitude_envelope.max_tilt_rad of {self.source}:")
        check_timing(self.source, self.dt_s, self.duration_s, reference.tf_s - reference.t0_s, self.hidden_units)
        return dataclasses.replace(self, reference=reference)

    def time_grid(self) -> np.ndarray:
        """Output grid ``0, dt, 2dt, …, duration`` (s): element i is ``i*dt`` (as Octave's ``0:dt:T`` range)."""
        n = int(round(self.duration_s / self.dt_s))
        t = np.arange(n + 1, dtype=float) * self.dt_s
        t[-1] = self.duration_s
        return t


# The replication keeps every step's plant, controller and output state in memory: this much at most.
MAX_HISTORY_BYTES = 512 * 2**20
DT_KEY, DURATION_KEY = "simulation.dt_s", "simulation.duration_s"


def max_steps(hidden_units: int) -> int:
    """The most steps a replication may take: ``MAX_HISTORY_BYTES`` of float64 histories (plant and
    controller state, the law's outputs and the trajectory table, per step) for ``hidden_units`` neurons."""
    row_bytes = 8 * (STATE_SIZE + state_size(hidden_units) + OUTPUT_SIZE + 21 + 2 * SAMPLE_SIZE)  # + the reference
    return MAX_HISTORY_BYTES // row_bytes


def check_timing(source: str, dt: float, duration: float, trajectory_s: float, hidden_units: int) -> None:
    """Validate a step ``dt`` (s) and a ``duration`` (s) of a replication.

    Both finite and > 0; ``dt`` divides ``duration`` into whole steps, at most ``max_steps(hidden_units)``;
    ``dt`` is no longer than the duration nor than a tenth of the trajectory's ``trajectory_s`` = tf − t0 (when
    it moves). Raises ``ConfigError`` naming ``simulation.dt_s`` or ``simulation.duration_s``.
    """
    if not (math.isfinite(dt) and dt > 0.0):
        raise ConfigError(source, DT_KEY, f"must be finite and > 0, got {dt:g}")
    if not (math.isfinite(duration) and duration > 0.0):
        raise ConfigError(source, DURATION_KEY, f"must be finite and > 0, got {duration:g}")
    if dt > duration:
        raise ConfigError(source, DT_KEY, f"must not exceed the duration ({duration:g} s), got {dt:g}")
    if trajectory_s > 0.0 and dt > trajectory_s / 10.0:
        raise ConfigError(source, DT_KEY, f"must be at most a tenth of the trajectory's tf - t0 = {trajectory_s:g} s "
                                          f"({trajectory_s / 10.0:g} s), got {dt:g}")
    n = duration / dt
    limit = max_steps(hidden_units)
    if n > limit:
        raise ConfigError(source, DURATION_KEY, f"{duration:g} s at dt {dt:g} s is {n:.3g} steps; at most {limit} "
                                                f"steps ({MAX_HISTORY_BYTES // 2**20} MiB of histories with "
                                                f"{hidden_units} hidden units)")
    if abs(n - round(n)) > 1e-6 * max(1.0, n):
        raise ConfigError(source, DT_KEY, f"must divide duration_s ({duration:g} s) into whole steps")


def load_input_weights(path: Path, n_inputs: int, hidden_units: int, source: str, key: str) -> np.ndarray:
    """Read ``n_inputs*L`` values (one per line, column-major as the listing's ``reshape``) → (n_inputs, L)."""
    try:
        values = np.loadtxt(path, delimiter=",", ndmin=1).ravel()
    except FileNotFoundError:
        raise ConfigError(source, key, f"file not found: {path}") from None
    except ValueError as exc:
        raise ConfigError(source, key, f"not a list of numbers: {path} ({exc})") from None
    if values.size != n_inputs * hidden_units:
        raise ConfigError(source, key, f"{path} has {values.size} values, expected {n_inputs}*{hidden_units}")
    if not np.all(np.isfinite(values)):
        raise ConfigError(source, key, f"{path} holds non-finite values")
    return values.reshape(hidden_units, n_inputs).T.copy()


def random_input_weights(seed: int, hidden_units: int) -> tuple[np.ndarray, np.ndarray]:
    """``V = 2 rand − 1`` (uniform in [-1, 1]) for both networks from numpy's default generator."""
    rng = np.random.default_rng(seed)
    v1 = 2.0 * rng.random(NN1_INPUTS * hidden_units) - 1.0
    v2 = 2.0 * rng.random(NN2_INPUTS * hidden_units) - 1.0
    return (v1.reshape(hidden_units, NN1_INPUTS).T.copy(), v2.reshape(hidden_units, NN2_INPUTS).T.copy())


def controller_inertia(eta: np.ndarray, sigma_kg_m2: np.ndarray) -> np.ndarray:
    """``J(η) = T(η)ᵀ Σ T(η)`` (3, 3), kg m², in angle order (ψ, θ, φ): the inertia on η of the project's angles.

    ``T`` is ``offboard.frames.paper_rate_matrix`` (``ω_frd = T η̇``), the map the controller uses for body rates
    and torques; it depends on θ and φ, not on ψ. At hover ``T`` is the permutation (ψ, θ, φ) → (z, y, x), so a
    diagonal Σ = diag(Ixx, Iyy, Izz) gives ``J = diag(Izz, Iyy, Ixx)``. (The paper plant's printed ``T_η``, which
    uses ψ where φ belongs, is the paper plant's only: ``offboard.dynamics.paper_plant``.)
    """
    T = paper_rate_matrix(np.asarray(eta, dtype=float))
    return T.T @ sigma_kg_m2 @ T


def theorem1_margins(
    k_r1: np.ndarray, lambda1: np.ndarray, mass_kg: float, k_r2: np.ndarray, lambda2: np.ndarray,
    sigma: np.ndarray, max_tilt_rad: float, n_grid: int = 25,
) -> tuple[float, float, tuple[float, float]]:
    """Smallest eigenvalues of the symmetric parts of ``K_r1 − mΛ1`` and of ``K_r2 − J(η)Λ2`` over the envelope.

    ``J(η)`` is ``controller_inertia`` (the project's angle convention, with Σ = ``sigma`` in body order),
    evaluated on a grid of θ, φ ∈ [−max_tilt, max_tilt] (``J`` does not depend on ψ). Units: N/(m/s) for the
    first, N·m/(rad/s) for the second. Returns ``(margin1, margin2, (θ, φ) of margin2)``, angles in rad.
    """
    m1 = k_r1 - mass_kg * lambda1
    margin1 = float(np.min(np.linalg.eigvalsh(0.5 * (m1 + m1.T))))
    margin2, where = math.inf, (0.0, 0.0)
    for th in np.linspace(-max_tilt_rad, max_tilt_rad, n_grid):
        for phi in np.linspace(-max_tilt_rad, max_tilt_rad, n_grid):
            J = controller_inertia(np.array([0.0, th, phi]), sigma)
            m2 = k_r2 - J @ lambda2
            e = float(np.min(np.linalg.eigvalsh(0.5 * (m2 + m2.T))))
            if e < margin2:
                margin2, where = e, (float(th), float(phi))
    return margin1, margin2, where


def check_theorem1(ctrl: ControllerConfig, key_prefix: str = "") -> None:
    """Raise ``ConfigError`` naming ``controller.<prefix>K_r1`` or ``K_r2`` when Theorem 1's conditions fail."""
    p = ctrl.law
    margin1, margin2, (th_w, phi_w) = theorem1_margins(p.k_r1, p.lambda1, p.mass_kg, p.k_r2, p.lambda2,
                                                      ctrl.sigma_kg_m2, ctrl.envelope_max_tilt_rad)
    if margin1 <= 0.0:
        raise ConfigError(ctrl.source, f"controller.{key_prefix}K_r1",
                          f"Theorem 1 needs K_r1 - m*Lambda1 > 0 (smallest eigenvalue {margin1:.3g})")
    if margin2 <= 0.0:
        raise ConfigError(
            ctrl.source, "controller.K_r2",
            f"Theorem 1 needs K_r2 - J(eta)*Lambda2 > 0 over |theta|, |phi| <= {ctrl.envelope_max_tilt_rad:g} rad; "
            f"fails at theta={th_w:.2f}, phi={phi_w:.2f} rad (smallest eigenvalue {margin2:.3g})",
        )


def _semidefinite(cs: Section, name: str, size: int) -> np.ndarray:
    """A gain that may be zero (off): symmetric positive semidefinite."""
    arr = cs.matrix(name, size)
    scale = max(1.0, float(np.max(np.abs(arr))))
    if not np.allclose(arr, arr.T, rtol=0.0, atol=1e-12 * scale) or np.min(np.linalg.eigvalsh(arr)) < -1e-12 * scale:
        raise cs.error(name, "must be symmetric positive semidefinite (0 turns it off)")
    return arr


def _switched_off(name: str, arr: np.ndarray) -> str | None:
    """The line saying what a zero or singular ``arr`` disables, or None."""
    eig = np.linalg.eigvalsh(arr)
    if np.all(eig <= 0.0):
        return f"{name} = 0: {SWITCHED_OFF[name]}"
    if np.min(eig) <= 0.0:
        return f"{name} is singular (zero along some directions): along those, {SWITCHED_OFF[name]}"
    return None


def read_controller(cs: Section, base_dir: Path, output: str | None = None,
                    check_theorem: bool = True) -> ControllerConfig:
    """Read and validate a ``controller:`` section (closes it).

    Parameters
    ----------
    cs : Section
        The section.
    base_dir : Path
        Where the weight files' relative paths start.
    output : {"attitude", "torque"}, optional
        Take the position gains (``Lambda1, K_r1, K_i1``) from ``output_gains.<output>`` where it gives them.
    check_theorem : bool
        Raise ``ConfigError`` when Theorem 1's conditions fail (for every gain set of ``output_gains`` too).
    """
    source = cs.source
    if output is not None and output not in OUTPUTS:
        raise ConfigError(source, "controller.output_gains", f"output must be one of {', '.join(OUTPUTS)}, "
                                                             f"got {output!r}")
    mode = cs.string("mode", "paper", choices=MODES)
    mass = cs.number("mass_kg", positive=True)
    gravity = cs.number("gravity_m_s2", positive=True)
    sigma_nominal = cs.matrix("sigma_kg_m2", 3, positive_definite=True)
    L = cs.integer("hidden_units", min_value=1)
    gains = {name: cs.matrix(name, 3, positive_definite=True) for name in ("Lambda1", "Lambda2", "K_r1", "K_r2")}
    gains.update({name: _semidefinite(cs, name, 3) for name in ("K_i1", "K_i2")})
    F1 = _semidefinite(cs, "F1", L)
    F2 = _semidefinite(cs, "F2", L)
    per_output: dict[str, dict[str, np.ndarray]] = {}
    og = cs.section("output_gains")
    og.expect(OUTPUTS)
    for name in OUTPUTS:
        if og.has(name):
            sec = og.section(name)
            sec.expect(POSITION_GAINS)
            per_output[name] = {k: (_semidefinite(sec, k, 3) if k == "K_i1" else
                                    sec.matrix(k, 3, positive_definite=True))
                                for k in POSITION_GAINS if sec.has(k)}
            sec.close()
    og.close()
    kappa = cs.number("kappa", positive=True)
    ws = cs.section("input_weights", required=True)
    seed = ws.raw("seed", None)
    v1_file, v2_file = ws.raw("v1_csv", None), ws.raw("v2_csv", None)
    if seed is not None:
        seed = ws.integer("seed", min_value=0)
        v1, v2 = random_input_weights(seed, L)
    elif v1_file is not None and v2_file is not None:
        v1 = load_input_weights(base_dir / ws.string("v1_csv"), NN1_INPUTS, L, source, ws.key("v1_csv"))
        v2 = load_input_weights(base_dir / ws.string("v2_csv"), NN2_INPUTS, L, source, ws.key("v2_csv"))
    else:
        raise ws.error("seed", "give either seed or both v1_csv and v2_csv")
    ws.close()
    rate_source = cs.string("rate_source", "analytic", choices=RATE_SOURCES)
    fs = cs.section("command_filter")
    bandwidth = fs.number("bandwidth_rad_s", 200.0, positive=True)
    damping = fs.number("damping", 1.0, positive=True)
    fs.close()
    obs = cs.section("observer")
    observer_bandwidth = obs.number("bandwidth_rad_s", 10.0, positive=True)
    obs.close()
    units = cs.string("learning_rates", "absolute", choices=LEARNING_RATE_UNITS)
    scale1, scale2 = network_scales(mass, sigma_nominal) if units == "normalized" else (1.0, 1.0)
    F1, F2 = F1 * scale1, F2 * scale2
    ns = cs.section("network_inputs")
    relative = ns.string("position", "absolute", choices=NETWORK_POSITION_INPUTS) == "relative"
    length = ns.number("length_m", 1.0, positive=True)
    speed = ns.number("speed_m_s", 1.0, positive=True)
    ns.close()
    min_fz = cs.number("min_vertical_force_n", 1e-6, positive=True)
    if not cs.has("weight_norm_max"):
        wmax = DEFAULT_WEIGHT_NORM_MAX
    elif cs.raw("weight_norm_max") is None:
        wmax = math.inf
    else:
        wmax = cs.number("weight_norm_max", positive=True)
    es = cs.section("attitude_envelope")
    max_tilt = es.number("max_tilt_rad", 1.2, positive=True, max_value=math.pi / 2 - 1e-3)
    es.close()
    cs.close()

    def law_with(position_gains: dict[str, np.ndarray]) -> LawParams:
        g = gains | position_gains
        return LawParams(
            mass_kg=mass, gravity_m_s2=gravity,
            lambda1=g["Lambda1"], lambda2=g["Lambda2"], k_r1=g["K_r1"], k_r2=g["K_r2"],
            k_i1=g["K_i1"], k_i2=g["K_i2"], gain1=F1, gain2=F2, kappa=kappa, v1=v1, v2=v2,
            mode=MODES[mode], rate_source=RATE_SOURCES[rate_source], filter_bandwidth_rad_s=bandwidth,
            filter_damping=damping, min_vertical_force_n=min_fz, weight_norm_max=wmax,
            weight_scale1=scale1, weight_scale2=scale2, nn_relative_position=relative, nn_length_m=length,
            nn_speed_m_s=speed, observer_bandwidth_rad_s=observer_bandwidth,
        )

    def config(out: str | None) -> ControllerConfig:
        law = law_with(per_output.get(out, {}) if out is not None else {})
        off = tuple(line for line in (_switched_off("K_i1", law.k_i1), _switched_off("K_i2", law.k_i2),
                                      _switched_off("F1", F1), _switched_off("F2", F2)) if line is not None)
        return ControllerConfig(source, law, out, sigma_nominal, max_tilt, off)

    if check_theorem:
        check_theorem1(config(None))
        for name in per_output:
            check_theorem1(config(name), f"output_gains.{name}.")
    return config(output)


def load_controller_config(path: str | Path, output: str | None = None,
                           check_theorem: bool = True) -> ControllerConfig:
    """Read only the ``controller:`` section of a file: enough to build the law for a user's own simulation.

    The other sections (``plant``, ``trajectory``, ``simulation``) may be there; they are not read.

    Parameters
    ----------
    path : str or Path
        The YAML file.
    output : {"attitude", "torque"}, optional
        The output the law will drive (chooses ``output_gains``).
    check_theorem : bool
        Refuse gains that fail Theorem 1 (``offboard check`` reports them instead).

    Raises
    ------
    ConfigError
        One line naming the file and the key.
    """
    p = Path(path)
    root = Section(load_yaml(p), str(p))
    root.expect(("plant", "controller", "reference", "trajectory", "simulation"))
    return read_controller(root.section("controller", required=True), p.resolve().parent, output, check_theorem)


def load_config(path: str | Path | None = None, output: str | None = None) -> ScenarioConfig:
    """Load and validate a scenario file (default ``configs/paper.yaml``).

    Only ``controller`` is required: without ``plant`` the paper's model is the plant the controller is told (its
    mass, gravity and inertia), and without ``reference`` (or ``trajectory``) and ``simulation`` those of
    ``configs/paper.yaml`` are used, so a file ``offboard tune`` writes is flown as it is.

    Parameters
    ----------
    path : str or Path, optional
        The file.
    output : {"attitude", "torque"}, optional
        The output the law will drive: its ``controller.output_gains`` entry, if any, replaces the position gains.
    """
    p = Path(path) if path is not None else DEFAULT_CONFIG
    source = str(p)
    root = Section(load_yaml(p), source)
    root.expect(("plant", "controller", "reference", "trajectory", "simulation"))
    base_dir = p.resolve().parent

    # controller
    ctrl = read_controller(root.section("controller", required=True), base_dir, output)
    law, L, max_tilt = ctrl.law, ctrl.law.v1.shape[1], ctrl.envelope_max_tilt_rad

    # plant: without the section (a controller file alone, as offboard tune writes it), the paper's model with the
    # mass, gravity and inertia the controller is told
    if root.has("plant"):
        ps = root.section("plant", required=True)
        ps.string("model", "paper", choices=["paper"])
        plant = read_paper_plant(ps)
    else:
        ps = Section({"mass_kg": law.mass_kg, "gravity_m_s2": law.gravity_m_s2,
                      "sigma_kg_m2": ctrl.sigma_kg_m2.tolist()}, f"{source} (plant: the controller's)")
        plant = read_paper_plant(ps)
    ps.close()

    # reference: the reference section (offboard.missions), or the older trajectory section of the same schema;
    # without either, configs/paper.yaml's (the paper's trajectory), as is its simulation section without one
    if root.has("reference") and root.has("trajectory"):
        raise root.error("trajectory", "give either reference or trajectory (the older name), not both")
    own_reference = root.has("reference") or root.has("trajectory")
    # configs/paper.yaml, for the sections this file leaves out (read only when it leaves one out)
    complete = own_reference and root.has("simulation")
    paper = root if complete else Section(load_yaml(DEFAULT_CONFIG), str(DEFAULT_CONFIG))
    ref_root, ref_dir = (root, base_dir) if own_reference else (paper, DEFAULT_CONFIG.resolve().parent)
    ref_key = "trajectory" if ref_root.has("trajectory") else "reference"
    reference = read_reference(ref_root.section(ref_key, required=True), ref_dir)
    check_tilt(reference, max_tilt, law.gravity_m_s2, ref_root.source, ref_key,
               "controller.attitude_envelope.max_tilt_rad")

    # simulation
    ss = (root if root.has("simulation") else paper).section("simulation", required=True)
    duration = ss.number("duration_s", positive=True)
    dt = ss.number("dt_s", positive=True)
    check_timing(source, dt, duration, reference.tf_s - reference.t0_s, L)
    x0 = np.concatenate([
        ss.vector("initial_position_m", 3, [0.0, 0.0, 0.0]),
        ss.vector("initial_velocity_m_s", 3, [0.0, 0.0, 0.0]),
        ss.vector("initial_eta_rad", 3, [0.0, 0.0, 0.0]),
        ss.vector("initial_eta_rate_rad_s", 3, [0.0, 0.0, 0.0]),
    ])
    ss.close()
    root.close()
    return ScenarioConfig(source, plant, law, reference, duration, dt, x0, max_tilt, ctrl)
