"""Standard frames, misalignment and marker alignment on the three full legs (../shared/data/knee_full_bones)."""

import numpy as np
import pytest

from ergocap.errors import InputError
from ergocap.knee.full_frames import femur_standard_frame
from ergocap.knee.marker_frames import align_knee, flexed_leg_markers
from ergocap.knee.misalignment import apply_misalignment, mean_misalignment
from ergocap.knee.slicing import cut_to_knee

pytestmark = pytest.mark.shared_data


def test_standard_frame_landmarks_are_anatomical(legs):
    for leg, fem, tib in legs:
        fs, ts = leg.details["femur_standard"], leg.details["tibia_standard"]
        assert 0.015 < fs.head.radius < 0.030 and fs.head.rms < 0.001  # a femoral head
        lat = fs.frame.axes[:, 2]
        # The head 4-8 cm medial of the greater trochanter (not of the knee: the hip centre
        # sits about above the knee); the epicondyles 65-100 mm apart.
        assert -0.08 < (fs.head.centre - fs.greater_trochanter) @ lat < -0.04
        assert 0.065 < np.linalg.norm(fs.lateral_epicondyle - fs.medial_epicondyle) < 0.10
        # Malleoli: lateral on the fibula (the tibia files hold it), 50-80 mm apart.
        assert ts.lateral_malleolus_from == "fibula"
        assert 0.045 < np.linalg.norm(ts.lateral_malleolus - ts.medial_malleolus) < 0.08
        # Both frames of each bone agree on which way is anterior, proximal, lateral.
        for a, s in ((leg.femur_auto, leg.femur_std), (leg.tibia_auto, leg.tibia_std)):
            assert np.all(np.einsum("ij,ij->j", a.axes, s.axes) > 0.6)


def test_misalignment_table_5(legs):
    """Femur: a small rotation; tibia: the tibial torsion about the long axis, as in Table 5."""
    for leg, _, _ in legs:
        assert 3.0 < np.degrees(leg.femur.angle_rad) < 20.0
        assert 25.0 < np.degrees(leg.tibia.angle_rad) < 50.0
        rv = leg.tibia.rotvec_rad
        assert abs(rv[1]) > 0.9 * np.linalg.norm(rv) and rv[1] < 0  # about -Y_t, like the thesis's q_t
        assert np.linalg.norm(leg.femur.p_AUTO_STD_m) < 0.010 and np.linalg.norm(leg.tibia.p_AUTO_STD_m) < 0.010
        # Applying a leg's own misalignment to its automatic frame gives its standard frame.
        est = apply_misalignment(leg.femur_auto, leg.femur)
        np.testing.assert_allclose(est.axes, leg.femur_std.axes, atol=1e-9)
        np.testing.assert_allclose(est.origin, leg.femur_std.origin, atol=1e-9)
    m = mean_misalignment([x[0].tibia for x in legs])
    assert m.q_AUTO_STD[0] > 0 and abs(np.linalg.norm(m.q_AUTO_STD) - 1) < 1e-12


def test_the_wrong_side_is_refused(legs):
    _, fem, _ = legs[0]
    with pytest.raises(InputError, match="other leg"):
        femur_standard_frame(fem, "left")


@pytest.mark.parametrize("flexion_deg", [0.0, 30.0])
def test_marker_alignment_recovers_the_knee_flexion(legs, flexion_deg):
    """5.4 on a leg whose tibia is flexed by a known angle: the misalignment is the mean of
    the *other* legs, the markers sit on the skin; the hinge angle comes back within 8°."""
    leg, fem, tib = legs[0]
    others = [x[0] for x in legs[1:]]
    mf, mt = mean_misalignment([o.femur for o in others]), mean_misalignment([o.tibia for o in others])
    mk, _, _, _ = flexed_leg_markers(leg, fem, tib, flexion_deg)
    al = align_knee(leg.femur_auto, leg.tibia_auto, mk, leg.side, mf, mt)
    assert abs(al.flexion_deg - flexion_deg) < 8.0
    part = cut_to_knee(fem, "femur", 0.1).vertices
    placed = part @ al.femur_R.T + al.femur_t
    assert np.sqrt(np.mean(np.sum((placed - part) ** 2, 1))) < 0.010  # the MRI femur lands on itself
