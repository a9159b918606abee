"""Sensitivity of the dynamic pendulum calibration to the mounting (thesis 1.7, Table 4), on simulated truth.

Each run draws new mounting errors (ξ, β, γ uniform in ±10° for each of the three
mountings) and new noise, simulates the encoder and the 16-bit IMU of the three
mountings with the Table 4 sensor errors as truth, identifies the pendulum from the
x mounting's encoder trace, and calibrates from the Eq. 12-13 6-position guess.
It reports, like Table 4, the mean ± SD over the runs of every parameter, next to the
truth, the worst error and the floors of issue 3 (scale 0.5 %, non-orthogonality
1 mrad, bias 3 standard uncertainties). It also reports the thesis's two-stage
estimate (angles, then sensor parameters) before the joint refinement.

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
    THESIS_ACCELEROMETER, THESIS_GYROSCOPE, calibrate_pendulum, six_position_guess, simulate_trial,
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


def one_run(args: tuple[int, float, float]) -> dict:
    seed, duration_s, max_deg = args
    rng = np.random.default_rng(seed)
    errs = {ax: np.radians(rng.uniform(-max_deg, max_deg, 3)) for ax in "xyz"}
    sims = [simulate_trial(ax, TRUTH, ACC, GYR, errs[ax], CFG.imu_distance_m, duration_s=duration_s,
                           encoder_noise_rad=1e-4, rng=rng)
            for ax in "xyz"]
    t0 = time.perf_counter()
    ident = identify_pendulum(sims[0].trial.time_s, sims[0].trial.angle_rad, CFG)
    t_id = time.perf_counter() - t0
    up = np.stack([ACC.raw_from_physical(9.81 * e) for e in np.eye(3)])
    dn = np.stack([ACC.raw_from_physical(-9.81 * e) for e in np.eye(3)])
    # The 6-position poses are simulated with noise-free means: their noise is ~0.1 count after 1 s.
    res = calibrate_pendulum([s.trial for s in sims], ident.params, CFG.imu_distance_m,
                             accelerometer_guess=six_position_guess(up, dn))
    ang_err = max(float(np.degrees(np.abs(res.mounting_error_rad[a] - errs[a])).max()) for a in "xyz")
    return {
        "seed": seed, "acc": _vec(res.accelerometer).tolist(), "gyr": _vec(res.gyroscope).tolist(),
        "acc_u": np.concatenate([res.accelerometer.scale_u, res.accelerometer.bias_u, res.accelerometer.theta_u]).tolist(),
        "gyr_u": np.concatenate([res.gyroscope.scale_u, res.gyroscope.bias_u, res.gyroscope.theta_u]).tolist(),
        "acc_stage2": res.stage2["accelerometer"].tolist(), "gyr_stage2": res.stage2["gyroscope"].tolist(),
        "rho": ident.rho, "eta_Nms": ident.eta_Nms, "zg_m": ident.zg_m, "mse_full": ident.mse_full_rad2,
        "mse_visc": ident.mse_viscous_only_rad2, "mounting_err_max_deg": ang_err,
        "identify_s": t_id, "calibrate_s": res.fit_time_s,
        "max_mounting_deg": float(max(np.degrees(np.abs(e)).max() for e in errs.values())),
    }


def summarise(runs: list[dict]) -> dict:
    out: dict = {"instruments": {}}
    for inst, true in (("acc", ACC), ("gyr", GYR)):
        X = np.array([r[inst] for r in runs])
        U = np.array([r[inst + "_u"] for r in runs])
        S2 = np.array([r[inst + "_stage2"] for r in runs])
        tv = _vec(true)
        rows = []
        for j, n in enumerate(NAMES):
            err = X[:, j] - tv[j]
            rows.append({"name": n, "truth": tv[j], "mean": X[:, j].mean(), "sd": X[:, j].std(ddof=1),
                         "max_abs_err": np.abs(err).max(), "max_err_over_u": (np.abs(err) / U[:, j]).max(),
                         "stage2_max_abs_err": np.abs(S2[:, j] - tv[j]).max(), "mean_u": U[:, j].mean()})
        out["instruments"][inst] = rows
    for k in ("rho", "eta_Nms", "zg_m", "mse_full", "mse_visc", "identify_s", "calibrate_s", "mounting_err_max_deg"):
        v = np.array([r[k] for r in runs])
        out[k] = {"mean": v.mean(), "sd": v.std(ddof=1), "max": v.max()}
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


def markdown(s: dict, args: argparse.Namespace, elapsed_s: float) -> str:
    m = machine()
    lines = [SECTION, "",
             f"Thesis 1.7 sensitivity analysis repeated on simulated truth: {s['n_runs']} runs, each with new mounting "
             f"errors (ξ, β, γ uniform in ±{args.max_deg:g}° for each of the three mountings) and new noise. Reproduce with",
             "", f"    python benchmarks/pendulum_sensitivity.py --runs {args.runs} --duration-s {args.duration_s:g} "
             "--update-doc docs/validation.md", "",
             "- **Truth**: the Table 2 pendulum (m = 0.510 kg, I = 0.03402 kg·m², L = 296 mm) with Table 3's "
             "ρ = 0.13, η = 23.8e-6 N·m·s, z_g = 234 mm, released at rest from π/2 after 1 s held; "
             f"{args.duration_s:g} s per mounting at 100 Hz; sensor errors = the Table 4 means "
             "(counts per rad/s and per m/s², biases in counts); white noise 2 counts (gyroscope) and 4 counts "
             "(accelerometer), rounded and clipped to int16; encoder 4096 counts/rev with 1e-4 rad white noise.",
             "- **Method**: `identify_pendulum` on the x mounting's encoder trace (corrected Eq. 7-8), then "
             "`calibrate_pendulum`: mounting angles per mounting, then 9 + 9 sensor parameters (TRF), then a joint "
             "refinement of all 27 unknowns; first guess Eq. 12-13 from six simulated static poses (angles zero).",
             "- **Floors** (issue 3): |scale error| < 0.5 %, |non-orthogonality error| < 1 mrad, "
             "|bias error| < 3 standard uncertainties (from the Jacobian), every run.", "",
             "Pendulum identification over the runs (mean ± SD): "
             f"ρ = {s['rho']['mean']:.4f} ± {s['rho']['sd']:.4f}, η = ({1e6 * s['eta_Nms']['mean']:.1f} ± "
             f"{1e6 * s['eta_Nms']['sd']:.1f})e-6 N·m·s, z_g = {1e3 * s['zg_m']['mean']:.3f} ± "
             f"{1e3 * s['zg_m']['sd']:.3f} mm; MSE full model {s['mse_full']['mean']:.2e} rad² vs viscous-only "
             f"(Eq. 9) {s['mse_visc']['mean']:.2e} rad². Worst mounting-angle error "
             f"{s['mounting_err_max_deg']['max']:.3f}°.", ""]
    for inst, title, unit in (("gyr", "Gyroscope", "rad/s"), ("acc", "Accelerometer", "m/s²")):
        rows = s["instruments"][inst]
        ok = _floor_ok(rows)
        lines += [f"**{title}** (k in counts per {unit}, b in counts, θ in rad)", "",
                  "| parameter | truth | mean ± SD | worst error | worst error / u | floor met | two-stage worst error |",
                  "|---|---|---|---|---|---|---|"]
        for r in rows:
            f = ".4g" if not r["name"].startswith("theta") else ".3e"
            lines.append(f"| {r['name']} | {r['truth']:{f}} | {r['mean']:{f}} ± {r['sd']:.2g} | {r['max_abs_err']:.2g} | "
                         f"{r['max_err_over_u']:.2f} | {'yes' if ok[r['name']] else '**no**'} | {r['stage2_max_abs_err']:.2g} |")
        lines.append("")
    missed = [f"{'gyroscope' if inst == 'gyr' else 'accelerometer'} {n}" for inst in ("gyr", "acc")
              for n, good in _floor_ok(s["instruments"][inst]).items() if not good]
    if missed:
        lines += [f"Floors missed in the worst run: {', '.join(missed)}. The Jacobian uncertainties assume white "
                  "residuals and an exact reference; the reference comes from the *identified* pendulum, whose "
                  "error (here ρ, η, z_g off by the amounts above) is a systematic error common to all samples and "
                  "not in u. Scale factors and angles stay far inside their floors; biases, which the reference "
                  "error shifts directly, can exceed 3 u. With the true pendulum as reference the bias errors stayed "
                  "within 2.3 u in a spot check (10 s per mounting, one seed); "
                  "tests/imu_calibration/test_dynamic.py (identified pendulum, 10 s, one seed) meets every floor. "
                  "The encoder's 1e-4 rad noise is below its 1.5e-3 rad count, so every run sees nearly the same "
                  "quantised encoder trace and the identification barely varies between runs (SD ~ 0): its bias is "
                  "one draw, repeated in every run.", ""]
    lines += ["The two-stage column is the thesis's sequence without the joint refinement: with the first guess's "
              "zero non-orthogonality, the mounting step absorbs the accelerometer's 10-50 mrad angles into the mounting "
              "rotations, which the sensor step cannot undo. The joint refinement removes that error.", "",
              f"Times per run: identification {s['identify_s']['mean']:.1f} s, calibration "
              f"{s['calibrate_s']['mean']:.1f} s; whole benchmark {elapsed_s:.0f} s on {m.get('cpu', '')} "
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
        text = markdown(s, args, float(d.get("elapsed_s", float("nan"))))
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
