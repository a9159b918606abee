"""Movella DOT CSV reader: real fixtures, the gyroscope unit evidence, bad input."""

import numpy as np
import pytest

from ergocap.io import InputError, read_movella_dot
from ergocap.rotations import angular_velocity_body, rotate

from .helpers import DOT60, UPPERLIMB, edit_lines, gzip_copy

TRK = next(UPPERLIMB.glob("1TRK_*.csv"))
LFEMUR = next(DOT60.glob("LFemur_*.csv"))


def test_bare_layout_fields():
    r = read_movella_dot(TRK)
    assert r.sensor_ids == ("80710194DFC4",)  # the device address in the file name
    assert r.rate_hz == 120.0  # estimated from SampleTimeFine (8333 µs steps)
    assert r.n_samples == 180 and r.valid.all()
    assert r.source["format"] == "movella_dot" and r.source["ecs"] == "ENU"
    assert r.source["files"] == [str(TRK)] and r.source["device_tag"] == ["1TRK"]
    # original counters and time stamps kept per sample
    assert r.source["packet_counter"][0, 0] == 300 and r.source["sample_time_fine"][0, 0] == 3601515491
    np.testing.assert_allclose(np.diff(r.time_s), 1 / 120)
    assert r.time_s[0] == 0
    assert r.acc.shape == r.gyr.shape == r.mag.shape == (180, 1, 3)


def test_gyro_is_deg_per_s_in_sensor_frame():
    """Evidence for the unit: ω from consecutive quaternions (rad/s, body frame) = Gyr × π/180."""
    for f in sorted(UPPERLIMB.glob("*.csv")):
        lines = [ln.split(",") for ln in f.read_text().splitlines()[2:]]
        raw = np.array([[float(c) for c in ln[:15]] for ln in lines])
        t = raw[:, 1] * 1e-6
        w = angular_velocity_body(raw[:, 2:6], np.diff(t))
        g = 0.5 * (raw[1:, 9:12] + raw[:-1, 9:12])
        scale = np.sum(w * g) / np.sum(g * g)
        if np.abs(g).max() > 60:  # moving sensors (the trunk barely moves in this window)
            assert scale == pytest.approx(np.pi / 180, rel=0.01), f.name
            assert np.corrcoef(w.ravel(), g.ravel())[0, 1] > 0.99
    # and the reader converts: its gyr matches the quaternion derivative in rad/s
    r = read_movella_dot(next(UPPERLIMB.glob("4RLA_*.csv")))
    w = angular_velocity_body(r.quat[:, 0], 1 / r.rate_hz)
    g = 0.5 * (r.gyr[1:, 0] + r.gyr[:-1, 0])
    assert np.sum(w * g) / np.sum(g * g) == pytest.approx(1.0, rel=0.01)


def test_header_layout_with_lost_packets():
    r = read_movella_dot(LFEMUR)
    assert r.sensor_ids == ("LFemur",) and r.rate_hz == 60.0  # OutputRate:,60Hz
    assert r.source["device_tag"] == ["zdt"] and r.source["sync_status"] == ["Synced"]
    pc = r.source["packet_counter"][:, 0]
    # every lost counter value is a NaN row, never an interpolated sample
    assert r.n_samples == int(np.nanmax(pc) - np.nanmin(pc) + 1)
    assert np.array_equal(np.isnan(pc), ~r.valid[:, 0])
    assert (~r.valid).sum() > 10 and len(r.gaps()) > 5
    assert r.acc is None and r.source["free_acc_ecs"].shape == (r.n_samples, 1, 3)
    assert np.isnan(r.source["free_acc_ecs"][~r.valid[:, 0]]).all()


def test_first_row_zero_acc_gyr_is_a_gap(shared_data):
    f = next((shared_data / "upperlimb_imu_optical/trials/01_N_cali").glob("3RUA_*.csv"))
    r = read_movella_dot(f)
    assert np.isnan(r.acc[0]).all() and np.isnan(r.gyr[0]).all()
    assert r.valid[0].all() and np.isfinite(r.mag[0]).all()  # quaternion and mag are real
    assert np.isfinite(r.acc[1:]).all()


def test_gravity_up_in_enu(shared_data):
    """At rest (N-pose) rotate(q_ECS_TRF, acc) = (0, 0, +9.8): q maps TRF to a z-up ECS."""
    for f in (shared_data / "upperlimb_imu_optical/trials/01_N_cali").glob("*.csv"):
        r = read_movella_dot(f)
        g = np.nanmean(rotate(r.quat[:, 0], r.acc[:, 0]), axis=0)
        np.testing.assert_allclose(g, [0, 0, 9.81], atol=0.2)


def test_gzip_is_transparent(tmp_path):
    a = read_movella_dot(LFEMUR)
    b = read_movella_dot(gzip_copy(LFEMUR, tmp_path / (LFEMUR.name + ".gz")))
    assert b.sensor_ids == a.sensor_ids
    np.testing.assert_array_equal(a.quat, b.quat)


def test_euler_columns(tmp_path):
    """DOT exports in Euler mode: Euler_X/Y/Z = roll/pitch/yaw (deg), R = Rz(yaw) Ry(pitch) Rx(roll)."""
    from ergocap.rotations import as_euler

    r = read_movella_dot(TRK)
    e = np.degrees(as_euler(r.quat[:, 0], "ZYX"))[:, ::-1]  # roll, pitch, yaw
    lines = ["PacketCounter,SampleTimeFine,Euler_X,Euler_Y,Euler_Z"]
    lines += [f"{i},{1000 + 8333 * i},{float(x)!r},{float(y)!r},{float(z)!r}" for i, (x, y, z) in enumerate(e)]
    f = tmp_path / "S1_euler.csv"
    f.write_text("\n".join(lines) + "\n")
    q = read_movella_dot(f).quat[:, 0]
    np.testing.assert_allclose(np.abs(np.sum(q * r.quat[:, 0], axis=-1)), 1, atol=1e-12)


@pytest.mark.parametrize(
    "edits, match",
    [
        ({5: "302, 3601532158, 0.86, abc, -0.41, 0.1, 1, 2, 3, 4, 5, 6, 7, 8, 9, "}, r"line 5: column 'Quat_X': expected a number, got 'abc'"),
        ({6: "303, 3601540491, 0.86, 0.15"}, r"line 6: expected 15 ',' -separated|line 6: expected 15"),
        ({7: "304, 3601548824, 2, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, "}, r"Quat_W..Quat_Z: line 7: quaternion norm 2"),
        ({2: "PacketCounter,SampleTimeFine,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z,Mag_X,Mag_Y,Mag_Z,Foo,Bar,Baz,Qux,"}, r"line 2: no orientation columns"),
        ({2: "PacketCounter,SampleTimeFine,Quat_W,Quat_X,Quat_Y,Foo,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z,Mag_X,Mag_Y,Mag_Z,"}, r"line 2: has Quat_W but not \['Quat_Z'\]"),
        ({8: "100, 3601557157, 0.8628, 0.1558, -0.4125, 0.2490, 1, 2, 3, 4, 5, 6, 7, 8, 9, "}, r"line 8: packet counter does not increase"),
        ({1: "hello", 2: "world"}, r"no column header line found"),
    ],
)
def test_bad_input_names_file_and_line(tmp_path, edits, match):
    f = edit_lines(TRK, tmp_path / TRK.name, edits)
    with pytest.raises(InputError, match=match) as e:
        read_movella_dot(f)
    assert str(f) in str(e.value)


def test_nan_cells_are_gaps(tmp_path):
    f = edit_lines(TRK, tmp_path / TRK.name, {10: "307, 3601573490, nan, nan, nan, nan, , , , , , , , , , "})
    r = read_movella_dot(f)
    assert not r.valid[7, 0] and r.valid[[6, 8], 0].all() and r.valid.sum() == 179
    assert np.isnan(r.acc[7]).all() and np.isnan(r.quat[7]).all()


def test_missing_file_and_empty_file(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_movella_dot(tmp_path / "nope.csv")
    f = tmp_path / "empty.csv"
    f.write_text("sep=,\nPacketCounter,SampleTimeFine,Quat_W,Quat_X,Quat_Y,Quat_Z,\n")
    with pytest.raises(InputError, match=r"empty.csv: line 2: column header but no data rows"):
        read_movella_dot(f)
