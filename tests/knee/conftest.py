"""Fixtures of the knee tests: the shared knee data (skipped when ../shared/data is absent)."""

from pathlib import Path

import numpy as np
import pytest

from tests.conftest import SHARED_DATA

SSM = SHARED_DATA / "knee_ssm" / "meshes"
FULL = SHARED_DATA / "knee_full_bones"

#: The three full legs of knee_full_bones: (name, file prefix, side).
LEGS = (("ICL right", "ICL_MRI_{}_r", "right"), ("JIA right", "JIA_MRI_{}_r", "right"), ("JIA left", "JIA_MRI_{}_l", "left"))


def _need(p: Path) -> Path:
    if not p.is_dir():
        pytest.skip(f"{p.resolve()} not found (the shared knee data lives next to the repo)")
    return p.resolve()


@pytest.fixture(scope="session")
def ssm_dir() -> Path:
    return _need(SSM)


@pytest.fixture(scope="session")
def full_dir() -> Path:
    return _need(FULL)


@pytest.fixture(scope="session")
def ssm_knees(ssm_dir):
    from ergocap.knee.mesh_io import load_knee_dir

    return load_knee_dir(ssm_dir)


@pytest.fixture(scope="session")
def model60(ssm_knees):
    """The default model (knee6 markers) trained on S001-S060; S061-S080 stay out of it."""
    from ergocap.knee.model import train_knee_model

    return train_knee_model(ssm_knees.subset(np.arange(60)))


@pytest.fixture(scope="session")
def held_out(ssm_knees):
    return ssm_knees.subset(np.arange(60, 80))


@pytest.fixture(scope="session")
def legs(full_dir):
    """Misalignment of the three full legs (standard vs automatic frames)."""
    from ergocap.knee.mesh_io import read_mesh
    from ergocap.knee.misalignment import leg_misalignment

    out = []
    for name, pat, side in LEGS:
        fem, tib = read_mesh(full_dir / (pat.format("femur") + ".ply")), read_mesh(full_dir / (pat.format("tibia") + ".ply"))
        out.append((leg_misalignment(name, fem, tib, side), fem, tib))
    return out
