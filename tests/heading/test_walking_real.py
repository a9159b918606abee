"""The heading stage on the lower body (opensense_walking): the knee and hip figures stay where they are."""

import sys
from pathlib import Path

import numpy as np
import pytest

from ..conftest import shared_data_dir

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

pytestmark = pytest.mark.shared_data


def test_constraints_keep_knee_and_hip_within_the_figures_without_them():
    shared_data_dir()
    import _walking as W

    rec, suit = W.load_recording(), W.load_suit()
    base = W.run_pipeline(rec, suit)
    head = W.run_heading(rec, suit, base)
    ref = W.load_opensense()
    n = min(len(ref.time_s), rec.n_samples)
    a_tab, b_tab = base["result"].angles_table_deg(), head["result"].angles_table_deg()
    for col in ("hip_flexion_r", "knee_angle_r", "hip_flexion_l", "knee_angle_l"):
        name, sign = W.OPENSENSE_TO_OURS[col]
        r = sign * ref.columns[col][:n]
        rms = [float(np.sqrt(np.nanmean((t[name][:n] - r) ** 2))) for t in (a_tab, b_tab)]
        assert rms[1] <= rms[0] + 1e-9, (col, rms)
    # Knee hinges and ankles were used; thighs (no evidence) stayed in their own frames.
    assert any("knee" in j for j in head["joints"]) and any("ankle" in j for j in head["joints"])
    offs = np.degrees(head["heading"].offset_rad)
    assert np.abs(offs).max() < 6.0  # MT Manager's frames already agree: small corrections
