"""Motion Shadow suits through the Motion SDK "Configurable" service (TCP): parser, sender, source.

Wire format (Motion Workshop Motion SDK, BSD-2; ``MotionSDK.py``):

* every message, both ways, is a u32 **big-endian** length followed by that many bytes;
* on connecting, the service first sends one message: a text description of itself;
* the client then sends its channel list as XML, e.g.
  ``<?xml version="1.0"?><configurable><Gq/><a/><g/></configurable>``;
* each data message is then, **little-endian**, repeated ``{u32 key, u32 n, n × f32}``:
  one element per node (sensor) with the requested channels concatenated in order.
  ``Gq`` global quaternion ``[w, x, y, z]`` (4), ``Lq`` local quaternion (4),
  ``a`` accelerometer in g (3), ``g`` gyroscope in deg/s (3), ``m`` magnetometer in µT
  (3), ``c`` constraint (4).

The Shadow earth frame is y-up (``ecs = "YUP"`` in the suit file). The stream carries
no sample clock: ``counter`` is the message index on the connection and
``sample_time_s = counter / rate_hz`` (TCP loses nothing, so the index is the count).
"""

from __future__ import annotations

import re
import socket
import struct
import threading
import time
from typing import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from ..types import SensorPacket
from ._base import MAX_MESSAGE_BYTES, QueueSource

__all__ = [
    "CHANNEL_SIZES", "DEFAULT_PORT", "encode_message", "encode_configurable", "decode_configurable",
    "channel_request", "parse_channel_request", "MotionSdkSource", "MotionSdkServer", "G",
]

DEFAULT_PORT = 32076
G = 9.80665
CHANNEL_SIZES: dict[str, int] = {"Gq": 4, "Lq": 4, "c": 4, "a": 3, "m": 3, "g": 3, "la": 3, "lv": 3, "r": 3}
#: A length prefix this large is not a message but a lost framing: reconnect.
_RESYNC_BYTES = 64 * 1024 * 1024
_LEN = struct.Struct(">I")


def encode_message(payload: bytes) -> bytes:
    """Length-prefixed message (u32 big-endian length, then the payload)."""
    return _LEN.pack(len(payload)) + payload


def channel_request(channels: Sequence[str]) -> bytes:
    """XML channel list a client sends to the Configurable service."""
    return ('<?xml version="1.0"?><configurable>' + "".join(f"<{c}/>" for c in channels) + "</configurable>").encode()


def parse_channel_request(xml: bytes) -> list[str]:
    """Channels named in a client's XML request, in order."""
    text = xml.decode("utf-8", "replace")
    body = text.split("<configurable", 1)[-1]
    return [c for c in re.findall(r"<\s*([A-Za-z]+)\s*/>", body)]


def encode_configurable(elements: Mapping[int, NDArray[np.floating]]) -> bytes:
    """Configurable payload of ``{key: values}`` (little-endian ``u32 key, u32 n, n f32``)."""
    parts = []
    for k, v in elements.items():
        a = np.asarray(v, dtype="<f4").ravel()
        parts.append(struct.pack("<II", int(k), a.size))
        parts.append(a.tobytes())
    return b"".join(parts)


def decode_configurable(payload: bytes) -> dict[int, NDArray[np.float64]]:
    """Decode a Configurable payload.

    Raises
    ------
    ValueError
        If the elements do not exactly fill the payload.
    """
    out: dict[int, NDArray[np.float64]] = {}
    pos, n = 0, len(payload)
    while pos < n:
        if n - pos < 8:
            raise ValueError(f"{n - pos} trailing bytes, expected an 8-byte element header")
        key, m = struct.unpack_from("<II", payload, pos)
        pos += 8
        if m > (n - pos) // 4:
            raise ValueError(f"element {key} declares {m} floats, only {(n - pos) // 4} remain")
        out[key] = np.frombuffer(payload, dtype="<f4", count=m, offset=pos).astype(np.float64)
        pos += 4 * m
    return out


def _recv_exact(sock: socket.socket, n: int, stop: threading.Event) -> bytes | None:
    buf = bytearray()
    while len(buf) < n:
        if stop.is_set():
            return None
        try:
            chunk = sock.recv(min(n - len(buf), 1 << 20))
        except socket.timeout:
            continue
        if not chunk:
            return None
        buf += chunk
    return bytes(buf)


class MotionSdkSource(QueueSource):
    """A Motion Shadow suit (Motion SDK Configurable service) as a Source.

    Connects as a client, requests the channels, and reads on a dedicated thread. A
    dropped connection is retried (every ``retry_s``) until :meth:`close`.

    Parameters
    ----------
    host : str
    port : int
        32076 for the Configurable service.
    channels : sequence of str
        Must start with ``Gq`` (or ``Lq``); ``a`` and ``g`` become ``acc`` (m/s²) and ``gyr`` (rad/s).
    names : mapping of int to str, optional
        Node key → sensor id; without it the ids are the decimal keys (``"1"``, ``"2"`` …).
        With it, keys not in the map are counted in ``dropped_unknown_sensor``.
    worker : str, optional
        Default ``shadow@HOST:PORT``.
    rate_hz : float
        Nominal rate, for ``sample_time_s``.
    retry_s : float
    """

    name = "motion-sdk"

    def __init__(self, host: str, port: int = DEFAULT_PORT, channels: Sequence[str] = ("Gq", "a", "g"),
                 names: Mapping[int, str] | None = None, worker: str | None = None, rate_hz: float = 100.0,
                 retry_s: float = 0.5) -> None:
        super().__init__()
        if not channels or channels[0] not in ("Gq", "Lq"):
            raise ValueError(f"channels must start with Gq or Lq, got {list(channels)}")
        unknown = [c for c in channels if c not in CHANNEL_SIZES]
        if unknown:
            raise ValueError(f"unknown channels {unknown}; expected some of {list(CHANNEL_SIZES)}")
        self.host, self.port = host, int(port)
        self.channels = tuple(channels)
        self.names = dict(names) if names is not None else None
        self.worker = worker or f"shadow@{host}:{port}"
        self.rate_hz = float(rate_hz)
        self.retry_s = retry_s
        self.description: bytes | None = None
        self.connections = 0
        self._sock: socket.socket | None = None
        off = 0
        self._slices: dict[str, slice] = {}
        for c in self.channels:
            self._slices[c] = slice(off, off + CHANNEL_SIZES[c])
            off += CHANNEL_SIZES[c]
        self._width = off
        self._counter = 0

    def _decode(self, payload: bytes, arrival: float) -> SensorPacket | None:
        try:
            elems = decode_configurable(payload)
        except ValueError:
            self.stats.dropped_malformed += 1
            return None
        if not elems or any(v.size != self._width for v in elems.values()):
            self.stats.dropped_malformed += 1
            return None
        keys = list(elems)
        if self.names is not None:
            known = [k for k in keys if k in self.names]
            if len(known) < len(keys):
                self.stats.dropped_unknown_sensor += 1
            keys = known
            if not keys:
                return None
            sensors = tuple(self.names[k] for k in keys)
        else:
            sensors = tuple(str(k) for k in keys)
        v = np.stack([elems[k] for k in keys])
        qs = self._slices.get("Gq", self._slices.get("Lq"))
        acc = v[:, self._slices["a"]] * G if "a" in self._slices else None
        gyr = np.deg2rad(v[:, self._slices["g"]]) if "g" in self._slices else None
        c = self._counter
        self._counter += 1
        self.stats.received += 1
        return SensorPacket(worker=self.worker, sample_time_s=c / self.rate_hz, arrival_time_s=arrival,
                            sensors=sensors, quat=v[:, qs], counter=c, acc=acc, gyr=gyr, raw=payload)

    def _session(self, sock: socket.socket) -> None:
        stop = self._stop
        head = _recv_exact(sock, 4, stop)
        if head is None:
            return
        (n,) = _LEN.unpack(head)
        if n > MAX_MESSAGE_BYTES:
            self.stats.dropped_oversize += 1
            return
        self.description = _recv_exact(sock, n, stop)
        sock.sendall(encode_message(channel_request(self.channels)))
        while not stop.is_set():
            head = _recv_exact(sock, 4, stop)
            if head is None:
                return
            (n,) = _LEN.unpack(head)
            if n > MAX_MESSAGE_BYTES:
                self.stats.dropped_oversize += 1
                if n > _RESYNC_BYTES:  # not a plausible message: the framing is lost
                    self.stats.dropped_malformed += 1
                    return
                left = n
                while left:  # skip it without holding it in memory
                    chunk = _recv_exact(sock, min(left, 1 << 20), stop)
                    if chunk is None:
                        return
                    left -= len(chunk)
                continue
            payload = _recv_exact(sock, n, stop)
            if payload is None:
                return
            pkt = self._decode(payload, time.monotonic())
            if pkt is not None:
                self._push([pkt])

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                sock = socket.create_connection((self.host, self.port), timeout=2.0)
            except OSError:
                self.stats.extra["connect_failures"] = self.stats.extra.get("connect_failures", 0) + 1
                self._stop.wait(self.retry_s)
                continue
            self._sock = sock
            self.connections += 1
            sock.settimeout(0.2)
            try:
                self._session(sock)
            except OSError:
                self.stats.extra["connection_errors"] = self.stats.extra.get("connection_errors", 0) + 1
            finally:
                try:
                    sock.close()
                except OSError:
                    pass
                self._sock = None
            if not self._stop.is_set():
                self.stats.extra["reconnects"] = self.stats.extra.get("reconnects", 0) + 1
                self._stop.wait(self.retry_s)

    def _release(self) -> None:
        s = self._sock
        if s is not None:
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass


class MotionSdkServer:
    """A minimal Configurable service that sends frames to its clients (simulate-suit, tests).

    Parameters
    ----------
    port : int
        0 for any free port (read :attr:`port`).
    host : str
    description : bytes

    Notes
    -----
    Accepts clients on a thread; each client gets the description, sends its channel
    list, then receives every frame given to :meth:`send`. Channels a client asks for
    that the server does not have are sent as zeros.
    """

    def __init__(self, port: int = 0, host: str = "127.0.0.1",
                 description: bytes = b'<?xml version="1.0"?><service name="Configurable" simulated="1"/>') -> None:
        self._srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._srv.bind((host, port))
        self._srv.listen(8)
        self._srv.settimeout(0.2)
        self.host, self.port = self._srv.getsockname()[:2]
        self.description = description
        self._clients: list[tuple[socket.socket, list[str]]] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.connected = threading.Event()
        self.messages = 0
        self._thread = threading.Thread(target=self._accept, name="ergocap-motion-sdk-server", daemon=True)
        self._thread.start()

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._srv.accept()
            except socket.timeout:
                continue
            except OSError:
                return
            try:
                conn.settimeout(2.0)
                conn.sendall(encode_message(self.description))
                head = _recv_exact(conn, 4, self._stop)
                if head is None:
                    conn.close()
                    continue
                (n,) = _LEN.unpack(head)
                req = _recv_exact(conn, min(n, 1 << 16), self._stop) or b""
                channels = parse_channel_request(req) or ["Gq"]
                conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            except OSError:
                conn.close()
                continue
            with self._lock:
                self._clients.append((conn, channels))
            self.connected.set()

    @property
    def n_clients(self) -> int:
        with self._lock:
            return len(self._clients)

    def send_raw(self, message: bytes) -> None:
        """Send bytes as they are to every client (fault injection: bad lengths, garbage)."""
        with self._lock:
            clients = list(self._clients)
        dead = []
        for conn, _ in clients:
            try:
                conn.sendall(message)
            except OSError:
                dead.append(conn)
        if dead:
            with self._lock:
                self._clients = [c for c in self._clients if c[0] not in dead]

    def payload(self, keys: Sequence[int], channels: Sequence[str], quat: NDArray[np.float64],
                acc_ms2: NDArray[np.float64] | None = None, gyr_rads: NDArray[np.float64] | None = None) -> bytes:
        """Configurable payload of one frame for a client asking ``channels``."""
        s = len(keys)
        cols = []
        for c in channels:
            if c in ("Gq", "Lq"):
                cols.append(np.asarray(quat, float).reshape(s, 4))
            elif c == "a" and acc_ms2 is not None:
                cols.append(np.asarray(acc_ms2, float) / G)
            elif c == "g" and gyr_rads is not None:
                cols.append(np.rad2deg(np.asarray(gyr_rads, float)))
            else:
                cols.append(np.zeros((s, CHANNEL_SIZES.get(c, 0))))
        v = np.concatenate(cols, axis=1) if cols else np.zeros((s, 0))
        return encode_configurable({int(k): v[i] for i, k in enumerate(keys)})

    def send(self, keys: Sequence[int], quat: NDArray[np.float64], acc_ms2: NDArray[np.float64] | None = None,
             gyr_rads: NDArray[np.float64] | None = None) -> int:
        """Send one frame to every client (in the channels each asked for); returns the clients reached."""
        with self._lock:
            clients = list(self._clients)
        cache: dict[tuple[str, ...], bytes] = {}
        dead = []
        for conn, ch in clients:
            key = tuple(ch)
            if key not in cache:
                cache[key] = encode_message(self.payload(keys, ch, quat, acc_ms2, gyr_rads))
            try:
                conn.sendall(cache[key])
            except OSError:
                dead.append(conn)
        if dead:
            with self._lock:
                self._clients = [c for c in self._clients if c[0] not in dead]
        self.messages += 1
        return len(clients) - len(dead)

    def close(self) -> None:
        self._stop.set()
        try:
            self._srv.close()
        except OSError:
            pass
        with self._lock:
            for conn, _ in self._clients:
                try:
                    conn.close()
                except OSError:
                    pass
            self._clients = []
        self._thread.join(1.0)
