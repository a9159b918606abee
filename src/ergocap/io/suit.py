"""Suit files (TOML): which IMU sits on which body segment, and what frame it reports in.

Example (``examples/upperlimb_imu_optical/suit.toml``)::

    name = "upperlimb_imu_optical"
    format = "movella_dot"        # reader used for the per-sensor files of a trial folder
    ecs = "ENU"                   # fusion earth frame: ENU, NWU (z up) or NED (z down)
    heading_alignment = "none"    # or "vqf9d": re-fuse raw acc/gyr/mag so that all IMUs
                                  # share one magnetic-north frame (ergocap.calibration.heading)

    [heading]                     # optional: how every IMU is brought into one earth frame
    method = "magnetometer"       # per recording from the magnetometers (ergocap.heading), or
                                  # "vqf9d" (re-fuse raw data), "none" (keep each fusion's frame)

    [vcs]                         # the heading-free virtual frame of thesis Eq. 3
    segment = "chest"             # the IMU whose mounting is known
    forward_axis = "-z"           # axis of that IMU's case that points anteriorly when worn
    heading = "elbow_flexion"     # optional: take the heading from this functional movement's
                                  # medio-lateral axis instead (when the IMU's yaw on the body
                                  # is not known well)

    [segments]
    chest = "1TRK_*"              # file-name glob, or a sensor id
    right_upper_arm = "3RUA_*"

    [subject]                     # optional
    height_m = 1.75
    model = "drillis_contini"     # or "deleva_male", "deleva_female"
    [subject.lengths_m]           # measured lengths override the model
    right_forearm = 0.27
"""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..segments import SEGMENTS
from .files import read_toml_file
from ..errors import ConfigError
from .recording import InputError, Recording

__all__ = ["Suit", "load_suit", "parse_axis", "ECS_UP"]

#: Up direction (opposite to gravity) in each supported fusion earth frame.
ECS_UP: dict[str, tuple[float, float, float]] = {
    "ENU": (0.0, 0.0, 1.0),
    "NWU": (0.0, 0.0, 1.0),
    "NED": (0.0, 0.0, -1.0),
    "YUP": (0.0, 1.0, 0.0),  # e.g. Shadow: x south, y up, z west
}

_AXES = {"x": 0, "y": 1, "z": 2}
#: Functional movements about a medio-lateral axis, usable to fix the VCS heading.
_HEADING_MOVEMENTS = ("elbow_flexion", "knee_flexion", "ankle_flexion")
#: Keys of ergocap.calibration.heading.HEADING_ALIGNMENTS (a literal: importing it here would be circular).
HEADING_ALIGNMENTS = ("none", "vqf9d", "vqf9d_online", "vqf9d_offline")


def parse_axis(text: str, where: str = "axis") -> np.ndarray:
    """Parse ``"x"``, ``"-z"`` … into a unit 3-vector; a list of 3 numbers is accepted too.

    Parameters
    ----------
    text : str or sequence of float
    where : str
        Field name for error messages.

    Returns
    -------
    numpy.ndarray, shape (3,)
    """
    if isinstance(text, (list, tuple)):
        v = np.asarray(text, dtype=float)
        if v.shape != (3,) or not np.linalg.norm(v) > 0:
            raise ConfigError(f"{where}: expected 3 numbers with non-zero length, got {text!r}")
        return v / np.linalg.norm(v)
    t = str(text).strip().lower()
    sign = -1.0 if t.startswith("-") else 1.0
    t = t.lstrip("+-")
    if t not in _AXES:
        raise ConfigError(f"{where}: expected one of x, y, z, -x, -y, -z, got {text!r}")
    v = np.zeros(3)
    v[_AXES[t]] = sign
    return v


@dataclass(frozen=True)
class Suit:
    """A parsed suit file.

    Attributes
    ----------
    name : str
    segments : dict of str to str
        Segment name -> sensor id or file-name glob.
    ecs : str
        Fusion earth frame convention (key of :data:`ECS_UP`).
    vcs_segment : str
        Segment whose IMU defines the virtual frame VCS.
    vcs_forward_axis : numpy.ndarray, shape (3,)
        Axis of that IMU (in its TRF) that points anteriorly.
    vcs_heading : str or None
        Functional movement whose medio-lateral axis fixes the VCS heading.
    heading_alignment : str
        The older way to name a heading method (``"none"``, ``"vqf9d"``…); ``[heading]
        method`` is the current one.
    heading : dict
        The ``[heading]`` table as written: ``method`` (a heading method of
        :mod:`ergocap.calibration.domain`: ``none``, ``vqf9d``, ``vqf9d_offline``,
        ``magnetometer``, …) and its parameters. Parsed and validated by
        :func:`ergocap.calibration.domain.suit_heading` (the pipeline does it at once).
    format : str or None
        Reader for per-sensor files.
    subject : dict
        Optional ``height_m``, ``mass_kg``, ``model``, ``lengths_m``.
    path : Path or None
        Where the suit was read from.
    """

    name: str
    segments: dict[str, str]
    ecs: str = "ENU"
    vcs_segment: str = "pelvis"
    vcs_forward_axis: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    vcs_heading: str | None = None
    heading_alignment: str = "none"
    heading: dict[str, Any] = field(default_factory=dict)
    format: str | None = None
    subject: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None

    @property
    def ecs_up(self) -> np.ndarray:
        """Unit up vector in the fusion earth frame."""
        return np.array(ECS_UP[self.ecs])

    def match(self, recording: Recording) -> dict[str, int]:
        """Map every segment of the suit to a column of ``recording``.

        A segment's entry matches a sensor whose id equals it, or whose id or file
        name (``recording.source["files"]``) matches it as a glob.

        Raises
        ------
        InputError
            If a segment matches no sensor or several.
        """
        files = recording.source.get("files") or [""] * len(recording.sensor_ids)
        out: dict[str, int] = {}
        for seg, pat in self.segments.items():
            hits = [
                j
                for j, (sid, f) in enumerate(zip(recording.sensor_ids, files))
                if sid == pat or fnmatch.fnmatch(sid, pat) or fnmatch.fnmatch(Path(str(f)).name, pat)
            ]
            where = f"suit {self.path or self.name}: segments.{seg} = {pat!r}"
            if not hits:
                raise InputError(
                    f"{where} matches no sensor of the trial; it has ids {list(recording.sensor_ids)}"
                    + (f" and files {[Path(str(f)).name for f in files]}" if any(files) else "")
                )
            if len(hits) > 1:
                raise InputError(f"{where} matches several sensors: {[recording.sensor_ids[j] for j in hits]}")
            out[seg] = hits[0]
        return out


def load_suit(path: str | Path) -> Suit:
    """Read a suit TOML file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    Suit

    Raises
    ------
    InputError
        The file cannot be read or parsed.
    ConfigError
        Naming the file and the field that is missing or malformed.
    """
    path = Path(path)
    data = read_toml_file(path, "suit file")
    where = f"suit file {path}"

    def table(d: Any, key: str) -> dict[str, Any]:
        v = d.get(key, {})
        if not isinstance(v, dict):
            raise ConfigError(f"{where}: [{key}] must be a table, got {type(v).__name__}")
        return v

    def text(d: Any, key: str, default: str | None, field_name: str | None = None) -> str | None:
        v = d.get(key, default)
        if v is not None and not isinstance(v, str):
            raise ConfigError(f"{where}: {field_name or key} = {v!r}: expected a string")
        return v

    segs = data.get("segments")
    if not isinstance(segs, dict) or not segs:
        raise ConfigError(f"{where}: needs a [segments] table mapping segment names to sensor ids or globs")
    for seg, pat in segs.items():
        if seg not in SEGMENTS:
            raise ConfigError(f"{where}: segments.{seg}: unknown segment; expected one of {list(SEGMENTS)}")
        if not isinstance(pat, str) or not pat:
            raise ConfigError(f"{where}: segments.{seg}: expected a sensor id or file glob string")
    ecs = str(text(data, "ecs", "ENU")).upper()
    if ecs not in ECS_UP:
        raise ConfigError(f"{where}: ecs = {ecs!r}: expected one of {list(ECS_UP)}")
    vcs = table(data, "vcs")
    vseg = text(vcs, "segment", "pelvis" if "pelvis" in segs else "chest", "vcs.segment")
    if vseg not in segs:
        raise ConfigError(f"{where}: vcs.segment = {vseg!r} has no sensor in [segments]")
    fwd = vcs.get("forward_axis", "x")
    if not isinstance(fwd, (str, list)):
        raise ConfigError(f"{where}: vcs.forward_axis = {fwd!r}: expected x, y, z, -x, -y, -z or 3 numbers")
    try:
        fwd = parse_axis(fwd, where=f"{where}: vcs.forward_axis")
    except (TypeError, ValueError) as e:
        if isinstance(e, ConfigError):
            raise
        raise ConfigError(f"{where}: vcs.forward_axis = {fwd!r}: expected x, y, z, -x, -y, -z or 3 numbers") from None
    if not np.all(np.isfinite(fwd)):
        raise ConfigError(f"{where}: vcs.forward_axis: expected finite numbers")
    heading = text(vcs, "heading", None, "vcs.heading")
    if heading is not None and heading not in _HEADING_MOVEMENTS:
        raise ConfigError(f"{where}: vcs.heading = {heading!r}: expected one of {list(_HEADING_MOVEMENTS)}")
    alignment = text(data, "heading_alignment", "none")
    if alignment not in HEADING_ALIGNMENTS:
        raise ConfigError(f"{where}: heading_alignment = {alignment!r}: expected one of {list(HEADING_ALIGNMENTS)}")
    heading_table = table(data, "heading")
    fmt = text(data, "format", None)
    name = text(data, "name", path.stem)
    subject = table(data, "subject")
    lengths = subject.get("lengths_m", {})
    if not isinstance(lengths, dict):
        raise ConfigError(f"{where}: subject.lengths_m must be a table of segment lengths in metres")
    for seg, v in lengths.items():
        if seg not in SEGMENTS:
            raise ConfigError(f"{where}: subject.lengths_m.{seg}: unknown segment")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 < v < 3.0:
            raise ConfigError(f"{where}: subject.lengths_m.{seg} = {v!r}: expected a length in metres (0-3)")
    for key, lo, hi in (("height_m", 0.5, 2.6), ("mass_kg", 10.0, 400.0)):
        v = subject.get(key)
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not lo <= v <= hi):
            raise ConfigError(f"{where}: subject.{key} = {v!r}: expected a number from {lo:g} to {hi:g}")
    if "model" in subject and not isinstance(subject["model"], str):
        raise ConfigError(f"{where}: subject.model = {subject['model']!r}: expected a model name")
    return Suit(
        name=str(name),
        segments=dict(segs),
        ecs=ecs,
        vcs_segment=vseg,
        vcs_forward_axis=fwd,
        vcs_heading=heading,
        heading_alignment=alignment,
        heading=dict(heading_table),
        format=fmt,
        subject=subject,
        path=path,
    )
