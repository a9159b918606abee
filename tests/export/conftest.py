"""Takes and models shared by the export tests (computed once per session)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from ..conftest import shared_data_dir

ROOT = Path(__file__).resolve().parents[2]
UPPER = ROOT / "examples" / "upperlimb_imu_optical"


def _bench(name: str):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        return __import__(name)
    finally:
        sys.path.pop(0)


@pytest.fixture(scope="session")
def upper_limb():
    """The bundled drinking trial: N-pose + functional calibration, batch kinematics (pipeline, result)."""
    return _bench("validate_exports").upper_limb_take()


@pytest.fixture(scope="session")
def walking_dir() -> Path:
    return shared_data_dir() / "opensense_walking"


@pytest.fixture(scope="session")
def rajagopal(walking_dir) -> Path:
    return walking_dir / "Rajagopal_2015.osim"


@pytest.fixture(scope="session")
def arm26() -> Path:
    return shared_data_dir() / "musculoskeletal" / "arm26" / "arm26.osim"


@pytest.fixture(scope="session")
def walking(walking_dir):
    """The OpenSense walking trial through ergocap as benchmarks/validate_walking.py runs it: {body, calibration, result}."""
    w = _bench("_walking")
    return w.run_pipeline(w.load_recording(walking_dir), w.load_suit())


@pytest.fixture(scope="session")
def walking_motion(walking, rajagopal):
    """The walking take as Rajagopal 2015 coordinates."""
    from ergocap.export import MotionMapping, read_osim

    res = walking["result"]
    mm = MotionMapping.build(read_osim(rajagopal), res.segments)
    return mm, mm.solve(res.q_VCS_BCS, res.time_s)
