"""``ergocap knee`` commands end to end, and their one-line errors."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from ergocap.cli.main import app

runner = CliRunner()


def _run(*args):
    return runner.invoke(app, [str(a) for a in args])


def test_errors_are_one_line_with_the_class_exit_code(tmp_path):
    r = _run("knee", "frames", tmp_path / "none.ply", "--bone", "femur")
    assert r.exit_code == 2 and "does not exist" in r.output and "Traceback" not in r.output
    r = _run("knee", "predict", "--model", tmp_path / "m.npz", "-o", tmp_path / "o")
    assert r.exit_code == 2 and "exactly one of --markers" in r.output  # UsageError
    r = _run("knee", "train", tmp_path, "-o", tmp_path / "m.npz")
    assert r.exit_code == 2 and "no <subject>_Femur.ply" in r.output


def test_frames_of_a_synthetic_femur_in_mm(tmp_path):
    from ergocap.knee.mesh_io import write_mesh

    from .primitives import synthetic_femur

    b = synthetic_femur("right")
    write_mesh(tmp_path / "f.ply", b.mesh.vertices, b.mesh.faces)
    up = b.proximal_hint
    ax = "+" + "xyz"[int(np.argmax(np.abs(up)))] if up[np.argmax(np.abs(up))] > 0 else "-" + "xyz"[int(np.argmax(np.abs(up)))]
    r = _run("knee", "frames", tmp_path / "f.ply", "--bone", "femur", "--up", ax, "--json")
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert d["unit"] == "mm"
    # Default slices start 40 mm up, in the spheres' caps: the origin is still the spheres' midpoint.
    np.testing.assert_allclose(d["frame"]["origin_mm"], 1e3 * 0.5 * (b.lateral_centre + b.medial_centre), atol=1e-3)
    assert d["lateral_sphere"]["radius_mm"] == pytest.approx(20.0, abs=1e-3)


@pytest.mark.shared_data
def test_loocv_command_with_its_progress_bar(ssm_dir):
    """The README's `knee loocv` (here 8 folds): its rich progress bar takes the CLI's real
    console (the lazy stand-in is no context manager: the README command failed on it)."""
    r = _run("knee", "loocv", ssm_dir, "--subjects", "S001:S008", "--json")
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert d["n_subjects"] == 8 and set(d["per_subject_mm"]) == {f"S00{i}" for i in range(1, 9)}


def test_train_predict_markers_on_ssm(ssm_dir, tmp_path):
    model = tmp_path / "knee.npz"
    r = _run("knee", "train", ssm_dir, "-o", model, "--subjects", "S001:S012")
    assert r.exit_code == 0, r.output
    assert "12 right knees" in r.stdout and "GPL" in r.output  # the licence note, on stderr
    r = _run("knee", "train", ssm_dir, "-o", tmp_path / "k2.npz", "--subjects", "S001:S012", "--json")
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert len(d["knees"]) == 12 and d["side"] == "right" and abs(sum(d["explained_ratio"]) - 1) < 1e-9
    out = tmp_path / "pred"
    r = _run("knee", "predict", "--model", model, "--from-mesh", ssm_dir / "S070_Femur.ply", ssm_dir / "S070_Tibia.ply",
             "-o", out, "--json")
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert d["vertex_rms_vs_input_mm"]["femur"] < 4.0 and d["predict_ms"] < 50
    import trimesh

    fem = trimesh.load(out / "femur.ply", process=False)
    ref = trimesh.load(ssm_dir / "S070_Femur.ply", process=False)
    assert fem.vertices.shape == ref.vertices.shape and np.array_equal(fem.faces, ref.faces)  # training order, mm
    assert np.sqrt(np.mean(np.sum((fem.vertices - ref.vertices) ** 2, 1))) == pytest.approx(
        d["vertex_rms_vs_input_mm"]["femur"], rel=1e-3)
    mk = tmp_path / "m.csv"
    r = _run("knee", "markers", "--model", model, ssm_dir / "S070_Femur.ply", ssm_dir / "S070_Tibia.ply", "-o", mk,
             "--json")
    assert r.exit_code == 0, r.output
    # --json gives the markers the CSV holds (metres in JSON, written to 0.1 µm in the CSV).
    js = json.loads(r.stdout)["markers_m"]
    rows = [ln.split(",") for ln in mk.read_text().splitlines() if ln and not ln.startswith("#")]
    unit = 1e-3 if rows[0][1].endswith("_mm") else 1.0
    csv_m = {row[0]: np.array([float(v) for v in row[1:4]]) * unit for row in rows[1:]}
    assert set(js) == set(csv_m) and len(js) >= 4
    for name, xyz in csv_m.items():
        np.testing.assert_allclose(js[name], xyz, atol=1e-6)
    # The same markers through a CSV (written to 0.1 µm), with the noise --from-mesh assumes.
    r = _run("knee", "predict", "--model", model, "--markers", mk, "-o", tmp_path / "p2", "--noise-mm", 0.1, "--json")
    assert r.exit_code == 0, r.output
    fem2 = trimesh.load(tmp_path / "p2" / "femur.ply", process=False)
    np.testing.assert_allclose(fem2.vertices, fem.vertices, atol=1e-3)
    bad = tmp_path / "bad.csv"
    bad.write_text(mk.read_text().replace("TCM", "XYZ"))
    r = _run("knee", "predict", "--model", model, "--markers", bad, "-o", tmp_path / "p3")
    assert r.exit_code == 4 and "missing TCM" in r.output
    # A femur given as the tibia (another topology): refused, one line.
    r = _run("knee", "predict", "--model", model, "--from-mesh", ssm_dir / "S070_Femur.ply", ssm_dir / "S070_Femur.ply",
             "-o", tmp_path / "p4")
    assert r.exit_code == 4 and "another connectivity than the model's tibia" in r.output
    r = _run("knee", "frames", ssm_dir / "S001_Tibia.ply", "--bone", "tibia", "--femur", ssm_dir / "S001_Femur.ply", "--json")
    assert r.exit_code == 0 and json.loads(r.stdout)["origin_from"] == "femur"


@pytest.mark.shared_data
def test_misalignment_command_on_the_full_legs(full_dir):
    r = _run("knee", "misalignment", full_dir, "--json")
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert [x["leg"] for x in d["legs"]] == ["ICL_MRI_r", "JIA_MRI_l", "JIA_MRI_r"]
    assert all(x["lateral_malleolus_from"] == "fibula" for x in d["legs"])
    assert 25 < d["mean"]["tibia"]["angle_deg"] < 50 and len(d["mean"]["femur"]["p_AUTO_STD_mm"]) == 3
