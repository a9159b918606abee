"""Xsens MVN ``.mvnx`` (XML) exports: sensor and segment orientations.

Fields read, as in the published MVNX schema (``http://www.xsens.com/mvn/mvnx``,
``<mvnx version="4">``; elements may be namespaced or not):

- ``subject@frameRate`` — sample rate (Hz);
- ``subject/segments/segment@label`` — segment order of the per-frame segment data;
- ``subject/sensors/sensor@label`` — sensor order of the per-frame sensor data;
- ``subject/frames/frame`` with ``@type`` (``normal`` for data; ``identity``, ``tpose``,
  ``tpose-isb`` … are calibration frames and are skipped), ``@time`` (ms since the start
  of the take), ``@index`` (frame number; a jump is a gap);
- ``frame/orientation`` — ``4 × segmentCount`` numbers, ``q0 q1 q2 q3`` = ``[w, x, y, z]``
  of each segment in MVN's global frame;
- ``frame/position`` — ``3 × segmentCount`` segment origins, metres;
- ``frame/sensorOrientation`` — ``4 × sensorCount`` numbers, each sensor in the global frame.

MVN's global frame is z up, x to magnetic north (unless a heading reset was applied),
y west: ``ecs = "NWU"``. Other per-frame elements (joint angles, free accelerations …)
are not read.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._streams import Stream, align
from ._text import is_float as _is_float
from ._text import open_text
from .recording import UNIT_NORM_TOLERANCE, InputError, Recording, check_quaternions, check_rate

__all__ = ["read_mvnx", "read_mvnx_segments", "MvnxSegments", "looks_like_mvnx"]

FORMAT = "mvnx"
Array = NDArray[np.float64]


@dataclass
class MvnxSegments:
    """Segment kinematics of an MVNX take (data frames only).

    Attributes
    ----------
    time_s : numpy.ndarray, shape (N,)
        From 0 at the first data frame.
    labels : tuple of str
        Segment labels (K), in file order.
    quat : numpy.ndarray, shape (N, K, 4)
        Segment orientations in the MVN global frame (NWU), ``[w, x, y, z]``; NaN in gaps.
    position_m : numpy.ndarray, shape (N, K, 3) or None
        Segment origins in metres.
    rate_hz : float
    source : dict
    """

    time_s: Array
    labels: tuple[str, ...]
    quat: Array
    position_m: Array | None
    rate_hz: float
    source: dict[str, Any] = field(default_factory=dict)


def looks_like_mvnx(head: str) -> bool:
    """True if the start of a text file looks like an MVNX document."""
    return "<mvnx" in head[:4096]


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _parse(path: str | Path) -> dict[str, Any]:
    """Stream through the XML once, keeping only what the readers need."""
    import xml.etree.ElementTree as ET  # here: read_trial imports this module to sniff formats, not to parse XML

    where = str(path)
    out: dict[str, Any] = {"segments": [], "sensors": [], "frames": [], "skipped": {}, "attrs": {}}
    frame: dict[str, Any] | None = None
    n = 0
    try:
        with open_text(path) as f:
            for event, el in ET.iterparse(f, events=("start", "end")):
                tag = _local(el.tag)
                if event == "start":
                    if tag == "frame":
                        frame = {"attrs": dict(el.attrib)}
                    continue
                if tag == "mvnx":
                    out["version"] = el.attrib.get("version")
                elif tag == "subject":
                    out["attrs"] = dict(el.attrib)
                elif tag == "segment" and frame is None:
                    out["segments"].append(el.attrib.get("label"))
                elif tag == "sensor" and frame is None:
                    out["sensors"].append(el.attrib.get("label"))
                elif frame is not None and tag in ("orientation", "position", "sensorOrientation"):
                    frame[tag] = el.text or ""
                elif tag == "frame" and frame is not None:
                    n += 1
                    kind = frame["attrs"].get("type", "normal")
                    if kind == "normal":
                        frame["n"] = n
                        out["frames"].append(frame)
                    else:
                        out["skipped"][kind] = out["skipped"].get(kind, 0) + 1
                    frame = None
                    el.clear()
    except ET.ParseError as e:
        raise InputError(f"{where}: line {e.position[0]}: not well-formed MVNX XML ({e})") from None
    except (OSError, EOFError) as e:
        raise InputError(f"{where}: cannot read: {e}") from None
    if "version" not in out:
        raise InputError(f"{where}: no <mvnx> root element; expected an MVNX document")
    if not out["frames"]:
        raise InputError(f"{where}: no <frame type=\"normal\"> data frames (calibration frames only: {out['skipped']})")
    return out


def _numbers(where: str, frames: list[dict[str, Any]], tag: str, k: int, width: int) -> Array:
    out = np.full((len(frames), k, width), np.nan)
    for i, fr in enumerate(frames):
        text = fr.get(tag)
        if text is None:
            raise InputError(f"{where}: frame {fr['n']} (time {fr['attrs'].get('time')}): no <{tag}> element")
        try:
            v = np.array(text.split(), dtype=float)
        except ValueError:
            bad = next(x for x in text.split() if not _is_float(x))
            raise InputError(f"{where}: frame {fr['n']}: <{tag}>: expected numbers, got {bad!r}") from None
        if v.size != k * width:
            raise InputError(
                f"{where}: frame {fr['n']}: <{tag}> has {v.size} numbers, expected {width} per item × {k} = {k * width}"
            )
        out[i] = v.reshape(k, width)
    return out


def _unit(where: str, q: Array, frames: list[dict[str, Any]], tag: str, labels: list[str]) -> Array:
    """Reject non-unit quaternions naming the frame and item (MVNX has no useful line numbers)."""
    with np.errstate(over="ignore", invalid="ignore"):
        n = np.linalg.norm(q, axis=-1)
    bad = np.argwhere(np.all(np.isfinite(q), axis=-1) & ~(np.abs(n - 1.0) <= UNIT_NORM_TOLERANCE))
    if bad.size:
        i, j = (int(x) for x in bad[0])
        raise InputError(
            f"{where}: frame {frames[i]['n']} (time {frames[i]['attrs'].get('time')} ms): <{tag}> of {labels[j]!r}: "
            f"quaternion norm {n[i, j]:.4g}, expected a unit quaternion w x y z"
        )
    return check_quaternions(q, f"{where}: <{tag}>")



def _timing(where: str, p: dict[str, Any]) -> tuple[float, NDArray[np.int64], Array]:
    try:
        rate = float(p["attrs"]["frameRate"])
    except (KeyError, ValueError):
        raise InputError(f"{where}: <subject frameRate=…>: expected the frame rate in Hz") from None
    rate = check_rate(rate, f"{where}: <subject frameRate={p['attrs'].get('frameRate')!r}>")
    frames = p["frames"]
    try:
        t = np.array([float(fr["attrs"]["time"]) for fr in frames]) * 1e-3
    except (KeyError, ValueError):
        bad = next(fr for fr in frames if not _is_float(fr["attrs"].get("time", "")))
        raise InputError(f"{where}: frame {bad['n']}: time={bad['attrs'].get('time')!r}: expected milliseconds") from None
    if not np.all(np.isfinite(t)):
        bad = frames[int(np.argmax(~np.isfinite(t)))]
        raise InputError(f"{where}: frame {bad['n']}: time={bad['attrs'].get('time')!r}: expected finite milliseconds")
    if all("index" in fr["attrs"] for fr in frames):
        for fr in frames:
            v = fr["attrs"]["index"]
            if not (v.isascii() and v.strip().lstrip("-").isdigit()) or len(v) > 12:
                raise InputError(f"{where}: frame {fr['n']}: index={v!r}: expected a frame number")
        idx = np.array([int(fr["attrs"]["index"]) for fr in frames], dtype=np.int64)
    else:
        with np.errstate(invalid="ignore", over="ignore"):
            steps = (t - t[0]) * rate
        if np.abs(steps).max(initial=0) > 1e12:
            raise InputError(f"{where}: frame times span {np.ptp(t):g} s at {rate:g} Hz; expected a take")
        idx = np.round(steps).astype(np.int64)
    return rate, idx, t


def _streams(where: str, labels: list[str], q: Array, idx: NDArray[np.int64], t: Array, rate: float, lines) -> list[Stream]:
    return [
        Stream(
            sensor_id=lab, file=where, quat=q[:, j], lines=lines, counter=idx, counter_shared=True,
            stamp_s=t, rate_hz=rate,
        )
        for j, lab in enumerate(labels)
    ]


def read_mvnx(path: str | Path) -> Recording:
    """Read the sensor orientations of an MVNX file.

    Parameters
    ----------
    path : str or Path
        ``.mvnx`` or gzipped.

    Returns
    -------
    Recording
        One column per ``<sensor label>`` (ids = labels), ``quat`` from
        ``<sensorOrientation>`` (``q_ECS_TRF``, ECS = MVN global frame, ``"NWU"``);
        calibration frames skipped; a jump of the frame ``index`` is a NaN gap.

    Raises
    ------
    InputError
        Malformed XML (with its line), missing sensors or elements, wrong number count.
    """
    where = str(path)
    p = _parse(path)
    labels = p["sensors"]
    if not labels:
        raise InputError(f"{where}: no <sensors><sensor label=…/></sensors>; expected the sensor list of the subject")
    rate, idx, t = _timing(where, p)
    q = _numbers(where, p["frames"], "sensorOrientation", len(labels), 4)
    nums = np.array([fr["n"] for fr in p["frames"]], dtype=np.int64)
    q = _unit(where, q, p["frames"], "sensorOrientation", labels)
    src = {"mvnx_version": p["version"], "subject": p["attrs"], "skipped_frames": p["skipped"], "first_frame_time_ms": t[0] * 1e3}
    return align(_streams(where, labels, q, idx, t, rate, nums), FORMAT, ecs="NWU", source=src)


def read_mvnx_segments(path: str | Path) -> MvnxSegments:
    """Read the segment orientations (and positions) of an MVNX file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    MvnxSegments
        Orientations from ``<orientation>``, positions from ``<position>`` (None if
        absent), data frames only, on the same time base as :func:`read_mvnx`.
    """
    where = str(path)
    p = _parse(path)
    labels = p["segments"]
    if not labels:
        raise InputError(f"{where}: no <segments><segment label=…> list; expected the segment list of the subject")
    rate, idx, t = _timing(where, p)
    nums = np.array([fr["n"] for fr in p["frames"]], dtype=np.int64)
    q = _unit(where, _numbers(where, p["frames"], "orientation", len(labels), 4), p["frames"], "orientation", labels)
    has_pos = all("position" in fr for fr in p["frames"])
    pos = _numbers(where, p["frames"], "position", len(labels), 3) if has_pos else None
    streams = _streams(where, labels, q, idx, t, rate, nums)
    if pos is not None:
        for j, s in enumerate(streams):
            s.extra["position_m"] = pos[:, j]
    rec = align(streams, FORMAT, ecs="NWU")
    return MvnxSegments(
        time_s=rec.time_s,
        labels=tuple(labels),
        quat=rec.quat,
        position_m=rec.source.get("position_m"),
        rate_hz=rec.rate_hz,
        source={"format": FORMAT, "files": [where], "ecs": "NWU", "mvnx_version": p["version"], "subject": p["attrs"]},
    )
