"""Sensitivity of the dynamic pendulum calibration to the mounting (thesis 1.7, Table 4), on simulated truth.

Each run draws new mounting errors (ξ, β, γ uniform in ±10° for each of the three
mountings), new release instants (uniform within a sample interval) and new noise,
simulates a static 6-position + 3-rotation session and, for the three mountings, the
encoder (4096 counts/rev plus noise) and the 16-bit IMU with the Table 4 sensor errors
as truth. It identifies the pendulum (ρ, η, z_g, release time) from the x mounting's
encoder trace, takes the first guess from ``calibrate_static`` on the static session
(Eq. 12-13) and calibrates, propagating the identification's covariance into the
sensor parameters' uncertainties. It reports, like Table 4, the mean ± SD over the runs
of every parameter, next to the truth, the worst error, the worst error in standard
uncertainties (with and without the pendulum's part) and the floors of issue 3 (scale
0.5 %, non-orthogonality 1 mrad, bias 3 standard uncertainties). It also reports the
thesis's two-stage estimate (angles, then sensor parameters) before the joint refinement.

    python benchmarks/pendulum_sensitivity.py [--runs 20] [--duration-s 20] [--json OUT.json]
                                              [--update-doc docs/validation.md]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import machine  # noqa: E402

from ergocap.imu_calibration.dynamic import (  # noqa: E402
    THESIS_ACCELEROMETER, THESIS_GYROSCOPE, calibrate_pendulum, simulate_static_session, simulate_trial,
    static_first_guess,
)
from ergocap.imu_calibration.error_model import SensorErrorModel  # noqa: E402
from ergocap.imu_calibration.pendulum import PendulumConfig  # noqa: E402
from ergocap.imu_calibration.pendulum_identify import identify_pendulum  # noqa: E402

SECTION = "## Pendulum calibration (simulated truth)"
NAMES = ["k_x", "k_y", "k_z", "b_x", "b_y", "b_z", "theta_yz", "theta_zy", "theta_zx"]
CFG = PendulumConfig.from_geometry()
TRUTH = CFG.params(zg_m=0.234)
ACC = SensorErrorModel(**THESIS_ACCELEROMETER, unit="m/s^2", raw_unit="LSB")
GYR = SensorErrorModel(**THESIS_GYROSCOPE, unit="rad/s", raw_unit="LSB")


def _vec(m: SensorErrorModel) -> np.ndarray:
    return np.concatenate([m.scale, m.bias, m.thetas])


#: Encoder of the simulated rig: a 12-bit optical encoder (4096 counts/rev, 1.53 mrad per
#: count) and 1 mrad of white angle noise (shaft coupling and vibration), which also
#: dithers the quantisation so that the residuals are close to white.
ENCODER_CPR = 4096
ENCODER_NOISE_RAD = 1e-3


def one_run(args: tuple[int, float, float]) -> dict:
    seed, duration_s, max_deg = args
    rng = np.random.default_rng(seed)
    errs = {ax: np.radians(rng.uniform(-max_deg, max_deg, 3)) for ax in "xyz"}
    # The release falls anywhere between two samples.
    lead = {ax: 1.0 + rng.uniform(0.0, 0.01) for ax in "xyz"}
    sims = [simulate_trial(ax, TRUTH, ACC, GYR, errs[ax], CFG.imu_distance_m, duration_s=duration_s,
                           lead_in_s=lead[ax], encoder_counts_per_rev=ENCODER_CPR,
                           encoder_noise_rad=ENCODER_NOISE_RAD, rng=rng)
            for ax in "xyz"]
    t0 = time.perf_counter()
    ident = identify_pendulum(sims[0].trial.time_s, sims[0].trial.angle_rad, CFG)
    t_id = time.perf_counter() - t0
    rec, sections = simulate_static_session(ACC, GYR, rng=rng)
    ga, gg = static_first_guess(rec, sections)
    res = calibrate_pendulum([s.trial for s in sims], ident.params, CFG.imu_distance_m,
                             accelerometer_guess=ga, gyroscope_guess=gg, pendulum_cov=ident.covariance)
    ang_err = max(float(np.degrees(np.abs(res.mounting_error_rad[a] - errs[a])).max()) for a in "xyz")
    bud = res.uncertainty_budget
    ident_true = np.array([TRUTH.rho, TRUTH.eta_Nms, TRUTH.zg_m, lead["x"]])
    ident_est = np.array([ident.rho, ident.eta_Nms, ident.zg_m, ident.t0_s])
    return {
        "seed": seed, "acc": _vec(res.accelerometer).tolist(), "gyr": _vec(res.gyroscope).tolist(),
        "acc_u": np.concatenate([res.accelerometer.scale_u, res.accelerometer.bias_u, res.accelerometer.theta_u]).tolist(),
        "gyr_u": np.concatenate([res.gyroscope.scale_u, res.gyroscope.bias_u, res.gyroscope.theta_u]).tolist(),
        "acc_u_noise": bud["accelerometer"]["noise"].tolist(), "gyr_u_noise": bud["gyroscope"]["noise"].tolist(),
        "acc_u_ref": bud["accelerometer"]["reference"].tolist(), "gyr_u_ref": bud["gyroscope"]["reference"].tolist(),
        "acc_stage2": res.stage2["accelerometer"].tolist(), "gyr_stage2": res.stage2["gyroscope"].tolist(),
        "acc_guess": _vec(ga).tolist(), "gyr_guess": _vec(gg).tolist(),
        "rho": ident.rho, "eta_Nms": ident.eta_Nms, "zg_m": ident.zg_m, "mse_full": ident.mse_full_rad2,
        "mse_visc": ident.mse_viscous_only_rad2, "mounting_err_max_deg": ang_err,
        "ident_z": ((ident_est - ident_true) / np.sqrt(np.diag(ident.covariance))).tolist(),
        "ident_u": np.sqrt(np.diag(ident.covariance)).tolist(),
        "release_err_s": [res.release_s[a] - lead[a] for a in "xyz"],
        "release_z": [(res.release_s[a] - lead[a]) / res.release_u_s[a] for a in "xyz"],
        "identify_s": t_id, "calibrate_s": res.fit_time_s,
        "max_mounting_deg": float(max(np.degrees(np.abs(e)).max() for e in errs.values())),
    }


def summarise(runs: list[dict]) -> dict:
    out: dict = {"instruments": {}}
    for inst, true in (("acc", ACC), ("gyr", GYR)):
        X = np.array([r[inst] for r in runs])
        U = np.array([r[inst + "_u"] for r in runs])
        UN = np.array([r[inst + "_u_noise"] for r in runs])
        UR = np.array([r[inst + "_u_ref"] for r in runs])
        S2 = np.array([r[inst + "_stage2"] for r in runs])
        GS = np.array([r[inst + "_guess"] for r in runs])
        tv = _vec(true)
        rows = []
        for j, n in enumerate(NAMES):
            err = X[:, j] - tv[j]
            rows.append({"name": n, "truth": tv[j], "mean": X[:, j].mean(), "sd": X[:, j].std(ddof=1),
                         "max_abs_err": np.abs(err).max(), "max_err_over_u": (np.abs(err) / U[:, j]).max(),
                         "max_err_over_u_noise": (np.abs(err) / UN[:, j]).max(),
                         "rms_z": float(np.sqrt(np.mean((err / U[:, j]) ** 2))),
                         "stage2_max_abs_err": np.abs(S2[:, j] - tv[j]).max(),
                         "guess_max_abs_err": np.abs(GS[:, j] - tv[j]).max(),
                         "mean_u": U[:, j].mean(), "mean_u_noise": UN[:, j].mean(), "mean_u_ref": UR[:, j].mean()})
        out["instruments"][inst] = rows
    for k in ("rho", "eta_Nms", "zg_m", "mse_full", "mse_visc", "identify_s", "calibrate_s", "mounting_err_max_deg"):
        v = np.array([r[k] for r in runs])
        out[k] = {"mean": v.mean(), "sd": v.std(ddof=1), "max": v.max()}
    Z = np.abs(np.array([r["ident_z"] for r in runs]))
    IU = np.array([r["ident_u"] for r in runs])
    out["ident_max_abs_z"] = Z.max(0).tolist()
    out["ident_mean_u"] = IU.mean(0).tolist()
    out["release_max_abs_err_s"] = float(np.abs(np.array([r["release_err_s"] for r in runs])).max())
    out["release_max_abs_z"] = float(np.abs(np.array([r["release_z"] for r in runs])).max())
    out["n_runs"] = len(runs)
    return out


def _floor_ok(inst_rows: list[dict]) -> dict:
    ok = {}
    for r in inst_rows:
        if r["name"].startswith("k_"):
            ok[r["name"]] = r["max_abs_err"] / r["truth"] < 0.005
        elif r["name"].startswith("theta"):
            ok[r["name"]] = r["max_abs_err"] < 1e-3
        else:
            ok[r["name"]] = r["max_err_over_u"] < 3
    return ok


def markdown(s: dict, args: argparse.Namespace, elapsed_s: float, m: dict | None = None) -> str:
    m = m or machine()
    iz, iu = s["ident_max_abs_z"], s["ident_mean_u"]
    lines = [SECTION, "",
             f"Thesis 1.7 sensitivity analysis repeated on simulated truth: {s['n_runs']} runs, each with new mounting "
             f"errors (ξ, β, γ uniform in ±{args.max_deg:g}° for each of the three mountings), new release instants "
             "and new noise. Reproduce with", "",
             f"    python benchmarks/pendulum_sensitivity.py --runs {args.runs} --duration-s {args.duration_s:g} "
             "--update-doc docs/validation.md", "",
             "- **Truth**: the Table 2 pendulum (m = 0.510 kg, I = 0.03402 kg·m², L = 296 mm) with Table 3's "
             "ρ = 0.13, η = 23.8e-6 N·m·s, z_g = 234 mm, released at rest from π/2 after 1 s held (plus a uniform "
             f"0-10 ms, so the release falls between samples); {args.duration_s:g} s per mounting at 100 Hz; sensor "
             "errors = the Table 4 means (counts per rad/s and per m/s², biases in counts); white noise 2 counts "
             "(gyroscope) and 4 counts (accelerometer), rounded and clipped to int16; encoder "
             f"{ENCODER_CPR} counts/rev ({1e3 * 2 * math.pi / ENCODER_CPR:.2f} mrad per count) with "
             f"{1e3 * ENCODER_NOISE_RAD:g} mrad white noise before quantisation; a static session (six 3 s poses, "
             "three 360° turns, same noise) for the first guess.",
             "- **Method**: `identify_pendulum` on the x mounting's encoder trace (corrected Eq. 7-8; ρ, η, z_g and "
             "the release time fitted, covariance `s²(JᵀJ)⁻¹`), `calibrate_static` on the static session as the "
             "first guess (Eq. 12-13), then `calibrate_pendulum`: release time of each mounting fitted on its encoder "
             "trace, mounting angles per mounting, 9 + 9 sensor parameters (TRF), joint refinement of all 27 "
             "unknowns.",
             "- **Uncertainty** (what a user gets from real data; no truth used): `s²(JᵀJ)⁻¹` of the IMU residuals "
             "(\"noise\") plus the identified pendulum's covariance (ρ, η, z_g) and the release times' "
             "uncertainty, propagated linearly through the least-squares solution, `G Σ Gᵀ` with "
             "`G = (JᵀJ)⁻¹ Jᵀ ∂r/∂(ρ, η, z_g, t_r)` (\"reference\"); σ is their root sum of squares.",
             "- **Floors** (issue 3): |scale error| < 0.5 %, |non-orthogonality error| < 1 mrad, "
             "|bias error| < 3 σ, every run.", "",
             "Pendulum identification over the runs (mean ± SD; mean reported u; worst |error|/u): "
             f"ρ = {s['rho']['mean']:.4f} ± {s['rho']['sd']:.4f} (u {iu[0]:.4f}; {iz[0]:.2f}), "
             f"η = ({1e6 * s['eta_Nms']['mean']:.1f} ± {1e6 * s['eta_Nms']['sd']:.1f})e-6 N·m·s "
             f"(u {1e6 * iu[1]:.1f}e-6; {iz[1]:.2f}), z_g = {1e3 * s['zg_m']['mean']:.4f} ± "
             f"{1e3 * s['zg_m']['sd']:.4f} mm (u {1e3 * iu[2]:.4f}; {iz[2]:.2f}), release time u "
             f"{1e6 * iu[3]:.0f} µs ({iz[3]:.2f}); MSE full model {s['mse_full']['mean']:.2e} rad² vs viscous-only "
             f"(Eq. 9) {s['mse_visc']['mean']:.2e} rad². Release times of all mountings: worst error "
             f"{1e6 * s['release_max_abs_err_s']:.0f} µs, {s['release_max_abs_z']:.2f} u. Worst mounting-angle error "
             f"{s['mounting_err_max_deg']['max']:.3f}°.", ""]
    for inst, title, unit in (("gyr", "Gyroscope", "rad/s"), ("acc", "Accelerometer", "m/s²")):
        rows = s["instruments"][inst]
        ok = _floor_ok(rows)
        lines += [f"**{title}** (k in counts per {unit}, b in counts, θ in rad)", "",
                  "| parameter | truth | mean ± SD | worst \\|error\\| | mean σ (noise / reference) | worst \\|error\\|/σ "
                  "| RMS error/σ | floor met | worst \\|error\\|/σ_noise | first guess worst | two-stage worst |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            f = ".4g" if not r["name"].startswith("theta") else ".3e"
            lines.append(f"| {r['name']} | {r['truth']:{f}} | {r['mean']:{f}} ± {r['sd']:.2g} | {r['max_abs_err']:.2g} | "
                         f"{r['mean_u']:.2g} ({r['mean_u_noise']:.2g} / {r['mean_u_ref']:.2g}) | "
                         f"{r['max_err_over_u']:.2f} | {r['rms_z']:.2f} | {'yes' if ok[r['name']] else '**no**'} | "
                         f"{r['max_err_over_u_noise']:.2f} | {r['guess_max_abs_err']:.2g} | {r['stage2_max_abs_err']:.2g} |")
        lines.append("")
    missed = [f"{'gyroscope' if inst == 'gyr' else 'accelerometer'} {n}" for inst in ("gyr", "acc")
              for n, good in _floor_ok(s["instruments"][inst]).items() if not good]
    lines += [("Floors missed in the worst run: " + ", ".join(missed) + ".") if missed else
              "Every floor is met in every run.", ""]
    over = [f"{'gyroscope' if inst == 'gyr' else 'accelerometer'} {r['name']} ({r['max_err_over_u_noise']:.2f})"
            for inst in ("gyr", "acc") for r in s["instruments"][inst] if r["max_err_over_u_noise"] > 3]
    lines += ["The σ_noise column is the Jacobian uncertainty alone, what the calibration reported before the "
              "pendulum's covariance and the release times were propagated: the reference comes from the "
              "*identified* pendulum, whose error is common to every sample. Measured against σ_noise alone, "
              + (", ".join(over) + " exceed 3 in the worst run" if over else "no parameter exceeds 3 in the worst run")
              + "; the reference part matters most for the scale factors and the accelerometer's b_y, b_z, "
              "which the pendulum's amplitude decay (ρ, η) and period (z_g) move. An RMS error/σ near 1 means σ "
              "is neither too small nor inflated.", "",
              "The two-stage column is the thesis's sequence without the joint refinement: the mounting step absorbs "
              "part of the first guess's error into the mounting rotations, which the sensor step cannot undo. The "
              "joint refinement removes that error.", "",
              f"Times per run: identification {s['identify_s']['mean']:.1f} s, calibration "
              f"{s['calibrate_s']['mean']:.1f} s; whole benchmark {elapsed_s:.0f} s with {args.workers} workers on "
              f"{m.get('cpu', '')} "
              f"({m.get('ergocap', {}).get('commit', '') if isinstance(m.get('ergocap'), dict) else m.get('ergocap')}; "
              "times are wall-clock on a shared, loaded machine).", ""]
    return "\n".join(lines)


def update_doc(path: Path, text: str) -> None:
    doc = path.read_text() if path.exists() else "# Validation\n"
    if SECTION in doc:
        a = doc.index(SECTION)
        b = doc.find("\n## ", a + len(SECTION))
        doc = doc[:a] + text.rstrip() + "\n" + (doc[b:] if b >= 0 else "")
    else:
        doc = doc.rstrip() + "\n\n" + text.rstrip() + "\n"
    path.write_text(doc)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--duration-s", type=float, default=20.0)
    ap.add_argument("--max-deg", type=float, default=10.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--update-doc", type=Path)
    ap.add_argument("--from-json", type=Path, help="Re-render the report of an earlier --json run.")
    args = ap.parse_args()
    if args.from_json:
        d = json.loads(args.from_json.read_text())
        s = summarise(d["runs"])
        text = markdown(s, args, float(d.get("elapsed_s", float("nan"))), d.get("machine"))
        print(text)
        if args.update_doc:
            update_doc(args.update_doc, text)
        return
    t0 = time.perf_counter()
    jobs = [(1000 + i, args.duration_s, args.max_deg) for i in range(args.runs)]
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as ex:
            runs = list(ex.map(one_run, jobs))
    else:
        runs = [one_run(j) for j in jobs]
    s = summarise(runs)
    elapsed = time.perf_counter() - t0
    text = markdown(s, args, elapsed)
    print(text)
    if args.json:
        args.json.write_text(json.dumps({"summary": s, "runs": runs, "machine": machine(), "elapsed_s": elapsed}, indent=2, default=float))
    if args.update_doc:
        update_doc(args.update_doc, text)


if __name__ == "__main__":
    main()
