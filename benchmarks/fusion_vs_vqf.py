"""IMU calibration and fusion: fit times, Ferraris vs imucal, BROAD RMSE and fusion speed vs plain vqf.

Speed: ``ergocap.fusion.fuse`` (unit checks, NaN/saturation flags, Recording output)
against ``vqf.VQF(...).updateBatch`` on the same contiguous arrays, interleaved in
the same run, median and best of ``--repeats``; overhead = ours / plain - 1.

    python benchmarks/fusion_vs_vqf.py [--repeats 15] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import SHARED, machine  # noqa: E402

from ergocap.fusion import broad_errors, fuse, read_broad  # noqa: E402
from ergocap.imu_calibration.magnetometer import calibrate_magnetometer  # noqa: E402
from ergocap.imu_calibration.session import read_sections, read_session_csv  # noqa: E402
from ergocap.imu_calibration.static import calibrate_static  # noqa: E402

BROAD = SHARED / "data" / "broad"
FERRARIS = SHARED / "data" / "imu_calibration_ferraris"


def _ferraris(repeats: int) -> dict:
    rec = read_session_csv(FERRARIS / "example_ferraris_session.csv", rate_hz=102.4)
    sec = read_sections(FERRARIS / "example_ferraris_session_list.json", rec.n_samples)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        res = calibrate_static(rec, sec, n_monte_carlo=0)
        times.append(time.perf_counter() - t)
    t = time.perf_counter()
    res_mc = calibrate_static(rec, sec)
    t_mc = time.perf_counter() - t
    t = time.perf_counter()
    res_auto = calibrate_static(rec, None, n_monte_carlo=0)
    t_auto = time.perf_counter() - t
    out = {"samples": rec.n_samples, "fit_s_median": statistics.median(times), "fit_s_with_uncertainty": t_mc,
           "fit_s_auto_sections": t_auto, "g_norm_raw": res.g_norm_raw, "g_norm_after": res.g_norm_after,
           "g_norm_after_auto": res_auto.g_norm_after, "rotation_deg_raw": res.rotation_deg_raw,
           "rotation_deg_after": res.rotation_deg_after}
    # Independent check: quaternion integration of the calibrated gyroscope over each
    # full turn must return to the start orientation (residual angle ~0).
    from ergocap.rotations import angle, from_rotvec, multiply

    sid = rec.sensor_ids[0]
    g = res.calibration.model(sid, "gyroscope")
    resid = {}
    for k in ("x_rot", "y_rot", "z_rot"):
        a, b = sec[k]
        w = g.apply(rec.gyr[a:b, 0]) / rec.rate_hz
        q = np.array([1.0, 0, 0, 0])
        for dq in from_rotvec(w):
            q = multiply(q, dq)
        resid[k] = float(np.rad2deg(angle(q)))
    out["turn_residual_deg"] = resid
    out["uncertainty_acc_scale"] = list(res_mc.calibration.model(sid, "accelerometer").scale_u)
    try:
        import imucal
        import pandas as pd

        data = pd.read_csv(FERRARIS / "example_ferraris_session.csv", index_col=0)
        sl = pd.read_json(FERRARIS / "example_ferraris_session_list.json").T
        times = []
        for _ in range(repeats):
            t = time.perf_counter()
            regions = imucal.ferraris_regions_from_section_list(data, sl)
            info = imucal.FerrarisCalibration().compute(regions, sampling_rate_hz=102.4, from_acc_unit="m/s^2",
                                                        from_gyr_unit="deg/s")
            times.append(time.perf_counter() - t)
        acc_i, gyr_i = info.calibrate(data[["acc_x", "acc_y", "acc_z"]].to_numpy(), data[["gyr_x", "gyr_y", "gyr_z"]].to_numpy(),
                                      "m/s^2", "deg/s")
        out["imucal"] = {
            "version": imucal.__version__ if hasattr(imucal, "__version__") else None,
            "fit_s_median": statistics.median(times),
            "g_norm_after": {k: float(np.linalg.norm(acc_i[a:b].mean(0))) for k, (a, b) in sec.items() if not k.endswith("rot")},
            "rotation_deg_after": {k: float(np.sum(gyr_i[a:b, i]) / 102.4) for i, k in enumerate(("x_rot", "y_rot", "z_rot"))
                                   for (a, b) in [sec[k]]},
        }
    except ImportError as e:
        out["imucal"] = {"skipped": str(e)}
    return out


def _broad(repeats: int) -> list[dict]:
    from vqf import VQF, offlineVQF

    rows = []
    for path in sorted(BROAD.glob("*.hdf5")):
        rec = read_broad(path)
        qo, mov = rec.source["opt_quat"], rec.source["movement"]
        g, a, m = (np.ascontiguousarray(x[:, 0]) for x in (rec.gyr, rec.acc, rec.mag))
        Ts = 1 / rec.rate_hz
        row = {"trial": path.stem, "samples": rec.n_samples}
        for mode, off in (("9d", False), ("9d", True), ("6d", False)):
            align = mode == "6d"
            res = fuse(rec, mode, off)
            if mode == "9d":
                qp = (offlineVQF(g, a, m, Ts, None) if off else VQF(Ts).updateBatch(g, a, m))["quat9D"]
            else:
                qp = VQF(Ts).updateBatch(g, a)["quat6D"]
            e_o = broad_errors(res.recording.quat[:, 0], qo, mov, align_heading=align)
            e_p = broad_errors(qp, qo, mov, align_heading=align)
            key = f"{mode}_{'offline' if off else 'online'}"
            row[key] = {"ours": [e_o.total_deg, e_o.heading_deg, e_o.inclination_deg], "vqf": [e_p.total_deg, e_p.heading_deg,
                        e_p.inclination_deg], "heading_offset_deg": e_o.heading_offset_deg,
                        "mag_disturbed_fraction": float(res.mag_disturbed.mean()),
                        "mag": res.magnetic_summary()[rec.sensor_ids[0]] if mode == "9d" else None}
        t = time.perf_counter()
        mres = calibrate_magnetometer(rec)
        row["mag_fit_s"] = time.perf_counter() - t
        row["mag"] = {k: v for k, v in mres.per_sensor[0].items() if k != "sensor"}
        recc = mres.calibration.apply(rec)
        e = broad_errors(fuse(recc, "9d").recording.quat[:, 0], qo, mov)
        row["9d_online_after_mag_fit"] = [e.total_deg, e.heading_deg, e.inclination_deg]
        ours, plain = [], []
        for _ in range(repeats):
            t = time.perf_counter()
            fuse(rec, "9d")
            ours.append(time.perf_counter() - t)
            t = time.perf_counter()
            VQF(Ts).updateBatch(g, a, m)
            plain.append(time.perf_counter() - t)
        row["speed"] = {"ours_sps_median": rec.n_samples / statistics.median(ours), "vqf_sps_median": rec.n_samples / statistics.median(plain),
                        "overhead_median": statistics.median(ours) / statistics.median(plain) - 1,
                        "overhead_best": min(ours) / min(plain) - 1}
        rows.append(row)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    out = {"benchmark": "fusion_vs_vqf", "machine": machine()}
    out["ferraris"] = _ferraris(args.repeats) if FERRARIS.is_dir() else {"skipped": f"{FERRARIS} not found"}
    out["broad"] = _broad(args.repeats) if BROAD.is_dir() else {"skipped": f"{BROAD} not found"}
    if isinstance(out["broad"], list) and out["broad"]:
        tot_o = sum(r["samples"] / r["speed"]["ours_sps_median"] for r in out["broad"])
        tot_p = sum(r["samples"] / r["speed"]["vqf_sps_median"] for r in out["broad"])
        out["overhead_total"] = tot_o / tot_p - 1
    line = json.dumps(out, default=float)
    if args.json:
        args.json.write_text(line + "\n")
    print(line)


if __name__ == "__main__":
    main()
