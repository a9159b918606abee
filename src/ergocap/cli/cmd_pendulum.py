"""Pendulum commands (thesis 1.5-1.7).

* ``ergocap pendulum model [--config PENDULUM.toml] [--json]`` — Table 2 mass properties.
* ``ergocap pendulum simulate OUT.csv [...]`` — encoder + 16-bit IMU trace with known truth.
* ``ergocap pendulum identify ANGLES.csv [--config PENDULUM.toml] [--json OUT.json]``
* ``ergocap calibrate-imu pendulum X.csv Y.csv Z.csv -o CAL.json`` — dynamic calibration.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Optional

import numpy as np
import typer
from rich.table import Table

from ..imu_calibration.dynamic import (
    THESIS_ACCELEROMETER, THESIS_GYROSCOPE, PendulumTrial, calibrate_pendulum, simulate_trial,
)
from ..imu_calibration.error_model import SensorErrorModel
from ..imu_calibration.pendulum import THESIS_ETA_NMS, THESIS_RHO, THESIS_ZG_M, load_pendulum_config
from ..imu_calibration.pendulum_identify import identify_pendulum, read_angles_csv
from ..io.recording import InputError
from .cmd_imu import imu_app
from .main import app, console

__all__ = ["pendulum_app"]

pendulum_app = typer.Typer(no_args_is_help=True, add_completion=False,
                           help="Calibration pendulum: mass properties, simulation, identification of rho, eta, zg.")
app.add_typer(pendulum_app, name="pendulum")


def _fail(msg: str) -> None:
    console.print(f"[bold red]error:[/] {msg}")
    raise typer.Exit(2)


@pendulum_app.command("model")
def model_cmd(
    config: Optional[Path] = typer.Option(None, "--config", metavar="PENDULUM.toml", help="Overrides of Table 2."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON to stdout instead of a table."),
) -> None:
    """Moment of inertia about the pivot and centre of mass of the Table 2 pendulum."""
    try:
        cfg = load_pendulum_config(config)
    except InputError as e:
        _fail(str(e))
    geo = cfg.geometry
    d = {"derived_from_table_2": geo.to_dict() if geo is not None else None, "used": cfg.to_dict()}
    if as_json:
        typer.echo(json.dumps(d, indent=2))
        return
    t = Table(title=f"pendulum ({cfg.source})")
    for c in ("part", "mass kg", "centre from pivot mm", "I_cm kg·m²", "I_pivot kg·m²", "formula"):
        t.add_column(c)
    if geo is not None:
        for p in geo.parts:
            t.add_row(p.name, f"{p.mass_kg:.3f}", f"{1e3 * p.center_m:.1f}", f"{p.inertia_cm_kgm2:.4e}",
                      f"{p.inertia_pivot_kgm2:.5f}", p.formula)
        t.add_row("total (Table 2)", f"{geo.mass_kg:.3f}", f"{1e3 * geo.zg_m:.1f} (z_g)", f"{geo.inertia_cm_kgm2:.4e}",
                  f"{geo.inertia_pivot_kgm2:.5f}", "")
    t.add_row("used", f"{cfg.mass_kg:.3f}", f"{1e3 * cfg.zg_m:.1f} (z_g)", "", f"{cfg.inertia_kgm2:.5f}",
              f"r={1e3 * cfg.pivot_radius_m:g} mm, 1/ω0={1 / cfg.omega0_rad_s:g} s/rad, L={1e3 * cfg.imu_distance_m:.1f} mm")
    console.print(t)
    typer.echo(f"mass_kg={cfg.mass_kg:.6g} zg_m={cfg.zg_m:.6g} inertia_kgm2={cfg.inertia_kgm2:.6g}")


def _vec3(text: str, option: str) -> np.ndarray:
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
    rho: float = typer.Option(THESIS_RHO, "--rho"),
    eta_Nms: float = typer.Option(THESIS_ETA_NMS, "--eta-Nms"),
    zg_m: float = typer.Option(THESIS_ZG_M, "--zg-m"),
    duration_s: float = typer.Option(20.0, "--duration-s"),
    rate_hz: float = typer.Option(100.0, "--rate-hz"),
    lead_in_s: float = typer.Option(1.0, "--lead-in-s", help="Still time before the release."),
    encoder_cpr: int = typer.Option(4096, "--encoder-cpr", help="Encoder counts per revolution."),
    seed: int = typer.Option(0, "--seed"),
) -> None:
    """Simulate one mounting: encoder angle and raw IMU with Table 4-like sensor errors; truth in OUT.truth.json."""
    if axis not in ("x", "y", "z"):
        _fail(f"--axis {axis!r}: expected x, y or z")
    try:
        cfg = load_pendulum_config(config)
    except InputError as e:
        _fail(str(e))
    err = np.radians(_vec3(mounting_error_deg, "--mounting-error-deg"))
    truth = cfg.params(rho=rho, eta_Nms=eta_Nms, zg_m=zg_m)
    A = SensorErrorModel(**THESIS_ACCELEROMETER, unit="m/s^2", raw_unit="LSB")
    G = SensorErrorModel(**THESIS_GYROSCOPE, unit="rad/s", raw_unit="LSB")
    sim = simulate_trial(axis, truth, A, G, err, cfg.imu_distance_m, duration_s, rate_hz, lead_in_s,
                         cfg.initial_angle_rad, encoder_counts_per_rev=encoder_cpr, rng=np.random.default_rng(seed))
    tr = sim.trial
    output.parent.mkdir(parents=True, exist_ok=True)
    M = np.column_stack([tr.time_s, tr.angle_rad, tr.acc_raw, tr.gyr_raw])
    header = "time_s,angle_rad,acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z"
    np.savetxt(output, M, delimiter=",", header=header, comments="", fmt=["%.4f", "%.7f"] + ["%d"] * 6)
    truth_path = output.with_suffix(".truth.json")
    truth_path.write_text(json.dumps({
        "axis": axis, "release_s": lead_in_s, "rho": rho, "eta_Nms": eta_Nms, "zg_m": zg_m,
        "mounting_error_deg": np.degrees(err).tolist(), "known": cfg.to_dict(),
        "accelerometer": A.to_dict(), "gyroscope": G.to_dict(),
    }, indent=2))
    console.print(f"{tr.time_s.size} samples ({axis} mounting) → {output}; truth → {truth_path}")


@pendulum_app.command("identify")
def identify_cmd(
    angles: Path = typer.Argument(..., metavar="ANGLES.csv", help="Columns time_s,angle_rad (from the hanging rest)."),
    config: Optional[Path] = typer.Option(None, "--config", metavar="PENDULUM.toml", help="Overrides of Table 2."),
    json_out: Optional[Path] = typer.Option(None, "--json", metavar="OUT.json", help="Write the result as JSON."),
) -> None:
    """Identify rho, eta and z_g (grey-box fit of Eq. 8) and compare with the viscous-only Eq. 9."""
    try:
        cfg = load_pendulum_config(config)
        t, th = read_angles_csv(angles)
        res = identify_pendulum(t, th, cfg, where=str(angles), lines=None)
    except InputError as e:
        _fail(str(e))
    d = res.to_dict() | {"source": str(angles)}
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(d, indent=2))
    tab = Table(title=f"pendulum identification ({angles.name}, {res.n_samples} samples, {res.duration_s:.1f} s)")
    for c in ("parameter", "value", "std. uncertainty"):
        tab.add_column(c)
    tab.add_row("rho", f"{res.rho:.4f}", f"{res.rho_u:.2g}")
    tab.add_row("eta N·m·s", f"{res.eta_Nms:.3e}", f"{res.eta_u_Nms:.2g}")
    tab.add_row("z_g mm", f"{1e3 * res.zg_m:.3f}", f"{1e3 * res.zg_u_m:.2g}")
    tab.add_row("MSE full rad²", f"{res.mse_full_rad2:.3e}", "")
    tab.add_row("MSE viscous only rad²", f"{res.mse_viscous_only_rad2:.3e}", "")
    console.print(tab)


def _read_trial(path: Path, axis: str) -> PendulumTrial:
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
                                           help="First guess, e.g. from calibrate-imu static in raw counts."),
    window_s: float = typer.Option(20.0, "--window-s", help="Seconds after each release used."),
    sensor_id: str = typer.Option("imu", "--sensor-id"),
) -> None:
    """Dynamic pendulum calibration (thesis 1.6): trials CSV time_s,angle_rad,acc_x..z,gyr_x..z in raw counts."""
    try:
        cfg = load_pendulum_config(config)
        trials = [_read_trial(p, a) for p, a in ((x_trial, "x"), (y_trial, "y"), (z_trial, "z"))]
        if pendulum is not None:
            try:
                pj = json.loads(pendulum.read_text())
                params = cfg.params(rho=float(pj["rho"]), eta_Nms=float(pj["eta_Nms"]), zg_m=float(pj["zg_m"]))
            except (OSError, ValueError, KeyError, TypeError) as e:
                raise InputError(f"{pendulum}: expected the JSON of 'pendulum identify' (rho, eta_Nms, zg_m): {e}") from None
            ident = {"source": str(pendulum)}
        else:
            res = identify_pendulum(trials[0].time_s, trials[0].angle_rad, cfg, where=str(x_trial))
            params = res.params
            ident = {"source": str(x_trial), "rho": res.rho, "eta_Nms": res.eta_Nms, "zg_m": res.zg_m}
        ga = gg = None
        if initial is not None:
            from ..imu_calibration.artifact import ImuCalibration

            cal0 = ImuCalibration.load(initial)
            sid = next(iter(cal0.sensors))
            ga, gg = cal0.model(sid, "accelerometer"), cal0.model(sid, "gyroscope")
        out = calibrate_pendulum(trials, params, cfg.imu_distance_m, cfg.initial_angle_rad, ga, gg, window_s)
    except InputError as e:
        _fail(str(e))
    src = {"trials": [str(x_trial), str(y_trial), str(z_trial)], "pendulum": ident,
           "imu_distance_m": cfg.imu_distance_m, "window_s": window_s}
    cal = out.calibration(sensor_id, src)
    output.parent.mkdir(parents=True, exist_ok=True)
    cal.save(output)
    tab = Table(title=f"pendulum calibration → {output}")
    for c in ("instrument", "k (LSB/unit)", "b (LSB)", "θyz θzy θzx (mrad)"):
        tab.add_column(c)
    for name, m in (("accelerometer", out.accelerometer), ("gyroscope", out.gyroscope)):
        tab.add_row(name, " ".join(f"{v:.2f}±{u:.2g}" for v, u in zip(m.scale, m.scale_u)),
                    " ".join(f"{v:.2f}±{u:.2g}" for v, u in zip(m.bias, m.bias_u)),
                    " ".join(f"{1e3 * v:.2f}±{1e3 * u:.2g}" for v, u in zip(m.thetas, m.theta_u)))
    console.print(tab)
    console.print("mounting errors (ξ, β, γ) °: " + "; ".join(
        f"{k}: " + ", ".join(f"{math.degrees(v):.2f}" for v in a) for k, a in out.mounting_error_rad.items()))
