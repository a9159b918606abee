"""IMU calibration and fusion commands (thesis ch. 1).

* ``ergocap calibrate-imu static|magnetometer ...`` — the sub-app :data:`imu_app`.
  Other stages add their own calibrations to it from their own module, e.g. the
  pendulum calibration in ``cmd_pendulum.py``::

      from .cmd_imu import imu_app

      @imu_app.command("pendulum")
      def pendulum(...): ...

* ``ergocap apply-imu-calibration INPUT --imu-calibration CAL.json -o OUT``
* ``ergocap fuse INPUT -o OUT.csv [--imu-calibration CAL.json] [--mode 6d|9d] [--offline]``
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Optional

import typer

from ..errors import ErgocapError, UsageError
from ._common import JSON_HELP, emit_json, emit_table, errors, note, warn
from ._common import fail as _fail
from .main import app

if TYPE_CHECKING:  # annotations only: the command imports what it runs
    from ..io.recording import Recording

__all__ = ["imu_app"]

#: ``ergocap calibrate-imu``: add subcommands with ``@imu_app.command("name")``.
imu_app = typer.Typer(no_args_is_help=True, add_completion=False,
                      help="Calibrate IMU instruments: static (6 positions + 3 rotations), magnetometer, pendulum.")
app.add_typer(imu_app, name="calibrate-imu")


def read_imu_input(path: Path, rate_hz: Optional[float] = None, acc_unit: str = "m/s^2", gyr_unit: str = "deg/s",
                   mag_unit: Optional[str] = None) -> Recording:
    """Raw IMU data from a BROAD ``.hdf5`` trial, a session CSV or any format :func:`ergocap.io.read_trial` reads."""
    suffix = path.suffix.lower()
    if suffix in (".hdf5", ".h5"):
        from ..fusion.broad import read_broad

        return read_broad(path)
    if suffix == ".csv":
        from ..imu_calibration.session import read_session_csv

        with path.open(errors="replace") as f:  # a binary file: the trial reader says what it is not
            header = f.readline(65536)
        if "acc_x" in header and "gyr_x" in header:
            return read_session_csv(path, rate_hz=rate_hz, acc_unit=acc_unit, gyr_unit=gyr_unit, mag_unit=mag_unit)
    from ..io import read_trial

    rec = read_trial(path)
    rec.source.setdefault("path", str(path))
    return rec


@imu_app.command("static")
def calibrate_static_cmd(
    session: Path = typer.Argument(..., metavar="SESSION.csv", help="Raw session: acc_x..z, gyr_x..z columns (time_s optional)."),
    sections: Optional[Path] = typer.Option(None, "--sections", metavar="SECTIONS.json",
                                            help="Section list (x_p, x_a, ..., x_rot, ...: start/end samples); detected when absent."),
    output: Path = typer.Option(..., "-o", "--output", help="IMU calibration JSON to write."),
    rate_hz: Optional[float] = typer.Option(None, "--rate-hz", help="Sample rate when the CSV has no time_s column."),
    acc_unit: str = typer.Option("m/s^2", "--acc-unit", help="Unit of the raw accelerometer columns (m/s^2, LSB, g ...)."),
    gyr_unit: str = typer.Option("deg/s", "--gyr-unit", help="Unit of the raw gyroscope columns (deg/s, rad/s, LSB ...)."),
    g: float = typer.Option(9.81, "--g", help="Local gravity, m/s^2."),
    sensor_id: Optional[str] = typer.Option(None, "--sensor-id", help="Sensor id in the artifact (default: file stem)."),
    as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
) -> None:
    """6-position accelerometer + gyroscope bias and 3-rotation calibration (thesis Eq. 12-13, Ferraris)."""
    from ..imu_calibration.session import read_sections, read_session_csv
    from ..imu_calibration.static import calibrate_static

    try:
        rec = read_session_csv(session, rate_hz=rate_hz, acc_unit=acc_unit, gyr_unit=gyr_unit, sensor_id=sensor_id)
        sec = read_sections(sections, rec.n_samples) if sections is not None else None
        res = calibrate_static(rec, sec, g=g)
    except ErgocapError as e:
        _fail(str(e), e.exit_code)
    res.calibration.sources[0]["command"] = "ergocap calibrate-imu static"
    with errors():  # an output that is a folder or cannot be written: one line, exit 2
        output.parent.mkdir(parents=True, exist_ok=True)
        res.calibration.save(output)
    note(f"static IMU calibration → {output}")
    if as_json:
        emit_json({"calibration": str(output), "sections": {k: {"samples": [int(a), int(b)],
                                                                "acc_norm_raw": res.g_norm_raw.get(k),
                                                                "acc_norm_after_m_s2": res.g_norm_after.get(k),
                                                                "rotation_raw_deg": res.rotation_deg_raw.get(k),
                                                                "rotation_after_deg": res.rotation_deg_after.get(k)}
                                                            for k, (a, b) in res.sections.items()}})
        return
    emit_table(f"static IMU calibration → {output}",
               ["section", "samples", f"|a| raw ({acc_unit})", "|a| after (m/s²)", "rotation raw °", "rotation after °"],
               [[k, f"{a}-{b}", f"{res.g_norm_raw[k]:.4f}" if k in res.g_norm_raw else "",
                 f"{res.g_norm_after[k]:.4f}" if k in res.g_norm_after else "",
                 f"{res.rotation_deg_raw[k]:.1f}" if k in res.rotation_deg_raw else "",
                 f"{res.rotation_deg_after[k]:.2f}" if k in res.rotation_deg_after else ""]
                for k, (a, b) in res.sections.items()])


@imu_app.command("magnetometer")
def calibrate_magnetometer_cmd(
    input: Path = typer.Argument(..., metavar="INPUT", help="Recording with magnetometer data (BROAD .hdf5, session CSV with mag_x..z, trial)."),
    output: Path = typer.Option(..., "-o", "--output", help="IMU calibration JSON to write."),
    merge: Optional[Path] = typer.Option(None, "--merge", help="Add the magnetometer to this existing IMU calibration."),
    mag_unit: Optional[str] = typer.Option(None, "--mag-unit", help="Unit of the raw magnetometer when the input does not say."),
    rate_hz: Optional[float] = typer.Option(None, "--rate-hz", help="Sample rate when a CSV has no time_s column."),
    as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
) -> None:
    """Hard- and soft-iron ellipsoid fit of the magnetometer (thesis 1.1.3)."""
    from ..imu_calibration.artifact import ImuCalibration
    from ..imu_calibration.magnetometer import calibrate_magnetometer

    try:
        rec = read_imu_input(input, rate_hz=rate_hz, mag_unit=mag_unit)
        if mag_unit is not None:
            rec.source["mag_unit"] = mag_unit
        res = calibrate_magnetometer(rec)
        cal = res.calibration
        if merge is not None:
            cal = ImuCalibration.load(merge).merged(cal)
    except ErgocapError as e:
        _fail(str(e), e.exit_code)
    with errors():  # an output that is a folder or cannot be written: one line, exit 2
        output.parent.mkdir(parents=True, exist_ok=True)
        cal.save(output)
    note(f"magnetometer calibration → {output}")
    if as_json:
        emit_json({"calibration": str(output), "sensors": res.per_sensor})
        return
    emit_table(f"magnetometer calibration → {output}",
               ["sensor", "samples", "|m| mean", "|m| SD before", "|m| SD after", "field strength", "coverage"],
               [[r["sensor"], str(r["n_samples"]), f"{r['norm_mean_before']:.2f}", f"{r['norm_sd_before']:.3f}",
                 f"{r['norm_sd_after']:.3f}", f"{r['field_strength']:.2f} {r['unit']}", f"{r['coverage']:.2f}"]
                for r in res.per_sensor])


@app.command("apply-imu-calibration")
def apply_imu_calibration_cmd(
    input: Path = typer.Argument(..., metavar="INPUT", help="Raw recording (session CSV, BROAD .hdf5, trial)."),
    imu_calibration: Path = typer.Option(..., "--imu-calibration", metavar="CAL.json", help="IMU calibration artifact."),
    output: Path = typer.Option(..., "-o", "--output", help="Calibrated recording: .csv (one sensor) or .parquet."),
    rate_hz: Optional[float] = typer.Option(None, "--rate-hz", help="Sample rate when a CSV has no time_s column."),
    acc_unit: str = typer.Option("m/s^2", "--acc-unit", help="Unit of raw CSV accelerometer columns."),
    gyr_unit: str = typer.Option("deg/s", "--gyr-unit", help="Unit of raw CSV gyroscope columns."),
    as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
) -> None:
    """Apply an IMU calibration to raw accelerometer / gyroscope / magnetometer data."""
    from ..imu_calibration.artifact import ImuCalibration

    try:
        cal = ImuCalibration.load(imu_calibration)
        rec = read_imu_input(input, rate_hz=rate_hz, acc_unit=acc_unit, gyr_unit=gyr_unit)
        out = cal.apply(rec)
    except ErgocapError as e:
        _fail(str(e), e.exit_code)
    if output.suffix != ".parquet" and len(out.sensor_ids) != 1:
        _fail(f"CSV output holds one sensor; the recording has {len(out.sensor_ids)}: write .parquet")
    with errors():  # an output that is a folder or cannot be written: one line, exit 2
        output.parent.mkdir(parents=True, exist_ok=True)
        if output.suffix == ".parquet":
            from ..io import write_recording_parquet

            write_recording_parquet(output, out)
        else:
            _write_imu_csv(output, out)
    done = out.source["imu_calibration"][out.sensor_ids[0]]
    note(f"{out.n_samples} samples calibrated ({', '.join(done)}) → {output}")
    if as_json:
        emit_json({"output": str(output), "samples": out.n_samples, "sensors": list(out.sensor_ids),
                   "calibrated": out.source["imu_calibration"],
                   "units": {f: out.source.get(f"{f}_unit") for f in ("acc", "gyr", "mag")}})


def _write_imu_csv(path: Path, rec: Recording) -> None:
    import numpy as np

    cols: dict[str, np.ndarray] = {"time_s": rec.time_s}
    for f in ("acc", "gyr", "mag"):
        a = getattr(rec, f)
        if a is not None:
            for k, c in enumerate("xyz"):
                cols[f"{f}_{c}"] = a[:, 0, k]
    header = ",".join(cols)
    data = np.column_stack(list(cols.values()))
    # Units are not in the CSV (the session reader wants a plain header on line 1):
    # acc m/s^2, gyr rad/s after calibration; the command prints them.
    with path.open("w") as fh:
        np.savetxt(fh, data, delimiter=",", header=header, comments="", fmt="%.9g")


@app.command("fuse")
def fuse_cmd(
    input: Path = typer.Argument(..., metavar="INPUT", help="Raw recording: BROAD .hdf5 trial, IMU CSV, or a trial format."),
    output: Path = typer.Option(..., "-o", "--output", help="Orientation CSV time_s,qw,qx,qy,qz (q_ECS_TRF, ECS East-North-Up)."),
    imu_calibration: Optional[Path] = typer.Option(None, "--imu-calibration", metavar="CAL.json", help="Apply this IMU calibration first."),
    mode: str = typer.Option("9d", "--mode", help="6d (gyr+acc, heading drifts) or 9d (with magnetometer)."),
    offline: bool = typer.Option(False, "--offline", help="Use offlineVQF (forward-backward, better; needs the whole take)."),
    rate_hz: Optional[float] = typer.Option(None, "--rate-hz", help="Sample rate when a CSV has no time_s column."),
    acc_unit: Optional[str] = typer.Option(None, "--acc-unit", help="Unit of raw CSV accelerometer columns: m/s^2 "
                                           "(default) or g (converted)."),
    gyr_unit: Optional[str] = typer.Option(None, "--gyr-unit", help="Unit of raw CSV gyroscope columns: rad/s "
                                           "(default) or deg/s (converted). A unit the data contradict is named."),
    mag_unit: Optional[str] = typer.Option(None, "--mag-unit", help="Unit of raw CSV magnetometer columns (uT, nT, G, a.u.)."),
    flags: Optional[Path] = typer.Option(None, "--flags", help="Also write per-sample flags (magnetic disturbance, "
                                         "magnetic reference pending, rest) CSV."),
    as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
) -> None:
    """Orientation from raw IMU data with VQF (6D/9D, online/offline), with a magnetic-disturbance flag."""
    import numpy as np

    from ..fusion import fuse
    from ..imu_calibration.artifact import ImuCalibration
    from ..imu_calibration.units import check_units, to_si

    if mode not in ("6d", "9d"):
        _fail(f"--mode {mode!r}: expected 6d or 9d")
    with errors():
        suffix = input.suffix.lower()
        given = {k: v for k, v in (("--acc-unit", acc_unit), ("--gyr-unit", gyr_unit), ("--mag-unit", mag_unit),
                                   ("--rate-hz", rate_hz)) if v is not None}
        if suffix in (".hdf5", ".h5") and given:
            warn(f"{', '.join(given)} ignored: {input.name} declares its units (m/s^2, rad/s, uT) and its rate")
        rec = read_imu_input(input, rate_hz=rate_hz, acc_unit=acc_unit or "m/s^2", gyr_unit=gyr_unit or "rad/s",
                             mag_unit=mag_unit)
        if rec.source.get("format") != "imu_session_csv" and suffix not in (".hdf5", ".h5"):
            ignored = [k for k in ("--acc-unit", "--gyr-unit", "--mag-unit") if k in given]
            if ignored:
                warn(f"{', '.join(ignored)} ignored: the {rec.source.get('format', 'trial')} reader declares the units")
        if imu_calibration is not None:
            rec = ImuCalibration.load(imu_calibration).apply(rec)
        rec, converted = to_si(rec)
        for n in converted:
            note(f"note: {n}")
        checks = check_units(rec)
        res = fuse(rec, mode=mode, offline=offline)
        if len(res.recording.sensor_ids) != 1:
            raise UsageError(f"the CSV output holds one sensor; the input has {len(res.recording.sensor_ids)}")
        # an output that is a folder or cannot be written: OSError inside errors(), one line, exit 2
        output.parent.mkdir(parents=True, exist_ok=True)
        q = res.recording.quat[:, 0]
        np.savetxt(output, np.column_stack([res.recording.time_s, q]), delimiter=",", header="time_s,qw,qx,qy,qz",
                   comments="", fmt="%.9g")
        pend = res.mag_reference_pending if res.mag_reference_pending is not None else np.zeros_like(res.mag_disturbed)
        if flags is not None:
            np.savetxt(flags, np.column_stack([res.recording.time_s, res.mag_disturbed[:, 0], pend[:, 0],
                                               res.rest[:, 0]]).astype(float),
                       delimiter=",", header="time_s,mag_disturbed,mag_reference_pending,rest", comments="", fmt="%.9g")
    mag = res.magnetic_summary()[res.recording.sensor_ids[0]] if mode == "9d" else None
    msg = f"{rec.n_samples} samples fused ({mode}, {'offline' if offline else 'online'} VQF) → {output}"
    if mag is not None:
        acq = mag["reference_acquired_s"]
        if acq is None:
            msg += ("; no magnetic reference was ever accepted (VQF needs the sensor to turn at 20°/s or more for 5 s "
                    "in a steady field): the heading is not checked against the magnetometer")
        else:
            if acq > 0:
                msg += (f"; magnetic reference acquired at {acq:.1f} s (before it VQF flags every sample: it needs "
                        "the sensor to turn to accept a field)")
            msg += f"; magnetic disturbance on {100 * mag['disturbed_fraction_after_reference']:.1f} % of the samples after it"
    note(msg)
    if as_json:
        emit_json({"output": str(output), "samples": rec.n_samples, "rate_hz": rec.rate_hz, "mode": mode,
                   "offline": offline, "units_converted": converted, "unit_checks": checks, "magnetic": mag,
                   "invalid_samples": int(res.invalid.sum()), "saturated_samples": int(res.saturated.sum())})
