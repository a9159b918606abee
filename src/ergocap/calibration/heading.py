"""One earth-frame heading for every IMU of a take, before calibration and kinematics.

ergocap's joint rotation ``q_VCS_BCSp* ⊗ q_VCS_BCSc`` (thesis Eq. 14) assumes that all
IMUs report in one earth frame. Sensors that fused on their own (each heading-reset at a
different moment, or magnetometer-free) do not: on the bundled Movella DOT data the arm
IMUs' frames are yawed 20-82° against the trunk IMU's, by a different amount in every
trial, and no constant sensor-to-segment rotation can absorb that (docs/validation.md).

:func:`align_headings` removes it by **re-fusing** every sensor's raw accelerometer,
gyroscope and magnetometer with VQF in 9D (``ergocap.fusion.fuse``), so that every
sensor's earth frame is the same East-North-Up frame fixed by gravity and magnetic
north. On the DOT data this measured best of the options tried (evidence in
docs/validation.md, "Heading alignment"): estimating the yaw between neighbouring IMUs
from the 2-DOF constraints of the elbow and wrist (Laidig et al. 2017, 2019) was not
observable in most single-joint trials, even with the optical joint axes given.

Re-fusion can only be as good as the magnetic field is common to all sensors, so
:func:`align_headings` measures that and reports it (:class:`HeadingAlignment`): per
sensor the dip angle of the field against gravity and the fraction of samples VQF
flagged as magnetically disturbed, and across sensors the spread of the dip angles.
Sensors in one homogeneous field see the same dip; a sensor near iron, or with an
uncalibrated magnetometer, does not, and then it cannot share the others' heading.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..io.recording import InputError, Recording

__all__ = ["HEADING_ALIGNMENTS", "MAX_DIP_SPREAD_DEG", "HeadingAlignment", "align_headings", "field_dip_rad"]

Array = NDArray[np.float64]

#: Accepted values of the suit's ``heading_alignment`` / the CLI's ``--heading-alignment``:
#: ``none`` keeps the recorded orientations, ``vqf9d`` re-fuses offline (forward-backward,
#: the most accurate; batch only), ``vqf9d_online`` re-fuses causally (what a live
#: pipeline could do).
HEADING_ALIGNMENTS: tuple[str, ...] = ("none", "vqf9d", "vqf9d_online")

#: Largest spread of the sensors' dip angles for which they are taken to share one field.
#: On the DOT data the spread is 3-12° in the 16 trials where re-fusion brought the
#: inter-sensor headings to within ~20° of the optical reference, and 29° and 48° in the
#: two trials (05, 06) where it left 50-120° (docs/validation.md).
MAX_DIP_SPREAD_DEG = 15.0


@dataclass
class HeadingAlignment:
    """Quality of one :func:`align_headings` run.

    Attributes
    ----------
    method : str
        Key of :data:`HEADING_ALIGNMENTS`.
    dip_deg : dict of str to float
        Per sensor id, median dip of the magnetic field below the horizontal.
    dip_sd_deg : dict of str to float
        Per sensor, the dip's standard deviation over the take (grows with magnetic
        disturbance, magnetometer error and fast motion).
    disturbed_fraction : dict of str to float
        Per sensor, fraction of samples VQF detected as magnetically disturbed once it had
        a field reference (:attr:`ergocap.fusion.FusionResult.mag_reference_pending`).
        Reported, not judged.
    dip_spread_deg : float
        Largest minus smallest ``dip_deg`` over the sensors.
    consistent : bool
        ``dip_spread_deg <= MAX_DIP_SPREAD_DEG``: the sensors plausibly share one heading.
    problems : list of str
        What made ``consistent`` false, naming the sensor.
    """

    method: str
    dip_deg: dict[str, float] = field(default_factory=dict)
    dip_sd_deg: dict[str, float] = field(default_factory=dict)
    disturbed_fraction: dict[str, float] = field(default_factory=dict)
    dip_spread_deg: float = 0.0
    consistent: bool = True
    problems: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (stored in ``Recording.source["heading_alignment"]``)."""
        return {
            "method": self.method, "dip_deg": dict(self.dip_deg), "dip_sd_deg": dict(self.dip_sd_deg),
            "disturbed_fraction": dict(self.disturbed_fraction), "dip_spread_deg": self.dip_spread_deg,
            "consistent": self.consistent, "problems": list(self.problems),
        }


def field_dip_rad(acc: np.ndarray, mag: np.ndarray) -> Array:
    """Dip of the magnetic field below the horizontal, per sample, from one sensor's readings.

    The accelerometer's specific force points up at rest, so the dip is
    ``−asin(â · m̂)``; it needs no orientation and no heading, which is why it can compare
    the field seen by sensors whose headings disagree.

    Parameters
    ----------
    acc : numpy.ndarray, shape (N, 3)
        Specific force in the sensor frame (any unit).
    mag : numpy.ndarray, shape (N, 3)
        Magnetic field in the sensor frame (any unit).

    Returns
    -------
    numpy.ndarray, shape (N,)
        Radians; NaN where either reading is missing or zero.
    """
    na = np.linalg.norm(acc, axis=-1)
    nm = np.linalg.norm(mag, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.sum(acc * mag, axis=-1) / (na * nm)
    s[~((na > 0) & (nm > 0))] = np.nan
    return -np.arcsin(np.clip(s, -1.0, 1.0))


def align_headings(
    recording: Recording,
    method: str = "vqf9d",
    strict: bool = False,
    params: dict[str, Any] | None = None,
) -> tuple[Recording, HeadingAlignment]:
    """Bring every IMU of a take into one magnetic-north ENU earth frame.

    Parameters
    ----------
    recording : Recording
        A take with raw ``acc`` (m/s²), ``gyr`` (rad/s) and ``mag`` (any unit) per
        sensor, as the readers of Movella DOT, Xsens MT and MVNX exports give it.
    method : str
        Key of :data:`HEADING_ALIGNMENTS`; ``"none"`` returns the input unchanged.
    strict : bool
        Raise instead of flagging when the sensors do not see one magnetic field.
    params : dict, optional
        VQF parameters passed to :func:`ergocap.fusion.fuse`.

    Returns
    -------
    recording : Recording
        ``quat`` replaced by the re-fused ``q_ECS_TRF`` (ECS = ENU, shared by all
        sensors), ``source["ecs"] = "ENU"``, ``source["heading_alignment"]`` the
        quality dict. Times, raw data and sensor order are unchanged.
    quality : HeadingAlignment

    Raises
    ------
    InputError
        Unknown method; a take without raw accelerometer, gyroscope or magnetometer
        data (the heading is then not observable from the take alone: name the cause
        instead of returning the old orientations); with ``strict``, sensors that do
        not share one field.
    """
    if method not in HEADING_ALIGNMENTS:
        raise InputError(f"heading alignment {method!r}: expected one of {list(HEADING_ALIGNMENTS)}")
    if method == "none":
        return recording, HeadingAlignment("none")
    where = str(recording.source.get("path", "recording"))
    missing = [k for k in ("acc", "gyr", "mag") if getattr(recording, k) is None]
    if missing:
        raise InputError(
            f"{where}: heading alignment {method!r} re-fuses the raw data and needs {', '.join(missing)} "
            "(export the raw accelerometer, gyroscope and magnetometer with the orientation)"
        )
    from ..fusion import fuse  # imported here: vqf is only needed when the feature is on

    res = fuse(recording, mode="9d", offline=(method == "vqf9d"), params=params)
    q = res.recording
    qual = HeadingAlignment(method)
    for j, sid in enumerate(recording.sensor_ids):
        dip = field_dip_rad(recording.acc[:, j], recording.mag[:, j])
        a = np.linalg.norm(recording.acc[:, j], axis=-1)
        # Only near-static samples: a dynamic acceleration tilts "up" and fakes a dip change.
        calm = np.isfinite(dip) & (np.abs(a - 9.81) < 0.5)
        d = dip[calm] if calm.sum() >= 10 else dip[np.isfinite(dip)]
        if d.size == 0:
            raise InputError(f"{where}: sensor {sid!r}: no sample with both accelerometer and magnetometer readings")
        qual.dip_deg[sid] = float(np.degrees(np.median(d)))
        qual.dip_sd_deg[sid] = float(np.degrees(np.std(d)))
        qual.disturbed_fraction[sid] = float(np.mean(res.mag_disturbed[:, j]))
    dips = np.array(list(qual.dip_deg.values()))
    qual.dip_spread_deg = float(dips.max() - dips.min())
    if qual.dip_spread_deg > MAX_DIP_SPREAD_DEG:
        lo = min(qual.dip_deg, key=qual.dip_deg.get)
        hi = max(qual.dip_deg, key=qual.dip_deg.get)
        qual.problems.append(
            f"dip angles differ by {qual.dip_spread_deg:.1f}° ({lo!r} {qual.dip_deg[lo]:.1f}°, {hi!r} {qual.dip_deg[hi]:.1f}°): "
            "the sensors do not see one magnetic field (iron nearby, or an uncalibrated magnetometer)"
        )
    qual.consistent = not qual.problems
    if strict and not qual.consistent:
        raise InputError(f"{where}: heading alignment {method!r}: " + "; ".join(qual.problems))
    source = dict(q.source)
    source["heading_alignment"] = qual.to_dict()
    return replace(q, source=source), qual
