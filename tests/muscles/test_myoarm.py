"""MyoArm on MuJoCo: its zero pose, the coupled shoulder, the angle mapping, inverse dynamics and a hand load."""

import numpy as np
import pytest

from ergocap.kinematics import joint_angles
from ergocap.muscles import ExternalLoad, solve_frame
from ergocap.muscles.myoarm import COORDINATES, R_WORLD_BCS, MyoArm
from ergocap.rotations import from_matrix

mujoco = pytest.importorskip("mujoco")  # declared in the 'muscles' extra, which CI installs


@pytest.fixture(scope="module")
def arm():
    return MyoArm()


def _kin(arm, q):
    arm._set(np.asarray(q, float), np.zeros(7), np.zeros(7))
    mujoco.mj_kinematics(arm._m, arm._d)
    return arm._d


def _body(arm, name):
    return arm._m.body(name).id


def test_zero_pose_is_ergocaps_neutral_pose(arm):
    d = _kin(arm, np.zeros(7))
    pos = lambda b: d.xpos[_body(arm, b)]  # noqa: E731
    down, fwd, left = -R_WORLD_BCS[:, 2], R_WORLD_BCS[:, 0], R_WORLD_BCS[:, 1]
    assert np.linalg.det(R_WORLD_BCS) == pytest.approx(1.0)
    # arm hanging: elbow and wrist straight below the shoulder
    for b in ("ulna_r", "lunate_r"):
        v = pos(b) - pos("humerus_r")
        assert v @ down / np.linalg.norm(v) > 0.97
    # thumb forward of the little finger, palm (pisiform) medial of the wrist's centre
    assert (pos("firstmc_r") - pos("fifthmc_r")) @ fwd > 0.03
    assert (pos("pisiform_r") - pos("lunate_r")) @ left > 0.005
    # elbow flexion lifts the hand forward
    d = _kin(arm, [0, 0, 0, 1.0, 0, 0, 0])
    assert (pos("lunate_r") - pos("ulna_r")) @ fwd > 0.15


def test_coupled_shoulder_satisfies_the_models_equalities(arm):
    """With constraints re-enabled, MuJoCo's own equality residuals vanish at the coupled pose."""
    m = arm._m
    flags = m.opt.disableflags
    try:
        m.opt.disableflags = 0
        for q in ([0.3, 1.2, -0.4, 1.0, 0.5, 0.1, 0.2], [-0.5, 2.0, 0.7, 0.2, -0.3, 0.0, -0.4]):
            arm._set(np.array(q), np.zeros(7), np.zeros(7))
            d = arm._d
            mujoco.mj_forward(m, d)
            eq = d.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY
            assert eq.sum() == m.neq and np.max(np.abs(d.efc_pos[eq])) < 1e-12
    finally:
        m.opt.disableflags = flags


def test_phantom_bodies_are_point_masses(arm):
    # the four shoulder helpers (and the finger bones' placeholder inertias) are made point masses
    assert {"clavphant_r", "scapphant_r", "humphant_r", "humphant1_r"} <= set(arm._phantoms)
    assert not {"humerus_r", "ulna_r", "radius_r", "scapula_r", "clavicle_r"} & set(arm._phantoms)
    arm._set(np.radians([-10, 8, -20, 60, 50, 0, 0]), np.zeros(7), np.zeros(7))
    mujoco.mj_forward(arm._m, arm._d)
    M = np.zeros((arm._m.nv, arm._m.nv))
    try:
        mujoco.mj_fullM(arm._m, arm._d, M)
    except TypeError:  # MuJoCo before 3.3: mj_fullM(m, dst, qM)
        mujoco.mj_fullM(arm._m, M, arm._d.qM)
    G = arm._full(np.radians([-10, 8, -20, 60, 50, 0, 0]), np.zeros(7), np.zeros(7))[3]
    # a hanging arm turning about the vertical: far below 1 kg·m² (was 2.05 with the placeholders)
    assert (G.T @ M @ G)[0, 0] < 0.1


def test_angle_mapping_reproduces_the_shoulder_exactly(arm):
    rng = np.random.default_rng(1)
    n = 40
    ang = {"right_shoulder_flexion": rng.uniform(-0.5, 2.0, n), "right_shoulder_abduction": rng.uniform(0.2, 1.5, n),
           "right_shoulder_rotation": rng.uniform(-0.8, 0.8, n), "right_elbow_flexion": rng.uniform(0.1, 2.0, n),
           "right_elbow_pronation": rng.uniform(-0.8, 1.2, n), "right_wrist_flexion": rng.uniform(-0.6, 0.6, n),
           "right_wrist_deviation": rng.uniform(-0.3, 0.4, n)}
    coords, err = arm._pose.coordinates(ang)
    assert np.max(err["shoulder"]) < 1e-9
    d0 = _kin(arm, np.zeros(7))
    X0 = {b: d0.xmat[_body(arm, b)].reshape(3, 3).copy() for b in ("torso", "humerus_r", "radius_r", "lunate_r")}
    worst = {k: 0.0 for k in ("elbow_flexion", "elbow_pronation", "wrist_flexion", "wrist_deviation")}
    for k in range(n):
        d = _kin(arm, [coords[c][k] for c in COORDINATES])
        # a body's rotation from the zero pose, in ergocap's BCS axes: its R_VCS_BCS
        R = lambda b: R_WORLD_BCS.T @ d.xmat[_body(arm, b)].reshape(3, 3) @ X0[b].T @ R_WORLD_BCS  # noqa: E731
        sh = joint_angles(from_matrix(R("torso").T @ R("humerus_r")), "shoulder")
        for dof in ("flexion", "abduction", "rotation"):
            assert sh[dof] == pytest.approx(ang[f"right_shoulder_{dof}"][k], abs=1e-6)
        el = joint_angles(from_matrix(R("humerus_r").T @ R("radius_r")), "elbow")
        wr = joint_angles(from_matrix(R("radius_r").T @ R("lunate_r")), "wrist")
        for name, got in (("elbow_flexion", el["flexion"]), ("elbow_pronation", el["pronation"]),
                          ("wrist_flexion", wr["flexion"]), ("wrist_deviation", wr["deviation"])):
            worst[name] = max(worst[name], abs(got - ang[f"right_{name}"][k]))
    # Angle to angle on the model's own axes (elbow 3° and pronation 7° oblique; the wrist turns
    # deviation before flexion): the anatomical angles carry over to within a few degrees.
    limits = {"elbow_flexion": 7.0, "elbow_pronation": 3.0, "wrist_flexion": 3.0, "wrist_deviation": 4.0}
    for name, lim in limits.items():
        assert np.degrees(worst[name]) < lim, (name, np.degrees(worst[name]))


def test_static_inverse_dynamics_is_the_gradient_of_potential_energy(arm):
    """An oracle independent of mj_inverse: τ = ∂V/∂q for a still arm."""
    m = arm._m

    def V(q):
        d = _kin(arm, q)
        return float(np.sum(m.body_mass * 9.81 * d.xipos[:, 2]))

    z = np.zeros(7)
    for q in (np.radians([90, 45, 10, 90, 30, 10, -10]), np.radians([-11.6, 8.3, -20, 60, 50, 0, 0])):
        tau = arm.inverse_dynamics(q, z, z)
        fd = np.array([(V(q + e) - V(q - e)) / 2e-6 for e in np.eye(7) * 1e-6])
        np.testing.assert_allclose(tau, fd, atol=1e-5)
    # a trunk bent forward 30°: gravity tilted in the torso's frame (what assess passes from the chest IMU)
    g = 9.81 * np.array([0.0, np.sin(np.radians(30)), -np.cos(np.radians(30))])  # tilted 30° in the sagittal plane

    def Vg(q):
        d = _kin(arm, q)
        return float(-np.sum(m.body_mass[:, None] * g[None, :] * d.xipos))

    q = np.radians([40, 30, 0, 70, 20, 0, 0])
    fd = np.array([(Vg(q + e) - Vg(q - e)) / 2e-6 for e in np.eye(7) * 1e-6])
    np.testing.assert_allclose(arm.inverse_dynamics(q, z, z, gravity=g), fd, atol=1e-5)
    assert np.max(np.abs(fd - arm.inverse_dynamics(q, z, z))) > 0.5


def test_hand_load_adds_its_lever_moment_at_the_elbow(arm):
    q = np.radians([0, 45, 0, 90, 0, 0, 0])
    z = np.zeros(7)
    F = np.array([0.0, 0.0, -20.0])
    load = ExternalLoad(F, np.zeros(3), np.array([0.0, 0.03, -0.07]), frame="vcs")
    dtau = arm.inverse_dynamics(q, z, z, load) - arm.inverse_dynamics(q, z, z)
    d = _kin(arm, q)
    j = arm._m.joint("elbow_flexion_r").id
    R = d.xmat[arm._hand].reshape(3, 3) @ arm._R_body_hand
    p = d.xanchor[arm._wrist] + R @ load.point_m
    # the muscles must hold the moment of a downward pull about the elbow axis: minus its moment
    expected = -d.xaxis[j] @ np.cross(p - d.xanchor[j], R_WORLD_BCS @ F)
    assert dtau[3] == pytest.approx(expected, rel=1e-9)
    assert dtau[3] > 2.0  # 20 N at ~25 cm in front of the elbow


@pytest.mark.parametrize("passive", [False, True])
def test_static_posture_with_a_hand_load(arm, passive):
    """Residual ≤ 1e-3 N·m through MuJoCo's own actuator forces; activations rise with the load."""
    a2 = MyoArm(passive_muscle_forces=True) if passive else arm
    q = np.radians([0, 45, 0, 90, 0, 0, 0])
    z = np.zeros(7)
    peaks, costs = [], []
    for f in (0.0, 10.0, 20.0, 40.0):
        load = ExternalLoad(np.array([0.0, 0.0, -f]), np.zeros(3), np.array([0.0, 0.0, -0.06]), frame="vcs")
        s = solve_frame(a2.problem(q, z, z, load))
        resid = a2.muscle_moments(q, z, s.activation) + s.reserve_Nm - a2.inverse_dynamics(q, z, z, load)
        assert np.max(np.abs(resid)) < 1e-3
        assert np.max(np.abs(s.reserve_Nm)) < 1e-3
        assert np.max(np.abs(a2.muscle_moments(q, z, s.activation) - a2.inverse_dynamics(q, z, z, load))) < 1e-3
        peaks.append(s.activation.max())
        costs.append(s.activation @ s.activation)
        top = {a2.muscle_names[i] for i in np.argsort(-s.activation)[:4]}
    assert np.all(np.diff(peaks) > 0) and np.all(np.diff(costs) > 0)
    assert {"DELT2", "SUPSP"} <= top  # abduction against a load: middle deltoid and supraspinatus lead


def test_motion_from_ergocap_angles(arm, tmp_path):
    from ergocap.io.table import write_table_csv
    from ergocap.muscles import muscle_activity, read_motion

    t = np.arange(0, 3, 1 / 60)
    cols = {"time_s": t, "right_shoulder_flexion_deg": 40 + 30 * np.sin(t), "right_shoulder_abduction_deg": 20 + 0 * t,
            "right_elbow_flexion_deg": 80 + 20 * np.sin(2 * t)}
    write_table_csv(tmp_path / "a.csv", cols)
    act = muscle_activity(arm, read_motion(tmp_path / "a.csv"))
    assert np.isfinite(act.activation).all() and not act.reserve_frames().any()
    assert any("held at 0" in n for n in act.notes)
    ja = act.joint_activity()
    assert set(ja) == {"shoulder", "elbow", "wrist"} and 0 < np.mean(ja["shoulder"]) < 0.5
