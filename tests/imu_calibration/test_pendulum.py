"""Pendulum model (thesis 1.5): Table 2 inertia by hand, ODE physics, identification, bad input, CLI."""

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from ergocap.cli.main import app
from ergocap.imu_calibration.pendulum import (
    PendulumConfig, PendulumParams, angular_acceleration, composite_pendulum, encoder_angles, load_pendulum_config,
    mechanical_energy, motion_sensitivities, normal_force, normal_force_eq7, simulate_motion, small_angle_period,
)
from ergocap.imu_calibration.pendulum_identify import identify_pendulum, read_angles_csv
from ergocap.io.recording import InputError

runner = CliRunner()


def test_table2_inertia_matches_hand_computation():
    # By hand, Table 2 with the documented stacking (rod from the pivot, cylinder's lower
    # face on the rod's end, case below it with 20 mm along the rod):
    rod = 0.102 * (0.004**2 / 4 + 0.286**2 / 3)                       # solid rod about its end
    cyl = 0.358 * (3 * 0.025**2 + 0.025**2) / 12 + 0.358 * (0.286 - 0.0125) ** 2
    case = 0.05 * (0.034**2 + 0.020**2) / 12 + 0.05 * (0.286 + 0.010) ** 2
    zg = (0.102 * 0.143 + 0.358 * 0.2735 + 0.05 * 0.296) / 0.51
    pi = composite_pendulum()
    assert pi.mass_kg == pytest.approx(0.510)
    assert pi.inertia_pivot_kgm2 == pytest.approx(rod + cyl + case, rel=1e-12)
    assert pi.inertia_pivot_kgm2 == pytest.approx(0.03402, abs=1e-5)
    assert pi.zg_m == pytest.approx(zg, rel=1e-12)
    assert pi.zg_m == pytest.approx(0.2496, abs=1e-4)
    assert pi.inertia_cm_kgm2 == pytest.approx(pi.inertia_pivot_kgm2 - 0.51 * zg**2)
    assert pi.pivot_radius_m == 0.005 and pi.imu_distance_m == pytest.approx(0.296)


def _p(**kw):
    return PendulumConfig.from_geometry().params(zg_m=0.234).with_(**kw)


def test_no_friction_conserves_energy_and_small_angle_period():
    p = _p(rho=0.0, eta_Nms=0.0)
    t = np.linspace(0, 10, 2001)
    m = simulate_motion(p, t, theta0_rad=1.2)
    e = mechanical_energy(m.theta_rad, m.omega_rad_s, p)
    assert np.ptp(e) / e[0] < 1e-8
    small = simulate_motion(p, t, theta0_rad=0.01)
    s = np.signbit(small.theta_rad)
    up = np.flatnonzero(~s[1:] & s[:-1])  # upward zero crossings
    T = np.diff(t[up]).mean()
    assert T == pytest.approx(small_angle_period(p), rel=2e-3)


def test_friction_always_dissipates_and_coulomb_decay_is_linear():
    p = _p()
    t = np.linspace(0, 20, 4001)
    m = simulate_motion(p, t)
    e = mechanical_energy(m.theta_rad, m.omega_rad_s, p)
    assert np.all(np.diff(e) <= 1e-12)  # the corrected sign: friction never drives the swing
    # Coulomb decay is nearly linear in time (faster at large amplitude, where |f_n| grows
    # with ω²); the thesis's η alone would barely damp the swing.
    c = simulate_motion(_p(eta_Nms=0.0), t)
    peaks = [np.abs(c.theta_rad[(t >= k) & (t < k + 1.2)]).max() for k in (0, 6, 12)]
    assert 1.0 < (peaks[0] - peaks[1]) / (peaks[1] - peaks[2]) < 1.3
    v = simulate_motion(_p(rho=0.0), t)
    assert np.abs(v.theta_rad[t > 18.8]).max() > 1.55


def test_normal_force_statics_and_eq7_form():
    p = _p()
    m, g, z, I = p.mass_kg, p.g_m_s2, p.zg_m, p.inertia_kgm2
    assert normal_force(0.0, 0.0, 0.0, p) == pytest.approx(m * g)  # hanging at rest: the weight
    # Released at rest from horizontal: centre of mass accelerates at z ω̇ = m g z² / I downwards.
    wd = float(angular_acceleration(math.pi / 2, 0.0, p.with_(rho=0.0, eta_Nms=0.0)))
    assert normal_force(math.pi / 2, 0.0, wd, p) == pytest.approx(m * g * (1 - m * z * z / I), rel=1e-9)
    w = 3.0
    # At the bottom (θ=0) moving at ω: weight + centripetal, Eq. 7 corrected = |g + z ω²| m.
    assert normal_force_eq7(0.0, w, p) == pytest.approx(m * (g + z * w * w))
    assert normal_force(0.0, w, 0.0, p) == pytest.approx(normal_force_eq7(0.0, w, p))


def test_full_normal_force_changes_the_motion():
    t = np.linspace(0, 10, 1001)
    a = simulate_motion(_p(), t)
    b = simulate_motion(_p(normal_force="full"), t)
    assert np.abs(a.theta_rad - b.theta_rad).max() > 0.05  # the dropped ω̇ terms of Eq. 6 matter


@pytest.mark.parametrize("force", ["eq7", "full"])
def test_motion_sensitivities_match_finite_differences(force):
    p = _p(normal_force=force)
    t = np.arange(0, 6, 0.01)
    m = motion_sensitivities(p, t, 0.503)
    for k, (field, h) in enumerate((("rho", 1e-5), ("eta_Nms", 1e-8), ("zg_m", 1e-6), (None, 1e-6))):
        def run(sign):
            if field is None:
                return motion_sensitivities(p, t, 0.503 + sign * h, rtol=1e-12, atol=1e-14)
            return motion_sensitivities(p.with_(**{field: getattr(p, field) + sign * h}), t, 0.503, rtol=1e-12, atol=1e-14)
        a, b = run(1), run(-1)
        for name in ("theta", "omega", "omega_dot"):
            fd = (getattr(a, name) - getattr(b, name)) / (2 * h)
            assert np.abs(getattr(m, "d_" + name)[:, k] - fd).max() < 1e-4 * np.abs(fd).max(), (field, name)
    held = t <= 0.503
    assert np.all(m.theta[held] == math.pi / 2) and np.all(m.d_theta[held] == 0)
    ref = simulate_motion(p, np.r_[0.503, t[~held]])
    assert np.allclose(m.theta[~held], ref.theta_rad[1:], atol=1e-7)


@pytest.fixture(scope="module")
def encoder_trace():
    p = _p()
    t = np.arange(0, 12, 0.01)
    m = simulate_motion(p, t)
    return t, encoder_angles(m.theta_rad, 4096, 1e-3, np.random.default_rng(3)), p


def test_identification_recovers_known_parameters(encoder_trace):
    t, th, p = encoder_trace
    cfg = PendulumConfig.from_geometry()  # zg first guess 249.6 mm, truth 234 mm
    r = identify_pendulum(t, th, cfg)
    assert r.zg_m == pytest.approx(p.zg_m, abs=1e-4)
    assert r.rho == pytest.approx(p.rho, rel=0.1)
    assert abs(r.rho - p.rho) < 4 * r.rho_u
    assert abs(r.eta_Nms - p.eta_Nms) < 4 * r.eta_u_Nms + 1e-5
    assert abs(r.t0_s) < 4 * r.t0_u_s  # released at the first sample; the release time is fitted
    assert r.mse_full_rad2 < 1.5e-6  # 1 mrad noise + the 1.53 mrad count
    assert r.mse_viscous_only_rad2 > r.mse_full_rad2
    C = r.covariance
    assert C.shape == (4, 4) and np.allclose(C, C.T) and np.all(np.linalg.eigvalsh(C) > 0)
    assert np.sqrt(np.diag(C))[:3] == pytest.approx([r.rho_u, r.eta_u_Nms, r.zg_u_m])


def test_identification_with_still_lead_in(encoder_trace):
    t, th, p = encoder_trace
    tt = np.concatenate([np.arange(-0.5, 0, 0.01) + 0.003, t[:500] + 0.003])
    hh = np.concatenate([np.full(50, th[0]), th[:500]])
    r = identify_pendulum(tt, hh, PendulumConfig.from_geometry())
    assert r.t0_s == pytest.approx(0.003, abs=2e-3)
    assert r.zg_m == pytest.approx(p.zg_m, abs=3e-4)


def _write(path, t, th):
    path.write_text("time_s,angle_rad\n" + "\n".join(f"{a:.4f},{b:.7f}" for a, b in zip(t, th)) + "\n")


def test_bad_input_named(tmp_path, encoder_trace):
    t, th, _ = encoder_trace
    cfg = PendulumConfig.from_geometry()
    f = tmp_path / "nan.csv"
    _write(f, t[:300], th[:300])
    lines = f.read_text().splitlines()
    lines[11] = "0.1000,nan"
    f.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"nan\.csv: line 12: column 'angle_rad' is empty or NaN"):
        read_angles_csv(f)
    hh = th.copy()
    hh[7] = np.nan
    with pytest.raises(InputError, match="sample 7: column 'angle_rad'"):
        identify_pendulum(t, hh, cfg)
    with pytest.raises(InputError, match="never swings"):
        identify_pendulum(t, np.full(t.size, math.pi / 2), cfg, where="held.csv")
    with pytest.raises(InputError, match="held.csv: trace too short"):
        identify_pendulum(t[:80], th[:80], cfg, where="held.csv")
    with pytest.raises(InputError, match="too short: 20 samples"):
        identify_pendulum(t[:20], th[:20], cfg)
    g = tmp_path / "cols.csv"
    g.write_text("time,angle\n0,1\n")
    with pytest.raises(InputError, match="cols.csv: line 1: no column 'time_s'"):
        read_angles_csv(g)
    h = tmp_path / "bad.toml"
    h.write_text("mass_kg = -1\n")
    with pytest.raises(InputError, match="bad.toml: key 'mass_kg'"):
        load_pendulum_config(h)
    h.write_text("masskg = 1\n")
    with pytest.raises(InputError, match="unknown key"):
        load_pendulum_config(h)


def test_cli_model_and_identify(tmp_path, encoder_trace):
    r = runner.invoke(app, ["pendulum", "model", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert d["used"]["inertia_kgm2"] == pytest.approx(0.03402, abs=1e-5)
    cfg = tmp_path / "p.toml"
    cfg.write_text("inertia_kgm2 = 0.034\nmass_kg = 0.51\n")
    r = runner.invoke(app, ["pendulum", "model", "--config", str(cfg), "--json"])
    assert json.loads(r.stdout)["used"]["inertia_kgm2"] == 0.034
    t, th, p = encoder_trace
    f = tmp_path / "angles.csv"
    _write(f, t[:700], th[:700])
    out = tmp_path / "id.json"
    r = runner.invoke(app, ["pendulum", "identify", str(f), "--json", str(out)])
    assert r.exit_code == 0, r.output
    d = json.loads(out.read_text())
    for k in ("rho", "eta_Nms", "zg_m", "mse_full_rad2", "mse_viscous_only_rad2"):
        assert k in d
    assert d["zg_m"] == pytest.approx(0.234, abs=3e-4)
    _write(f, t[:100], np.full(100, math.pi / 2))
    r = runner.invoke(app, ["pendulum", "identify", str(f)])
    assert r.exit_code == 2 and "never swings" in r.output
