"""Virtual markers: the set, rigid motion with their segments, TRC and C3D read back by other readers."""

from __future__ import annotations

import ezc3d
import numpy as np
import opensim as osim  # the `peer` extra: CI installs it (.ci/run)
import pytest

from ergocap.body.model import build_body_model
from ergocap.export import MARKERS, ergocap_skeleton, virtual_markers, write_c3d, write_trc
from ergocap.io import read_c3d
from ergocap.rotations import from_axis_angle, identity, rotate
from ergocap.segments import FULL_SUIT

osim.Logger.setLevelString("Error")

PLUG_IN_GAIT = {"LFHD", "RFHD", "LBHD", "RBHD", "C7", "T10", "CLAV", "STRN", "RBAK",
                *(f"{s}{m}" for s in "LR" for m in ("SHO", "UPA", "ELB", "FRM", "WRA", "WRB", "FIN",
                                                    "ASI", "PSI", "THI", "KNE", "TIB", "ANK", "HEE", "TOE"))}


def test_the_set_is_plug_in_gait_plus_eight():
    names = [m.name for m in MARKERS]
    assert len(names) == len(set(names)) == 47
    assert PLUG_IN_GAIT <= set(names) and len(PLUG_IN_GAIT) == 39
    assert set(names) - PLUG_IN_GAIT == {f"{s}{m}" for s in "LR" for m in ("ELM", "KNM", "MED", "5MT")}


def test_neutral_skeleton_is_symmetric_and_stands_on_the_floor():
    body = build_body_model(FULL_SUIT, 1.80)
    vm = virtual_markers(body, body.segments, identity((1, len(body.segments))), np.zeros(1))
    p = dict(zip(vm.names, vm.positions_m[0]))
    pairs = [n for n in vm.names if n[0] == "L" and "R" + n[1:] in p]
    assert len(pairs) == 21
    for n in pairs:
        np.testing.assert_allclose(p[n] * [1, -1, 1], p["R" + n[1:]], atol=1e-12, err_msg=n)  # mirror images
    assert min(v[2] for v in p.values()) > 0.0  # nothing below the floor
    assert 0.0 < p["LHEE"][2] < 0.05 and 1.5 < p["LFHD"][2] < 1.8  # heel near the floor, head near the stature
    assert p["LKNE"][1] > p["LKNM"][1] and p["RKNE"][1] < p["RKNM"][1]  # lateral outside the medial
    assert p["LTOE"][0] > p["LHEE"][0] and p["CLAV"][0] > p["C7"][0]  # toe ahead of heel, sternum ahead of spine


def test_markers_move_rigidly_with_their_segment(upper_limb):
    p, res = upper_limb
    vm = virtual_markers(p.body, res.segments, res.q_VCS_BCS, res.time_s)
    assert set(vm.carriers) == {"chest", "right_upper_arm", "right_forearm", "right_hand"}
    assert "RKNE" not in vm.names  # no leg IMU, no leg markers
    for seg in set(vm.carriers):
        idx = [i for i, c in enumerate(vm.carriers) if c == seg]
        if len(idx) < 2:
            continue
        P = vm.positions_m[:, idx]
        d = np.linalg.norm(P[:, :, None] - P[:, None, :], axis=-1)
        assert np.nanmax(np.abs(d - d[0])) < 1e-9, seg  # distances on one segment never change
    # An analytic case: the elbow flexed 90° carries the forearm markers about the elbow.
    body = p.body
    q = identity((1, len(body.segments)))
    k = list(body.segments).index("right_forearm")
    q[0, k] = q[0, k + 1] = from_axis_angle([0, 1.0, 0], -np.pi / 2)  # forearm and hand pitched forward
    vm0 = virtual_markers(body, body.segments, identity((1, len(body.segments))), np.zeros(1))
    vm1 = virtual_markers(body, body.segments, q, np.zeros(1))
    sk = ergocap_skeleton(body)
    elbow = sk.origins["right_forearm"] + sk.root_m
    i = vm0.names.index("RWRA")
    np.testing.assert_allclose(vm1.positions_m[0, i], elbow + rotate(q[0, k], vm0.positions_m[0, i] - elbow), atol=1e-12)
    assert vm1.positions_m[0, i, 0] > elbow[0] + 0.2  # the wrist is now in front of the elbow


def test_trc_reads_back_in_opensim(upper_limb, tmp_path):
    p, res = upper_limb
    vm = virtual_markers(p.body, res.segments, res.q_VCS_BCS[:300], res.time_s[:300])
    vm.positions_m[10, 3] = np.nan  # a gap
    path = tmp_path / "m.trc"
    write_trc(path, vm)
    t = osim.TimeSeriesTableVec3(str(path))
    assert list(t.getColumnLabels()) == list(vm.names)
    assert t.getNumRows() == 300 and t.getTableMetaDataAsString("Units") == "mm"
    assert float(t.getTableMetaDataAsString("DataRate")) == pytest.approx(vm.rate_hz, rel=1e-6)
    for f in (0, 10, 299):
        row = t.getRowAtIndex(f)
        got = np.array([[row[j].get(i) for i in range(3)] for j in range(len(vm.names))]) / 1000.0
        want = vm.positions_m[f] @ np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]]).T  # OpenSim axes: y up, z right
        np.testing.assert_allclose(got, want, atol=1e-8, equal_nan=True)
    assert np.isnan(np.array([t.getRowAtIndex(10)[3].get(0)])).all()


def test_c3d_reads_back_with_ezc3d_and_ergocap(upper_limb, tmp_path):
    p, res = upper_limb
    vm = virtual_markers(p.body, res.segments, res.q_VCS_BCS[:200], res.time_s[:200])
    vm.positions_m[5, 2] = np.nan
    path = tmp_path / "m.c3d"
    write_c3d(path, vm)
    c = ezc3d.c3d(str(path))
    assert c["parameters"]["POINT"]["LABELS"]["value"] == list(vm.names)
    assert c["parameters"]["POINT"]["UNITS"]["value"] == ["mm"]
    assert c["parameters"]["POINT"]["RATE"]["value"][0] == pytest.approx(vm.rate_hz, rel=1e-6)
    pts = c["data"]["points"]
    np.testing.assert_allclose(pts[:3, 0, 0] / 1000.0, vm.positions_m[0, 0], atol=1e-6)  # float32 in the file
    rec = read_c3d(path)
    assert rec.labels == vm.names
    np.testing.assert_allclose(rec.positions_m, vm.positions_m, atol=1e-6, equal_nan=True)
    assert np.isnan(rec.positions_m[5, 2]).all()  # the gap is an invalid point, not (0, 0, 0)
