"""What a body calibration applies to, and the heading treatment that travels with it.

A sensor-to-segment calibration is only valid for orientations in the earth frame it
was made in (:mod:`ergocap.frames`). :class:`CalibrationDomain` records that frame and
how it was obtained — the heading method and its parameters, the sensors and the rate —
and every consumer calls :func:`prepare` (batch) or :func:`heading_stream` (live) to give
new data the same treatment, or gets a one-line :class:`~ergocap.errors.CalibrationError`.

Heading methods (:data:`HEADING_METHODS`) make the sensors of a take share one earth
frame. Each has a batch form over a whole recording and, when it is causal, a stream
form (:class:`HeadingStream`: one update over a block of frames with explicit state)
that the live pipeline runs frame by frame; for a causal method the batch form **is**
the stream over the whole recording, so live equals batch by construction:

==============================  =====  =====================================================
method                          live   what it does
==============================  =====  =====================================================
``none``                        yes    keep the recorded orientations (each sensor's own fusion)
``magnetometer``                yes    estimate each sensor's constant heading offset to the
                                       reference sensor's fusion frame from its magnetometer
                                       (:mod:`ergocap.heading`; hard-iron prior fitted on the
                                       calibration session, gated against disturbances)
``magnetometer+constraints``,   yes    the same with (or only with) the 1- and 2-DoF joint
``constraints``                        constraints (:mod:`ergocap.heading.constraints`)
``vqf9d``                       yes    re-fuse raw acc/gyr/mag with online VQF 9D: one
                                       magnetic-north ENU frame for every sensor
``vqf9d_offline``               no     the same with VQF's acausal (forward-backward) filter
==============================  =====  =====================================================

(``vqf9d_online`` is read as ``vqf9d``. Calibrations of format version 1 said ``vqf9d``
for the offline filter; they are read as ``vqf9d_offline``.)
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Callable, Mapping, Protocol, Sequence

import numpy as np
from numpy.typing import NDArray

from ..errors import CalibrationError, ConfigError, InputError
from ..frames import SENSOR_FUSION, EarthFrame
from ..io.recording import Recording

__all__ = [
    "HeadingSpec", "CalibrationDomain", "HeadingMethod", "HeadingStream", "HEADING_METHODS", "heading_method",
    "register_heading_method", "recording_earth", "prepare", "heading_stream", "check_domain", "suit_heading",
    "STAGE_METHODS",
]

Array = NDArray[np.float64]

#: Old names of heading methods, read as their current name.
_ALIASES = {"vqf9d_online": "vqf9d"}


@dataclass(frozen=True)
class HeadingSpec:
    """A heading method and its parameters, as a suit file or a calibration names it."""

    method: str = "none"
    params: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "method", _ALIASES.get(self.method, self.method))

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {"method": self.method, "params": dict(self.params)}


class HeadingStream(Protocol):
    """The online form of a heading method for one worker's suit (explicit state).

    ``update`` takes the next block of frames in order (``time_s`` ``(B,)``, ``q_ECS_TRF``
    ``(B, S, 4)`` as recorded, and the raw ``acc``, ``gyr``, ``mag`` ``(B, S, 3)`` or None)
    and returns the block's orientations in the method's shared earth frame ``(B, S, 4)``.
    ``warnings()`` lists what the method could not correct (sensor, time span, reason).
    """

    needs_raw: bool

    def update(self, time_s: Array, q: Array, acc: Array | None, gyr: Array | None, mag: Array | None) -> Array:
        ...

    def warnings(self) -> list[str]:
        ...


@dataclass(frozen=True)
class HeadingMethod:
    """One heading method: its batch form, its stream form (None: batch only), its frame.

    Attributes
    ----------
    name : str
    batch : callable
        ``batch(recording, params, suit) -> (recording, quality dict)``: the whole take in
        the method's frame (the quality's ``warnings``: what it could not correct).
    stream : callable or None
        ``stream(segments, rate_hz, params, suit) -> HeadingStream`` for frames whose
        columns are ``segments``; None for acausal methods.
    needs_raw : tuple of str
        Raw instruments the method reads (``"acc"``, ``"gyr"``, ``"mag"``).
    enu : bool
        The output frame is East-North-Up (a magnetic-north re-fusion); else it keeps the
        vertical convention of the recorded frames (the suit's ``ecs``).
    """

    name: str
    batch: Callable[[Recording, Mapping[str, Any], Any], tuple[Recording, dict[str, Any]]]
    stream: Callable[[Sequence[str], float, Mapping[str, Any], Any], HeadingStream] | None
    needs_raw: tuple[str, ...] = ()
    enu: bool = False

    def earth(self, up: str, params: Mapping[str, Any] | None = None, suit: Any = None) -> EarthFrame:
        """The frame this method's output is in (``none`` keeps the sensors' own).

        A frame is named by what it is, not by the estimator: the heading stage's methods
        all make the reference sensor's fusion frame (``"common:<segment>"``), whichever
        evidence they use; the re-fusions make magnetic-north ENU by their filter."""
        if self.name == "none":
            return EarthFrame("sensor", up)
        if self.name in STAGE_METHODS:
            cfg = dict((params or {}).get("config", {}))
            ref = cfg.get("reference") or getattr(suit, "vcs_segment", None) or "reference"
            return EarthFrame(f"common:{ref}", up)
        return EarthFrame(self.name, "ENU" if self.enu else up)


# -- the built-in methods -------------------------------------------------------------------


def _none_batch(rec: Recording, params: Mapping[str, Any], suit: Any) -> tuple[Recording, dict[str, Any]]:
    return rec, {"method": "none"}


class _Identity:
    needs_raw = False

    def update(self, time_s: Array, q: Array, acc: Array | None, gyr: Array | None, mag: Array | None) -> Array:
        return q

    def warnings(self) -> list[str]:
        return []


class _VqfStream:
    """Online VQF 9D re-fusion (:class:`ergocap.fusion.FusionStream`) as a heading stream."""

    needs_raw = True

    def __init__(self, sensor_ids: Sequence[str], rate_hz: float, params: Mapping[str, Any]) -> None:
        from ..fusion.stream import FusionStream

        self.fusion = FusionStream(sensor_ids, rate_hz, "9d", dict(params))

    def update(self, time_s: Array, q: Array, acc: Array | None, gyr: Array | None, mag: Array | None) -> Array:
        if acc is None or gyr is None or mag is None:
            # A frame without raw data cannot be re-fused: a gap, never the un-aligned value.
            n, s = q.shape[:2]
            nan = np.full((n, s, 3), np.nan)
            acc = nan if acc is None else acc
            gyr = nan if gyr is None else gyr
            mag = nan if mag is None else mag
        return self.fusion.update(gyr, acc, mag)

    def warnings(self) -> list[str]:
        return []


def _vqf_batch(offline: bool) -> Callable[[Recording, Mapping[str, Any], Any], tuple[Recording, dict[str, Any]]]:
    def run(rec: Recording, params: Mapping[str, Any], suit: Any) -> tuple[Recording, dict[str, Any]]:
        from .heading import align_headings

        out, quality = align_headings(rec, "vqf9d" if offline else "vqf9d_online", params=dict(params) or None)
        q = quality.to_dict()
        q["warnings"] = list(q.get("problems", []))
        return out, q

    return run


def _stage_parts(params: Mapping[str, Any]) -> tuple[Any, Any, Any]:
    """The heading stage's config, session prior and joint constraints from a heading spec's
    params. The joint axes come from the body calibration (:func:`with_joint_axes`); without
    them (the calibration session itself, before there is a calibration) a constraints
    method uses the magnetometer alone."""
    from ..heading import HeadingConfig, MagnetometerPrior
    from ..heading.constraints import JointConstraints, axes_from_list

    cfg = HeadingConfig.from_table(dict(params.get("config", {})), where="heading method parameters")
    p = params.get("prior")
    prior = MagnetometerPrior.from_dict(dict(p), "calibration heading prior") if p else None
    axes = params.get("joint_axes")
    jc = JointConstraints(axes_from_list(axes)) if cfg.uses_constraints and axes else None
    return cfg, prior, jc


def with_joint_axes(spec: HeadingSpec, calibration: Any, segments: Sequence[str]) -> HeadingSpec:
    """The heading spec with the joint axes of ``calibration`` for a constraints method (else unchanged).

    The constraints of the elbow, wrist, knee and ankle need each joint's axes in the two
    sensors' case frames, which only the body calibration knows; stored with the method,
    they travel with the artifact to every later take, batch and live.
    """
    if spec.method not in ("magnetometer+constraints", "constraints"):
        return spec
    from ..heading.constraints import axes_to_list, joint_constraints

    return HeadingSpec(spec.method, {**dict(spec.params), "joint_axes": axes_to_list(joint_constraints(calibration, segments))})


def _stage_batch(rec: Recording, params: Mapping[str, Any], suit: Any) -> tuple[Recording, dict[str, Any]]:
    from ..heading import apply_heading

    cfg, prior, jc = _stage_parts(params)
    out, rep = apply_heading(rec, suit, prior, cfg, constraints=jc)
    return out, {"method": cfg.method, "warnings": [str(w) for w in rep.warnings], "report": rep.to_dict()}


class _StageStream:
    """The heading stage's online estimator (:class:`ergocap.heading.HeadingEstimator`) for
    frames whose columns are segments: the batch path's update, block by block."""

    needs_raw = True

    def __init__(self, segments: Sequence[str], rate_hz: float, params: Mapping[str, Any], suit: Any) -> None:
        from ..heading import HeadingEstimator

        cfg, prior, jc = _stage_parts(params)
        ref = cfg.reference or getattr(suit, "vcs_segment", None)
        bound = None if jc is None else jc.for_recording(list(segments), rate_hz, cfg)
        self.estimator = HeadingEstimator(list(segments), rate_hz, cfg, reference=ref, prior=prior, constraints=bound)

    def update(self, time_s: Array, q: Array, acc: Array | None, gyr: Array | None, mag: Array | None) -> Array:
        # As estimate_headings feeds it: orientations, magnetometer and gyroscope.
        return self.estimator.update(time_s, q, mag, gyr).q

    def warnings(self) -> list[str]:
        return [str(w) for w in self.estimator.report().warnings]


HEADING_METHODS: dict[str, HeadingMethod] = {}


def register_heading_method(method: HeadingMethod) -> None:
    """Add (or replace) a heading method; its name becomes valid in suits and calibrations."""
    HEADING_METHODS[method.name] = method


register_heading_method(HeadingMethod("none", _none_batch, lambda segs, rate, p, suit: _Identity()))
register_heading_method(HeadingMethod("vqf9d", _vqf_batch(False), lambda segs, rate, p, suit: _VqfStream(segs, rate, p),
                                      ("acc", "gyr", "mag"), enu=True))
register_heading_method(HeadingMethod("vqf9d_offline", _vqf_batch(True), None, ("acc", "gyr", "mag"), enu=True))
for _m, _raw in (("magnetometer", ("mag",)), ("magnetometer+constraints", ("mag",)), ("constraints", ())):
    register_heading_method(HeadingMethod(_m, _stage_batch, lambda segs, rate, p, suit: _StageStream(segs, rate, p, suit),
                                          _raw))

#: Methods of the heading stage (:mod:`ergocap.heading`): their parameters are a
#: ``HeadingConfig`` and the calibration session's magnetometer prior.
STAGE_METHODS = ("magnetometer", "magnetometer+constraints", "constraints")


def heading_method(name: str, where: str = "heading method") -> HeadingMethod:
    """The registered method called ``name`` (aliases accepted); ConfigError naming the known ones."""
    m = HEADING_METHODS.get(_ALIASES.get(name, name))
    if m is None:
        raise ConfigError(f"{where}: {name!r} is not a heading method; expected one of {sorted(HEADING_METHODS)}")
    return m


# -- the domain --------------------------------------------------------------------------------


@dataclass
class CalibrationDomain:
    """The data a body calibration was made from, hence the data it applies to.

    Attributes
    ----------
    earth : EarthFrame
        Frame of the orientations the calibration was computed in.
    heading : HeadingSpec
        How they were brought into it; applied again to every take it is used on.
    body_frame : str
        ``"TRF"`` (IMU orientations) or ``"BCS"`` (segment-level streams, identity calibration).
    sensor_ids : dict of str to str
        Segment → sensor id in the calibration trials (informative: a suit's globs may
        match other ids in other takes).
    rate_hz : float or None
        Sample rate of the calibration trials.
    format : str or None
        Reader of the calibration trials.
    """

    earth: EarthFrame = SENSOR_FUSION
    heading: HeadingSpec = field(default_factory=HeadingSpec)
    body_frame: str = "TRF"
    sensor_ids: dict[str, str] = field(default_factory=dict)
    rate_hz: float | None = None
    format: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON form (the artifact's ``domain`` field)."""
        return {"earth": self.earth.to_dict(), "heading": self.heading.to_dict(), "body_frame": self.body_frame,
                "sensor_ids": dict(self.sensor_ids), "rate_hz": self.rate_hz, "format": self.format}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "calibration") -> "CalibrationDomain":
        """Parse :meth:`to_dict`'s form; unknown heading methods are refused."""
        if not isinstance(d, Mapping):
            raise InputError(f"{where}: field 'domain' must be an object")
        h = d.get("heading", {})
        if not isinstance(h, Mapping) or not isinstance(h.get("method", "none"), str):
            raise InputError(f"{where}: field 'domain.heading' must be {{'method': str, 'params': {{}}}}")
        params = h.get("params", {})
        if not isinstance(params, Mapping):
            raise InputError(f"{where}: field 'domain.heading.params' must be an object")
        spec = HeadingSpec(str(h.get("method", "none")), dict(params))
        heading_method(spec.method, f"{where}: field 'domain.heading.method'")
        if "joint_axes" in params:  # checked when read, not first when a take is corrected
            from ..heading.constraints import axes_from_list

            axes_from_list(params["joint_axes"], f"{where}: field 'domain.heading.params'")
        bf = d.get("body_frame", "TRF")
        if bf not in ("TRF", "BCS"):
            raise InputError(f"{where}: field 'domain.body_frame' is {bf!r}, expected 'TRF' or 'BCS'")
        ids = d.get("sensor_ids", {})
        rate = d.get("rate_hz")
        if not isinstance(ids, Mapping) or (rate is not None and (isinstance(rate, bool) or not isinstance(rate, (int, float))
                                                                 or not 0 < rate < 1e6)):
            raise InputError(f"{where}: field 'domain': sensor_ids must be an object and rate_hz a positive number")
        if d.get("format") is not None and not isinstance(d.get("format"), str):
            raise InputError(f"{where}: field 'domain.format' must be a string")
        return cls(EarthFrame.from_dict(d.get("earth", {}), f"{where}: field 'domain.earth'"), spec, bf,
                   {str(k): str(v) for k, v in ids.items()}, None if rate is None else float(rate),
                   None if d.get("format") is None else str(d.get("format")))

    def describe(self) -> str:
        """One line: the frame and the heading method."""
        def short(k: str, v: Any) -> str:
            # A parameter table (the heading stage's config, its session prior) is summarised:
            # the whole of it is in the artifact, one line is for a person to read.
            if k == "joint_axes" and isinstance(v, list):
                return "joint constraints of " + (", ".join(str(a.get("joint")) for a in v if isinstance(a, Mapping)) or "no joint")
            if not isinstance(v, Mapping):
                return f"{k}={v}"
            if k == "prior":
                return (f"session prior of {len(v.get('sensors', {}))} sensors from "
                        f"{len(v.get('sources', []))} recordings")
            ref = v.get("reference")
            return f"{k}: {len(v)} settings" + (f", reference {ref}" if ref is not None else "")

        p = ", ".join(short(k, v) for k, v in self.heading.params.items())
        return f"{self.earth.describe()}; heading method {self.heading.method!r}" + (f" ({p})" if p else "")


def suit_heading(suit: Any, override: "HeadingSpec | str | None" = None) -> HeadingSpec:
    """The heading method a suit file asks for, with its parameters, unless overridden.

    The ``[heading]`` table names the method (``method = …``) and its parameters; the older
    top-level ``heading_alignment`` key is read as the method when there is no table.
    For the heading stage's methods the parameters are validated here
    (``{"config": HeadingConfig}``; the calibration adds its session ``prior``).

    Raises
    ------
    ConfigError
        An unknown method, a bad parameter, or a ``[heading]`` method and a
        ``heading_alignment`` that disagree.
    """
    where = f"suit {getattr(suit, 'path', None) or getattr(suit, 'name', '')}"
    table = dict(getattr(suit, "heading", {}) or {})
    legacy = _ALIASES.get(str(getattr(suit, "heading_alignment", "none") or "none"),
                          str(getattr(suit, "heading_alignment", "none") or "none"))
    named = _ALIASES.get(str(table.get("method", legacy)), str(table.get("method", legacy)))
    if "method" in table and legacy != "none" and legacy != named:
        raise ConfigError(f"{where}: [heading] method = {named!r} but heading_alignment = {legacy!r}: name the method once")
    if isinstance(override, HeadingSpec):
        spec = override
    else:
        method = _ALIASES.get(str(override), str(override)) if override is not None else named
        heading_method(method, f"{where}: heading method")
        if method in STAGE_METHODS:
            from ..heading import HeadingConfig

            own = dict(table) if named == method else {}
            own["method"] = method
            cfg = HeadingConfig.from_table(own, where=f"{where}: [heading]")
            segs = getattr(suit, "segments", None)
            if cfg.reference is not None and segs is not None and cfg.reference not in segs:
                raise ConfigError(f"{where}: [heading] reference = {cfg.reference!r} has no sensor in [segments]")
            spec = HeadingSpec(method, {"config": cfg.to_dict()})
        else:
            params = {k: v for k, v in table.items() if k != "method"} if named == method else {}
            spec = HeadingSpec(method, params)
    heading_method(spec.method, f"{where}: heading method")
    return spec


def recording_earth(rec: Recording, up: str = "ENU") -> EarthFrame:
    """The earth frame of a recording: its own tag, else each sensor's fusion frame (``up`` from the suit)."""
    return rec.earth if rec.earth is not None else EarthFrame("sensor", up)


def check_domain(rec: Recording, domain: CalibrationDomain, up: str = "ENU") -> None:
    """Raise :class:`CalibrationError` unless ``rec`` is in the calibration's frame."""
    e = recording_earth(rec, up)
    if e.heading != domain.earth.heading:
        where = rec.source.get("path", "recording")
        raise CalibrationError(
            f"{where}: the orientations are in {e.describe()}, the calibration was made in {domain.earth.describe()}; "
            f"read the take as the calibration says (heading method {domain.heading.method!r}) or recalibrate"
        )


def prepare(rec: Recording, heading: HeadingSpec, suit: Any, strict: bool = False) -> tuple[Recording, dict[str, Any]]:
    """A take in the frame a heading method makes (batch form).

    Parameters
    ----------
    rec : Recording
        As read (each sensor's own fusion), or already in the method's frame (returned
        unchanged: preparing twice is harmless).
    heading : HeadingSpec
    suit : Suit
        Maps the take's columns to segments; its ``ecs`` is the vertical of the recorded frames.
    strict : bool
        Raise instead of flagging when the method reports that its evidence fails.

    Returns
    -------
    recording : Recording
        With ``earth`` set and the method's figures in ``source["heading_quality"]``.
    quality : dict
        The method's own figures, ``warnings`` among them (``{}`` when nothing was done).

    Raises
    ------
    CalibrationError
        The take is in another shared frame than the method's.
    InputError
        The method needs raw data the take lacks (names the instruments).
    """
    up = getattr(suit, "ecs", "ENU") if not isinstance(suit, str) else suit
    m = heading_method(heading.method)
    have = recording_earth(rec, up)
    target = m.earth(up, heading.params, suit)
    if m.name == "none" or have == target:  # "none" keeps whatever frame the take is in
        return (rec if rec.earth is not None else replace(rec, earth=have)), {}
    if have.shared:
        raise CalibrationError(
            f"{rec.source.get('path', 'recording')}: the orientations are already in {have.describe()}; heading method "
            f"{m.name!r} starts from each sensor's own fusion frame"
        )
    missing = [k for k in m.needs_raw if getattr(rec, k) is None]
    if missing:
        raise InputError(
            f"{rec.source.get('path', 'recording')}: heading method {m.name!r} needs the raw {', '.join(missing)} "
            "(export the raw accelerometer, gyroscope and magnetometer with the orientation)"
        )
    out, quality = m.batch(rec, heading.params, suit)
    if strict and (quality.get("consistent") is False or quality.get("warnings")):
        raise CalibrationError(f"{rec.source.get('path', 'recording')}: heading method {m.name!r}: "
                               + "; ".join(quality.get("warnings") or quality.get("problems", [])))
    source = dict(out.source)
    source["heading_quality"] = quality
    return replace(out, earth=target, source=source), quality


def heading_stream(heading: HeadingSpec, segments: Sequence[str], rate_hz: float | None,
                   where: str = "live pipeline", suit: Any = None) -> HeadingStream:
    """The stream form of a calibration's heading method, for frames whose columns are ``segments``.

    Raises
    ------
    CalibrationError
        The method is acausal (batch only) or the stream's rate is unknown.
    """
    m = heading_method(heading.method)
    if m.stream is None:
        live = sorted(k for k, v in HEADING_METHODS.items() if v.stream is not None)
        raise CalibrationError(
            f"{where}: the calibration's heading method {m.name!r} is acausal (batch only) and cannot run live; "
            f"recalibrate with one of {live}"
        )
    if m.name != "none" and not rate_hz:
        raise CalibrationError(f"{where}: heading method {m.name!r} needs the stream's sample rate (set rate_hz)")
    if m.name in STAGE_METHODS and suit is None:
        raise CalibrationError(f"{where}: heading method {m.name!r} needs the suit (its reference segment)")
    return m.stream(tuple(segments), float(rate_hz or 0.0), heading.params, suit)
