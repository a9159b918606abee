"""Pendulum commands (thesis 1.5-1.7).

* ``ergocap pendulum model [--config PENDULUM.toml] [--json]`` — Table 2 mass properties.
* ``ergocap pendulum simulate OUT.csv [...]`` — encoder + 16-bit IMU trace with known truth.
* ``ergocap pendulum simulate-static OUT.csv [...]`` — a raw 6-position + 3-rotation session and its section list.
* ``ergocap pendulum identify ANGLES.csv [--config PENDULUM.toml] [--json OUT.json]``
* ``ergocap calibrate-imu pendulum X.csv Y.csv Z.csv [--static SESSION.csv [--sections SECTIONS.json]] -o CAL.json``
  — dynamic calibration, started from the 6-position calibration of the static session.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Optional

import typer

from .cmd_imu import imu_app
from ..errors import ErgocapError, InputError
from ._common import JSON_HELP, emit_json, emit_table, errors, note
from ._common import fail as _fail
from .main import app

if TYPE_CHECKING:  # annotations only: each command imports what it runs
    import numpy as np

    from ..imu_calibration.dynamic import PendulumTrial

__all__ = ["pendulum_app"]

pendulum_app = typer.Typer(no_args_is_help=True, add_completion=False,
                           help="Calibration pendulum: mass properties, simulation, identification of rho, eta, zg.")
app.add_typer(pendulum_app, name="pendulum")


@pendulum_app.command("model")
def model_cmd(
    config: Optional[Path] = typer.Option(None, "--config", metavar="PENDULUM.toml", help="Overrides of Table 2."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON to stdout instead of a table."),
) -> None:
    """Moment of inertia about the pivot and centre of mass of the Table 2 pendulum."""
    from ..imu_calibration.pendulum import load_pendulum_config

    try:
        cfg = load_pendulum_config(config)
    except ErgocapError as e:
        _fail(str(e), e.exit_code)
    geo = cfg.geometry
    d = {"derived_from_table_2": geo.to_dict() if geo is not None else None, "used": cfg.to_dict()}
    if as_json:
        typer.echo(json.dumps(d, indent=2))
        return
    rows = []
    if geo is not None:
        for p in geo.parts:
            rows.append([p.name, f"{p.mass_kg:.3f}", f"{1e3 * p.center_m:.1f}", f"{p.inertia_cm_kgm2:.4e}",
                         f"{p.inertia_pivot_kgm2:.5f}", p.formula])
        rows.append(["total (Table 2)", f"{geo.mass_kg:.3f}", f"{1e3 * geo.zg_m:.1f} (z_g)", f"{geo.inertia_cm_kgm2:.4e}",
                     f"{geo.inertia_pivot_kgm2:.5f}", ""])
    rows.append(["used", f"{cfg.mass_kg:.3f}", f"{1e3 * cfg.zg_m:.1f} (z_g)", "", f"{cfg.inertia_kgm2:.5f}",
                 f"r={1e3 * cfg.pivot_radius_m:g} mm, 1/ω0={1 / cfg.omega0_rad_s:g} s/rad, L={1e3 * cfg.imu_distance_m:.1f} mm"])
    emit_table(f"pendulum ({cfg.source})",
               ["part", "mass kg", "centre from pivot mm", "I_cm kg·m²", "I_pivot kg·m²", "formula"], rows)
    typer.echo(f"mass_kg={cfg.mass_kg:.6g} zg_m={cfg.zg_m:.6g} inertia_kgm2={cfg.inertia_kgm2:.6g}")


def _vec3(text: str, option: str) -> np.ndarray:
    import numpy as np

    try:
        v = np.array([float(x) for x in text.split(",")])
    except ValueError:
        v = np.array([])
    if v.shape != (3,):
        _fail(f"{option} {text!r}: expected three comma-separated numbers")
    return v


@pendulum_app.command("simulate")
def simulate_cmd(
    output: Path = typer.Argument(..., metavar="OUT.csv", help="time_s,angle_rad,acc_x..z,gyr_x..z (raw counts)."),
    config: Optional[Path] = typer.Option(None, "--config", metavar="PENDULUM.toml"),
    axis: str = typer.Option("x", "--axis", help="Gyroscope axis on the pendulum axis: x, y or z."),
    mounting_error_deg: str = typer.Option("0,0,0", "--mounting-error-deg", help="True xi,beta,gamma (Eq. 14), degrees."),
    rho: Optional[float] = typer.Option(None, "--rho", help="Default: the thesis value (Table 2 pendulum)."),
    eta_Nms: Optional[float] = typer.Option(None, "--eta-Nms", help="Default: the thesis value (Table 2 pendulum)."),
    zg_m: Optional[float] = typer.Option(None, "--zg-m", help="Default: the thesis value (Table 2 pendulum)."),
    duration_s: float = typer.Option(20.0, "--duration-s"),
    rate_hz: float = typer.Option(100.0, "--rate-hz"),
    lead_in_s: float = typer.Option(1.0, "--lead-in-s", help="Still time before the release."),
    encoder_cpr: int = typer.Option(4096, "--encoder-cpr", help="Encoder counts per revolution."),
    encoder_noise_rad: float = typer.Option(1e-3, "--encoder-noise-rad",
                                            help="White angle noise before quantisation (rad)."),
    seed: int = typer.Option(0, "--seed"),
    as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
) -> None:
    """Simulate one mounting: encoder angle and raw IMU with Table 4-like sensor errors; truth in OUT.truth.json."""
    import numpy as np

    from ..imu_calibration.dynamic import THESIS_ACCELEROMETER, THESIS_GYROSCOPE, simulate_trial
    from ..imu_calibration.error_model import SensorErrorModel
    from ..imu_calibration.pendulum import THESIS_ETA_NMS, THESIS_RHO, THESIS_ZG_M, load_pendulum_config

    if axis not in ("x", "y", "z"):
        _fail(f"--axis {axis!r}: expected x, y or z")
    try:
        cfg = load_pendulum_config(config)
    except ErgocapError as e:
        _fail(str(e), e.exit_code)
    err = np.radians(_vec3(mounting_error_deg, "--mounting-error-deg"))
    rho = THESIS_RHO if rho is None else rho
    eta_Nms = THESIS_ETA_NMS if eta_Nms is None else eta_Nms
    zg_m = THESIS_ZG_M if zg_m is None else zg_m
    truth = cfg.params(rho=rho, eta_Nms=eta_Nms, zg_m=zg_m)
    A = SensorErrorModel(**THESIS_ACCELEROMETER, unit="m/s^2", raw_unit="LSB")
    G = SensorErrorModel(**THESIS_GYROSCOPE, unit="rad/s", raw_unit="LSB")
    sim = simulate_trial(axis, truth, A, G, err, cfg.imu_distance_m, duration_s, rate_hz, lead_in_s,
                         cfg.initial_angle_rad, encoder_counts_per_rev=encoder_cpr, encoder_noise_rad=encoder_noise_rad,
                         rng=np.random.default_rng(seed))
    tr = sim.trial
    with errors():  # an output that is a folder or cannot be written: one line, exit 2
        output.parent.mkdir(parents=True, exist_ok=True)
        M = np.column_stack([tr.time_s, tr.angle_rad, tr.acc_raw, tr.gyr_raw])
        header = "time_s,angle_rad,acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z"
        np.savetxt(output, M, delimiter=",", header=header, comments="", fmt=["%.4f", "%.7f"] + ["%d"] * 6)
        truth_path = output.with_suffix(".truth.json")
        truth_path.write_text(json.dumps({
            "axis": axis, "release_s": lead_in_s, "rho": rho, "eta_Nms": eta_Nms, "zg_m": zg_m,
            "mounting_error_deg": np.degrees(err).tolist(), "known": cfg.to_dict(),
            "encoder_counts_per_rev": encoder_cpr, "encoder_noise_rad": encoder_noise_rad,
            "accelerometer": A.to_dict(), "gyroscope": G.to_dict(),
        }, indent=2))
    note(f"{tr.time_s.size} samples ({axis} mounting) → {output}; truth → {truth_path}")
    if as_json:
        emit_json({"output": str(output), "truth": str(truth_path), "samples": int(tr.time_s.size), "axis": axis,
                   "rate_hz": rate_hz})


@pendulum_app.command("simulate-static")
def simulate_static_cmd(
    output: Path = typer.Argument(..., metavar="OUT.csv", help="time_s,acc_x..z,gyr_x..z (raw counts)."),
    seed: int = typer.Option(0, "--seed"),
    as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
) -> None:
    """Simulate a static 6-position + 3-rotation session with the Table 4 errors; sections → OUT.sections.json."""
    import numpy as np

    from ..imu_calibration.dynamic import THESIS_ACCELEROMETER, THESIS_GYROSCOPE, simulate_static_session
    from ..imu_calibration.error_model import SensorErrorModel

    A = SensorErrorModel(**THESIS_ACCELEROMETER, unit="m/s^2", raw_unit="LSB")
    G = SensorErrorModel(**THESIS_GYROSCOPE, unit="rad/s", raw_unit="LSB")
    rec, sections = simulate_static_session(A, G, rng=np.random.default_rng(seed))
    with errors():  # an output that is a folder or cannot be written: one line, exit 2
        output.parent.mkdir(parents=True, exist_ok=True)
        M = np.column_stack([rec.time_s, rec.acc[:, 0], rec.gyr[:, 0]])
        np.savetxt(output, M, delimiter=",", header="time_s,acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z", comments="",
                   fmt=["%.4f"] + ["%d"] * 6)
        sec_path = output.with_suffix(".sections.json")
        sec_path.write_text(json.dumps({k: {"start": a, "end": b} for k, (a, b) in sections.items()}, indent=2))
    note(f"{rec.n_samples} samples → {output}; sections → {sec_path}")
    if as_json:
        emit_json({"output": str(output), "sections": str(sec_path), "samples": rec.n_samples, "rate_hz": rec.rate_hz})


@pendulum_app.command("identify")
def identify_cmd(
    angles: Path = typer.Argument(..., metavar="ANGLES.csv", help="Columns time_s,angle_rad (from the hanging rest)."),
    config: Optional[Path] = typer.Option(None, "--config", metavar="PENDULUM.toml", help="Overrides of Table 2."),
    json_out: Optional[Path] = typer.Option(None, "--json", metavar="OUT.json", help="Write the result as JSON to this "
                                            "file (`-`: to stdout, instead of the table)."),
) -> None:
    """Identify rho, eta and z_g (grey-box fit of Eq. 8) and compare with the viscous-only Eq. 9."""
    from ..imu_calibration.pendulum import load_pendulum_config
    from ..imu_calibration.pendulum_identify import identify_pendulum, read_angles_csv

    try:
        cfg = load_pendulum_config(config)
        t, th = read_angles_csv(angles)
        res = identify_pendulum(t, th, cfg, where=str(angles), lines=None)
    except ErgocapError as e:
        _fail(str(e), e.exit_code)
    d = res.to_dict() | {"source": str(angles)}
    if json_out is not None and str(json_out) == "-":
        emit_json(d)
        return
    if json_out is not None:
        with errors():  # an output that is a folder or cannot be written: one line, exit 2
            json_out.parent.mkdir(parents=True, exist_ok=True)
            json_out.write_text(json.dumps(d, indent=2))
        note(f"pendulum → {json_out}")
    emit_table(f"pendulum identification ({angles.name}, {res.n_samples} samples, {res.duration_s:.1f} s)",
               ["parameter", "value", "std. uncertainty"],
               [["rho", f"{res.rho:.4f}", f"{res.rho_u:.2g}"], ["eta N·m·s", f"{res.eta_Nms:.3e}", f"{res.eta_u_Nms:.2g}"],
                ["z_g mm", f"{1e3 * res.zg_m:.3f}", f"{1e3 * res.zg_u_m:.2g}"],
                ["MSE full rad²", f"{res.mse_full_rad2:.3e}", ""],
                ["MSE viscous only rad²", f"{res.mse_viscous_only_rad2:.3e}", ""]])


def _read_trial(path: Path, axis: str) -> PendulumTrial:
    from ..imu_calibration.dynamic import PendulumTrial
    from ..imu_calibration.pendulum_identify import read_angles_csv
    from ..imu_calibration.session import read_session_csv

    rec = read_session_csv(path, acc_unit="LSB", gyr_unit="LSB")
    t, th = read_angles_csv(path)
    return PendulumTrial(axis, t, rec.acc[:, 0], rec.gyr[:, 0], angle_rad=th, where=str(path), first_line=2)


@imu_app.command("pendulum")
def calibrate_pendulum_cmd(
    x_trial: Path = typer.Argument(..., metavar="X.csv", help="Mounting with gyroscope x on the pendulum axis."),
    y_trial: Path = typer.Argument(..., metavar="Y.csv", help="... gyroscope y on the pendulum axis."),
    z_trial: Path = typer.Argument(..., metavar="Z.csv", help="... gyroscope z on the pendulum axis."),
    output: Path = typer.Option(..., "-o", "--output", help="IMU calibration JSON to write."),
    config: Optional[Path] = typer.Option(None, "--config", metavar="PENDULUM.toml", help="Overrides of Table 2."),
    pendulum: Optional[Path] = typer.Option(None, "--pendulum", metavar="OUT.json",
                                            help="Identified pendulum (pendulum identify --json); default: identify from X.csv's angle_rad."),
    initial: Optional[Path] = typer.Option(None, "--initial", metavar="CAL.json",
                                           help="First guess from an earlier calibration in raw counts (instead of --static)."),
    static: Optional[Path] = typer.Option(None, "--static", metavar="SESSION.csv",
                                          help="Static 6-position + 3-rotation session in raw counts: the first guess "
                                               "is its calibrate_static result (Eq. 12-13), as in the thesis."),
    sections: Optional[Path] = typer.Option(None, "--sections", metavar="SECTIONS.json",
                                            help="Section list of the static session; detected when absent."),
    static_rate_hz: Optional[float] = typer.Option(None, "--static-rate-hz",
                                                   help="Sample rate of the static session if it has no time_s column."),
    window_s: float = typer.Option(20.0, "--window-s", help="Seconds after each release used."),
    sensor_id: str = typer.Option("imu", "--sensor-id"),
    as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
) -> None:
    """Dynamic pendulum calibration (thesis 1.6): trials CSV time_s,angle_rad,acc_x..z,gyr_x..z in raw counts."""
    import numpy as np

    from ..imu_calibration.dynamic import calibrate_pendulum, static_first_guess
    from ..imu_calibration.pendulum import load_pendulum_config
    from ..imu_calibration.pendulum_identify import identify_pendulum

    try:
        if static is not None and initial is not None:
            raise InputError("give either --static (a session to calibrate as the first guess) or --initial, not both")
        if sections is not None and static is None:
            raise InputError("--sections belongs to --static SESSION.csv")
        cfg = load_pendulum_config(config)
        trials = [_read_trial(p, a) for p, a in ((x_trial, "x"), (y_trial, "y"), (z_trial, "z"))]
        if pendulum is not None:
            try:
                pj = json.loads(pendulum.read_text())
                params = cfg.params(rho=float(pj["rho"]), eta_Nms=float(pj["eta_Nms"]), zg_m=float(pj["zg_m"]))
                cov = pj.get("covariance", {}).get("matrix") if isinstance(pj.get("covariance"), dict) else None
                pcov = None if cov is None else np.asarray(cov, dtype=float)
            except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
                raise InputError(f"{pendulum}: expected the JSON of 'pendulum identify' (rho, eta_Nms, zg_m): {e}") from None
            if pcov is None:
                # An older or hand-written file: its standard uncertainties, if any, as a diagonal.
                us = [pj.get(k) for k in ("rho_u", "eta_u_Nms", "zg_u_m")]
                pcov = np.diag(np.square([float(u) for u in us])) if all(u is not None for u in us) else None
            ident = {"source": str(pendulum), "covariance_propagated": pcov is not None}
        else:
            res = identify_pendulum(trials[0].time_s, trials[0].angle_rad, cfg, where=str(x_trial))
            params, pcov = res.params, res.covariance
            ident = {"source": str(x_trial), "rho": res.rho, "eta_Nms": res.eta_Nms, "zg_m": res.zg_m,
                     "rho_u": res.rho_u, "eta_u_Nms": res.eta_u_Nms, "zg_u_m": res.zg_u_m,
                     "covariance_propagated": True}
        ga = gg = None
        guess = "regression of the raw counts on the nominal references (no --static or --initial)"
        if static is not None:
            from ..imu_calibration.session import read_sections, read_session_csv

            srec = read_session_csv(static, rate_hz=static_rate_hz, acc_unit="LSB", gyr_unit="LSB",
                                    rate_option="--static-rate-hz")
            sec = read_sections(sections, srec.n_samples) if sections is not None else None
            ga, gg = static_first_guess(srec, sec, cfg.g_m_s2)
            guess = f"calibrate_static on {static} (Eq. 12-13)"
        elif initial is not None:
            from ..imu_calibration.artifact import ImuCalibration

            cal0 = ImuCalibration.load(initial)
            sid = next(iter(cal0.sensors))
            ga, gg = cal0.model(sid, "accelerometer"), cal0.model(sid, "gyroscope")
            for inst, m0 in (("accelerometer", ga), ("gyroscope", gg)):
                if m0.raw_unit not in ("LSB", ""):
                    raise InputError(f"{initial}: the {inst} maps {m0.raw_unit}, but the pendulum trials are raw "
                                     "counts (LSB)")
            guess = f"{initial}"
        out = calibrate_pendulum(trials, params, cfg.imu_distance_m, cfg.initial_angle_rad, ga, gg, window_s,
                                 pendulum_cov=pcov)
    except ErgocapError as e:
        _fail(str(e), e.exit_code)
    src = {"trials": [str(x_trial), str(y_trial), str(z_trial)], "pendulum": ident,
           "imu_distance_m": cfg.imu_distance_m, "window_s": window_s, "first_guess": guess}
    cal = out.calibration(sensor_id, src)
    with errors():  # an output that is a folder or cannot be written: one line, exit 2
        output.parent.mkdir(parents=True, exist_ok=True)
        cal.save(output)
    note(f"pendulum calibration → {output}; first guess: {guess}")
    mounting = {k: [math.degrees(v) for v in a] for k, a in out.mounting_error_rad.items()}
    if as_json:
        emit_json({"calibration": str(output), "first_guess": guess, "mounting_error_deg": mounting,
                   **{name: {"scale": m.scale, "scale_u": m.scale_u, "bias": m.bias, "bias_u": m.bias_u,
                             "thetas_rad": m.thetas, "thetas_u_rad": m.theta_u}
                      for name, m in (("accelerometer", out.accelerometer), ("gyroscope", out.gyroscope))}})
        return
    emit_table(f"pendulum calibration → {output}", ["instrument", "k (LSB/unit)", "b (LSB)", "θyz θzy θzx (mrad)"],
               [[name, " ".join(f"{v:.2f}±{u:.2g}" for v, u in zip(m.scale, m.scale_u)),
                 " ".join(f"{v:.2f}±{u:.2g}" for v, u in zip(m.bias, m.bias_u)),
                 " ".join(f"{1e3 * v:.2f}±{1e3 * u:.2g}" for v, u in zip(m.thetas, m.theta_u))]
                for name, m in (("accelerometer", out.accelerometer), ("gyroscope", out.gyroscope))])
    typer.echo("mounting errors (ξ, β, γ) °: " + "; ".join(
        f"{k}: " + ", ".join(f"{v:.2f}" for v in a) for k, a in mounting.items()))
