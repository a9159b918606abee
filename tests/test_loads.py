"""Joint loads: closed-form static arms, a compound pendulum through the batch path,
pinocchio's RNEA on the equivalent chain, F/T resampling and bad input."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ergocap.body import build_body_model
from ergocap.body.model import SEGMENTS
from ergocap.io.recording import InputError
from ergocap.kinematics.motion import KinematicsResult
from ergocap.loads import (
    FtPose, HandMount, LoadsConfig, WrenchSeries, build_loads_model, compute_loads, read_ft_pose,
    read_wrench_csv, resample_wrench, solve, write_wrench_csv,
)
from ergocap.rotations import as_matrix, from_axis_angle, from_matrix, identity, multiply, rotate

G = 9.81
ARM = ["chest", "right_upper_arm", "right_forearm", "right_hand"]
BOTH = ["chest", "right_shoulder", "right_upper_arm", "right_forearm", "right_hand",
        "left_shoulder", "left_upper_arm", "left_forearm", "left_hand"]


def _static(model, q):
    z = np.zeros(q.shape[:2] + (3,))
    return solve(model, q, z, z, z)


def _col(model, tq, name):
    return tq[..., model.names.index(name)]


def _arm_q(body, rot):
    q = identity((1, len(body.segments)))
    for k, s in enumerate(body.segments):
        if s != "chest":
            q[:, k] = rot
    return q


def _lever_sum(body, model, side="right"):
    L = body.lengths
    I = model.inertia
    return sum(I[f"{side}_{s}"].mass_kg * (-I[f"{side}_{s}"].com_m[2] + off)
               for s, off in (("upper_arm", 0.0), ("forearm", L.upper_arm), ("hand", L.upper_arm + L.forearm)))


def test_hanging_arm_has_no_moment_and_carries_its_weight():
    body = build_body_model(ARM, 1.75)
    model = build_loads_model(body, LoadsConfig(mass_kg=70))
    tq, f = _static(model, identity((1, 4)))
    assert np.allclose(tq, 0.0, atol=1e-12)
    m_arm = sum(model.inertia[s].mass_kg for s in ARM[1:])
    fz = f[0, model.force_names.index("right_shoulder_z_N")]
    assert fz == pytest.approx(m_arm * G)  # the trunk holds the arm up


@pytest.mark.parametrize("side", ["right", "left"])
def test_arm_forward_holding_a_load_closed_form(side):
    """Arm straight forward (90° flexion), 2 kg in the hand at the fingertip."""
    segs = ["chest"] + [f"{side}_{s}" for s in ("upper_arm", "forearm", "hand")]
    body = build_body_model(segs, 1.80)
    L = body.lengths
    tip = np.array([0.0, 0.0, -L.hand])
    pose = FtPose((HandMount(side, tip, np.array([1.0, 0, 0, 0]), 1.0),))
    model = build_loads_model(body, LoadsConfig(mass_kg=80), pose)
    q = _arm_q(body, from_axis_angle([0, -1, 0], np.pi / 2))
    # The load's weight in the sensor (= hand) frame: VCS -z seen from the hand (z_hand points backward).
    R_hand = as_matrix(q[0, 3])
    F_S = R_hand.T @ np.array([0.0, 0.0, -2.0 * G])
    z = np.zeros((1, 4, 3))
    tq, _ = solve(model, q, z, z, z, np.concatenate([F_S, np.zeros(3)])[None])
    reach = L.upper_arm + L.forearm + L.hand
    exp_sh = G * (_lever_sum(body, model, side) + 2.0 * reach)
    assert _col(model, tq, f"{side}_shoulder_flexion_Nm")[0] == pytest.approx(exp_sh, rel=1e-12)
    I = model.inertia
    exp_el = G * (I[f"{side}_forearm"].mass_kg * -I[f"{side}_forearm"].com_m[2]
                  + I[f"{side}_hand"].mass_kg * (L.forearm - I[f"{side}_hand"].com_m[2]) + 2.0 * (L.forearm + L.hand))
    assert _col(model, tq, f"{side}_elbow_flexion_Nm")[0] == pytest.approx(exp_el, rel=1e-12)
    for ax in ("abduction", "rotation"):
        assert abs(_col(model, tq, f"{side}_shoulder_{ax}_Nm")[0]) < 1e-12


@pytest.mark.parametrize("side", ["right", "left"])
def test_arm_abducted_is_an_abductor_moment_on_both_sides(side):
    segs = ["chest"] + [f"{side}_{s}" for s in ("upper_arm", "forearm", "hand")]
    body = build_body_model(segs, 1.75)
    model = build_loads_model(body, LoadsConfig(mass_kg=75))
    axis = [-1, 0, 0] if side == "right" else [1, 0, 0]  # abduction axis of each side
    tq, _ = _static(model, _arm_q(body, from_axis_angle(axis, np.pi / 2)))
    assert _col(model, tq, f"{side}_shoulder_abduction_Nm")[0] == pytest.approx(G * _lever_sum(body, model, side))
    assert abs(_col(model, tq, f"{side}_shoulder_flexion_Nm")[0]) < 1e-12


def test_bimanual_handle_shares_the_load():
    body = build_body_model(BOTH, 1.75)
    q = identity((1, len(BOTH)))
    W = np.array([[0.0, 0.0, -40.0, 0.0, 0.0, 0.0]])  # 40 N pulling both hands down
    half = FtPose((HandMount("right", np.zeros(3), np.array([1.0, 0, 0, 0]), 0.5),
                   HandMount("left", np.zeros(3), np.array([1.0, 0, 0, 0]), 0.5)))
    z = np.zeros((1, len(BOTH), 3))
    m0 = build_loads_model(body, LoadsConfig(mass_kg=75))
    m2 = build_loads_model(body, LoadsConfig(mass_kg=75), half)
    _, f0 = solve(m0, q, z, z, z)
    _, f2 = solve(m2, q, z, z, z, W)
    for side in ("right", "left"):
        i = m2.force_names.index(f"{side}_shoulder_z_N")
        assert f2[0, i] - f0[0, i] == pytest.approx(20.0)
        j = m2.force_names.index(f"{side}_sternoclavicular_z_N")
        assert f2[0, j] - f0[0, j] == pytest.approx(20.0)  # the massless girdle passes it on


def test_sensor_pose_moves_the_force_to_its_point():
    """A sensor 10 cm palmar of the wrist, rotated 90° about z: a sensor-x force is a hand -y... check by hand."""
    body = build_body_model(ARM, 1.75)
    r = np.array([0.0, 0.10, -0.05])
    qs = from_axis_angle([0, 0, 1], np.pi / 2)  # sensor x = hand +y
    model = build_loads_model(body, LoadsConfig(mass_kg=75), FtPose((HandMount("right", r, qs, 1.0),)))
    m0 = build_loads_model(body, LoadsConfig(mass_kg=75))
    q = identity((1, 4))
    W = np.array([[5.0, 0.0, 0.0, 0.0, 0.0, 0.3]])
    t1, _ = _static(model, q) if False else solve(model, q, *(np.zeros((1, 4, 3)),) * 3, W)
    t0, _ = _static(m0, q)
    F = np.array([0.0, 5.0, 0.0])  # in the hand BCS (= VCS in neutral)
    M = np.array([0.0, 0.0, 0.3]) + np.cross(r, F)  # about the wrist, the load on the hand
    Mw = -M  # the forearm balances it
    d = t1 - t0
    assert _col(model, d, "right_wrist_flexion_Nm")[0] == pytest.approx(Mw[0])
    assert _col(model, d, "right_wrist_deviation_Nm")[0] == pytest.approx(Mw[1])
    assert _col(model, d, "right_wrist_pronation_Nm")[0] == pytest.approx(Mw[2])


def test_table14_posture_matches_en1005_3_module():
    """The loads kernel and the EN 1005-3 lever arms agree: F_B upwards in the Table 14 posture."""
    from ergocap.ergonomics.en1005_3 import table14

    body = build_body_model(ARM, 1.72)
    L = body.lengths
    pose = FtPose((HandMount("right", np.array([0, 0, -L.hand]), np.array([1.0, 0, 0, 0]), 1.0),))
    model = build_loads_model(body, LoadsConfig(mass_kg=70), pose)
    q = identity((1, 4))
    q[:, 2:] = from_axis_angle([0, -1, 0], np.pi / 2)
    R_hand = as_matrix(q[0, 3])
    z = np.zeros((1, 4, 3))
    t1, _ = solve(model, q, z, z, z, np.concatenate([R_hand.T @ [0, 0, 50.0], np.zeros(3)])[None])
    t0, _ = solve(model, q, z, z, z, np.zeros((1, 6)))
    ref = table14(1.72)["arm_sitting_upwards"]
    for k, v in ref.items():
        assert (t1 - t0)[0, model.names.index(f"right_{k}_Nm")] == pytest.approx(v, abs=1e-9)


# ---------------------------------------------------------------- dynamic: the batch path


def _kinematics(body, t, q):
    """A KinematicsResult with segment-origin positions from orientations (root fixed)."""
    segs = body.segments
    idx = {s: i for i, s in enumerate(segs)}
    pos = np.zeros((t.size, len(segs), 3))
    for k, s in enumerate(segs):
        p = body.parents[s]
        if p is not None:
            pos[:, k] = pos[:, idx[p]] + rotate(q[:, idx[p]], body.origin_offset_m[s])
    names = tuple(SEGMENTS[s].origin_joint for s in segs)
    return KinematicsResult(t, segs, q, (), np.zeros((t.size, 0)), names, pos, np.ones((t.size, len(segs)), bool))


def test_compound_pendulum_through_the_batch_path():
    """Straight arm swinging in flexion θ(t) = 0.6 sin(2π 0.5 t): M = J θ̈ + g S sin θ."""
    body = build_body_model(ARM, 1.75)
    cfg = LoadsConfig(mass_kg=75, angular_velocity="orientation")
    rate = 120.0
    t = np.arange(0, 6, 1 / rate)
    A, w = 0.6, 2 * np.pi * 0.5
    th = A * np.sin(w * t)
    thdd = -A * w**2 * np.sin(w * t)
    q = identity((t.size, 4))
    q[:, 1:] = from_axis_angle(np.array([0, -1, 0]), th)[:, None]
    res = compute_loads(_kinematics(body, t, q), body, cfg)
    model = build_loads_model(body, cfg)
    L = body.lengths
    J = 0.0
    for s, off in (("upper_arm", 0.0), ("forearm", L.upper_arm), ("hand", L.upper_arm + L.forearm)):
        si = model.inertia[f"right_{s}"]
        d = off - si.com_m[2]
        J += si.inertia_kgm2[1, 1] + si.mass_kg * d**2
    exp = J * thdd + G * _lever_sum(body, model) * np.sin(th)
    got = res.torque("right_shoulder_flexion_Nm")
    inner = slice(30, -30)  # the filter's end effects
    assert np.max(np.abs(got[inner] - exp[inner])) < 2e-3 * np.max(np.abs(exp))
    assert np.max(np.abs(res.torque("right_shoulder_abduction_Nm"))) < 1e-5  # round-off through the filter
    assert any("orientations" in n for n in res.notes)


# ---------------------------------------------------------------- pinocchio RNEA


def _pin_chain(pin, body, model, limb):
    """A pinocchio model of one arm: chest fixed, spherical joints, the same inertia."""
    pm = pin.Model()
    parent = 0
    placement = body.origin_offset_m[limb[0]].copy()  # from the chest origin
    ids = []
    for s in limb:
        jid = pm.addJoint(parent, pin.JointModelSpherical(), pin.SE3(np.eye(3), placement), s)
        si = model.inertia[s]
        pm.appendBodyToJoint(jid, pin.Inertia(si.mass_kg, si.com_m, si.inertia_kgm2), pin.SE3.Identity())
        ids.append(jid)
        parent = jid
        kids = [c for c in limb if body.parents[c] == s]
        placement = body.origin_offset_m[kids[0]].copy() if kids else None
    pm.gravity = pin.Motion(np.array([0, 0, -G]), np.zeros(3))
    return pm, ids


@pytest.mark.parametrize("side", ["right", "left"])
def test_agrees_with_pinocchio_rnea(side):
    pin = pytest.importorskip("pinocchio", reason="pinocchio not installed (pip install pin, or the [dev] extra)")
    segs = ["chest", f"{side}_shoulder", f"{side}_upper_arm", f"{side}_forearm", f"{side}_hand"]
    body = build_body_model(segs, 1.78)
    rng = np.random.default_rng(7 if side == "right" else 8)
    r_s = np.array([0.01, 0.03, -0.09])
    q_s = from_axis_angle(rng.normal(size=3), 0.7)
    model = build_loads_model(body, LoadsConfig(mass_kg=70, inertia_model="deleva_male"),
                              FtPose((HandMount(side, r_s, q_s, 1.0),)))
    # Give the (massless in the tables) shoulder girdle a mass so that its row is exercised too.
    lb = model.limbs[0]
    mass = lb.mass.copy()
    mass[3] = 0.8
    com = lb.com.copy()
    com[3] = body.origin_offset_m[f"{side}_upper_arm"] * 0.5
    inertia = lb.inertia.copy()
    inertia[3] = np.diag([1e-3, 2e-3, 1.5e-3])
    model = dataclasses.replace(model, limbs=(dataclasses.replace(lb, mass=mass, com=com, inertia=inertia),))
    for k, s in enumerate(lb.segs):
        model.inertia[s] = dataclasses.replace(model.inertia[s], mass_kg=mass[k], com_m=com[k], inertia_kgm2=inertia[k])
    chain = [f"{side}_shoulder", f"{side}_upper_arm", f"{side}_forearm", f"{side}_hand"]
    pm, ids = _pin_chain(pin, body, model, chain)
    data = pm.createData()
    n = 5
    qv = identity((n, len(segs)))
    om = np.zeros((n, len(segs), 3))
    al = np.zeros((n, len(segs), 3))
    ac = np.zeros((n, len(segs), 3))
    W = rng.normal(size=(n, 6)) * np.array([20, 20, 20, 2, 2, 2])
    ref = []
    for f in range(n):
        qc = rng.normal(size=(4, 4))
        qc /= np.linalg.norm(qc, axis=1, keepdims=True)
        qpin = np.concatenate([np.r_[c[1:], c[0]] for c in qc])  # pinocchio: x, y, z, w
        v = rng.normal(size=12)
        a = rng.normal(size=12) * 3
        pin.forwardKinematics(pm, data, qpin, v, a)
        fext = [pin.Force.Zero() for _ in range(pm.njoints)]
        Rh = data.oMi[ids[-1]].rotation
        Rs = as_matrix(q_s)
        Fh, Mh = Rs @ W[f, :3], Rs @ W[f, 3:]  # the load on the hand, hand frame, about the sensor origin
        fext[ids[-1]] = pin.Force(Fh, Mh + np.cross(r_s, Fh))
        ref.append(pin.rnea(pm, data, qpin, v, a, fext).copy())
        for k, s in enumerate(chain):
            j = ids[k]
            kk = segs.index(s)
            R = data.oMi[j].rotation
            qv[f, kk] = from_matrix(R)
            vel, acc = data.v[j], data.a[j]
            om[f, kk] = vel.angular
            al[f, kk] = acc.angular
            c = model.inertia[s].com_m
            v_c = vel.linear + np.cross(vel.angular, c)
            a_c = acc.linear + np.cross(acc.angular, c) + np.cross(vel.angular, v_c)  # classical, at the CoM
            ac[f, kk] = R @ a_c
        assert np.allclose(Rh, as_matrix(qv[f, segs.index(f"{side}_hand")]))
    tq, _ = solve(model, qv, om, al, ac, W)
    ref = np.array(ref)  # (n, 12): per joint, the moment on the child in the child frame
    for k, s in enumerate(chain):
        joint = {"shoulder": "sternoclavicular", "upper_arm": "shoulder", "forearm": "elbow", "hand": "wrist"}[s.split("_", 1)[1]]
        cols = [i for i, nm in enumerate(model.names) if nm.startswith(f"{side}_{joint}_")]
        axes = lb.axes[lb.segs.index(s)]  # lb.segs runs hand → shoulder
        M_bcs = tq[:, cols] @ axes  # named components back to BCS x, y, z
        err = np.max(np.abs(M_bcs - ref[:, 3 * k:3 * k + 3]))
        print(f"pinocchio {side} {s}: max |diff| {err:.2e} N·m")
        assert err < 1e-6


# ---------------------------------------------------------------- F/T input


def test_wrench_at_another_rate_with_a_gap_is_resampled_with_nan(tmp_path):
    t = np.arange(0, 2.0001, 0.01)  # 100 Hz
    w = np.tile([1.0, 2.0, 3.0, 0.1, 0.2, 0.3], (t.size, 1)) * t[:, None]
    keep = (t < 0.8) | (t > 1.0)  # a 0.2 s hole in the file
    w[(t > 1.3) & (t < 1.35)] = np.nan  # empty cells
    p = tmp_path / "ft.csv"
    write_wrench_csv(p, t[keep], w[keep])
    ws = read_wrench_csv(p)
    tk = np.arange(0, 2.5, 1 / 120)  # 120 Hz and longer than the wrench
    rs = resample_wrench(ws, tk)
    ok = np.isfinite(rs.wrench).all(axis=1)
    assert not ok[(tk > 0.8) & (tk < 1.0)].any()
    assert not ok[(tk > 1.31) & (tk < 1.34)].any()
    assert not ok[tk > 2.0 + 1e-9].any()
    good = ok & (tk < 0.75)
    assert np.allclose(rs.wrench[good], np.array([1, 2, 3, 0.1, 0.2, 0.3]) * tk[good, None], atol=1e-6)
    assert "100 Hz" in rs.note and "120 Hz" in rs.note and "no wrench" in rs.note


@pytest.mark.parametrize("text, match", [
    ("time_s,fx_N,fy_N,fz_N,tx_Nm,ty_Nm\n0,1,2,3,4,5\n", r"line 1.*missing \['tz_Nm'\]"),
    ("time_s,fx_N,fy_N,fz_N,tx_Nm,ty_Nm,tz_Nm,fx_lbf\n0,1,2,3,4,5,6,7\n0.1,1,2,3,4,5,6,7\n", r"unknown columns \['fx_lbf'\]"),
    ("time_s,fx_N,fy_N,fz_N,tx_Nm,ty_Nm,tz_Nm\n0,1,2,3,4,5,6\n0.1,1,x,3,4,5,6\n", r"line 3, column 'fy_N': 'x' is not a number"),
    ("time_s,fx_N,fy_N,fz_N,tx_Nm,ty_Nm,tz_Nm\n0,1,2,3,4,5,6\n0,1,2,3,4,5,6\n", r"line 3, column 'time_s'.*increase"),
    ("time_s,fx_N,fy_N,fz_N,tx_Nm,ty_Nm,tz_Nm\n0,1,2,3,4,5,6\n0.1,1,2,3\n", r"line 3: 4 cells, expected 7"),
])
def test_bad_wrench_files_name_line_and_field(tmp_path, text, match):
    p = tmp_path / "ft.csv"
    p.write_text(text)
    with pytest.raises(InputError, match=match):
        read_wrench_csv(p)


@pytest.mark.parametrize("text, match", [
    ('measures = "load_on_hand"\n[hands.right]\nshare = 0.5\n', r"shares sum to 0.5"),
    ('[hands.right]\nshare = 0.5\n[hands.left]\n', r"hands.left.share: missing"),
    ('[hands.right]\nposition_m = [0, 0, -8]\n', r"position_m.*under 0.5 m"),
    ('[hands.right]\nq_hand_sensor = [1, 1, 0, 0]\n', r"q_hand_sensor: norm 1.414"),
    ('[hands.right]\nshare = 1\nrotation = 3\n', r"hands.right: unknown keys \['rotation'\]"),
    ('[hands.middle]\n', r"hands.middle: unknown hand"),
    ('measures = "push"\n[hands.right]\n', r"measures = 'push'"),
    ('[hands.right\n', r"line 1"),
])
def test_bad_pose_files(tmp_path, text, match):
    p = tmp_path / "pose.toml"
    p.write_text(text)
    with pytest.raises(InputError, match=match):
        read_ft_pose(p)


def test_pose_for_an_absent_hand_is_refused(tmp_path):
    p = tmp_path / "pose.toml"
    p.write_text("[hands.left]\nshare = 1.0\n")
    body = build_body_model(ARM, 1.75)
    with pytest.raises(InputError, match="hands.left: that arm is not in the body"):
        build_loads_model(body, LoadsConfig(), read_ft_pose(p))


def test_body_without_an_arm_is_refused():
    with pytest.raises(InputError, match="hand, forearm and upper-arm"):
        build_loads_model(build_body_model(["pelvis", "chest", "head"], 1.75), LoadsConfig())


def test_loads_benchmark_smoke(tmp_path, capsys):
    import json
    import sys
    from pathlib import Path

    bench = Path(__file__).resolve().parents[1] / "benchmarks"
    sys.path.insert(0, str(bench))
    import loads_throughput

    doc = tmp_path / "perf.md"
    doc.write_text("# Performance\n\n## Other\n\ntext\n")
    assert loads_throughput.main(["--frames", "3000", "--naive-frames", "50", "--repeat", "1", "--update-doc", str(doc)]) == 0
    r = json.loads([ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("{")][-1])
    assert r["moments"] == 24 and r["max_abs_diff_naive_vs_batch_Nm"] < 1e-9
    text = doc.read_text()
    assert "## Other\n\ntext" in text and text.count("## Joint loads") == 1
    loads_throughput.update_doc(doc, loads_throughput.doc_section(r))
    assert doc.read_text().count("## Joint loads") == 1
