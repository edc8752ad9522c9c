"""The paper plant's parameters from a configuration section: the one reader of its keys, for the law's scenario
file (``offboard.config``) and the emulator's vehicle file (``sim_bridge.config``) alike."""

from __future__ import annotations

from offboard.configtools import Section
from offboard.dynamics.paper_plant import CORIOLIS_CHRISTOFFEL, CORIOLIS_LISTING, PaperPlantParams

__all__ = ["CORIOLIS_FORMS", "read_paper_plant"]

CORIOLIS_FORMS = {"listing": CORIOLIS_LISTING, "christoffel": CORIOLIS_CHRISTOFFEL}


def read_paper_plant(section: Section, defaults: PaperPlantParams | None = None) -> PaperPlantParams:
    """The paper plant's keys (``mass_kg, gravity_m_s2, sigma_kg_m2, uncertainty_*_gain, coriolis``) of a section.

    Without ``defaults`` the physical parameters are required; the caller closes the section.
    """
    d = defaults
    return PaperPlantParams(
        mass_kg=section.number("mass_kg", ... if d is None else d.mass_kg, positive=True),
        gravity_m_s2=section.number("gravity_m_s2", ... if d is None else d.gravity_m_s2, positive=True),
        sigma_kg_m2=section.matrix("sigma_kg_m2", 3, ... if d is None else d.sigma_kg_m2.tolist(),
                                   positive_definite=True),
        uncertainty_xyz_gain=section.number("uncertainty_xyz_gain", 1.0 if d is None else d.uncertainty_xyz_gain),
        uncertainty_eta_gain=section.number("uncertainty_eta_gain", 1.0 if d is None else d.uncertainty_eta_gain),
        coriolis=CORIOLIS_FORMS[section.string("coriolis", "listing", choices=CORIOLIS_FORMS)],
    )
