"""Body model and anthropometry: table values, subsets, measured overrides."""

import numpy as np
import pytest

from ergocap.body import FULL_SUIT, SEGMENTS, build_body_model, segment_lengths


def test_seventeen_segments_in_five_chains():
    assert len(FULL_SUIT) == 17
    roots = [s for s, d in SEGMENTS.items() if d.parent is None]
    assert roots == ["pelvis"]
    # Five chains: pelvis-chest-head, two arms from the chest, two legs from the pelvis.
    leaves = [s for s in SEGMENTS if not any(d.parent == s for d in SEGMENTS.values())]
    assert sorted(leaves) == sorted(["head", "right_hand", "left_hand", "right_foot", "left_foot"])


def test_drillis_contini_fractions_of_stature():
    L = segment_lengths(1.80)
    assert L.upper_arm == pytest.approx(0.186 * 1.80)
    assert L.forearm == pytest.approx(0.146 * 1.80)
    assert L.thigh == pytest.approx(0.245 * 1.80)
    assert L.shank == pytest.approx(0.246 * 1.80)
    assert L.shoulder_width == pytest.approx(0.259 * 1.80)


def test_deleva_scales_reference_lengths():
    m = segment_lengths(1.741, "deleva_male")  # the male reference stature: table lengths exactly
    assert m.upper_arm == pytest.approx(0.2817)
    assert m.thigh == pytest.approx(0.4222)
    f = segment_lengths(1.735 * 1.1, "deleva_female")
    assert f.thigh == pytest.approx(0.3685 * 1.1)
    with pytest.raises(ValueError, match="height_m"):
        segment_lengths(175.0)
    with pytest.raises(ValueError, match="anthropometric model"):
        segment_lengths(1.7, "zatsiorsky")


def test_subset_hangs_from_nearest_present_ancestor():
    b = build_body_model(["chest", "right_upper_arm", "right_forearm", "right_hand"], 1.75)
    assert b.root == "chest"
    assert b.parents["right_upper_arm"] == "chest"
    # Without a shoulder IMU the humerus origin is the shoulder joint: half the shoulder width to the right.
    off = b.origin_offset_m["right_upper_arm"]
    assert off[1] == pytest.approx(-0.5 * b.lengths.shoulder_width)
    assert off[2] > 0.3
    lower = build_body_model(["pelvis", "right_thigh", "right_foot"], 1.75)
    # The foot hangs from the thigh through the missing shank: knee and ankle offsets add.
    assert lower.parents["right_foot"] == "right_thigh"
    np.testing.assert_allclose(lower.origin_offset_m["right_foot"], [0, 0, -(lower.lengths.thigh + lower.lengths.shank)])


def test_measured_lengths_override_the_model():
    b = build_body_model(["chest", "right_upper_arm", "right_forearm"], 1.75, lengths_m={"right_upper_arm": 0.30})
    np.testing.assert_allclose(b.origin_offset_m["right_forearm"], [0, 0, -0.30])
    with pytest.raises(ValueError, match="lengths_m"):
        build_body_model(["chest"], 1.75, lengths_m={"right_upper_arm": 30})
    with pytest.raises(ValueError, match="unknown segment"):
        build_body_model(["torso"], 1.75)
