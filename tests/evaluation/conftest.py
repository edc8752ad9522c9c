"""Fixtures: the law's minimum-jerk segment behind the reference protocol (offboard.references.base)."""

from __future__ import annotations

import numpy as np
import pytest

from offboard.control.trajectory import MinimumJerk, min_jerk_sample
from offboard.references.base import SAMPLE_SIZE, ReferenceSample


class MinimumJerkReference(MinimumJerk):
    """``MinimumJerk`` with the protocol's ``sample`` and ``sample_many`` (constant yaw, zero yaw rate); still a
    ``MinimumJerk``, so the law accepts it too."""

    def sample(self, t_s: float) -> ReferenceSample:  # type: ignore[override]
        s = min_jerk_sample(self.packed, float(t_s))
        return ReferenceSample(s[0:3], s[3:6], s[6:9], s[9:12], float(self.yaw_rad), 0.0)

    def sample_many(self, t_s: np.ndarray) -> np.ndarray:
        out = np.zeros((len(t_s), SAMPLE_SIZE))
        for i, t in enumerate(np.asarray(t_s, dtype=float)):
            out[i, :12] = min_jerk_sample(self.packed, float(t))
            out[i, 12] = self.yaw_rad
        return out


@pytest.fixture
def min_jerk():
    """``min_jerk(start_m, end_m, t0_s, tf_s, yaw_rad=0.0)`` → a protocol reference (paper frame)."""

    def make(start_m, end_m, t0_s=0.0, tf_s=0.0, yaw_rad=0.0) -> MinimumJerkReference:
        return MinimumJerkReference(np.asarray(start_m, float), np.asarray(end_m, float), t0_s, tf_s, yaw_rad)

    return make
