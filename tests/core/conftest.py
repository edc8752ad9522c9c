from pathlib import Path

import numpy as np
import pytest

from offboard.config import load_config

ROOT = Path(__file__).resolve().parents[2]
PAPER_YAML = ROOT / "configs" / "paper.yaml"
REFERENCE_DIR = ROOT / "tests" / "data" / "reference"


@pytest.fixture(scope="session")
def paper_cfg():
    return load_config(PAPER_YAML)


@pytest.fixture(scope="session")
def reference_code():
    """The Octave run of the listing as written (out_code.csv), columns of TRAJECTORY_COLUMNS."""
    return np.loadtxt(REFERENCE_DIR / "out_code.csv", delimiter=",", skiprows=1)
