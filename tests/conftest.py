from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MOCAP = ROOT.parent / "shared" / "mocap" / "bandai-namco-1"


@pytest.fixture(scope="session")
def mocap_dir() -> Path:
    """The Bandai Namco clips beside the project; tests that need them skip without them."""
    if not MOCAP.is_dir() or not any(MOCAP.glob("*.bvh")):
        pytest.skip("../shared/mocap/bandai-namco-1 is absent")
    return MOCAP
