"""Xsens MT Manager text exports: the rotation-matrix convention against OpenSim, variants, bad input."""

import numpy as np
import pytest

from ergocap.io import InputError, read_quaternion_sto, read_trial, read_xsens_mt
from ergocap.rotations import as_euler, as_matrix, from_matrix, rotate

from .helpers import MT, STO, edit_lines, gzip_copy

#: OpenSense's names for the device ids (myIMUMappings.xml of the OpenSim example).
MAPPING = {
    "00B42268": "torso_imu", "00B42279": "pelvis_imu", "00B4227D": "tibia_r_imu", "00B4227C": "femur_r_imu",
    "00B421ED": "tibia_l_imu", "00B421EE": "femur_l_imu", "00B421EF": "calcn_r_imu", "00B421E6": "calcn_l_imu",
}
E6 = MT / "MT_012005D6_009-001_00B421E6.txt"  # PacketCounter 472-671, like the .sto excerpt


def _same(a, b):
    """Largest deviation of |<a, b>| from 1 (quaternions equal up to sign)."""
    ok = np.isfinite(a[..., 0]) & np.isfinite(b[..., 0])
    return float(np.max(np.abs(np.abs(np.sum(a * b, axis=-1))[ok] - 1)))


def test_fields():
    r = read_xsens_mt(E6)
    assert r.sensor_ids == ("00B421E6",) and r.rate_hz == 100.0
    assert r.n_samples == 200 and r.valid.all()
    assert r.packet_counter[0] == 472 and r.packet_counter[-1] == 671
    assert r.source["ecs"] == "ENU" and r.source["filter_profile"] == ["human (46.1)"]
    assert r.acc.shape == (200, 1, 3) and r.gyr is None


def _agreement(folder, sto):
    """Max deviation between our reading of Mat and OpenSim's XsensDataReader output, per convention."""
    ref = read_quaternion_sto(sto)
    out = {"R": 0.0, "R.T": 0.0}
    for f in sorted(folder.glob("*.txt")):
        r = read_xsens_mt(f)
        j = ref.sensor_ids.index(MAPPING[r.sensor_ids[0]])
        # the .sto starts at the common first counter of the take, 472
        rows = r.packet_counter - 472
        keep = rows < ref.n_samples
        q_ref = ref.quat[rows[keep], j]
        q = r.quat[keep, 0]
        out["R"] = max(out["R"], _same(q, q_ref))
        out["R.T"] = max(out["R.T"], _same(from_matrix(np.swapaxes(as_matrix(q), -1, -2)), q_ref))
    return out


def test_matrix_is_R_ECS_TRF_like_opensim():
    """Mat[i][j] (listed column-major) = R[i-1, j-1] = R_ECS_TRF reproduces OpenSim's quaternions;
    the transpose does not."""
    dev = _agreement(MT, STO)
    assert dev["R"] < 1e-6
    assert dev["R.T"] > 0.1


def test_matrix_agrees_with_opensim_on_the_full_take(shared_data):
    dev = _agreement(shared_data / "opensense_walking/xsens_mt_export", shared_data / "opensense_walking/walking_orientations.sto")
    assert dev["R"] < 1e-6 and dev["R.T"] > 0.1


def test_matrix_maps_gravity_up():
    """R @ acc ≈ +9.8 z at the (quasi-static) start: TRF -> z-up ECS."""
    r = read_xsens_mt(E6)
    g = np.mean(rotate(r.quat[:20, 0], r.acc[:20, 0]), axis=0)
    assert g[2] == pytest.approx(9.8, abs=0.5) and np.hypot(g[0], g[1]) < 1.0


def _rewrite(tmp_path, name, header, cells):
    lines = E6.read_text().splitlines()[:5]
    body = ["\t".join(header)] + ["\t".join(c) for c in cells]
    f = tmp_path / name
    f.write_text("\n".join(lines + body) + "\n")
    return f


def test_quaternion_and_euler_columns(tmp_path):
    r = read_xsens_mt(E6)
    q = r.quat[:, 0]
    pc = [f"{c:05d}" for c in r.packet_counter]
    f = _rewrite(tmp_path, "MT_x_00000001.txt", ["PacketCounter", "Quat_q0", "Quat_q1", "Quat_q2", "Quat_q3"],
                 [[p, *(repr(float(v)) for v in qq)] for p, qq in zip(pc, q)])
    assert _same(read_xsens_mt(f).quat[:, 0], q) < 1e-12
    rpy = np.degrees(as_euler(q, "ZYX"))[:, ::-1]  # Roll, Pitch, Yaw with R = Rz(yaw) Ry(pitch) Rx(roll)
    f = _rewrite(tmp_path, "MT_x_00000002.txt", ["PacketCounter", "Roll", "Pitch", "Yaw"],
                 [[p, *(repr(float(v)) for v in e)] for p, e in zip(pc, rpy)])
    assert _same(read_xsens_mt(f).quat[:, 0], q) < 1e-12


def test_lost_rows_are_gaps_and_gzip(tmp_path):
    f = edit_lines(E6, tmp_path / E6.name, {20: None, 21: None, 50: None})
    r = read_xsens_mt(gzip_copy(f, tmp_path / (E6.name + ".gz")))
    assert r.n_samples == 200 and (~r.valid).sum() == 3
    assert np.isnan(r.quat[[13, 14, 43], 0]).all()  # line 20 = counter 472 + 13
    full = read_xsens_mt(E6)
    np.testing.assert_array_equal(r.quat[r.valid[:, 0]], full.quat[r.valid[:, 0]])


def test_counter_wrap(tmp_path):
    lines = E6.read_text().splitlines()
    body = []
    for k, ln in enumerate(lines[6:]):
        c = ln.split("\t")
        c[0] = f"{(65530 + k) % 65536:05d}"
        body.append("\t".join(c))
    f = tmp_path / "MT_w_0000000A.txt"
    f.write_text("\n".join(lines[:6] + body) + "\n")
    r = read_xsens_mt(f)
    assert r.n_samples == 200 and r.valid.all() and r.packet_counter[-1] == 65530 + 199


@pytest.mark.parametrize(
    "edits, match",
    [
        ({10: "00475\t\t\t\t\t\t\t\t\t\t\t\t\t\t0.1\t4.8\t-8.5\t-0.9\t0.3\tx\t0.3\t0.8\t0.5\t0.1\t0.4\t-0.8"}, r"line 10: column 'Mat\[3\]\[1\]': expected a number, got 'x'"),
        ({11: "00476\t\t\t\t\t\t\t\t\t\t\t\t\t\t0.1\t4.8\t-8.5\t1\t0\t0\t0\t1\t0\t0\t0\t5"}, r"line 11: Mat\[1\]\[1\]..Mat\[3\]\[3\] is not a rotation matrix"),
        ({12: "00477\t\t\t\t\t\t\t\t\t\t\t\t\t\t0.1\t4.8\t-8.5\t1\t0\t0\t0\t1\t0\t0\t0\t-1"}, r"line 12: .* det = -1"),
        ({13: "00478\t\t\t\t\t"}, r"line 13: expected 26 '\\t'-separated fields as in the header, got 6 \(truncated line\?\)"),
        ({2: "// nothing"}, r"no '// Update Rate: <rate>Hz' header line"),
        ({6: "PacketCounter\tAcc_X\tAcc_Y"}, r"line 6: expected 3 .*fields|line 7: expected 3"),
    ],
)
def test_bad_input_names_file_and_line(tmp_path, edits, match):
    f = edit_lines(E6, tmp_path / E6.name, edits)
    with pytest.raises(InputError, match=match) as e:
        read_xsens_mt(f)
    assert str(f) in str(e.value)


def test_no_orientation_columns(tmp_path):
    f = _rewrite(tmp_path, "MT_n_00000003.txt", ["PacketCounter", "Acc_X", "Acc_Y", "Acc_Z"], [["00001", "1", "2", "3"]])
    with pytest.raises(InputError, match=r"MT_n_00000003.txt: line 6: no orientation columns"):
        read_xsens_mt(f)


def test_full_take_folder(shared_data):
    r = read_trial(shared_data / "opensense_walking/xsens_mt_export")
    assert r.n_samples == 2432 and r.valid.all()  # counters 472-2903, as OpenSim's .sto
    ref = read_quaternion_sto(shared_data / "opensense_walking/walking_orientations.sto")
    for j, sid in enumerate(r.sensor_ids):
        assert _same(r.quat[:, j], ref.quat[:, ref.sensor_ids.index(MAPPING[sid])]) < 1e-6
