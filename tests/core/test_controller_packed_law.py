"""The law's parameters as the compiled update reads them: packed into one array, and replaced between updates."""

import numpy as np
import pytest

from offboard.control.controller import NeuroAdaptiveBackstepping, pack_law, unpack_law
from offboard.control.trajectory import hover


def test_packed_law_reads_back_every_parameter(paper_cfg):
    law = paper_cfg.law._replace(nn_relative_position=True, weight_norm_max=np.inf, observer_bandwidth_rad_s=7.5)
    back = unpack_law(pack_law(law))
    for name in law._fields:
        mine, theirs = getattr(law, name), getattr(back, name)
        if isinstance(mine, np.ndarray):
            np.testing.assert_array_equal(theirs, mine, err_msg=name)
        else:
            assert theirs == mine and type(theirs) is type(mine), name


def test_a_law_assigned_between_updates_flies_from_the_next_update(paper_cfg):
    x = np.zeros(12)
    x[0:3] = [0.4, -0.2, 0.1]
    stiffer = paper_cfg.law._replace(k_r1=3.0 * paper_cfg.law.k_r1, mass_kg=1.3 * paper_cfg.law.mass_kg)
    ctrl = NeuroAdaptiveBackstepping(paper_cfg.law, hover([0.0, 0.0, 1.0]))
    before = ctrl.update(0.0, x)
    ctrl.law = stiffer
    fresh = NeuroAdaptiveBackstepping(stiffer, hover([0.0, 0.0, 1.0]))
    after, expected = ctrl.update(0.0, x), fresh.update(0.0, x)
    assert ctrl.law is stiffer
    assert after.thrust_n != before.thrust_n
    assert after.thrust_n == expected.thrust_n
    np.testing.assert_array_equal(after.force_desired_n, expected.force_desired_n)


def test_a_law_of_another_hidden_layer_size_is_refused(paper_cfg):
    ctrl = NeuroAdaptiveBackstepping(paper_cfg.law, hover([0.0, 0.0, 1.0]))
    L = paper_cfg.law.v1.shape[1]
    smaller = paper_cfg.law._replace(v1=paper_cfg.law.v1[:, :L - 1], v2=paper_cfg.law.v2[:, :L - 1],
                                     gain1=paper_cfg.law.gain1[:L - 1, :L - 1],
                                     gain2=paper_cfg.law.gain2[:L - 1, :L - 1])
    with pytest.raises(ValueError, match="hidden units"):
        ctrl.law = smaller
    assert ctrl.law is paper_cfg.law
