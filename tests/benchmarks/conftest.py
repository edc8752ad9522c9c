"""The benches live in the repository's ``bench/`` (run as ``python -m bench`` from the root), not in the package."""

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))
