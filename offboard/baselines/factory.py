"""Controllers by name, from the law's configuration: ``nab``, ``nab-frozen``, ``se3``, ``se3-integral``.

Every controller is told the same vehicle (mass and gravity of the configuration's ``controller`` section) and
has the law's interface (``update``, ``set_reference``, ``restart``, ``set_output_saturation``,
``freeze_learning``). Gains come from the configuration (the law's own) or from a gains file
(``configs/baselines/*.yaml``, as :mod:`offboard.baselines.tuning` writes it)::

    controllers:
      se3:          {gains: {k_x_1_s2: [..], k_v_1_s: [..], k_r_1_s2: [..], k_omega_1_s: [..]}}
      se3-integral: {gains: {..., k_i_1_s3: [..], integral_limit_m_s2: 2.0}}
      nab:          {gains: {Lambda1: 1.0, K_r1: 3.0, K_i1: 0.5}}
      nab-frozen:   {gains: {Lambda1: 1.0, K_r1: 3.0, K_i1: 0.5}}
      px4-position: {gains: {MPC_XY_P: 0.95, MPC_Z_P: 1.0, MPC_XY_VEL_P_ACC: 1.8, ...}}

``px4-position``'s gains (:class:`offboard.baselines.px4_position.Px4PositionGains`) are the vehicle's own MPC_*
parameters: no controller is made for them here (``offboard.evaluation.flight.flight_controller`` and the service
set them on the vehicle).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from offboard.baselines.frozen import FrozenNetworks
from offboard.baselines.px4_position import PARAM_NAMES as PX4_PARAM_NAMES
from offboard.baselines.px4_position import PX4_POSITION, Px4PositionGains, param_specs
from offboard.baselines.se3 import Se3Controller, Se3Gains, Se3Params
from offboard.configtools import ConfigError, Section, load_yaml
from offboard.control.controller import NeuroAdaptiveBackstepping
from offboard.control.law import LawParams
from offboard.control.names import CONTROLLERS, TRACKING_CONTROLLERS
from offboard.control.types import TrackingController

SE3_GAIN_KEYS = ("k_x_1_s2", "k_v_1_s", "k_r_1_s2", "k_omega_1_s", "k_i_1_s3")
NAB_GAIN_KEYS = ("Lambda1", "K_r1", "K_i1")

# The integral variant's default integral gain (1/s³): a pole near 0.5 rad/s with the default k_x, k_v.
DEFAULT_K_I_1_S3 = (1.0, 1.0, 1.5)


@dataclass(frozen=True)
class NabGains:
    """The law's position-loop gains, each a scalar times the identity (units as in the configuration).

    Attributes
    ----------
    lambda1 : float
        Λ1, 1/s.
    k_r1 : float
        K_r1, N·s/m; Theorem 1 needs ``K_r1 − m Λ1 > 0``.
    k_i1 : float
        K_i1, N/m (on ∫r1).
    """

    lambda1: float
    k_r1: float
    k_i1: float

    def as_dict(self) -> dict[str, float]:
        return {"Lambda1": float(self.lambda1), "K_r1": float(self.k_r1), "K_i1": float(self.k_i1)}

    def applied_to(self, law: LawParams) -> LawParams:
        """``law`` with these position-loop gains (ValueError when Theorem 1's K_r1 − m Λ1 > 0 fails)."""
        for name, v in (("Lambda1", self.lambda1), ("K_r1", self.k_r1), ("K_i1", self.k_i1)):
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be > 0, got {v}")
        if self.k_r1 - law.mass_kg * self.lambda1 <= 0.0:
            raise ValueError(f"Theorem 1 needs K_r1 - m*Lambda1 > 0 (K_r1 = {self.k_r1:g}, m = {law.mass_kg:g}, "
                             f"Lambda1 = {self.lambda1:g})")
        eye = np.eye(3)
        return law._replace(lambda1=self.lambda1 * eye, k_r1=self.k_r1 * eye, k_i1=self.k_i1 * eye)


Gains = Se3Gains | NabGains | Px4PositionGains


def nab_gains_of(law: LawParams) -> NabGains:
    """The law's own position-loop gains (the mean of each diagonal)."""
    return NabGains(float(np.mean(np.diag(law.lambda1))), float(np.mean(np.diag(law.k_r1))),
                    float(np.mean(np.diag(law.k_i1))))


def default_gains(name: str, law: LawParams) -> Gains:
    """The gains a controller flies without a gains file: the law's own for ``nab``/``nab-frozen``,
    :class:`Se3Gains`' defaults for ``se3`` (no integral) and ``se3-integral`` (``DEFAULT_K_I_1_S3``)."""
    check_name(name)
    if name in ("nab", "nab-frozen"):
        return nab_gains_of(law)
    if name == "se3":
        return Se3Gains()
    return Se3Gains(k_i_1_s3=np.array(DEFAULT_K_I_1_S3))


def check_name(name: str) -> None:
    """ValueError naming the known controllers when ``name`` is not one."""
    if name not in TRACKING_CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}: choose one of {', '.join(TRACKING_CONTROLLERS)}")


def make_controller(name: str, cfg: object, reference: Any, gains: Gains | None = None,
                    inertia_kg_m2: np.ndarray | None = None) -> TrackingController:
    """A controller by name, told the vehicle of ``cfg``'s ``controller`` section.

    Parameters
    ----------
    name : str
        One of ``TRACKING_CONTROLLERS``.
    cfg : ScenarioConfig
        From ``offboard.config.load_config``: mass, gravity, the law's parameters and (for ``nab`` and
        ``nab-frozen``) its gains unless ``gains`` is given.
    reference
        What to follow: an ``offboard.references.base.Reference`` (the law takes what
        ``NeuroAdaptiveBackstepping.set_reference`` takes).
    gains : Se3Gains or NabGains, optional
        Instead of :func:`default_gains`. ``se3`` flies :class:`Se3Gains` with the integral gain set to zero.
    inertia_kg_m2 : ndarray (3,), optional
        Diagonal body inertia the SE(3) torque output is computed for; default: the diagonal of the
        configuration's plant ``sigma_kg_m2``.

    Raises
    ------
    ValueError
        An unknown name, gains of the wrong kind for the controller, or gains that break Theorem 1.
    """
    check_name(name)
    law = getattr(cfg, "law", None)
    if not isinstance(law, LawParams):
        raise TypeError(f"make_controller expects a ScenarioConfig, got {type(cfg).__name__}")
    g = default_gains(name, law) if gains is None else gains
    if name in ("nab", "nab-frozen"):
        if not isinstance(g, NabGains):
            raise ValueError(f"{name} takes NabGains (Lambda1, K_r1, K_i1), got {type(g).__name__}")
        tuned = law if gains is None else g.applied_to(law)  # without gains: the law exactly as configured
        if name == "nab":
            return NeuroAdaptiveBackstepping(tuned, reference)
        return FrozenNetworks(tuned, reference)
    if not isinstance(g, Se3Gains):
        raise ValueError(f"{name} takes Se3Gains, got {type(g).__name__}")
    if name == "se3" and g.has_integral:
        g = Se3Gains(g.k_x_1_s2, g.k_v_1_s, g.k_r_1_s2, g.k_omega_1_s, np.zeros(3), g.integral_limit_m_s2)
    if inertia_kg_m2 is None:
        plant = getattr(cfg, "plant", None)
        sigma = getattr(plant, "sigma_kg_m2", None)
        inertia_kg_m2 = np.diag(sigma).copy() if sigma is not None else np.ones(3)
    params = Se3Params(law.mass_kg, law.gravity_m_s2, np.asarray(inertia_kg_m2, dtype=float), g,
                       law.min_vertical_force_n)
    return Se3Controller(params, reference)


def px4_gains_from_mapping(section: Section) -> Px4PositionGains:
    """``px4-position``'s gains from a ``gains`` mapping of the six MPC_* names (``PX4_PARAM_NAMES``), each within
    PX4's allowed range (ConfigError naming the key)."""
    specs = param_specs()
    values = {name: section.number(name, min_value=specs[name].min_value, max_value=specs[name].max_value)
              for name in PX4_PARAM_NAMES.values()}
    section.close()
    return Px4PositionGains.from_params(values)


def gains_from_mapping(name: str, section: Section) -> Gains:
    """Gains of controller ``name`` from a ``gains`` mapping (ConfigError naming the key)."""
    if name == PX4_POSITION:
        return px4_gains_from_mapping(section)
    check_name(name)
    if name in ("nab", "nab-frozen"):
        values = [section.number(k, positive=True) for k in NAB_GAIN_KEYS]
        section.close()
        return NabGains(*values)
    defaults = Se3Gains()
    vectors = {}
    for k in SE3_GAIN_KEYS:
        v = section.vector(k, 3, getattr(defaults, k))
        if not np.all(np.isfinite(v)) or np.any(v < 0.0) or (k != "k_i_1_s3" and np.any(v == 0.0)):
            raise section.error(k, f"every gain must be {'>= 0' if k == 'k_i_1_s3' else '> 0'}, got {v.tolist()}")
        vectors[k] = v
    limit = section.number("integral_limit_m_s2", defaults.integral_limit_m_s2, positive=True)
    section.close()
    return Se3Gains(vectors["k_x_1_s2"], vectors["k_v_1_s"], vectors["k_r_1_s2"], vectors["k_omega_1_s"],
                    vectors["k_i_1_s3"], limit)


def load_gains(path: str | Path) -> dict[str, Gains]:
    """Read a gains file: ``{controller name: gains}`` for the controllers it lists.

    Raises
    ------
    ConfigError
        One line naming the file and the key: an unknown controller, a missing or bad gain.
    """
    src = str(path)
    root = Section(load_yaml(path), src)
    root.expect(("tuning", "controllers"))
    root.raw("tuning", None)
    controllers = root.section("controllers", required=True)
    out: dict[str, Gains] = {}
    for name in list(controllers.data):
        if name not in CONTROLLERS:
            raise controllers.error(str(name), f"unknown controller: choose from {', '.join(CONTROLLERS)}")
        entry = controllers.section(name, required=True)
        # how the gains were found (offboard.baselines.tuning)
        for extra in ("score", "fastest_pole_rad_s", "per_scenario_rms_m", "start_gains", "start_score",
                      "moved_from_start", "evaluations", "feasible_evaluations", "wall_s"):
            entry.raw(extra, None)
        out[name] = gains_from_mapping(name, entry.section("gains", required=True))
        entry.close()
    controllers.close()
    root.close()
    if not out:
        raise ConfigError(src, "controllers", "lists no controller")
    return out
