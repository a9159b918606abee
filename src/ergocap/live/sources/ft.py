"""Force/torque sensor streams for the loads stage: UDP datagrams or an LSL stream of 6 values.

A six-axis F/T sample is ``Fx Fy Fz`` (N) and ``Tx Ty Tz`` (N·m) in the sensor frame.

* **UDP**: one sample per datagram, little-endian, either ``<6f`` (24 bytes, no counter)
  or ``<I6f`` (28 bytes: u32 counter, then the six values). Any other size is
  malformed; above the size cap it is oversize.
* **LSL**: a 6-channel stream (optionally a 7th ``counter`` channel).

The sources yield :class:`ForcePacket` (not :class:`~ergocap.live.types.SensorPacket`:
there is no orientation) with the same ``packets()`` / ``close()`` / ``stats`` shape.
"""

from __future__ import annotations

import socket
import struct
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ._base import QueueSource

__all__ = ["FT_MAX_BYTES", "ForcePacket", "FtUdpSource", "FtLslSource", "FtUdpSender", "encode_ft", "decode_ft", "parse_ft_source"]

#: Size cap of an F/T datagram (a valid one is 24 or 28 bytes).
FT_MAX_BYTES = 1024
_PLAIN = struct.Struct("<6f")
_COUNTED = struct.Struct("<I6f")


@dataclass
class ForcePacket:
    """One force/torque sample.

    Attributes
    ----------
    sensor : str
    sample_time_s : float
        Sender's time stamp (LSL) or arrival time (UDP has no clock).
    arrival_time_s : float
        ``time.monotonic()`` at reception.
    force_N, torque_Nm : numpy.ndarray, shape (3,)
    counter : int or None
    raw : bytes or None
    """

    sensor: str
    sample_time_s: float
    arrival_time_s: float
    force_N: NDArray[np.float64]
    torque_Nm: NDArray[np.float64]
    counter: int | None = None
    raw: bytes | None = None


def encode_ft(force_N, torque_Nm, counter: int | None = None) -> bytes:
    """One UDP datagram of an F/T sample."""
    v = [*map(float, force_N), *map(float, torque_Nm)]
    return _PLAIN.pack(*v) if counter is None else _COUNTED.pack(counter & 0xFFFFFFFF, *v)


def decode_ft(data: bytes) -> tuple[int | None, NDArray[np.float64], NDArray[np.float64]]:
    """``(counter, force_N, torque_Nm)`` of one datagram; ValueError for any other size."""
    if len(data) == _PLAIN.size:
        c, v = None, _PLAIN.unpack(data)
    elif len(data) == _COUNTED.size:
        c, *v = _COUNTED.unpack(data)
    else:
        raise ValueError(f"F/T datagram of {len(data)} bytes; expected {_PLAIN.size} or {_COUNTED.size}")
    a = np.asarray(v, dtype=np.float64)
    return c, a[:3], a[3:]


class FtUdpSource(QueueSource):
    """F/T samples over UDP (see module docstring); bound on construction (``port=0`` allowed).

    Parameters
    ----------
    port : int
    host : str
    sensor : str
    """

    name = "ft-udp"

    def __init__(self, port: int, host: str = "127.0.0.1", sensor: str = "ft") -> None:
        super().__init__()
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        except OSError:
            pass
        self._sock.bind((host, port))
        self._sock.settimeout(0.1)
        self.host, self.port = self._sock.getsockname()[:2]
        self.sensor = sensor

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self._sock.recv(FT_MAX_BYTES + 1)
            except socket.timeout:
                continue
            except OSError:
                if self._stop.is_set():
                    return
                time.sleep(0.01)
                continue
            now = time.monotonic()
            if len(data) > FT_MAX_BYTES:
                self.stats.dropped_oversize += 1
                continue
            try:
                c, f, t = decode_ft(data)
            except ValueError:
                self.stats.dropped_malformed += 1
                continue
            self.stats.received += 1
            self._push([ForcePacket(self.sensor, now, now, f, t, c, data)])  # type: ignore[list-item]

    def _release(self) -> None:
        self._sock.close()


class FtLslSource(QueueSource):
    """F/T samples from a 6- (or 7-, with counter) channel LSL stream found by name."""

    name = "ft-lsl"

    def __init__(self, name: str, sensor: str | None = None) -> None:
        super().__init__()
        import pylsl  # noqa: F401

        self.stream_name = name
        self.sensor = sensor or name

    def _run(self) -> None:
        import pylsl

        info = None
        while info is None and not self._stop.is_set():
            found = pylsl.resolve_byprop("name", self.stream_name, 1, 1.0)
            info = found[0] if found else None
        if info is None:
            return
        inlet = pylsl.StreamInlet(info, max_buflen=60, recover=True)
        n = info.channel_count()
        try:
            while not self._stop.is_set():
                samples, stamps = inlet.pull_chunk(timeout=0.1, max_samples=1024)
                if not samples:
                    continue
                now = time.monotonic()
                if n not in (6, 7):
                    self.stats.dropped_malformed += len(samples)
                    continue
                a = np.asarray(samples, dtype=np.float64)
                batch = [ForcePacket(self.sensor, float(stamps[i]), now, a[i, :3], a[i, 3:6],
                                     int(a[i, 6]) if n == 7 and np.isfinite(a[i, 6]) else None) for i in range(len(a))]
                self.stats.received += len(batch)
                self._push(batch)  # type: ignore[arg-type]
        finally:
            inlet.close_stream()


class FtUdpSender:
    """Sends F/T samples as UDP datagrams (tests, simulations)."""

    def __init__(self, port: int, host: str = "127.0.0.1") -> None:
        self.addr = (host, port)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def send(self, force_N, torque_Nm, counter: int | None = None) -> bytes:
        d = encode_ft(force_N, torque_Nm, counter)
        self._sock.sendto(d, self.addr)
        return d

    def send_raw(self, data: bytes) -> None:
        try:
            self._sock.sendto(data, self.addr)
        except OSError:
            pass

    def close(self) -> None:
        self._sock.close()


def parse_ft_source(spec: str) -> QueueSource:
    """``udp:[HOST:]PORT`` or ``lsl:NAME`` → an F/T source.

    Raises
    ------
    ValueError
        Naming the accepted forms.
    """
    kind, _, rest = spec.partition(":")
    if kind == "udp" and rest:
        host, _, port = rest.rpartition(":")
        try:
            return FtUdpSource(int(port), host=host or "127.0.0.1")
        except ValueError:
            pass
    elif kind == "lsl" and rest:
        return FtLslSource(rest)
    raise ValueError(f"F/T source {spec!r}: expected udp:[HOST:]PORT or lsl:NAME")
