"""The knee model and the automatic frames on the 80 synthetic SSM knees (../shared/data/knee_ssm).

The SSM's frame is x lateral (these are right knees), y anterior, z proximal, and every
knee has the same vertex order: the truth for landmarks and for predicted vertices.
"""

import json

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from ergocap.errors import CalibrationError, InputError
from ergocap.knee.landmarks import femur_knee_landmarks, tibia_knee_landmarks
from ergocap.knee.loocv import Condition, evaluate_model, holdout, loocv, vertex_rms
from ergocap.knee.markers import SkinModel
from ergocap.knee.model import KneeModel, KneeModelConfig
from ergocap.knee.partial_frames import femur_partial_frame, tibia_partial_frame
from ergocap.knee.slicing import cut_mesh

pytestmark = pytest.mark.shared_data

SAMPLE = range(0, 80, 8)  # ten knees for the per-knee frame checks


def _bones(knees, i):
    return (trimesh.Trimesh(knees.vertices_m["femur"][i], knees.faces["femur"], process=False),
            trimesh.Trimesh(knees.vertices_m["tibia"][i], knees.faces["tibia"], process=False))


def test_automatic_frames_point_the_anatomical_way_on_ssm_knees(ssm_knees):
    for i in SAMPLE:
        fm, tm = _bones(ssm_knees, i)
        F = femur_partial_frame(fm, "right")
        T = tibia_partial_frame(tm, "right", femur_origin=F.frame.origin)
        for fr in (F.frame, T.frame):
            assert fr.axes[:, 0] @ [0, 1, 0] > 0.98  # anterior
            assert fr.axes[:, 1] @ [0, 0, 1] > 0.98  # proximal
            assert fr.axes[:, 2] @ [1, 0, 0] > 0.98  # lateral
        for s in (F.lateral_sphere, F.medial_sphere):
            assert 0.020 < s.radius < 0.035 and s.rms < 0.0015
        assert F.slices.valid.sum() >= 25
        # The tibial origin is O_f projected on the tibial axis: within a few mm of O_f.
        assert np.linalg.norm(T.frame.origin - F.frame.origin) < 0.02


def test_landmark_rules_per_knee_land_near_the_correspondence_of_the_template(ssm_knees, model60):
    """The rules applied on each knee find (nearly) the vertex the template's rules gave."""
    lm = {m.landmark: model60.landmark_vertex[m.name] for m in model60.markers}
    d = []
    for i in SAMPLE:
        fm, tm = _bones(ssm_knees, i)
        F = femur_partial_frame(fm, "right")
        T = tibia_partial_frame(tm, "right", femur_origin=F.frame.origin)
        g = femur_knee_landmarks(fm.vertices, F.frame, F.distal_m, F.long_axis.direction)
        g.update(tibia_knee_landmarks(tm.vertices, T.frame, T.proximal_m))
        d.append([np.linalg.norm((fm.vertices if k.endswith("epicondyle") else tm.vertices)[v]
                                 - (fm.vertices if k.endswith("epicondyle") else tm.vertices)[lm[k]]) for k, v in g.items()])
    assert np.median(d, axis=0).max() < 0.004


def test_femur_frame_after_cutting_the_segmentation_shorter(ssm_knees):
    """Where the segmentation ends moves the frame by degrees on a 100 mm femur (docs/knee.md)."""
    fm, _ = _bones(ssm_knees, 3)
    F = femur_partial_frame(fm, "right").frame
    top = fm.vertices[:, 2].max()
    for cut_m, max_deg in ((0.010, 5.0), (0.020, 9.0)):
        G = femur_partial_frame(cut_mesh(fm, [0, 0, 1], [0, 0, top - cut_m]), "right").frame
        R = G.axes.T @ F.axes
        assert np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))) < max_deg
        assert np.linalg.norm(G.origin - F.origin) < 0.005


def test_knees_outside_the_training_set_are_predicted_within_2_mm_from_markers(model60, ssm_knees, held_out):
    """The issue's floor on S061-S080, which the model never saw: median vertex RMS ≤ 2 mm."""
    conds = [Condition("exact"), Condition("noise 0.5 mm", SkinModel(noise_sd_m=0.0005)),
             Condition("noise 2 mm", SkinModel(noise_sd_m=0.002))]
    ev = evaluate_model(model60, held_out, conds, repeats=3, seed=1)
    med = {k: np.median(v.reshape(-1, 2), axis=0) for k, v in ev.items()}
    assert med["exact"].max() <= 0.002
    assert med["noise 0.5 mm"].max() <= 0.002
    assert (med["noise 2 mm"] > med["exact"]).all()  # noise costs accuracy
    # Far better than a generic model (the training mean where it stands).
    mean_f = ssm_knees.vertices_m["femur"][:60].mean(0)
    as_is = vertex_rms(mean_f, held_out.vertices_m["femur"])
    assert (ev["exact"][:, 0, 0] < as_is).all() and np.median(as_is) > 0.005


def test_the_thesis_four_markers_also_meet_the_floor_on_held_out_knees(ssm_knees, held_out):
    _, err = holdout(ssm_knees.subset(np.arange(60)), held_out, KneeModelConfig(marker_set="thesis4", noise_sd_m=0.0002))
    assert np.median(err.rms_m["exact"].reshape(-1, 2), axis=0).max() <= 0.002


def test_prediction_follows_the_markers_frame(model60, held_out):
    """Markers moved rigidly give the same knee moved the same way (the marker frame)."""
    mk = model60.markers_on(held_out.vertices_m["femur"][0], held_out.vertices_m["tibia"][0])
    R = Rotation.from_euler("xyz", [30, -50, 120], degrees=True).as_matrix()
    t = np.array([0.5, -1.2, 0.9])
    a = model60.predict(mk)
    b = model60.predict(mk @ R.T + t)
    np.testing.assert_allclose(b.femur, a.femur @ R.T + t, atol=1e-9)
    np.testing.assert_allclose(b.tibia, a.tibia @ R.T + t, atol=1e-9)


def test_model_artifact_round_trip_and_its_domain(model60, held_out, tmp_path):
    p = tmp_path / "knee.npz"
    model60.save(p)
    m = KneeModel.load(p)
    mk = model60.markers_on(held_out.vertices_m["femur"][1], held_out.vertices_m["tibia"][1])
    np.testing.assert_allclose(m.predict(mk).femur, model60.predict(mk).femur, atol=1e-8)  # float32 components
    h = json.loads(str(np.load(p)["header"]))
    assert h["format"] == "ergocap-knee-pca" and h["version"] == 1 and h["length_unit"] == "m"
    assert h["subjects"] == [f"S{i:03d}" for i in range(1, 61)]
    assert h["domain"]["bones"]["femur"]["n_vertices"] == 7313 and h["domain"]["bones"]["tibia"]["n_vertices"] == 5880
    assert [x["name"] for x in h["domain"]["markers"]] == ["KNL", "KNM", "SHPA", "SHPP", "TCL", "TCM"]
    # Refusals: millimetres passed as metres, a missing marker, the other side, another topology.
    with pytest.raises(CalibrationError, match="reference configuration"):
        m.predict(mk * 1000.0)
    with pytest.raises(CalibrationError, match="expected 6 markers"):
        m.predict(mk[:4])
    named = dict(zip(m.marker_names, mk))
    named.pop("TCM")
    with pytest.raises(CalibrationError, match="missing TCM"):
        m.marker_array(named)
    with pytest.raises(CalibrationError, match="left-side marker"):
        m.marker_array({"L" + k: v for k, v in zip(m.marker_names, mk)})
    np.testing.assert_allclose(m.marker_array({"R" + k: v for k, v in zip(m.marker_names, mk)}), mk)
    with pytest.raises(CalibrationError, match="7313 femur vertices"):
        m.markers_on(held_out.vertices_m["femur"][0][:-1], held_out.vertices_m["tibia"][0])
    # A mirrored knee (a left knee for this right-knee model) is not a rigid motion away.
    mirrored = mk * [-1, 1, 1]
    with pytest.raises(CalibrationError, match="outside the model's domain"):
        m.predict(mirrored)
    bad = tmp_path / "bad.npz"
    np.savez(bad, header=np.array(json.dumps({**h, "version": 99})))
    with pytest.raises(InputError, match="version 99"):
        KneeModel.load(bad)


def test_loocv_on_a_few_knees(ssm_knees):
    res = loocv(ssm_knees.subset(np.arange(10)), KneeModelConfig(), [Condition("exact")])
    s = res.summary()
    assert s["n_subjects"] == 10
    exact = s["conditions"]["exact"]
    # Nine training knees are few, yet the markers beat the generic mean shape by far.
    assert exact["femur"]["median_mm"] < 0.5 * s["mean_as_is"]["femur"]["median_mm"]
    assert exact["tibia"]["median_mm"] < 0.5 * s["mean_as_is"]["tibia"]["median_mm"]
    assert 1.0 < s["mean_rigid_to_truth"]["femur"]["median_mm"] < 2.5
