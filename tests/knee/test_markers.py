"""Skin markers: exact placement off the bone, the scatter model's statistics, marker files."""

import numpy as np
import pytest
import trimesh

from ergocap.errors import ConfigError, InputError
from ergocap.knee.markers import SkinModel, place_markers, read_markers_csv, write_markers_csv


def test_exact_markers_sit_tissue_plus_radius_off_a_sphere():
    s = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    idx = [0, 10, 100]
    p = s.vertices[idx]
    n = p / np.linalg.norm(p, axis=1, keepdims=True)
    m = place_markers(p, n, [0.005, 0.010, 0.0], SkinModel(marker_radius_m=0.007))
    np.testing.assert_allclose(np.linalg.norm(m, axis=1), 0.03 + np.array([0.012, 0.017, 0.007]), atol=1e-12)


def test_scatter_has_the_stated_spread_along_and_across_the_normal():
    rng = np.random.default_rng(7)
    N = 20000
    p = np.zeros((N, 1, 3))
    n = np.broadcast_to(np.array([0.0, 0.0, 1.0]), (N, 1, 3))
    sk = SkinModel(marker_radius_m=0.007, tissue_sd_m=0.002, palpation_sd_m=0.004, noise_sd_m=0.0)
    m = place_markers(p, n, [0.010], sk, rng)[:, 0]
    assert m[:, 2].mean() == pytest.approx(0.017, abs=1e-4)
    assert m[:, 2].std() == pytest.approx(0.002, rel=0.03)
    assert m[:, 0].std() == pytest.approx(0.004, rel=0.03) and m[:, 1].std() == pytest.approx(0.004, rel=0.03)
    m2 = place_markers(p, n, [0.010], SkinModel(noise_sd_m=0.001), rng)[:, 0]
    np.testing.assert_allclose(m2.std(0), 0.001, rtol=0.03)
    with pytest.raises(ConfigError, match="random generator"):
        place_markers(p[:1], n[:1], [0.01], sk)
    with pytest.raises(ConfigError):
        SkinModel(noise_sd_m=-1.0)
    # What the scatter amounts to per coordinate: tissue along one axis, palpation along two.
    assert sk.equivalent_noise_sd_m() == pytest.approx(np.sqrt((0.002**2 + 2 * 0.004**2) / 3))
    assert SkinModel().equivalent_noise_sd_m(floor_m=1e-4) == 1e-4


def test_marker_csv_round_trip_and_errors(tmp_path):
    f = tmp_path / "m.csv"
    write_markers_csv(f, {"KNL": [0.0405, -0.001, 0.002], "KNM": [-0.04, 0.0, 0.01]}, "test")
    assert "x_mm" in f.read_text().splitlines()[1]
    d = read_markers_csv(f)
    np.testing.assert_allclose(d["KNL"], [0.0405, -0.001, 0.002], atol=1e-9)
    g = tmp_path / "m_m.csv"
    g.write_text("marker,x_m,y_m,z_m\nKNL,0.1,0.2,0.3\n")
    np.testing.assert_allclose(read_markers_csv(g)["KNL"], [0.1, 0.2, 0.3])
    bad = tmp_path / "bad.csv"
    bad.write_text("marker,x,y,z\nKNL,1,2,3\n")
    with pytest.raises(InputError, match="line 1"):
        read_markers_csv(bad)
    bad.write_text("marker,x_mm,y_mm,z_mm\nKNL,1,2,3\nknl,1,2,3\n")
    with pytest.raises(InputError, match="line 3: marker knl appears twice"):
        read_markers_csv(bad)
    bad.write_text("marker,x_mm,y_mm,z_mm\nKNL,1,nan,3\n")
    with pytest.raises(InputError, match="NaN"):
        read_markers_csv(bad)
    with pytest.raises(InputError, match="does not exist"):
        read_markers_csv(tmp_path / "none.csv")
