"""Fault injection around any source: loss, reordering, duplicates, bad quaternions, a sensor that drops out.

Packet-level faults are applied by :class:`FaultInjector` (wrapping any
:class:`~ergocap.live.types.Source`). Wire-level faults — oversize and malformed
messages — only make sense where there is a wire: :func:`wire_garbage` makes them, and
``ergocap simulate-suit --faults`` interleaves them with the real messages so that the
receiving source has to count and drop them.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, replace
from typing import AsyncIterator

import numpy as np

from ..types import SensorPacket, Source

__all__ = ["FaultSpec", "FaultInjector", "wire_garbage", "parse_faults"]


@dataclass
class FaultSpec:
    """Which faults to inject, as probabilities per packet.

    Attributes
    ----------
    loss : float
        Packets dropped (e.g. 0.1 for 10 % loss).
    reorder : float
        Packets held back and sent after the next one.
    duplicate : float
        Packets sent twice.
    nan : float
        Packets with one sensor's quaternion set to NaN.
    nonunit : float
        Packets with one sensor's quaternion scaled away from unit norm.
    stop_sensor : str or None
        A sensor that stops (is left out of the packets) between ``stop_from_s`` and
        ``stop_until_s`` of sample time, then comes back.
    stop_from_s, stop_until_s : float
    oversize, malformed : float
        Wire level only (see :func:`wire_garbage`): probability per message of sending an
        oversized or a malformed message in addition.
    seed : int
    """

    loss: float = 0.0
    reorder: float = 0.0
    duplicate: float = 0.0
    nan: float = 0.0
    nonunit: float = 0.0
    stop_sensor: str | None = None
    stop_from_s: float = 1.0
    stop_until_s: float = 2.0
    oversize: float = 0.0
    malformed: float = 0.0
    seed: int = 1

    @classmethod
    def standard(cls, seed: int = 1) -> "FaultSpec":
        """The issue's fault set: 10 % loss, some reordering, duplicates, NaN and non-unit
        quaternions, the right forearm stopping from 1 s to 2 s, oversize and malformed messages."""
        return cls(loss=0.10, reorder=0.03, duplicate=0.03, nan=0.02, nonunit=0.02, stop_sensor="right_forearm",
                   stop_from_s=1.0, stop_until_s=2.0, oversize=0.01, malformed=0.01, seed=seed)


def parse_faults(text: str) -> FaultSpec:
    """``"standard"`` or ``"loss=0.1,reorder=0.05,stop=right_forearm@1-2,seed=3"`` → FaultSpec.

    Raises
    ------
    ValueError
        Unknown keys or bad values, naming them.
    """
    text = text.strip()
    if text in ("", "none"):
        return FaultSpec()
    if text == "standard":
        return FaultSpec.standard()
    spec = FaultSpec()
    fields = {"loss", "reorder", "duplicate", "nan", "nonunit", "oversize", "malformed"}
    for item in text.replace("&", ",").split(","):
        if not item:
            continue
        if item == "standard":
            spec = FaultSpec.standard(spec.seed)
            continue
        k, sep, v = item.partition("=")
        if not sep:
            raise ValueError(f"fault {item!r}: expected KEY=VALUE (keys: {sorted(fields | {'stop', 'seed'})})")
        if k in fields:
            p = float(v)
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"fault {k}={v}: expected a probability in [0, 1]")
            setattr(spec, k, p)
        elif k == "seed":
            spec.seed = int(v)
        elif k == "stop":
            sensor, _, span = v.partition("@")
            a, _, b = (span or "1-2").partition("-")
            spec.stop_sensor, spec.stop_from_s, spec.stop_until_s = sensor, float(a), float(b)
        else:
            raise ValueError(f"fault {k!r}: unknown; expected one of {sorted(fields | {'stop', 'seed'})}")
    return spec


class FaultInjector:
    """A source that passes another source's packets through packet-level faults.

    Parameters
    ----------
    source : Source
    spec : FaultSpec

    Attributes
    ----------
    stats : SourceStats
        The wrapped source's counters (shared object), with the injected faults counted
        in ``extra`` as ``injected_loss``, ``injected_reorder``, ``injected_duplicate``,
        ``injected_nan``, ``injected_nonunit``, ``injected_stopped``.
    """

    def __init__(self, source: Source, spec: FaultSpec) -> None:
        self.source = source
        self.spec = spec
        self.stats = source.stats
        self._rng = random.Random(spec.seed)
        self._held: SensorPacket | None = None

    def _count(self, name: str) -> None:
        self.stats.extra[f"injected_{name}"] = self.stats.extra.get(f"injected_{name}", 0) + 1

    def apply(self, pkt: SensorPacket) -> list[SensorPacket]:
        """Packets to emit in place of ``pkt`` (zero, one or more)."""
        s, r = self.spec, self._rng
        if s.stop_sensor is not None and s.stop_sensor in pkt.sensors and s.stop_from_s <= pkt.sample_time_s < s.stop_until_s:
            keep = [j for j, n in enumerate(pkt.sensors) if n != s.stop_sensor]
            pkt = replace(pkt, sensors=tuple(pkt.sensors[j] for j in keep), quat=pkt.quat[keep],
                          acc=None if pkt.acc is None else pkt.acc[keep], gyr=None if pkt.gyr is None else pkt.gyr[keep])
            self._count("stopped")
        if s.loss and r.random() < s.loss:
            self._count("loss")
            return []
        if (s.nan or s.nonunit) and len(pkt.sensors):
            if s.nan and r.random() < s.nan:
                q = np.array(pkt.quat, dtype=float, copy=True)
                q[r.randrange(q.shape[0])] = np.nan
                pkt = replace(pkt, quat=q)
                self._count("nan")
            if s.nonunit and r.random() < s.nonunit:
                q = np.array(pkt.quat, dtype=float, copy=True)
                q[r.randrange(q.shape[0])] *= r.choice([0.3, 1.7, 5.0])
                pkt = replace(pkt, quat=q)
                self._count("nonunit")
        out: list[SensorPacket] = []
        if self._held is not None:
            out = [pkt, self._held]  # the held packet arrives after its successor
            self._held = None
        elif s.reorder and r.random() < s.reorder:
            self._held = pkt
            self._count("reorder")
            return []
        else:
            out = [pkt]
        if s.duplicate and r.random() < s.duplicate:
            out.append(pkt)
            self._count("duplicate")
        return out

    async def packets(self) -> AsyncIterator[SensorPacket]:
        """The wrapped source's packets, with faults.

        Yields
        ------
        SensorPacket
        """
        async for pkt in self.source.packets():
            for p in self.apply(pkt):
                yield p
        if self._held is not None:
            yield self._held
            self._held = None

    async def close(self) -> None:
        await self.source.close()


def wire_garbage(rng: random.Random, valid: bytes, cap: int) -> tuple[str, bytes]:
    """A malformed or oversized variant of a valid message (for senders).

    Parameters
    ----------
    rng : random.Random
    valid : bytes
        A valid message of the protocol.
    cap : int
        The receiver's size cap.

    Returns
    -------
    (str, bytes)
        ``"oversize"`` with a message longer than ``cap``, or ``"malformed"`` with a
        truncated / corrupted one.
    """
    if rng.random() < 0.5:
        return "oversize", valid + bytes(cap + 1 - len(valid) + rng.randrange(64))
    choice = rng.randrange(3)
    if choice == 0:
        return "malformed", valid[: rng.randrange(1, max(2, len(valid) // 2))]
    if choice == 1:
        return "malformed", b"XXXX" + valid[4:]
    return "malformed", bytes(rng.randrange(256) for _ in range(rng.randrange(1, 40)))
