"""The bundled drinking trial calibrated once for the ergonomics tests (N-pose and the four functional trials)."""

from pathlib import Path

import pytest

from ergocap.pipeline import Pipeline

EX = Path(__file__).resolve().parents[2] / "examples" / "upperlimb_imu_optical"
T = EX / "trials"


@pytest.fixture(scope="session")
def drinking():
    """``(pipeline with the drinking task and the cup pose, the drinking recording)``."""
    p = Pipeline.from_files(EX / "suit.toml", task=EX / "drinking_task.toml", ft_pose=EX / "cup_pose.toml")
    p.calibrate({"npose": (T / "01_N_cali", (0.0, 1.0))},
                {"elbow_flexion": T / "02_eFlexCali", "elbow_pronation": T / "03_eProCali",
                 "wrist_flexion": T / "04_wFlexCali", "wrist_deviation": T / "05_wDevCali"})
    return p, p.read(T / "18_drinking")
