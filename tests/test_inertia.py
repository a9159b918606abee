"""Segment inertia: mass sums, CoM placement on the body model's segments, tensors."""

from __future__ import annotations

import numpy as np
import pytest

from ergocap.body import FULL_SUIT, build_body_model
from ergocap.body.inertia import INERTIA_MODELS, segment_inertia


@pytest.mark.parametrize("model, total", [("winter", 1.0), ("deleva_male", 1.0), ("deleva_female", 0.9999)])
def test_masses_sum_to_body_mass(model, total):
    body = build_body_model(FULL_SUIT, 1.75)
    r = segment_inertia(body, 80.0, model)
    assert sum(v.mass_kg for v in r.values()) == pytest.approx(80.0 * total, abs=1e-3)
    assert r["right_shoulder"].mass_kg == 0.0 and "massless" in r["right_shoulder"].source


def test_limb_values_from_the_tables():
    body = build_body_model(FULL_SUIT, 1.80)
    L = body.lengths
    w = segment_inertia(body, 70.0, "winter")
    ua = w["right_upper_arm"]
    assert ua.mass_kg == pytest.approx(0.028 * 70)
    assert ua.com_m == pytest.approx([0, 0, -0.436 * L.upper_arm])
    assert ua.inertia_kgm2[1, 1] == pytest.approx(0.028 * 70 * (0.322 * L.upper_arm) ** 2)
    d = segment_inertia(body, 70.0, "deleva_female")
    fa = d["left_forearm"]
    assert fa.mass_kg == pytest.approx(0.0138 * 70)
    assert fa.com_m[2] == pytest.approx(-0.4559 * L.forearm)
    assert fa.inertia_kgm2[2, 2] == pytest.approx(0.0138 * 70 * (0.094 * L.forearm) ** 2)
    assert d["right_hand"].com_m[2] == pytest.approx(-0.3427 * L.hand)  # WJC-DAC3 row


@pytest.mark.parametrize("model", INERTIA_MODELS)
def test_tensors_are_symmetric_positive(model):
    r = segment_inertia(build_body_model(FULL_SUIT, 1.65), 60.0, model)
    for v in r.values():
        if v.mass_kg:
            assert np.allclose(v.inertia_kgm2, v.inertia_kgm2.T)
            ev = np.linalg.eigvalsh(v.inertia_kgm2)
            assert ev.min() > 0
            assert ev.max() <= ev.sum() - ev.max() + 1e-12  # triangle inequality of a real body


def test_measured_lengths_move_the_com():
    a = segment_inertia(build_body_model(["chest", "right_upper_arm"], 1.75), 75, "winter")
    b = segment_inertia(build_body_model(["chest", "right_upper_arm"], 1.75, lengths_m={"right_upper_arm": 0.40}), 75, "winter")
    assert b["right_upper_arm"].com_m[2] == pytest.approx(-0.436 * 0.40)
    assert a["right_upper_arm"].com_m[2] != b["right_upper_arm"].com_m[2]


def test_bad_input():
    body = build_body_model(FULL_SUIT, 1.75)
    with pytest.raises(ValueError, match="mass_kg"):
        segment_inertia(body, 5.0)
    with pytest.raises(ValueError, match="unknown inertia model"):
        segment_inertia(body, 70.0, "dempster")
