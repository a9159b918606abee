"""Lab Streaming Layer (``pylsl``): a suit stream as a Source, and an outlet to send one.

Channel layout (ergocap's convention, stated in the stream's ``desc/channels``): per
sensor ``<id>_qw <id>_qx <id>_qy <id>_qz`` (``q_ECS_TRF``), optionally
``<id>_acc_x/y/z`` (m/s²) and ``<id>_gyr_x/y/z`` (rad/s), and optionally one
``counter`` channel. A stream without labels whose channel count is a multiple of 4 is
read as quaternions of sensors ``s0``, ``s1`` …; anything else is counted as malformed.
``desc/worker`` names the worker (default: the stream name). ``sample_time_s`` is the
LSL time stamp corrected to the local clock.

Discovery multicasts on the network by default; tests and CI point ``LSLAPICFG`` at
``tests/fixtures/live/lsl_api_loopback.cfg`` to keep it on the machine.
"""

from __future__ import annotations

import time
from typing import Sequence

import numpy as np

from ..types import SensorPacket
from ._base import QueueSource

__all__ = ["LslSource", "LslSuitOutlet", "suit_channel_labels", "parse_layout"]


def suit_channel_labels(sensors: Sequence[str], acc: bool = False, gyr: bool = False, counter: bool = True) -> list[str]:
    """Channel labels of a suit stream in ergocap's layout."""
    out = [f"{s}_q{c}" for s in sensors for c in "wxyz"]
    if acc:
        out += [f"{s}_acc_{c}" for s in sensors for c in "xyz"]
    if gyr:
        out += [f"{s}_gyr_{c}" for s in sensors for c in "xyz"]
    if counter:
        out.append("counter")
    return out


def parse_layout(labels: Sequence[str], n_channels: int):
    """Indices of quaternion / acc / gyr / counter channels from labels.

    Returns
    -------
    (sensors, qi, ai, gi, ci) or None
        ``qi`` (S, 4), ``ai`` / ``gi`` (S, 3) or None, ``ci`` int or None; None if the
        channels are not a suit stream.
    """
    labels = list(labels)
    if not any(labels) or len(labels) != n_channels:
        if n_channels % 4 or n_channels == 0:
            return None
        s = n_channels // 4
        return tuple(f"s{i}" for i in range(s)), np.arange(n_channels).reshape(s, 4), None, None, None
    pos = {l: i for i, l in enumerate(labels)}
    sensors = tuple(dict.fromkeys(l[:-3] for l in labels if l.endswith(("_qw",)) and l[:-3]))
    if not sensors:
        return None
    try:
        qi = np.array([[pos[f"{s}_q{c}"] for c in "wxyz"] for s in sensors])
    except KeyError:
        return None

    def opt(kind: str):
        try:
            return np.array([[pos[f"{s}_{kind}_{c}"] for c in "xyz"] for s in sensors])
        except KeyError:
            return None

    return sensors, qi, opt("acc"), opt("gyr"), pos.get("counter")


class LslSource(QueueSource):
    """A suit stream from Lab Streaming Layer, found by name.

    Parameters
    ----------
    name : str
        The stream's name.
    resolve_timeout_s : float
        Per attempt; resolution is retried until the stream appears or :meth:`close`.
    worker : str, optional
    """

    name = "lsl"

    def __init__(self, name: str, resolve_timeout_s: float = 1.0, worker: str | None = None) -> None:
        super().__init__()
        import pylsl  # noqa: F401 - fail here, not in the thread, if liblsl is missing

        self.stream_name = name
        self.resolve_timeout_s = resolve_timeout_s
        self.worker = worker
        self.connected = False
        self.sensors: tuple[str, ...] = ()

    def _run(self) -> None:
        import pylsl

        info = None
        while info is None and not self._stop.is_set():
            found = pylsl.resolve_byprop("name", self.stream_name, 1, self.resolve_timeout_s)
            info = found[0] if found else None
        if info is None:
            return
        inlet = pylsl.StreamInlet(info, max_buflen=60, recover=True)
        try:
            full = inlet.info(timeout=5.0)
            n = full.channel_count()
            labels = []
            ch = full.desc().child("channels").child("channel")
            for _ in range(n):
                labels.append(ch.child_value("label"))
                ch = ch.next_sibling()
            worker = self.worker or full.desc().child_value("worker") or self.stream_name
            layout = parse_layout(labels, n)
            if layout is not None:
                self.sensors = layout[0]
            self.connected = True
            k = 0
            while not self._stop.is_set():
                try:
                    samples, stamps = inlet.pull_chunk(timeout=0.1, max_samples=1024)
                except pylsl.LostError:
                    self.stats.extra["lost_connections"] = self.stats.extra.get("lost_connections", 0) + 1
                    continue
                if not samples:
                    continue
                now = time.monotonic()
                try:
                    corr = inlet.time_correction(timeout=0.5)
                except Exception:  # no correction yet (timeout): stamps stay on the sender's clock
                    corr = 0.0
                if layout is None:
                    self.stats.dropped_malformed += len(samples)
                    continue
                sensors, qi, ai, gi, ci = layout
                a = np.asarray(samples, dtype=np.float64)
                if a.ndim != 2 or a.shape[1] != n:
                    self.stats.dropped_malformed += len(samples)
                    continue
                batch = []
                for i in range(a.shape[0]):
                    row = a[i]
                    c = int(row[ci]) if ci is not None and np.isfinite(row[ci]) else k
                    batch.append(SensorPacket(
                        worker=worker, sample_time_s=float(stamps[i]) + corr, arrival_time_s=now, sensors=sensors,
                        quat=row[qi], counter=c, acc=None if ai is None else row[ai], gyr=None if gi is None else row[gi],
                    ))
                    k += 1
                self.stats.received += len(batch)
                self._push(batch)
        finally:
            inlet.close_stream()


class LslSuitOutlet:
    """Publishes suit packets as an LSL stream in ergocap's layout (simulate-suit, tests).

    Parameters
    ----------
    name : str
    sensors : sequence of str
    rate_hz : float
    acc, gyr : bool
        Include accelerometer / gyroscope channels.
    worker : str, optional
    """

    def __init__(self, name: str, sensors: Sequence[str], rate_hz: float = 100.0, acc: bool = True, gyr: bool = True,
                 worker: str | None = None) -> None:
        import pylsl

        self.sensors = tuple(sensors)
        self.acc, self.gyr = acc, gyr
        labels = suit_channel_labels(self.sensors, acc, gyr, counter=True)
        info = pylsl.StreamInfo(name, "MoCap", len(labels), rate_hz, "float32", f"ergocap-{name}")
        chans = info.desc().append_child("channels")
        for l in labels:
            chans.append_child("channel").append_child_value("label", l)
        if worker:
            info.desc().append_child_value("worker", worker)
        self.outlet = pylsl.StreamOutlet(info)

    def row(self, packet: SensorPacket) -> list[float]:
        parts = [np.asarray(packet.quat, float).ravel()]
        if self.acc:
            parts.append(np.asarray(packet.acc, float).ravel() if packet.acc is not None else np.full(3 * len(self.sensors), np.nan))
        if self.gyr:
            parts.append(np.asarray(packet.gyr, float).ravel() if packet.gyr is not None else np.full(3 * len(self.sensors), np.nan))
        parts.append([float(packet.counter or 0)])
        return np.concatenate(parts).tolist()

    def send(self, packet: SensorPacket) -> None:
        self.outlet.push_sample(self.row(packet))

    def have_consumers(self) -> bool:
        return bool(self.outlet.have_consumers())
