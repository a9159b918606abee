"""The body-calibration artifact: versioned JSON with units, provenance and quality."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from ..io.files import read_json_file
from ..io.jsonable import jsonable
from ..io.recording import InputError
from ..rotations import normalize
from .domain import CalibrationDomain, HeadingSpec, heading_method

__all__ = ["BodyCalibration", "SegmentCalibration", "FORMAT", "VERSION"]

FORMAT = "ergocap.body_calibration"
#: 2: the ``domain`` field (earth frame, heading method, sensors, rate) was added; version-1
#: files are still read (their heading choice was ``vcs.heading_alignment``).
VERSION = 2
READABLE_VERSIONS = (1, 2)


@dataclass
class SegmentCalibration:
    """Sensor-to-segment result for one segment.

    Attributes
    ----------
    q_TRF_BCS : numpy.ndarray, shape (4,)
        Orientation of the segment frame in the IMU case frame.
    method : str
        What produced it, e.g. ``"npose"`` or ``"mean(tpose,npose)+elbow_flexion+elbow_pronation"``.
    quality : dict
        Figures per step: ``spread_deg`` (RMS angle of the averaged quaternions around
        their mean, static poses), ``planarity`` (λ1/Σλ of the axis scatter, functional
        movements: 1 = a clean single-axis motion), ``axis_vs_static_deg`` (angle
        between the functional axis and the static estimate), ``range_deg`` …
    """

    q_TRF_BCS: np.ndarray
    method: str
    quality: dict[str, Any] = field(default_factory=dict)


@dataclass
class BodyCalibration:
    """Everything kinematics needs besides the orientations: VCS and sensor-to-segment.

    Attributes
    ----------
    q_ECS_VCS : numpy.ndarray, shape (4,)
        Virtual frame in the fusion earth frame (thesis Eq. 3).
    segments : dict of str to SegmentCalibration
    vcs : dict
        ``segment``, ``forward_axis`` and ``quality`` of the VCS estimate.
    sources : list of dict
        Every trial and window the calibration came from.
    body : dict
        Anthropometry used (``height_m``, ``model``, ``lengths_m``).
    warnings : list of str
        What the calibration found doubtful (functional axes far from the static result,
        functional movements of one joint that disagree); printed by ``calibrate-body``.
    heading : dict
        The heading stage of the session: ``config`` and the magnetometer ``prior``
        (:class:`ergocap.heading.MagnetometerPrior` as a dict) later recordings start from.
    created : str
        ISO time stamp (UTC).
    domain : CalibrationDomain
        The data the calibration applies to: earth frame and heading method of its
        trials, sensors, rate. Consumers give new data the same treatment or refuse
        (:func:`ergocap.calibration.domain.prepare`).
    """

    q_ECS_VCS: np.ndarray
    segments: dict[str, SegmentCalibration]
    vcs: dict[str, Any] = field(default_factory=dict)
    sources: list[dict[str, Any]] = field(default_factory=list)
    body: dict[str, Any] = field(default_factory=dict)
    created: str = field(default_factory=lambda: datetime.now(timezone.utc).isoformat(timespec="seconds"))
    domain: CalibrationDomain = field(default_factory=CalibrationDomain)
    warnings: list[str] = field(default_factory=list)

    def q_TRF_BCS(self, segments: list[str] | tuple[str, ...]) -> np.ndarray:
        """``(K, 4)`` sensor-to-segment quaternions in the given segment order."""
        missing = [s for s in segments if s not in self.segments]
        if missing:
            raise InputError(f"the body calibration has no entry for segments {missing}; it has {list(self.segments)}")
        return np.stack([self.segments[s].q_TRF_BCS for s in segments])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        return {
            "format": FORMAT,
            "version": VERSION,
            "units": {"quaternion": "[w, x, y, z] Hamilton, q_A_B maps B to A", "angles": "deg", "lengths": "m"},
            "created": self.created,
            "q_ECS_VCS": [float(x) for x in self.q_ECS_VCS],
            "vcs": jsonable(self.vcs),
            "segments": {
                k: {"q_TRF_BCS": [float(x) for x in v.q_TRF_BCS], "method": v.method, "quality": jsonable(v.quality)}
                for k, v in self.segments.items()
            },
            "sources": jsonable(self.sources),
            "body": jsonable(self.body),
            "domain": jsonable(self.domain.to_dict()),
            "warnings": list(self.warnings),
        }

    def save(self, path: str | Path) -> None:
        """Write the artifact as indented JSON."""
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "calibration") -> "BodyCalibration":
        """Parse and validate a dictionary produced by :meth:`to_dict`.

        Raises
        ------
        InputError
            Naming ``where`` and the field: a document of the wrong shape (a list, a
            number where an object belongs), a missing or non-unit quaternion, an
            unknown format, version or heading method.
        """
        if not isinstance(d, dict):
            raise InputError(f"{where}: expected a JSON object (a body calibration), got {type(d).__name__}")
        if d.get("format") != FORMAT:
            raise InputError(f"{where}: field 'format' is {_short(d.get('format'))}, expected {FORMAT!r}")
        version = d.get("version")
        if isinstance(version, bool) or version not in READABLE_VERSIONS:
            raise InputError(f"{where}: field 'version' is {_short(version)}; this ergocap reads versions "
                             f"{list(READABLE_VERSIONS)}")

        def quat(v: Any, field_name: str) -> np.ndarray:
            ok = isinstance(v, list) and len(v) == 4 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                             for x in v)
            a = np.asarray(v, dtype=float) if ok else np.array([])
            with np.errstate(over="ignore", invalid="ignore"):
                good = ok and bool(np.all(np.isfinite(a))) and abs(float(np.linalg.norm(a)) - 1) <= 1e-3
            if not good:
                raise InputError(f"{where}: field {field_name!r}: expected a unit quaternion [w, x, y, z], got {_short(v)}")
            # Keep the stored bits when already unit (exact round trip); else renormalise.
            return a if abs(np.linalg.norm(a) - 1) < 1e-12 else normalize(a)

        def obj(v: Any, field_name: str, kind: type = dict) -> Any:
            if not isinstance(v, kind):
                raise InputError(f"{where}: field {field_name!r} must be {'an object' if kind is dict else 'a list'}, "
                                 f"got {_short(v)}")
            return v

        segs = d.get("segments")
        if not isinstance(segs, dict) or not segs:
            raise InputError(f"{where}: field 'segments' must be a non-empty object")
        segments = {}
        for k, v in segs.items():
            v = obj(v, f"segments.{k}")
            method = v.get("method", "")
            if not isinstance(method, str):
                raise InputError(f"{where}: field 'segments.{k}.method' must be a string, got {_short(method)}")
            segments[k] = SegmentCalibration(quat(v.get("q_TRF_BCS"), f"segments.{k}.q_TRF_BCS"), method,
                                             dict(obj(v.get("quality", {}), f"segments.{k}.quality")))
        vcs = dict(obj(d.get("vcs", {}), "vcs"))
        body = dict(obj(d.get("body", {}), "body"))
        for key, lo, hi in (("height_m", 0.5, 2.6), ("mass_kg", 10.0, 400.0)):
            x = body.get(key)
            if x is not None and (isinstance(x, bool) or not isinstance(x, (int, float)) or not lo <= x <= hi):
                raise InputError(f"{where}: field 'body.{key}' is {_short(x)}; expected a number from {lo:g} to {hi:g}")
        if "lengths_m" in body:
            obj(body["lengths_m"], "body.lengths_m")
        created = d.get("created", "")
        return cls(
            q_ECS_VCS=quat(d.get("q_ECS_VCS"), "q_ECS_VCS"),
            segments=segments,
            vcs=vcs,
            sources=list(obj(d.get("sources", []), "sources", list)),
            body=body,
            created=created if isinstance(created, str) else str(created)[:64],
            domain=(CalibrationDomain.from_dict(d.get("domain"), where) if version >= 2
                    else _v1_domain(vcs, where)),
            warnings=[str(w) for w in obj(d.get("warnings", []), "warnings", list)],
        )

    @classmethod
    def load(cls, path: str | Path) -> "BodyCalibration":
        """Read an artifact written by :meth:`save`."""
        d = read_json_file(path, "calibration file")
        return cls.from_dict(d, where=f"calibration file {path}")


def _short(v: Any) -> str:
    """``repr`` of a value for a message, cut short (a field may hold a whole document)."""
    r = repr(v)
    return r if len(r) <= 80 else r[:77] + "..."


def _v1_domain(vcs: Any, where: str) -> CalibrationDomain:
    """The domain of a version-1 artifact: its heading choice was ``vcs.heading_alignment``,
    where ``vqf9d`` meant VQF's offline filter (now ``vqf9d_offline``)."""
    old = vcs.get("heading_alignment", "none") if isinstance(vcs, dict) else "none"
    name = {"vqf9d": "vqf9d_offline", "vqf9d_online": "vqf9d"}.get(str(old), str(old))
    m = heading_method(name, f"{where}: field 'vcs.heading_alignment'")
    return CalibrationDomain(m.earth("ENU"), HeadingSpec(m.name))
