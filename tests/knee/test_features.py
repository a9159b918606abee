"""The thesis's feature cases (Tables 8-9, Eq. 8-9) and the arithmetic of its printed tables."""

import numpy as np
import pytest

from ergocap.knee.features import FEMUR_CASES, TIBIA_CASES, _eq8_deg, case_matrices, feature_loocv, knee_features
from ergocap.knee.thesis_tables import TABLE_5, recomputed_means


def test_eq8_angles_of_known_normals():
    g, d = _eq8_deg(np.array([0.0, 1.0, 0.0]))
    assert g == pytest.approx(90.0) and d == pytest.approx(90.0)
    t = np.radians(10.0)  # tilted 10° anteriorly in the sagittal plane: γ = 80°, δ stays 90°
    g, d = _eq8_deg(np.array([np.sin(t), np.cos(t), 0.0]))
    assert g == pytest.approx(80.0) and d == pytest.approx(90.0)


def test_thesis_table_means_and_the_two_that_disagree_with_their_rows():
    m = recomputed_means()
    for key, (rows, printed) in m["table_10"].items():
        if key == (2, "classic"):
            assert rows == pytest.approx(28.853, abs=1e-3) and printed == 9.6  # printed 9.6
        elif key == (1, "min"):
            assert rows == pytest.approx(379.151, abs=1e-3) and printed == 380.26  # printed 380.26
        else:
            assert rows == pytest.approx(printed, abs=0.01)
    for _, (rows, printed) in m["table_11"].items():
        assert rows == pytest.approx(printed, abs=0.015)  # case 3: 20.379 printed 20.39, rounding
    for b in ("femur", "tibia"):  # Table 5's quaternions are unit to print precision
        assert np.linalg.norm(TABLE_5[b]["q"]) == pytest.approx(1.0, abs=1e-4)


@pytest.mark.shared_data
def test_feature_cases_on_nine_ssm_knees(ssm_knees, model60):
    knees = ssm_knees.subset(np.arange(9))
    feat = knee_features(knees, model60)
    K, U, kl, ul = case_matrices(feat, TIBIA_CASES[3], np.arange(9))
    assert K.shape == (9, 18) and U.shape == (9, 13) and ul[:8] == ["CLx", "CLy", "CLz", "rL", "CMx", "CMy", "CMz", "rM"]
    # In the marker frame the lateral sphere is lateral (+z), the plateau normal proximal (γ, δ near 90°).
    assert (U[:, 2] > 10).all() and (U[:, 6] < -10).all()
    assert np.abs(U[:, 11:] - 90).max() < 15
    r = feature_loocv(feat, FEMUR_CASES[1], method="pinv")
    assert r.mse.shape == (9,) and np.isfinite(r.mse).all() and r.explained_ratio[:5].sum() > 0.9
    reg = feature_loocv(feat, FEMUR_CASES[1], method="map", noise_sd=0.5)
    assert reg.mse.mean() < r.mse.mean()  # the regularised scores beat the pseudo-inverse on 8 knees
