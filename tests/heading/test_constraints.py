"""Joint constraints as heading evidence, on simulated hinge and 2-DoF chains with known truth."""

import numpy as np
import pytest

from ergocap.calibration import BodyCalibration, SegmentCalibration
from ergocap.heading import HeadingConfig, HeadingFlag as F, estimate_headings
from ergocap.heading.constraints import JointConstraints, hinge_offset, joint_constraints, perpendicular_offset, _stats
from ergocap.rotations import from_axis_angle, identity, rotate

from .sim import LEG, heading_error_deg, simulate_chain


def _calibration(sim):
    return BodyCalibration(identity(), {s: SegmentCalibration(q, "sim") for s, q in sim.q_TRF_BCS.items()})


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def test_hinge_and_perpendicular_offsets_on_exact_data():
    rng = np.random.default_rng(0)
    a = _unit(rng.normal(size=(200, 3)))
    true = np.radians(33.0)
    b = rotate(from_axis_angle([0, 0, 1.0], -true), a)  # the child's frame is turned by -33°
    d, rating, sd = hinge_offset(_stats(a, b))
    assert d == pytest.approx(true, abs=1e-9) and rating > 0.3 and sd < 1e-3
    # Perpendicular axes: b ⟂ a after the true turn.
    c = _unit(np.cross(a, rng.normal(size=(200, 3))))
    bc = rotate(from_axis_angle([0, 0, 1.0], -true), c)
    d2, _, sd2 = perpendicular_offset(_stats(a, bc), near=np.radians(20.0))
    assert d2 == pytest.approx(true, abs=1e-6) and sd2 < 1e-3
    # A vertical hinge axis carries no heading: flat cost, no rating.
    z = np.tile([0.0, 0.0, 1.0], (50, 1))
    assert hinge_offset(_stats(z, z))[1] == 0.0


def test_knee_hinge_recovers_the_shank_heading_without_magnetometer():
    sim = simulate_chain(seed=11, segments=LEG, with_mag=False, hinge=True, offsets_deg={"right_shank": 20.0})
    axes = joint_constraints(_calibration(sim), list(sim.suit.segments))
    assert [(a.joint, a.kind) for a in axes] == [("knee", "hinge")]
    cfg = HeadingConfig(method="constraints", reference="pelvis", unresolved="raw")
    res = estimate_headings(sim.recording, sim.suit, cfg, constraints=JointConstraints(axes))
    e = np.abs(heading_error_deg(res.recording.quat, sim.q_true))
    late = sim.recording.time_s > 10.0
    assert np.nanmax(e[late, 2]) < 1.0, np.nanmax(e[late, 2])  # shank brought into the thigh's frame
    assert np.nanmax(e[:, :2]) < 1e-9  # pelvis and thigh untouched (own frames taken as common)
    assert np.all(res.flags[late, 2] & F.CONSTRAINT) and np.all(res.flags[:, 1] & F.NO_EVIDENCE)
    # Without constraint evidence the shank stays in its own frame: 20° off, and says so.
    none = estimate_headings(sim.recording, sim.suit, cfg)
    assert np.nanmedian(np.abs(heading_error_deg(none.recording.quat, sim.q_true)[late, 2])) == pytest.approx(20.0, abs=0.1)
    assert any(w.sensor == "right_shank" for w in none.report.warnings)


def test_elbow_constraint_resolves_a_forearm_whose_magnetometer_is_disturbed():
    off = {"right_upper_arm": 25.0, "right_forearm": -40.0, "right_hand": 60.0}
    sim = simulate_chain(seed=12, duration_s=40.0, offsets_deg=off, two_dof=True,
                         disturb={"right_forearm": (0.0, 40.0, 60.0, 0.5)})
    axes = joint_constraints(_calibration(sim), list(sim.suit.segments))
    assert {a.joint for a in axes} == {"elbow", "wrist"}
    cfg = HeadingConfig(method="magnetometer+constraints", reference="chest", gate=0.2)
    mag_only = estimate_headings(sim.recording, sim.suit, cfg.with_(method="magnetometer"))
    assert np.all(np.isnan(mag_only.recording.quat[:, 2]))  # no trustworthy magnetometer: no forearm
    res = estimate_headings(sim.recording, sim.suit, cfg, constraints=JointConstraints(axes))
    e = np.abs(heading_error_deg(res.recording.quat, sim.q_true))
    late = sim.recording.time_s > 20.0
    assert np.nanmax(e[late, 2]) < 2.0, np.nanmax(e[late, 2])
    assert np.nanmax(e[late][:, [1, 3]]) < 1.0
    assert np.mean(res.flags[late, 2] & F.CONSTRAINT > 0) > 0.9
