"""BVH writer and reader: round trip, the local ZYX channels, bad input."""

import numpy as np
import pytest

from ergocap.io import InputError, read_bvh, write_bvh
from ergocap.rotations import from_axis_angle, from_euler, normalize

RNG = np.random.default_rng(5)
SEGMENTS = ["pelvis", "chest", "head", "right_upper_arm", "right_forearm", "right_thigh"]
PARENTS = [None, "pelvis", "chest", "chest", "right_upper_arm", "pelvis"]
OFFSETS = np.array([[0, 0, 0], [0, 0, 0.3], [0, 0, 0.35], [0, -0.18, 0.3], [0, 0, -0.3], [0, -0.1, -0.05]])


def _same(a, b, atol):
    ok = np.isfinite(a[..., 0])
    assert np.array_equal(ok, np.isfinite(b[..., 0]))
    assert np.max(np.abs(np.abs(np.sum(a * b, axis=-1))[ok] - 1)) < atol


@pytest.mark.parametrize("unit", ["cm", "m"])
def test_round_trip(tmp_path, unit):
    n = 40
    q = normalize(RNG.normal(size=(n, len(SEGMENTS), 4)))
    pos = RNG.normal(size=(n, 3))
    t = np.arange(n) / 60
    f = tmp_path / "m.bvh"
    write_bvh(f, t, SEGMENTS, PARENTS, OFFSETS, q, pos, length_unit=unit, end_offsets_m={"head": [0, 0, 0.2]})
    b = read_bvh(f, length_unit=unit)
    assert b.segments == tuple(SEGMENTS) and b.parents == tuple(PARENTS)
    np.testing.assert_allclose(b.offsets_m, OFFSETS, atol=1e-12)
    np.testing.assert_allclose(b.root_position_m, pos, atol=1e-9)
    np.testing.assert_allclose(b.time_s, t, atol=1e-12)
    assert b.rate_hz == pytest.approx(60)
    np.testing.assert_allclose(b.end_offsets_m["head"], [0, 0, 0.2])
    _same(b.q_VCS_BCS, q, 1e-6)


def test_channels_are_local_intrinsic_zyx_degrees(tmp_path):
    """chest = pelvis ⊗ ZYX(30°, -20°, 10°): the chest's channels read Z 30, Y -20, X 10."""
    q_pelvis = from_axis_angle([0, 0, 1], np.radians(50.0))
    local = from_euler("ZYX", np.radians([30.0, -20.0, 10.0]))
    from ergocap.rotations import multiply

    q = np.stack([q_pelvis, multiply(q_pelvis, local)])[None]
    f = tmp_path / "two.bvh"
    write_bvh(f, [0.0], ["pelvis", "chest"], [None, 0], np.zeros((2, 3)), q)
    text = f.read_text()
    assert "CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation" in text
    assert "CHANNELS 3 Zrotation Yrotation Xrotation" in text
    vals = np.array(text.strip().splitlines()[-1].split(), dtype=float)
    np.testing.assert_allclose(vals, [0, 0, 0, 50, 0, 0, 30, -20, 10], atol=1e-9)


def test_gaps_and_other_channel_orders(tmp_path):
    q = normalize(RNG.normal(size=(5, 2, 4)))
    q[2, 1] = np.nan
    f = tmp_path / "g.bvh"
    write_bvh(f, np.arange(5) / 10, ["a", "b"], [None, "a"], np.zeros((2, 3)), q)
    b = read_bvh(f)
    assert np.isnan(b.q_VCS_BCS[2, 1]).all() and np.isfinite(b.q_VCS_BCS[2, 0]).all()
    # a file with ZXY channels (as many mocap exports) is composed in the listed order
    g = tmp_path / "zxy.bvh"
    g.write_text(
        "HIERARCHY\nROOT r\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
        " End Site\n {\n  OFFSET 0 10 0\n }\n}\nMOTION\nFrames: 1\nFrame Time: 0.01\n1 2 3 10 20 30\n"
    )
    b = read_bvh(g)
    _same(b.q_VCS_BCS[:, 0], from_euler("ZXY", np.radians([[10, 20, 30]])), 1e-12)
    np.testing.assert_allclose(b.root_position_m, [[0.01, 0.02, 0.03]])


def test_bad_input(tmp_path):
    q = np.tile([1.0, 0, 0, 0], (3, 2, 1))
    with pytest.raises(InputError, match="exactly one root"):
        write_bvh(tmp_path / "x.bvh", [0, 1, 2], ["a", "b"], [None, None], np.zeros((2, 3)), q)
    with pytest.raises(InputError, match="uniformly spaced"):
        write_bvh(tmp_path / "x.bvh", [0, 1, 3], ["a", "b"], [None, "a"], np.zeros((2, 3)), q)
    with pytest.raises(InputError, match="cycle"):
        write_bvh(tmp_path / "x.bvh", [0, 1, 2], ["a", "b", "c"], [None, "c", "b"], np.zeros((3, 3)), np.tile([1.0, 0, 0, 0], (3, 3, 1)))
    write_bvh(tmp_path / "ok.bvh", [0, 1, 2], ["a", "b"], [None, "a"], np.zeros((2, 3)), q)
    lines = (tmp_path / "ok.bvh").read_text().splitlines()
    bad = tmp_path / "bad.bvh"
    bad.write_text("\n".join(lines[:-1] + ["0 0 0 0 0 x 0 0 0"]) + "\n")
    with pytest.raises(InputError, match=rf"bad.bvh: line {len(lines)}: expected a number, got 'x'"):
        read_bvh(bad)
    bad.write_text("\n".join(lines[:-1]) + "\n")
    with pytest.raises(InputError, match="Frames: 3 but 2 motion lines follow"):
        read_bvh(bad)
    bad.write_text("\n".join(lines[:5]) + "\n")
    with pytest.raises(InputError, match="bad.bvh: unexpected end of file"):
        read_bvh(bad)
