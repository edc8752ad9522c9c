"""Fixtures: references for the controllers (``offboard.references``, paper frame)."""

from __future__ import annotations

import numpy as np
import pytest

from offboard.references import MinimumJerk


@pytest.fixture
def min_jerk():
    """``min_jerk(start_m, end_m, t0_s=0, tf_s=0, yaw_rad=0)``: Section V's quintic segment (a hover when equal)."""

    def make(start_m, end_m, t0_s=0.0, tf_s=0.0, yaw_rad=0.0) -> MinimumJerk:
        return MinimumJerk(np.asarray(start_m, float), np.asarray(end_m, float), t0_s, tf_s, yaw_rad)

    return make
