"""Hand-eye recovery of known constant rotations, and the heading/inclination split."""

import numpy as np
import pytest

from ergocap import rotations as rot
from ergocap.validation.diagnostics import earth_frames, hand_eye, heading_and_tilt

from .test_align import movement


def test_hand_eye_recovers_sensor_to_segment_and_earth_frame():
    t = np.arange(0, 12, 1 / 120)
    q_GCS_BCS = movement(t)
    X = rot.from_axis_angle(np.array([0.2, 0.9, -0.4]) / np.linalg.norm([0.2, 0.9, -0.4]), 1.3)   # q_TRF_BCS
    Y = rot.from_axis_angle([0, 0, 1.0], -0.7)                                                      # q_GCS_ECS
    # q_GCS_BCS = Y ⊗ q_ECS_TRF ⊗ X  ⇒  q_ECS_TRF = Y* ⊗ q_GCS_BCS ⊗ X*
    q_ECS_TRF = rot.multiply(rot.multiply(rot.conjugate(Y), q_GCS_BCS), rot.conjugate(X))
    h = hand_eye(q_ECS_TRF, q_GCS_BCS, 1 / 120)
    assert rot.angle(rot.multiply(rot.conjugate(X), h.q_TRF_BCS)) < 1e-6
    assert rot.angle(rot.multiply(rot.conjugate(Y), h.q_GCS_ECS)) < 1e-6
    assert h.rms_rad < 1e-6
    assert rot.angle(rot.multiply(rot.conjugate(Y), earth_frames(q_ECS_TRF, q_GCS_BCS, X))) < 1e-9


def test_heading_and_tilt_split():
    q = rot.multiply(rot.from_axis_angle([0, 0, 1.0], 0.5), rot.from_axis_angle([1.0, 0, 0], 0.2))
    h, i = heading_and_tilt(q)
    assert h == pytest.approx(0.5, abs=1e-9)
    assert i == pytest.approx(0.2, abs=1e-9)
