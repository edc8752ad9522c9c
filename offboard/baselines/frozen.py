"""The neuro-adaptive law with its networks frozen at Ŵ1 = Ŵ2 = 0: what the law is without what the networks add.

Everything else is the law as configured (the same ``LawParams``: gains, integrals, mode, inverse kinematics,
anti-windup); only the weight updates (laws 35/36) never run, so the networks' outputs ``Ŵᵀμ`` stay zero.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from offboard.control.controller import NeuroAdaptiveBackstepping
from offboard.control.law import LawParams
from offboard.control.types import Command, KernelState, VehicleState


class FrozenNetworks:
    """``NeuroAdaptiveBackstepping`` whose networks never learn (weights held at zero).

    Parameters
    ----------
    law : LawParams
        The law's parameters, as for ``NeuroAdaptiveBackstepping``.
    reference
        What ``NeuroAdaptiveBackstepping`` accepts as a reference.

    Attributes
    ----------
    freeze_learning : bool
        Always True; setting it (the service does, every step) has no effect.
    """

    def __init__(self, law: LawParams, reference: object) -> None:
        self._law = NeuroAdaptiveBackstepping(law, reference)  # type: ignore[arg-type]
        self._law.freeze_learning = True

    @property
    def freeze_learning(self) -> bool:
        return True

    @freeze_learning.setter
    def freeze_learning(self, value: bool) -> None:
        self._law.freeze_learning = True

    @property
    def law(self) -> LawParams:
        return self._law.law

    @property
    def mass_kg(self) -> float:
        """The mass the law is told, kg."""
        return self._law.mass_kg

    @property
    def reference(self) -> object:
        return self._law.reference

    @property
    def weights(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of (Ŵ1, Ŵ2): zeros."""
        return self._law.weights

    @property
    def integrals(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of (∫r1 dt, ∫r2 dt)."""
        return self._law.integrals

    def set_reference(self, reference: object) -> None:
        """Follow ``reference`` from the next update on."""
        self._law.set_reference(reference)  # type: ignore[arg-type]

    def reset(self) -> None:
        """Forget the integrals; the next update initializes."""
        self._law.reset()

    def restart(self) -> None:
        """Start again from the next update (clock and integrals afresh)."""
        self._law.reset()  # nothing learned to keep: the weights are zero

    def set_integral_force(self, force_paper_n: np.ndarray) -> None:
        """As ``NeuroAdaptiveBackstepping.set_integral_force``."""
        self._law.set_integral_force(force_paper_n)

    def set_output_saturation(self, force_axes: Sequence[bool] | None = None,
                              torque_axes: Sequence[bool] | None = None) -> None:
        """As ``NeuroAdaptiveBackstepping.set_output_saturation`` (the integrals hold on the flagged axes)."""
        self._law.set_output_saturation(force_axes, torque_axes)

    def update(self, t_s: float, state: VehicleState | np.ndarray) -> Command:
        """As ``NeuroAdaptiveBackstepping.update``, with the networks frozen at zero."""
        self._law.freeze_learning = True
        return self._law.update(t_s, state)

    def prepare_compiled_update(self, t_s: float) -> tuple[float, bool, np.ndarray, np.ndarray, np.ndarray] | None:
        """As ``NeuroAdaptiveBackstepping.prepare_compiled_update`` (learning never on)."""
        self._law.freeze_learning = True
        return self._law.prepare_compiled_update(t_s)

    def finish_compiled_update(self, t_s: float) -> Command:
        """As ``NeuroAdaptiveBackstepping.finish_compiled_update``."""
        return self._law.finish_compiled_update(t_s)

    def kernel_state(self) -> KernelState:
        """The law's (``NeuroAdaptiveBackstepping.kernel_state``); a compiled loop steps it with learning off."""
        return self._law.kernel_state()

    def set_clock(self, t_prev_s: float | None, after_failure: bool) -> None:
        self._law.set_clock(t_prev_s, after_failure)
