"""The replication against the Octave reference, and the two modes' behaviour over step sizes and gains."""

from pathlib import Path

import numpy as np
import pytest

from offboard.analysis import torque_output_poles
from offboard.config import load_config
from offboard.control.law import MODE_FAITHFUL, MODE_PAPER, RATE_SOURCES
from offboard.simulation import run_replication
from offboard.trajectory_table import TRAJECTORY_COLUMNS

ROOT = Path(__file__).resolve().parents[2]
PAPER_YAML = ROOT / "configs" / "paper.yaml"
REFERENCE_DIR = ROOT / "tests" / "data" / "reference"


def test_faithful_mode_matches_the_octave_listing_in_every_column(paper_cfg, reference_code):
    result = run_replication(paper_cfg.with_mode("faithful"))
    assert result.failure is None
    ours = result.table()
    assert ours.shape == reference_code.shape == (6001, len(TRAJECTORY_COLUMNS))
    np.testing.assert_array_equal(ours[:, 0], reference_code[:, 0])
    cols = {name: i for i, name in enumerate(TRAJECTORY_COLUMNS)}
    for name in ("x", "y", "z", "xd", "yd", "zd"):
        assert np.abs(ours[:, cols[name]] - reference_code[:, cols[name]]).max() <= 1e-9, name
    for name in ("vx", "vy", "vz", "psi", "theta", "phi", "u"):
        assert np.abs(ours[:, cols[name]] - reference_code[:, cols[name]]).max() <= 1e-9, name
    for name in ("tau1", "tau2", "tau3"):
        assert np.abs(ours[:, cols[name]] - reference_code[:, cols[name]]).max() <= 1e-6, name


def _paper_sign_config(tmp_path):
    """configs/paper.yaml with ``rate_source: backward_difference`` (paper mode), as a user would write it."""
    text = PAPER_YAML.read_text()
    assert "rate_source: analytic" in text and "v1_csv: weights/" in text
    text = text.replace("rate_source: analytic", "rate_source: backward_difference")
    text = text.replace("v1_csv: weights/", f"v1_csv: {PAPER_YAML.parent}/weights/")
    text = text.replace("v2_csv: weights/", f"v2_csv: {PAPER_YAML.parent}/weights/")
    path = tmp_path / "paper_sign.yaml"
    path.write_text(text)
    return load_config(path)


def test_paper_sign_with_the_listings_backward_difference_matches_the_octave_paper_sign_run(tmp_path):
    """Eq. (13)'s sign with the listing's ė2 is the Octave ``paper_sign`` variant, to the faithful test's bounds."""
    cfg = _paper_sign_config(tmp_path)
    assert cfg.mode == "paper" and cfg.law.rate_source == RATE_SOURCES["backward_difference"]
    reference = np.loadtxt(REFERENCE_DIR / "out_paper_sign.csv", delimiter=",", skiprows=1)
    listing = np.loadtxt(REFERENCE_DIR / "out_code.csv", delimiter=",", skiprows=1)
    result = run_replication(cfg)
    assert result.failure is None
    ours = result.table()
    assert ours.shape == reference.shape == (6001, len(TRAJECTORY_COLUMNS))
    np.testing.assert_array_equal(ours[:, 0], reference[:, 0])
    cols = {name: i for i, name in enumerate(TRAJECTORY_COLUMNS)}
    for name in ("x", "y", "z", "xd", "yd", "zd", "vx", "vy", "vz", "psi", "theta", "phi", "u"):
        assert np.abs(ours[:, cols[name]] - reference[:, cols[name]]).max() <= 1e-9, name
    for name in ("tau1", "tau2", "tau3"):
        assert np.abs(ours[:, cols[name]] - reference[:, cols[name]]).max() <= 1e-6, name
    # and it is the sign that makes the difference: the listing's own run is 6.6e-7 m away in x
    assert np.abs(ours[:, cols["x"]] - listing[:, cols["x"]]).max() > 1e-7


def test_paper_mode_differs_from_the_listing_by_the_network_sign(paper_cfg, reference_code):
    paper = run_replication(paper_cfg.with_mode("paper")).table()
    faithful = run_replication(paper_cfg.with_mode("faithful")).table()
    assert np.abs(paper[:, 1] - faithful[:, 1]).max() > 1e-7  # the two laws are not the same
    assert np.abs(paper[:, 1] - paper[:, 10]).max() < 1e-4  # and both track to tens of micrometres


def _final_and_max_error(cfg, dt):
    r = run_replication(cfg.with_timing(dt_s=dt))
    assert r.failure is None
    return r.state[-1, 0:3], r.table()


def test_paper_mode_converges_as_the_step_shrinks(paper_cfg):
    cfg = paper_cfg.with_mode("paper")
    runs = {dt: _final_and_max_error(cfg, dt) for dt in (0.02, 0.01, 0.005)}
    # compare on the common 0.02 s grid
    x = {dt: tab[:: int(round(0.02 / dt)), 1:4] for dt, (_, tab) in runs.items()}
    d1 = np.abs(x[0.02] - x[0.01]).max()
    d2 = np.abs(x[0.01] - x[0.005]).max()
    assert d2 < d1 / 4  # RK4 on a smooth ODE: differences shrink with the step
    assert d2 < 1e-9


def test_faithful_mode_depends_on_the_step_size(paper_cfg):
    cfg = paper_cfg.with_mode("faithful")
    finals = {dt: _final_and_max_error(cfg, dt)[0] for dt in (0.02, 0.01, 0.005)}
    d1 = np.abs(finals[0.02] - finals[0.01]).max()
    d2 = np.abs(finals[0.01] - finals[0.005]).max()
    assert d2 > d1 / 4  # no fourth-order convergence: the backward difference sees the RK4 stages
    assert d2 > 1e-6


def _lambda(cfg, value):
    I3 = np.eye(3)
    return cfg.law._replace(lambda1=value * I3, lambda2=value * I3)


def test_faithful_mode_diverges_with_lambda_1_5_although_theorem_1_holds(paper_cfg):
    import dataclasses

    cfg = dataclasses.replace(paper_cfg, law=_lambda(paper_cfg, 1.5)._replace(mode=MODE_FAITHFUL))
    r = run_replication(cfg)
    assert r.failure is not None and 25.0 < r.failure_t_s < 40.0


def _hover_jacobian_max_real_eigenvalue(cfg, lam):
    """The largest real part of the closed loop's poles at hover (``offboard.analysis``, as ``offboard check``)."""
    law = _lambda(cfg, lam)._replace(mode=MODE_PAPER, gain1=0 * cfg.law.gain1, gain2=0 * cfg.law.gain2)
    plant = cfg.plant._replace(uncertainty_xyz_gain=0.0, uncertainty_eta_gain=0.0, coriolis=1)
    poles, _ = torque_output_poles(law, plant)
    return poles.real.max()


def test_paper_mode_cannot_stay_bounded_at_lambda_1_5_because_the_law_itself_is_unstable(paper_cfg):
    """Why paper mode diverges at Λ1 = Λ2 = 1.5: linearized at hover with the networks off, no uncertainty and the
    textbook Coriolis matrix, the closed loop already has a pair of eigenvalues in the right half plane. Theorem
    1's conditions hold there, but its proof needs ν_NN2 (which holds J η̈_d and J Λ2² e2) to be approximated by
    the network; with Ŵ2 starting at zero and F2 = 0.02 it is not, and the uncompensated term destabilizes."""
    assert _hover_jacobian_max_real_eigenvalue(paper_cfg, 1.0) < -0.1
    assert _hover_jacobian_max_real_eigenvalue(paper_cfg, 1.5) > 0.1
    import dataclasses

    r = run_replication(dataclasses.replace(paper_cfg, law=_lambda(paper_cfg, 1.5)._replace(mode=MODE_PAPER)))
    assert r.failure is not None


@pytest.mark.parametrize("bandwidth, bounded", [(50.0, False), (200.0, True)])
def test_paper_mode_command_filter_needs_a_high_bandwidth_with_these_gains(paper_cfg, bandwidth, bounded):
    import dataclasses

    law = paper_cfg.law._replace(mode=MODE_PAPER, rate_source=1, filter_bandwidth_rad_s=bandwidth)
    cfg = dataclasses.replace(paper_cfg, law=law).with_timing(dt_s=0.002)
    r = run_replication(cfg)
    assert (r.failure is None) == bounded
    if bounded:
        assert np.abs(r.state[:, 0:3] - r.desired_m).max() < 1e-3
