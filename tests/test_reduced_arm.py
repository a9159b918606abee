"""The reduced subject-specific 7-DoF arm (thesis 3.5): Jacobian, functional axes, marker fit, artifact, real data."""

import sys
from pathlib import Path

import numpy as np
import pytest

from ergocap.kinematics.reduced_arm import (DOFS, NOMINAL_AXES, ReducedArm, _rot, build_reduced_arm,
                                            functional_axes)
from ergocap.rotations import from_matrix
from tests.ergonomics.test_assess import calibration  # noqa: F401  (the bundled arm's calibration fixture)


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def _arm(rng):
    axes = {"elbow_flexion": _unit([-0.35, -0.93, 0.1]), "elbow_pronation": _unit([-0.05, 0.04, 1.0]),
            "wrist_flexion": _unit([0.98, 0.06, 0.18]), "wrist_deviation": _unit([-0.16, 0.85, 0.5])}
    segs = {"upper_arm": np.array([0.0, 0.0, -0.28]), "forearm": np.array([0.03, 0.0, -0.26])}
    markers = {f"{s[:2].upper()}{i}": (s, rng.normal(size=3) * 0.04 + np.array([0, 0, -0.12]))
               for s in ("upper_arm", "forearm", "hand") for i in range(3)}
    C = {"elbow": _rot(_unit([1, 0.2, 0]), np.array([0.15]))[0], "wrist": _rot(_unit([0, 0, 1]), np.array([0.3]))[0]}
    return ReducedArm(axes, segs, markers, offsets=C)


def _motion(n, rng):
    t = np.linspace(0, 4, n)
    q = np.stack([0.6 + 0.5 * np.sin(t), 0.4 + 0.3 * np.cos(1.3 * t), 0.2 * np.sin(0.7 * t), 1.0 + 0.6 * np.sin(1.1 * t),
                  0.3 * np.cos(t), 0.3 * np.sin(2 * t), 0.15 * np.cos(1.7 * t)], axis=1)
    R_th = np.stack([_rot(_unit([0, 0, 1]), np.array([0.2 * np.sin(x)]))[0] for x in t])
    p_sh = np.stack([np.array([0.1, -0.2, 1.4]) + 0.01 * np.array([np.sin(x), 0, np.cos(x)]) for x in t])
    return q, R_th, p_sh


def test_analytic_jacobian_matches_finite_differences():
    rng = np.random.default_rng(0)
    arm = _arm(rng)
    q, R, p = _motion(5, rng)
    m, J = arm.jacobian(q, R, p)
    fd = np.stack([(arm.forward(q + e, R, p)[0] - arm.forward(q - e, R, p)[0]) / 2e-6 for e in np.eye(7) * 1e-6], -1)
    np.testing.assert_allclose(J, fd, atol=1e-8)
    # a joint distal to a segment does not move its markers
    assert np.all(J[:, :3, :, 3:] == 0) and np.all(J[:, 3:6, :, 5:] == 0)


def test_fit_recovers_the_angles_from_noisy_markers():
    rng = np.random.default_rng(1)
    arm = _arm(rng)
    q, R, p = _motion(200, rng)
    m = arm.forward(q, R, p)[0] + rng.normal(scale=0.002, size=(200, 9, 3))  # 2 mm marker noise
    m[50, 4] = np.nan  # a lost marker
    obs = {n: m[:, i] for i, n in enumerate(arm.markers)}
    fit = arm.fit(obs, R, p, q0=q + rng.normal(scale=0.15, size=q.shape))  # ~9° off at the start
    err = np.degrees(np.abs(fit.q - q))
    assert np.max(err) < 6.0 and np.sqrt(np.mean(err**2)) < 1.5  # markers ~4 cm from the axes, 2 mm noise
    # the noise, not more: 2 mm per coordinate is 3.46 mm in 3-D, 27 coordinates less 7 fitted: ≈ 3.0 mm
    assert np.median(fit.residual_rms_m) == pytest.approx(0.002 * np.sqrt(3 * 20 / 27), rel=0.1)
    names = fit.angles()
    assert list(names) == [f"right_{j}_{d}" for j, d in DOFS]
    # the same optimum as scipy's least_squares (finite-difference Jacobian) from the same start
    from scipy.optimize import least_squares

    for k in (0, 77, 150):
        f = lambda x, k=k: (arm.forward(x[None], R[k:k + 1], p[k:k + 1])[0][0] - m[k]).ravel()  # noqa: E731
        ref = least_squares(f, q[k] + 0.05, xtol=1e-12, ftol=1e-12)
        np.testing.assert_allclose(fit.q[k], ref.x, atol=1e-5)


def test_functional_axes_recover_hinges_fixed_in_parent_and_child():
    rng = np.random.default_rng(2)
    n = 400
    truth = {"elbow_flexion": _unit([-0.3, -0.95, 0.1]), "elbow_pronation": _unit([0.05, 0.02, 1.0]),
             "wrist_flexion": _unit([1.0, 0.1, 0.1]), "wrist_deviation": _unit([0.1, 1.0, 0.3])}
    trials = {}
    for joint, first, second in (("elbow", "elbow_flexion", "elbow_pronation"), ("wrist", "wrist_flexion", "wrist_deviation")):
        for moving in (first, second):
            t = np.linspace(0, 6 * np.pi, n)
            big = 0.8 * np.sin(t)
            small = 0.05 * np.sin(0.37 * t) + 0.3
            q1, q2 = (big, small) if moving == first else (small, big)
            R_rel = _rot(truth[first], q1) @ _rot(truth[second], q2)  # first fixed in the parent, second in the child
            R_p = np.stack([_rot(_unit(rng.normal(size=3)), np.array([0.1 * k / n]))[0] for k in range(n)])
            trials[moving] = (from_matrix(R_p), from_matrix(R_p @ R_rel))
    axes, quality = functional_axes(trials)
    for k, v in truth.items():
        assert np.degrees(np.arccos(np.clip(axes[k] @ v, -1, 1))) < 2.0, k
        assert axes[k] @ NOMINAL_AXES[k] > 0
    assert quality["elbow_axes_angle_deg"] == pytest.approx(
        np.degrees(np.arccos(abs(truth["elbow_flexion"] @ truth["elbow_pronation"]))), abs=2.0)


def test_static_trial_is_reproduced_and_the_artifact_round_trips(tmp_path):
    rng = np.random.default_rng(3)
    ref = _arm(rng)
    q, R, p = _motion(30, rng)
    q[:] = q[0]  # a static trial
    m, segR, _, centres = ref.forward(q, R, p)
    arm = build_reduced_arm({n: m[:, i] for i, n in enumerate(ref.markers)},
                            dict(zip(("upper_arm", "forearm", "hand"), segR)), centres[0], centres[1], centres[2],
                            ref.axes, {n: s for n, (s, _) in ref.markers.items()}, {"static": "synthetic"})
    fit = arm.fit({n: m[:, i] for i, n in enumerate(ref.markers)}, R, p, q0=np.zeros_like(q) + 0.1)
    assert np.max(fit.residual_rms_m) < 1e-6
    path = tmp_path / "arm.json"
    arm.save(path)
    back = ReducedArm.load(path)
    np.testing.assert_allclose(back.forward(fit.q, R, p)[0], arm.forward(fit.q, R, p)[0], atol=1e-12)
    assert back.source["static"] == "synthetic"


def test_on_the_optical_recordings(shared_data):
    """upperlimb_imu_optical: the subject's arm fitted to the 9 cluster markers of the drinking trial."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from _reduced_arm import build_subject_arm, fit_trial

    arm, used = build_subject_arm(shared_data / "upperlimb_imu_optical")
    assert used["elbow_flexion"]["trial"] == "11_elbowFlexion"  # 02's optical take holds no flexion
    assert arm.source["axes_quality"]["elbow_pronation"]["planarity"] > 0.99
    f, q_isb, _ = fit_trial(arm, shared_data / "upperlimb_imu_optical", 18, every=8)
    assert np.nanmedian(f.residual_rms_m) < 0.006      # 4.3 mm over the whole trial
    d = np.degrees(f.q - q_isb)
    for i in (0, 1):                                   # shoulder flexion and abduction follow ISB
        assert np.sqrt(np.nanmean(d[:, i] ** 2)) < 5.0
    assert np.nanstd(d[:, 3]) < 5.0                    # elbow flexion up to an offset


def test_subject_axis_torques_project_the_joint_moment():
    from types import SimpleNamespace

    from ergocap.loads.subject_axes import subject_axis_torques
    from ergocap.loads import LoadsResult
    from ergocap.rotations import from_axis_angle, rotate

    rng = np.random.default_rng(4)
    n = 20
    names = tuple(f"right_{j}_{d}_Nm" for j, ds in (("elbow", ("flexion", "abduction", "pronation")),
                                                     ("wrist", ("flexion", "deviation", "pronation"))) for d in ds)
    tq = rng.normal(size=(n, 6))
    loads = LoadsResult(np.arange(n) * 0.01, names, tq, (), np.zeros((n, 0)))
    segs = ("chest", "right_upper_arm", "right_forearm", "right_hand")
    q = np.stack([from_axis_angle(_unit(rng.normal(size=3)), rng.uniform(0, 1.5)) for _ in range(n * 4)]).reshape(n, 4, 4)
    kin = SimpleNamespace(segments=segs, q_VCS_BCS=q)
    # nominal axes: the named flexion/pronation/deviation columns come back
    out = subject_axis_torques(loads, kin, dict(NOMINAL_AXES))
    np.testing.assert_allclose(out["right_elbow_pronation_subject_Nm"], tq[:, 2], atol=1e-12)
    np.testing.assert_allclose(out["right_wrist_deviation_subject_Nm"], tq[:, 4], atol=1e-12)
    # a tilted flexion axis fixed in the upper arm: a · M, both in the lab
    a = _unit([-0.35, -0.93, 0.1])
    out = subject_axis_torques(loads, kin, dict(NOMINAL_AXES, elbow_flexion=a))
    M_fa = tq[:, 0:1] * np.array([0, -1.0, 0]) + tq[:, 1:2] * np.array([-1.0, 0, 0]) + tq[:, 2:3] * np.array([0, 0, 1.0])
    M_lab = rotate(q[:, 2], M_fa)
    a_lab = rotate(q[:, 1], np.broadcast_to(a, (n, 3)))
    np.testing.assert_allclose(out["right_elbow_flexion_subject_Nm"], np.sum(a_lab * M_lab, axis=1), atol=1e-12)


def test_cli_subject_axes_into_loads(calibration, tmp_path):
    """``ergocap subject-axes`` from the bundled IMU functional trials, then ``loads --subject-axes``."""
    from typer.testing import CliRunner

    from ergocap.cli.main import app
    from ergocap.io.table import read_table_csv

    ex = Path(__file__).resolve().parents[1] / "examples" / "upperlimb_imu_optical"
    t = ex / "trials"
    cal = calibration
    run = CliRunner().invoke
    arm = tmp_path / "arm.json"
    r = run(app, ["subject-axes", str(ex / "suit.toml"), "--calibration", str(cal),
                  "--functional", f"elbow_flexion={t / '02_eFlexCali'}", "--functional", f"elbow_pronation={t / '03_eProCali'}",
                  "--functional", f"wrist_flexion={t / '04_wFlexCali'}", "--functional", f"wrist_deviation={t / '05_wDevCali'}",
                  "-o", str(arm), "--json"])
    assert r.exit_code == 0, r.output
    a = ReducedArm.load(arm)
    assert a.source["axes_quality"]["elbow_pronation"]["planarity"] > 0.98
    import json

    js = json.loads(r.stdout)  # --json: the artifact's axes on stdout, diagnostics on stderr
    np.testing.assert_allclose(js["axes"]["elbow_pronation"], a.axes["elbow_pronation"], atol=1e-12)
    out = tmp_path / "tq.csv"
    r = run(app, ["loads", str(t / "18_drinking"), "--suit", str(ex / "suit.toml"), "--calibration", str(cal),
                  "--wrench", str(ex / "cup_wrench.csv"), "--ft-pose", str(ex / "cup_pose.toml"), "--mass-kg", "75",
                  "--subject-axes", str(arm), "-o", str(out), "--external", str(tmp_path / "ext.csv")])
    assert r.exit_code == 0, r.output
    tab = read_table_csv(out)
    ext = read_table_csv(tmp_path / "ext.csv")
    assert set(ext) == set(tab)  # the subject-axis columns have their external part too
    # The projection is linear: the external part of a subject-axis moment obeys the same
    # bound against the named external moment as the totals do (checked below).
    assert {"right_elbow_flexion_subject_Nm", "right_wrist_deviation_subject_Nm"} <= set(tab)
    ok = np.isfinite(tab["right_elbow_pronation_subject_Nm"])
    assert ok.mean() > 0.9
    # The functional pronation axis is within a few degrees of the forearm's long axis, so its
    # moment differs from the named column by at most that angle's share of the elbow moment.
    ax = a.axes["elbow_pronation"] / np.linalg.norm(a.axes["elbow_pronation"])
    tilt = np.arccos(abs(ax[2]))
    assert np.degrees(tilt) < 10.0
    d = tab["right_elbow_pronation_subject_Nm"][ok] - tab["right_elbow_pronation_Nm"][ok]
    m = np.sqrt(sum(tab[f"right_elbow_{k}_Nm"][ok] ** 2 for k in ("flexion", "abduction", "pronation")))
    # |a·M − z·M| ≤ |a − z| |M|, up to the CSV's 6 decimals on each of the two columns
    csv_eps = 2e-6
    assert np.all(np.abs(d) <= 2 * np.sin(tilt / 2) * m + csv_eps)
    ok_e = ok & np.isfinite(ext["right_elbow_pronation_subject_Nm"])
    d_e = ext["right_elbow_pronation_subject_Nm"][ok_e] - ext["right_elbow_pronation_Nm"][ok_e]
    m_e = np.sqrt(sum(ext[f"right_elbow_{k}_Nm"][ok_e] ** 2 for k in ("flexion", "abduction", "pronation")))
    assert ok_e.mean() > 0.9 and np.all(np.abs(d_e) <= 2 * np.sin(tilt / 2) * m_e + csv_eps)
    assert np.abs(ext["right_elbow_flexion_subject_Nm"][ok_e]).max() > 0.1  # the cup's weight is there
