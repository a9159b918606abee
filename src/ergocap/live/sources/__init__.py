"""Live sources: everything that turns a stream into :class:`~ergocap.live.types.SensorPacket`\\ s.

=====================  ==============================================================
``--source``           source
=====================  ==============================================================
``replay:PATH[@SPEED]``  :class:`ReplaySource` — a take (anything ``read_trial`` reads) or a
                       live recording folder; SPEED 1 (default), 10, ``max``
``mvn-udp:[HOST:]PORT``  :class:`MvnUdpSource` — Xsens MVN network stream (MXTP02); options
                       ``avatars=0,1,4-6`` (allow-list), ``max_avatars=32``, ``confirm=3``
                       (samples a new avatar streams before it is a worker), ``filter=0``
                       (no kernel socket filter)
``motion-sdk:HOST:PORT`` :class:`MotionSdkSource` — Motion Shadow, Configurable service
``lsl:NAME``           :class:`LslSource` — a Lab Streaming Layer stream by name
``sim:N_WORKERS``      :class:`SimSource` — simulated 17-IMU suits at exactly 100 Hz
=====================  ==============================================================

Any of them takes options after ``?``: ``faults=standard`` (or ``faults=loss=0.1;reorder=0.05``,
``;``-separated) wraps it in a :class:`FaultInjector`; ``sim`` also takes ``rate``,
``duration``, ``seed``, ``realtime=0``; ``replay`` takes ``loop=1``.
"""

from __future__ import annotations

import math
from pathlib import Path
from urllib.parse import parse_qsl

from ..types import Source
from ._base import MAX_MESSAGE_BYTES, QueueSource
from .faults import FaultInjector, FaultSpec, parse_faults
from .replay import ReplaySource
from .sim import SimSource, SimSuit

__all__ = [
    "parse_source", "SourceSpecError", "SOURCE_FORMS", "MAX_MESSAGE_BYTES", "QueueSource",
    "ReplaySource", "SimSource", "SimSuit", "FaultInjector", "FaultSpec", "parse_faults",
    "MvnUdpSource", "MotionSdkSource", "LslSource",
]

SOURCE_FORMS = ("replay:PATH[@SPEED]", "mvn-udp:PORT", "motion-sdk:HOST:PORT", "lsl:NAME", "sim:N_WORKERS")


class SourceSpecError(ValueError):
    """A ``--source`` string that names no source; the message lists the accepted forms."""


def __getattr__(name: str):  # network sources import lazily: pylsl is only loaded when LSL is used
    if name == "MvnUdpSource":
        from .mvn import MvnUdpSource

        return MvnUdpSource
    if name == "MotionSdkSource":
        from .motion_sdk import MotionSdkSource

        return MotionSdkSource
    if name == "LslSource":
        from .lsl import LslSource

        return LslSource
    raise AttributeError(name)


def _fail(spec: str, why: str) -> SourceSpecError:
    return SourceSpecError(f"--source {spec!r}: {why}; expected one of {', '.join(SOURCE_FORMS)}")


def _port(spec: str, text: str) -> int:
    try:
        p = int(text)
    except ValueError:
        raise _fail(spec, f"port {text!r} is not a number") from None
    if not 0 <= p <= 65535:
        raise _fail(spec, f"port {p} out of range 0-65535")
    return p


def _id_list(text: str) -> list[int]:
    """``"0,1,4-6"`` → ``[0, 1, 4, 5, 6]`` (avatar ids, 0-255)."""
    out: list[int] = []
    for part in text.replace(";", ",").split(","):
        part = part.strip()
        if not part:
            continue
        a, dash, b = part.partition("-")
        lo, hi = int(a), int(b) if dash else int(a)
        if not 0 <= lo <= hi <= 255:
            raise ValueError(f"avatar ids {part!r}: expected 0-255")
        out.extend(range(lo, hi + 1))
    if not out:
        raise ValueError("avatars: no id given")
    return out


def parse_source(spec: str, suit_format: str | None = None) -> Source:
    """Build the source a ``--source`` string names.

    Parameters
    ----------
    spec : str
        ``replay:PATH[@SPEED]``, ``mvn-udp:PORT``, ``motion-sdk:HOST:PORT``, ``lsl:NAME``
        or ``sim:N_WORKERS``, optionally followed by ``?key=value&…`` options.
    suit_format : str, optional
        Reader format for replayed takes (the suit file's ``format``).

    Returns
    -------
    Source
        Sockets are bound / files read here, so errors surface before serving.

    Raises
    ------
    SourceSpecError
        For anything else, naming the accepted forms.
    InputError
        A replay path that cannot be read.
    """
    if not isinstance(spec, str) or ":" not in spec:
        raise _fail(str(spec), "no KIND: prefix")
    kind, _, rest = spec.partition(":")
    kind = kind.strip().lower()
    opts: dict[str, str] = {}
    if "?" in rest and kind != "replay" or (kind == "replay" and "?" in rest and not Path(rest).exists()):
        rest, _, q = rest.partition("?")
        opts = dict(parse_qsl(q, keep_blank_values=True))
    faults = opts.pop("faults", None)
    src: Source
    if kind == "replay":
        path, speed = rest, 1.0
        head, at, tail = rest.rpartition("@")
        if at and not Path(rest).exists():
            t = tail.strip().lower()
            if t in ("max", "inf", "fast"):
                path, speed = head, math.inf
            else:
                try:
                    path, speed = head, float(t.rstrip("x"))
                except ValueError:
                    raise _fail(spec, f"speed {tail!r} is not a number (or 'max')") from None
            if not speed > 0:
                raise _fail(spec, f"speed {tail!r} must be positive")
        if not path:
            raise _fail(spec, "no path")
        src = ReplaySource(path, speed=speed, loop=opts.pop("loop", "0") in ("1", "true", "yes"), format=suit_format)
    elif kind == "mvn-udp":
        from .mvn import MvnUdpSource

        host, _, port = rest.rpartition(":")
        kw = {}
        try:
            if "avatars" in opts:
                kw["avatars"] = _id_list(opts.pop("avatars"))
            if "max_avatars" in opts:
                kw["max_avatars"] = int(opts.pop("max_avatars"))
            if "confirm" in opts:
                kw["confirm_samples"] = int(opts.pop("confirm"))
            if "filter" in opts:
                kw["kernel_filter"] = opts.pop("filter") not in ("0", "false", "no")
        except ValueError as e:
            raise _fail(spec, f"bad option value ({e})") from None
        if kw.get("max_avatars", 1) < 1 or kw.get("confirm_samples", 1) < 1:
            raise _fail(spec, "max_avatars and confirm must be at least 1")
        src = MvnUdpSource(_port(spec, port), host=host or "127.0.0.1", **kw)
    elif kind == "motion-sdk":
        host, sep, port = rest.rpartition(":")
        if not sep or not host:
            raise _fail(spec, "expected motion-sdk:HOST:PORT")
        p = _port(spec, port)
        from .motion_sdk import MotionSdkSource

        src = MotionSdkSource(host, p)
    elif kind == "lsl":
        if not rest:
            raise _fail(spec, "no stream name")
        from .lsl import LslSource

        src = LslSource(rest)
    elif kind == "sim":
        try:
            n = int(rest)
        except ValueError:
            raise _fail(spec, f"number of workers {rest!r} is not an integer") from None
        if n < 1:
            raise _fail(spec, "the number of workers must be at least 1")
        try:
            src = SimSource(
                n, rate_hz=float(opts.pop("rate", 100.0)),
                duration_s=float(opts["duration"]) if "duration" in opts else None,
                realtime=opts.pop("realtime", "1") not in ("0", "false", "no"), seed=int(opts.pop("seed", 7)),
            )
        except ValueError as e:
            raise _fail(spec, str(e)) from None
        opts.pop("duration", None)
    else:
        raise _fail(spec, f"unknown source kind {kind!r}")
    if opts:
        raise _fail(spec, f"unknown option(s) {sorted(opts)}")
    if faults is not None:
        try:
            fs = parse_faults(faults.replace(";", ","))
        except ValueError as e:
            raise _fail(spec, str(e)) from None
        src = FaultInjector(src, fs)
    return src
