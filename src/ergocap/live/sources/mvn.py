"""Xsens MVN real-time network stream (UDP, MXTP02 pose datagrams): parser, sender, source.

Layout (big-endian; public SDK ``xsens_mvn_ros2 … datagram.cpp``, vendor doc MV0305P):

* header, 24 bytes, ``>6sIBBIBBBB2sH``: ``b"MXTP02"``, sample counter (u32), datagram
  counter (u8; bit 0x80 marks the last datagram of a sample), number of items (u8),
  time code (u32, ms), avatar id (u8), body segments, props, finger segments (u8 each),
  2 reserved bytes, payload size (u16);
* MXTP02 items, 32 bytes each: segment id (i32), position x, y, z (f32, m, Z up),
  orientation ``re, i, j, k`` (f32) — scalar first, as in ergocap, and *not* in degrees
  (some public forks apply rad2deg to them; we do not).

MVN sends *segment* orientations, already calibrated by MVN: packets are
``segment_level`` so the pipeline skips sensor-to-segment calibration. Several avatars
on one port are several workers (``mvn<avatar id>``). A sample larger than one datagram
is split over several (datagram counter 0, 1, … with 0x80 on the last) and reassembled.
"""

from __future__ import annotations

import asyncio
import socket
import struct
import sys
import time
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

import numpy as np
from numpy.typing import NDArray

from ..types import SensorPacket
from ._base import AddressBudget, QueueSource, WorkerGate

__all__ = [
    "HEADER", "ITEM", "MVN_MAX_BYTES", "MVN_SEGMENTS", "MVN_TO_ERGOCAP", "DEFAULT_PORT", "MvnPose", "encode_pose", "decode_datagram",
    "MvnAssembler", "MvnUdpSource", "MvnSender", "raise_receive_buffer",
    "host_udp_rcvbuf_errors",
]

HEADER = struct.Struct(">6sIBBIBBBB2sH")
ITEM = struct.Struct(">i3f4f")
DEFAULT_PORT = 9763
#: Datagrams are kept below a typical Ethernet-safe UDP payload; more items are split.
MAX_ITEMS_PER_DATAGRAM = 44
LAST_DATAGRAM = 0x80
#: Size cap of an MVN datagram: the largest legal one is 24 + 255·32 = 8184 bytes (and a
#: UDP datagram cannot exceed 65507 bytes, so the generic cap would never trigger).
MVN_MAX_BYTES = 16 * 1024

#: MVN body segment ids (1-based) in MVN order.
MVN_SEGMENTS: tuple[str, ...] = (
    "Pelvis", "L5", "L3", "T12", "T8", "Neck", "Head",
    "RightShoulder", "RightUpperArm", "RightForeArm", "RightHand",
    "LeftShoulder", "LeftUpperArm", "LeftForeArm", "LeftHand",
    "RightUpperLeg", "RightLowerLeg", "RightFoot", "RightToe",
    "LeftUpperLeg", "LeftLowerLeg", "LeftFoot", "LeftToe",
)
#: MVN segments that are ergocap segments (the rest keep their MVN names).
MVN_TO_ERGOCAP: dict[str, str] = {
    "Pelvis": "pelvis", "T8": "chest", "Head": "head",
    **{f"{S}{m}": f"{s}_{e}" for S, s in (("Right", "right"), ("Left", "left")) for m, e in (
        ("Shoulder", "shoulder"), ("UpperArm", "upper_arm"), ("ForeArm", "forearm"), ("Hand", "hand"),
        ("UpperLeg", "thigh"), ("LowerLeg", "shank"), ("Foot", "foot"))},
}
_ERGOCAP_TO_ID = {MVN_TO_ERGOCAP.get(n, n): i + 1 for i, n in enumerate(MVN_SEGMENTS)}


def segment_name(seg_id: int) -> str:
    """ergocap name of an MVN segment id (MVN name when ergocap has no such segment; ``mvn<id>`` for props/fingers)."""
    if 1 <= seg_id <= len(MVN_SEGMENTS):
        n = MVN_SEGMENTS[seg_id - 1]
        return MVN_TO_ERGOCAP.get(n, n)
    return f"mvn{seg_id}"


def segment_id(name: str) -> int:
    """MVN segment id of an ergocap or MVN segment name (inverse of :func:`segment_name`)."""
    if name in _ERGOCAP_TO_ID:
        return _ERGOCAP_TO_ID[name]
    if name.startswith("mvn") and name[3:].isdigit():
        return int(name[3:])
    raise ValueError(f"no MVN segment id for {name!r}; expected one of {list(_ERGOCAP_TO_ID)}")


@dataclass
class MvnPose:
    """One decoded MXTP02 datagram (or a reassembled sample)."""

    sample_counter: int
    datagram_counter: int
    time_code_ms: int
    avatar: int
    n_body: int
    n_props: int
    n_fingers: int
    segment_ids: NDArray[np.int32]
    position_m: NDArray[np.float64]
    quat: NDArray[np.float64]

    @property
    def last(self) -> bool:
        return bool(self.datagram_counter & LAST_DATAGRAM)


def encode_pose(sample_counter: int, time_code_ms: int, avatar: int, segment_ids: Sequence[int],
                quat: NDArray[np.float64], position_m: NDArray[np.float64] | None = None,
                n_props: int = 0, n_fingers: int = 0, max_items: int = MAX_ITEMS_PER_DATAGRAM) -> list[bytes]:
    """MXTP02 datagrams of one sample (several if it has more than ``max_items`` segments).

    Parameters
    ----------
    sample_counter : int
    time_code_ms : int
    avatar : int
    segment_ids : sequence of int
    quat : numpy.ndarray, shape (S, 4)
        ``[re, i, j, k]`` per segment.
    position_m : numpy.ndarray, shape (S, 3), optional
    n_props, n_fingers : int
    max_items : int

    Returns
    -------
    list of bytes
    """
    ids = np.asarray(segment_ids, dtype=np.int32)
    q = np.asarray(quat, dtype=np.float64).reshape(-1, 4)
    pos = np.zeros((q.shape[0], 3)) if position_m is None else np.asarray(position_m, dtype=float)
    if not (ids.shape[0] == q.shape[0] == pos.shape[0]):
        raise ValueError("segment_ids, quat and position_m must have one row per segment")
    body = ids.shape[0] - n_props - n_fingers
    items = np.zeros(ids.shape[0], dtype=[("id", ">i4"), ("p", ">f4", 3), ("q", ">f4", 4)])
    items["id"], items["p"], items["q"] = ids, pos, q
    chunks = [items[i:i + max_items] for i in range(0, max(len(items), 1), max_items)]
    out = []
    for k, ch in enumerate(chunks):
        dc = k | (LAST_DATAGRAM if k == len(chunks) - 1 else 0)
        payload = ch.tobytes()
        hdr = HEADER.pack(b"MXTP02", sample_counter & 0xFFFFFFFF, dc, len(ch), time_code_ms & 0xFFFFFFFF,
                          avatar & 0xFF, max(body, 0) & 0xFF, n_props & 0xFF, n_fingers & 0xFF, b"\0\0", len(payload))
        out.append(hdr + payload)
    return out


_ITEM_DT = np.dtype([("id", ">i4"), ("p", ">f4", 3), ("q", ">f4", 4)])


def decode_datagram(data: bytes) -> MvnPose:
    """Decode one MXTP02 datagram.

    Raises
    ------
    ValueError
        Wrong id string, a message type other than 02, or sizes that do not add up.
    """
    if len(data) < HEADER.size:
        raise ValueError(f"datagram of {len(data)} bytes is shorter than the {HEADER.size}-byte header")
    ident, sc, dc, n, tc, av, nb, npr, nf, _, size = HEADER.unpack_from(data)
    if ident[:4] != b"MXTP":
        raise ValueError(f"id string {ident!r}, expected b'MXTPnn'")
    if ident != b"MXTP02":
        raise ValueError(f"message type {ident[4:]!r}; only 02 (pose, quaternion) is read")
    if len(data) - HEADER.size < n * ITEM.size:
        raise ValueError(f"{n} items need {n * ITEM.size} bytes, the datagram has {len(data) - HEADER.size}")
    # Payload size is not always filled by every MVN version: trust the item count, but
    # reject a payload size that contradicts it.
    if size not in (0, n * ITEM.size):
        raise ValueError(f"payload size {size} does not match {n} items of {ITEM.size} bytes")
    it = np.frombuffer(data, dtype=_ITEM_DT, count=n, offset=HEADER.size)
    return MvnPose(sc, dc, tc, av, nb, npr, nf, it["id"].astype(np.int32), it["p"].astype(np.float64),
                   it["q"].astype(np.float64))


class MvnAssembler:
    """Turns MXTP02 datagrams into :class:`SensorPacket`\\ s, counting what it drops.

    Parameters
    ----------
    stats : SourceStats
    max_pending : int
        Incomplete samples kept waiting for their other datagrams.
    """

    def __init__(self, stats, max_pending: int = 64, max_bytes: int = MVN_MAX_BYTES) -> None:
        self.stats = stats
        self.max_bytes = max_bytes
        self.max_pending = max_pending
        self._pending: dict[tuple[int, int], list[tuple[MvnPose, bytes]]] = {}
        self._names: dict[int, str] = {}
        self._tuples: dict[bytes, tuple[str, ...]] = {}  # segment-id row -> sensor names
        self._workers: dict[int, str] = {}

    def _name(self, i: int) -> str:
        n = self._names.get(i)
        if n is None:
            n = self._names[i] = segment_name(i)
        return n

    def feed(self, data: bytes, arrival_s: float) -> SensorPacket | None:
        """Decode one datagram; a packet when a sample is complete, else None."""
        if len(data) > self.max_bytes:
            self.stats.dropped_oversize += 1
            return None
        try:
            pose = decode_datagram(data)
        except ValueError:
            self.stats.dropped_malformed += 1
            return None
        key = (pose.avatar, pose.sample_counter)
        if not pose.last or (pose.datagram_counter & 0x7F):
            parts = self._pending.setdefault(key, [])
            parts.append((pose, data))
            if not pose.last:
                if len(self._pending) > self.max_pending:  # forget the oldest incomplete sample
                    old = next(iter(self._pending))
                    self._pending.pop(old)
                    self.stats.extra["incomplete_samples"] = self.stats.extra.get("incomplete_samples", 0) + 1
                return None
            parts = self._pending.pop(key)
            idx = sorted(p.datagram_counter & 0x7F for p, _ in parts)
            if idx != list(range(len(parts))):
                self.stats.extra["incomplete_samples"] = self.stats.extra.get("incomplete_samples", 0) + 1
                return None
            parts.sort(key=lambda x: x[0].datagram_counter & 0x7F)
            ids = np.concatenate([p.segment_ids for p, _ in parts])
            quat = np.concatenate([p.quat for p, _ in parts])
            raw = b"".join(r for _, r in parts)
        else:
            ids, quat, raw = pose.segment_ids, pose.quat, data
        n_decl = pose.n_body + pose.n_props + pose.n_fingers
        limit = max(n_decl, len(MVN_SEGMENTS)) if n_decl else len(MVN_SEGMENTS)
        known = (ids >= 1) & (ids <= limit)
        if not known.all():
            self.stats.dropped_unknown_sensor += 1
            ids, quat = ids[known], quat[known]
            if ids.size == 0:
                return None
        if np.unique(ids).size != ids.size:
            self.stats.dropped_malformed += 1
            return None
        self.stats.received += 1
        return SensorPacket(
            worker=f"mvn{pose.avatar}", sample_time_s=pose.time_code_ms / 1000.0, arrival_time_s=arrival_s,
            sensors=tuple(self._name(int(i)) for i in ids), quat=quat, counter=pose.sample_counter,
            segment_level=True, raw=raw,
        )


    def feed_many(self, datagrams: Sequence[bytes], arrivals: Sequence[float]) -> tuple[list[SensorPacket], NDArray[np.float64] | None]:
        """Decode a burst of datagrams: the packets :meth:`feed` would give, in order.

        The common case — every datagram a whole sample (one datagram, no continuation)
        with the same segment ids — is decoded with one ``frombuffer`` for the whole
        burst; the stacked quaternions are returned too (``quat[b]`` is
        ``packets[b].quat``) so the pipeline validates them in one pass. Anything else is
        decoded datagram by datagram (and the second value is None).
        """
        bursts = self.feed_bursts(datagrams, arrivals)
        if len(bursts) == 1:
            return bursts[0][0], bursts[0][1]
        order: list[tuple[int, SensorPacket]] = [x for b in bursts for x in zip(b[2], b[0])]
        order.sort(key=lambda x: x[0])
        return [p for _, p in order], None

    def feed_bursts(self, datagrams: Sequence[bytes], arrivals: Sequence[float]
                    ) -> list[tuple[list[SensorPacket], NDArray[np.float64] | None, list[int]]]:
        """Decode a burst as groups: ``(packets, stacked quaternions or None, datagram indices)``.

        Whole-sample datagrams that share one segment-id layout (every datagram of every
        suit of a tick, normally) form one group decoded with one ``frombuffer``; the
        others — continuations, other layouts, garbage — are decoded one by one into a
        last group, so that a stray datagram in a burst costs itself, not the whole
        burst (it used to send every datagram of the burst down the slow path).
        Within a group the order of arrival is kept; each worker's datagrams are in one
        group unless it mixes layouts.
        """
        n = len(datagrams)
        if n == 0:
            return [([], None, [])]
        hs, cap = HEADER.size, self.max_bytes
        unpack = HEADER.unpack_from
        by_n: dict[int, list[int]] = {}
        heads: list = [None] * n
        slow: list[int] = []
        for i, d in enumerate(datagrams):
            if hs <= len(d) <= cap:
                h = unpack(d)
                # Only whole samples of one datagram count, with the size fields consistent.
                if h[0] == b"MXTP02" and h[2] == LAST_DATAGRAM and h[3] > 0 and len(d) - hs >= h[3] * ITEM.size \
                        and h[10] in (0, h[3] * ITEM.size):
                    heads[i] = h
                    by_n.setdefault(h[3], []).append(i)
                    continue
            slow.append(i)
        out = []
        for n0, idx in by_n.items():
            width = hs + n0 * ITEM.size
            body = b"".join(datagrams[i][hs:width] for i in idx)
            it = np.frombuffer(body, dtype=_ITEM_DT).reshape(len(idx), n0)
            ids = it["id"]
            hd = [heads[i] for i in idx]
            limits = np.array([max(h[6] + h[7] + h[8], len(MVN_SEGMENTS)) if h[6] + h[7] + h[8] else len(MVN_SEGMENTS)
                               for h in hd])
            in_range = ((ids >= 1) & (ids <= limits[:, None])).all(axis=1)
            if (ids == ids[0]).all():
                layouts = [np.arange(len(idx))] if in_range.all() else [np.flatnonzero(in_range)]
                if not in_range.all():
                    slow.extend(idx[j] for j in np.flatnonzero(~in_range))
            else:  # several layouts (or a garbled one): one group per layout
                key = np.ascontiguousarray(ids).view(np.dtype((np.void, 4 * n0))).ravel()
                _, inv = np.unique(key, return_inverse=True)
                layouts = [np.flatnonzero((inv == g) & in_range) for g in range(inv.max() + 1)]
                slow.extend(idx[j] for j in np.flatnonzero(~in_range))
            for rows in layouts:
                if rows.size == 0:
                    continue
                id0 = ids[rows[0]]
                if np.unique(id0).size != id0.size:  # a segment twice: malformed, the slow path counts it
                    slow.extend(idx[j] for j in rows)
                    continue
                key0 = id0.tobytes()
                sensors = self._tuples.get(key0)
                if sensors is None:
                    sensors = tuple(self._name(int(i)) for i in id0)
                    if len(self._tuples) < 256:
                        self._tuples[key0] = sensors
                quat = it["q"][rows].astype(np.float64)
                workers = self._workers
                pk = []
                for j in rows.tolist():
                    h = hd[j]
                    av = h[5]
                    wn = workers.get(av)
                    if wn is None:
                        wn = workers[av] = f"mvn{av}"
                    b = idx[j]
                    pk.append(SensorPacket(wn, h[4] / 1000.0, arrivals[b], sensors, quat[len(pk)], counter=h[1],
                                           segment_level=True, raw=datagrams[b]))
                self.stats.received += len(pk)
                out.append((pk, quat, [idx[j] for j in rows.tolist()]))
        if slow:
            slow.sort()
            pk, where = [], []
            for i in slow:
                p = self.feed(datagrams[i], arrivals[i])
                if p is not None:
                    pk.append(p)
                    where.append(i)
            if pk:
                out.append((pk, None, where))
        out = [b for b in out if b[0]] or [([], None, [])]
        return out


#: ``SO_TIMESTAMPNS`` (Linux; Python's socket module does not name it): the kernel stamps
#: each datagram with its arrival time (CLOCK_REALTIME, ns), read with ``recvmsg``.
_SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)
_TIMESPEC = struct.Struct("@qq")
#: ``SO_RXQ_OVFL`` (Linux): every datagram read carries the socket's drop counter (u32).
_SO_RXQ_OVFL = getattr(socket, "SO_RXQ_OVFL", 40)
_SO_ATTACH_FILTER = getattr(socket, "SO_ATTACH_FILTER", 26)


def attach_mxtp02_filter(sock: socket.socket) -> bool:
    """Attach a classic BPF socket filter that keeps only MXTP02 datagrams of consistent length.

    The program sees the UDP header (8 bytes) before the payload; it passes a datagram
    when its payload starts with ``MXTP02`` and is at least the 24-byte header plus
    32 bytes per item the header counts. Returns False where socket filters are not
    available (not Linux); the user-space checks then do all the work.
    """
    import ctypes
    import sys

    if not sys.platform.startswith("linux"):
        return False
    ld_w_abs, ld_h_abs, ld_b_abs, ld_len, ldx_len = 0x20, 0x28, 0x30, 0x80, 0x81
    alu_mul_k, alu_add_k = 0x24, 0x04
    jge_k, jeq_k, jgt_x, ret_k = 0x35, 0x15, 0x2D, 0x06
    # Jump offsets count from the next instruction; instruction 12 drops, 11 accepts.
    prog = [
        (ld_len, 0, 0, 0),
        (jge_k, 0, 10, 8 + HEADER.size),  # shorter than UDP + MVN headers: drop
        (ld_w_abs, 0, 0, 8),
        (jeq_k, 0, 8, 0x4D585450),  # "MXTP"
        (ld_h_abs, 0, 0, 12),
        (jeq_k, 0, 6, 0x3032),  # "02"
        (ld_b_abs, 0, 0, 8 + 11),  # number of items
        (alu_mul_k, 0, 0, ITEM.size),
        (alu_add_k, 0, 0, 8 + HEADER.size),
        (ldx_len, 0, 0, 0),
        (jgt_x, 1, 0, 0),  # needed > length: drop
        (ret_k, 0, 0, 0xFFFFFFFF),
        (ret_k, 0, 0, 0),
    ]

    class _Insn(ctypes.Structure):
        _fields_ = [("code", ctypes.c_uint16), ("jt", ctypes.c_uint8), ("jf", ctypes.c_uint8), ("k", ctypes.c_uint32)]

    insns = (_Insn * len(prog))(*[_Insn(*x) for x in prog])
    fprog = struct.pack("HL", len(prog), ctypes.addressof(insns))  # struct sock_fprog {len; filter*}
    try:
        sock.setsockopt(socket.SOL_SOCKET, _SO_ATTACH_FILTER, fprog)  # the kernel copies the program
    except OSError:
        return False
    return True


#: ``SO_RCVBUFFORCE`` (Linux): like ``SO_RCVBUF`` but not capped by ``net.core.rmem_max``
#: (needs ``CAP_NET_ADMIN``). Not named by Python's socket module; 33 on Linux only.
_SO_RCVBUFFORCE = getattr(socket, "SO_RCVBUFFORCE", 33 if sys.platform.startswith("linux") else None)


def raise_receive_buffer(sock: socket.socket, nbytes: int) -> int:
    """Ask for a receive buffer of ``nbytes``; returns the size the kernel granted.

    ``SO_RCVBUFFORCE`` first (granted with ``CAP_NET_ADMIN``: root, or a service given
    that capability), else ``SO_RCVBUF``, which the kernel caps at ``net.core.rmem_max``
    (212,992 bytes by default on many systems; raise it with
    ``sysctl -w net.core.rmem_max=33554432``). Linux reports (and accounts) twice the
    size asked for.
    """
    for opt in (_SO_RCVBUFFORCE, socket.SO_RCVBUF):
        if opt is None:
            continue
        try:
            sock.setsockopt(socket.SOL_SOCKET, opt, int(nbytes))
            break
        except OSError:
            continue
    return sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)


def _set_flag(sock: socket.socket, option: int) -> bool:
    """Turn a SOL_SOCKET flag on; False where the system does not have it."""
    try:
        sock.setsockopt(socket.SOL_SOCKET, option, 1)
        return True
    except OSError:
        return False


def _inode(sock: socket.socket) -> int | None:
    import os

    try:
        return os.fstat(sock.fileno()).st_ino
    except OSError:
        return None


def proc_udp_drops(inode: int) -> int | None:
    """The ``drops`` column of ``/proc/net/udp`` (and ``udp6``) for the socket with this inode."""
    for name in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            with open(name) as f:
                next(f, None)
                for line in f:
                    parts = line.split()
                    if len(parts) >= 13 and parts[9] == str(inode):
                        return int(parts[12])
        except (OSError, ValueError):
            continue
    return None


def host_udp_rcvbuf_errors() -> int | None:
    """UDP datagrams the host dropped because a socket's receive buffer was full, all
    sockets together (``RcvbufErrors`` of ``/proc/net/snmp``; None where it is absent).

    A socket's own drop counter (:func:`proc_udp_drops`) also counts what its filter
    refused; this one counts overflows only, so an operator can tell a flood the filter
    stopped from valid datagrams lost for want of buffer.
    """
    try:
        with open("/proc/net/snmp") as f:
            rows = [line.split() for line in f if line.startswith("Udp:")]
        if len(rows) >= 2:
            return int(dict(zip(rows[0][1:], rows[1][1:]))["RcvbufErrors"])
    except (OSError, ValueError, KeyError):
        pass
    return None


class MvnUdpSource(QueueSource):
    """Xsens MVN network stream as a Source.

    The socket is bound on construction (so ``port=0`` picks a free port, then read
    :attr:`port`) with a raised ``SO_RCVBUF``. It is read **on the event loop**
    (``loop.add_reader``): each time it is readable, every queued datagram is drained
    and decoded in one pass (:meth:`MvnAssembler.feed_bursts`) and handed to the consumer
    as bursts. A receive thread would compete with the event loop for the GIL and,
    on a one-core deployment, for the core. Where the loop cannot watch sockets
    (Windows' proactor loop) a receive thread is used instead.

    Arrival times are the kernel's receive time stamps (``SO_TIMESTAMPNS``, Linux) mapped
    onto ``time.monotonic()``: the latency the service reports then includes the time a
    datagram waited in the socket buffer, not only the time after it was read.

    Hostile traffic (issue 11) is stopped as early as possible:

    - in the kernel, a socket filter (classic BPF, Linux) passes only datagrams that
      start with ``MXTP02`` and are as long as their item count says: other bytes never
      reach the socket buffer, so they cannot push valid datagrams out of it;
    - a sender address whose datagrams keep failing to decode is muted for a second
      (:class:`~ergocap.live.sources._base.AddressBudget`);
    - new avatars must stream before they become workers, or be on the allow-list, and
      there are at most ``max_avatars`` (:class:`~ergocap.live.sources._base.WorkerGate`);
    - the kernel's drop counter of the socket (``/proc/net/udp``, or ``SO_RXQ_OVFL``) is
      :meth:`kernel_drops`, on ``/metrics``.

    Parameters
    ----------
    port : int
        UDP port (MVN's default is 9763); 0 for any free port.
    host : str
        Address to bind; loopback unless told otherwise.
    rcvbuf_bytes : int
        Requested receive buffer (see :func:`raise_receive_buffer`: the kernel caps it at
        ``net.core.rmem_max`` unless the process may force it). 32 MiB (the kernel
        accounts 64) hold ~29,000 whole-suit datagrams (~2.3 KB each as the kernel counts
        them), 14 s of 20 suits at 100 Hz: a flood or a stall of the loop is absorbed
        instead of dropping real samples.
    avatars : sequence of int, optional
        Allow-list of avatar ids (workers ``mvn<id>``); others are dropped.
    max_avatars : int
        Workers this source creates at most.
    confirm_samples : int
        Consecutive samples a new avatar must send before it becomes a worker (when no
        allow-list is given); its first samples are released then, in order.
    kernel_filter : bool
        Attach the socket filter (Linux; ignored elsewhere).
    """

    name = "mvn-udp"
    #: Datagrams read per readable event at most (then the loop serves others again).
    MAX_BURST = 2048

    def __init__(self, port: int = DEFAULT_PORT, host: str = "127.0.0.1", rcvbuf_bytes: int = 32 * 1024 * 1024,
                 avatars: Sequence[int] | None = None, max_avatars: int = 32, confirm_samples: int = 3,
                 kernel_filter: bool = True) -> None:
        super().__init__()
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.rcvbuf_bytes = raise_receive_buffer(self._sock, rcvbuf_bytes)
        self.kernel_filter = kernel_filter and attach_mxtp02_filter(self._sock)
        self._sock.bind((host, port))
        self.host, self.port = self._sock.getsockname()[:2]
        self.assembler = MvnAssembler(self.stats)
        allow = None if avatars is None else [f"mvn{int(a)}" for a in avatars]
        self.gate = WorkerGate(self.stats, allow, max_avatars, confirm_samples)
        self.budget = AddressBudget()
        self.kernel_timestamps = _set_flag(self._sock, _SO_TIMESTAMPNS)
        self.kernel_overflow = _set_flag(self._sock, _SO_RXQ_OVFL)
        self._ovfl = 0  # the kernel's drop counter as of the last datagram read
        self._inode = _inode(self._sock)
        self._reader = False

    def kernel_drops(self) -> int | None:
        """Datagrams the kernel dropped for this socket since it was opened: receive buffer
        full, or refused by the socket filter (``/proc/net/udp``'s ``drops``, else the
        ``SO_RXQ_OVFL`` count of the last read; None if neither is available)."""
        d = proc_udp_drops(self._inode) if self._inode is not None else None
        if d is None:
            return self._ovfl if self.kernel_overflow else None
        return max(d, self._ovfl)

    def host_buffer_overflows(self) -> int | None:
        """See :func:`host_udp_rcvbuf_errors` (host-wide: every UDP socket of the machine)."""
        return host_udp_rcvbuf_errors()

    def _deliver(self, pkts: list[SensorPacket], quat: Any) -> None:
        through = self.gate.passes(pkts)
        if through is None:
            self._accept(pkts, quat)
        elif through:
            self._accept(through, None)

    # -- event-loop reader ----------------------------------------------------------------
    def _start(self) -> None:
        if self._thread is not None or self._reader:
            return
        loop = asyncio.get_running_loop()
        self._loop = loop
        self._wake = asyncio.Event()
        self._sock.setblocking(False)
        try:
            loop.add_reader(self._sock.fileno(), self._on_readable)
            self._reader = True
        except (NotImplementedError, AttributeError):
            self._sock.settimeout(0.1)  # the thread notices close() promptly
            super()._start()

    def _on_readable(self) -> None:
        sock, asm, budget = self._sock, self.assembler, self.budget
        bufsize = asm.max_bytes + 1  # one byte more than the cap: a full read means oversize
        data, arr, src = [], [], []
        anc = (socket.CMSG_SPACE(_TIMESPEC.size) if self.kernel_timestamps else 0) + \
              (socket.CMSG_SPACE(4) if self.kernel_overflow else 0)
        # Kernel stamps are wall-clock: map them onto the monotonic clock once per burst.
        now = time.monotonic()
        off = time.time() - now
        muted = budget.muted
        try:
            for _ in range(self.MAX_BURST):
                try:
                    d, cm, _, addr = sock.recvmsg(bufsize, anc)
                except (BlockingIOError, InterruptedError):
                    break
                if muted and budget.is_muted(addr, now):
                    continue
                a = now
                for lvl, typ, raw in cm:
                    if lvl == socket.SOL_SOCKET:
                        if typ == _SO_TIMESTAMPNS and len(raw) >= _TIMESPEC.size:
                            sec, ns = _TIMESPEC.unpack_from(raw)
                            a = min(sec + ns * 1e-9 - off, now)
                        elif typ == _SO_RXQ_OVFL and len(raw) >= 4:
                            self._ovfl = struct.unpack_from("I", raw)[0]
                data.append(d)
                arr.append(a)
                src.append(addr)
        except OSError:
            if self._closed:
                return
            self.stats.extra["socket_errors"] = self.stats.extra.get("socket_errors", 0) + 1
        if budget.dropped:
            self.stats.extra["dropped_rate_limited"] = budget.dropped
        if data:
            bad0 = self.stats.dropped_malformed + self.stats.dropped_oversize
            bursts = asm.feed_bursts(data, arr)
            bad = self.stats.dropped_malformed + self.stats.dropped_oversize - bad0
            if bad:
                self._charge(data, src, bursts, now)
            for pkts, quat, _ in bursts:
                if pkts:
                    self._deliver(pkts, quat)

    def _charge(self, data: list[bytes], src: list[Any], bursts: list, now: float) -> None:
        """Charge the malformed datagrams of a burst to their senders' budgets."""
        ok = set()
        for _, _, idx in bursts:
            ok.update(idx)
        multi = {i for i, d in enumerate(data) if len(d) > 10 and d[:6] == b"MXTP02" and d[10] != LAST_DATAGRAM}
        per: dict[Any, int] = {}
        for i, addr in enumerate(src):
            if i not in ok and i not in multi:  # continuation datagrams of a split sample are not garbage
                per[addr] = per.get(addr, 0) + 1
        for addr, k in per.items():
            self.budget.spend(addr, now, k)

    # -- receive thread (loops that cannot watch sockets) -------------------------------------
    def _run(self) -> None:
        sock, asm = self._sock, self.assembler
        bufsize = asm.max_bytes + 1
        while not self._stop.is_set():
            try:
                data = sock.recv(bufsize)
            except socket.timeout:
                continue
            except OSError:
                if self._stop.is_set():
                    return
                self.stats.extra["socket_errors"] = self.stats.extra.get("socket_errors", 0) + 1
                time.sleep(0.01)
                continue
            batch = []
            pkt = asm.feed(data, time.monotonic())
            if pkt is not None:
                batch.append(pkt)
            self._push(self.gate.filter(batch))

    def _release(self) -> None:
        if self._reader and self._loop is not None:
            try:
                self._loop.remove_reader(self._sock.fileno())
            except (ValueError, OSError, RuntimeError):
                pass
            self._reader = False
        try:
            self._sock.close()
        except OSError:
            pass


class MvnSender:
    """Sends samples as MXTP02 datagrams (for ``ergocap simulate-suit`` and tests).

    Parameters
    ----------
    port : int
    host : str
    """

    def __init__(self, port: int, host: str = "127.0.0.1") -> None:
        self.addr = (host, port)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.datagrams = 0

    def send_raw(self, data: bytes) -> None:
        """Send arbitrary bytes as one datagram (fault injection)."""
        try:
            self._sock.sendto(data, self.addr)
            self.datagrams += 1
        except OSError:  # e.g. EMSGSIZE for a deliberately oversized message
            pass

    def send(self, packet: SensorPacket, avatar: int = 0) -> list[bytes]:
        """Encode and send one packet's sample; returns the datagrams sent."""
        ids = [segment_id(s) for s in packet.sensors]
        dgs = encode_pose(int(packet.counter or 0), int(round(packet.sample_time_s * 1000)), avatar, ids, packet.quat)
        for d in dgs:
            self.send_raw(d)
        return dgs

    def close(self) -> None:
        self._sock.close()


def iter_sample_datagrams(packets: Iterable[SensorPacket], avatar: int = 0) -> Iterable[bytes]:
    """Datagrams of a sequence of packets (for tests that drive the parser without a socket)."""
    for p in packets:
        yield from encode_pose(int(p.counter or 0), int(round(p.sample_time_s * 1000)), avatar,
                               [segment_id(s) for s in p.sensors], p.quat)
