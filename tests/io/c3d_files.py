"""A small C3D writer for tests: Intel, DEC and MIPS processors, int16 or float32 data.

Written from the C3D user guide (c3d.org), independently of ``ergocap.io.c3d``; ezc3d
reads what it writes (the oracle of ``tests/io/test_c3d.py``).
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

PROCESSORS = {"intel": 84, "dec": 85, "mips": 86}


def _ieee_to_dec(x: np.ndarray) -> bytes:
    """float32 values as DEC F-floats: ×4, then the two 16-bit words swapped."""
    a = (np.asarray(x, dtype="<f4") * np.float32(4.0)).astype("<f4")
    w = a.view("<u2").reshape(-1, 2)[:, ::-1]
    return w.astype("<u2").tobytes()


class _Enc:
    def __init__(self, processor: str) -> None:
        self.p = processor
        self.e = ">" if processor == "mips" else "<"

    def i16(self, v) -> bytes:
        return np.asarray(v, dtype=self.e + "i2").tobytes()

    def u16(self, v) -> bytes:
        return np.asarray(v, dtype=self.e + "u2").tobytes()

    def f32(self, v) -> bytes:
        a = np.asarray(v, dtype=np.float32).reshape(-1)
        return _ieee_to_dec(a) if self.p == "dec" else a.astype(self.e + "f4").tobytes()


def _param(enc: _Enc, gid: int, name: str, ptype: int, dims: tuple[int, ...], data: bytes, last: bool = False) -> bytes:
    nm = name.encode()
    body = struct.pack("b", ptype) + bytes([len(dims)]) + bytes(dims) + data + b"\x00"  # no description
    offset = 0 if last else 2 + len(body)
    return struct.pack("b", len(nm)) + struct.pack("b", gid) + nm + enc.i16(offset) + body


def _group(enc: _Enc, gid: int, name: str) -> bytes:
    nm = name.encode()
    body = b"\x00"
    return struct.pack("b", len(nm)) + struct.pack("b", -gid) + nm + enc.i16(2 + len(body)) + body


def _chars(items: list[str], width: int | None = None) -> tuple[tuple[int, ...], bytes]:
    width = width or max([len(s) for s in items] + [1])
    return (width, len(items)), b"".join(s.encode().ljust(width) for s in items)


def write_c3d(path: str | Path, xyz: np.ndarray, labels: list[str], *, rate_hz: float = 100.0,
              residual_word: np.ndarray | None = None, processor: str = "intel", float_data: bool = True,
              scale: float = 0.1, units: str = "mm", first_frame: int = 1, analog_per_frame: int = 0) -> Path:
    """Write a C3D file of ``xyz`` (N, M, 3) in ``units`` (float data, or int16 / ``scale``).

    ``residual_word`` (N, M): the 4th word of each point (negative: not seen; low byte:
    residual in units of ``|scale|``); zeros if omitted. Analog samples (zeros) can be
    interleaved to exercise the frame stride.
    """
    enc = _Enc(processor)
    xyz = np.asarray(xyz, dtype=float)
    n, m, _ = xyz.shape
    w4 = np.zeros((n, m)) if residual_word is None else np.asarray(residual_word, dtype=float)
    sc = -abs(scale) if float_data else abs(scale)
    params = [_group(enc, 1, "POINT"), _group(enc, 2, "ANALOG")]
    dims, lab = _chars(labels)
    udims, ub = _chars([units], 4)
    channels = analog_per_frame  # one analog sample per channel and point frame
    adims, alab = _chars([f"A{i + 1}" for i in range(channels)], 4)
    aud, aub = _chars(["V"] * channels, 4)
    rest = [
        _param(enc, 1, "USED", 2, (), enc.i16(m)),
        _param(enc, 1, "SCALE", 4, (), enc.f32(sc)),
        _param(enc, 1, "RATE", 4, (), enc.f32(rate_hz)),
        None,  # DATA_START, once the parameter section's size is known
        _param(enc, 1, "FRAMES", 2, (), enc.i16(n)),
        _param(enc, 1, "LABELS", -1, dims, lab),
        _param(enc, 1, "UNITS", -1, udims, ub),
        _param(enc, 2, "USED", 2, (), enc.i16(channels)),
        _param(enc, 2, "LABELS", -1, adims, alab),
        _param(enc, 2, "SCALE", 4, (channels,), enc.f32(np.ones(channels))),
        _param(enc, 2, "OFFSET", 2, (channels,), enc.i16(np.zeros(channels))),
        _param(enc, 2, "UNITS", -1, aud, aub),
        _param(enc, 2, "GEN_SCALE", 4, (), enc.f32(1.0)),
        _param(enc, 2, "RATE", 4, (), enc.f32(rate_hz), last=True),
    ]
    size = 4 + sum(len(x) for x in params) + sum(len(x) for x in rest if x is not None) + 12
    n_param_blocks = -(-size // 512)
    data_start = 2 + n_param_blocks
    rest[3] = _param(enc, 1, "DATA_START", 2, (), enc.i16(data_start))
    params += rest
    section = bytes([1, 0x50, n_param_blocks, PROCESSORS[processor]]) + b"".join(params)
    assert len(section) <= 512 * n_param_blocks
    section = section.ljust(512 * n_param_blocks, b"\x00")
    header = bytearray(512)
    header[0:2] = bytes([2, 0x50])
    words = {2: enc.u16(m), 3: enc.u16(analog_per_frame), 4: enc.u16(first_frame), 5: enc.u16(first_frame + n - 1),
             6: enc.u16(0), 9: enc.u16(data_start), 10: enc.u16(1 if analog_per_frame else 0)}
    for k, b in words.items():
        header[2 * (k - 1):2 * k] = b
    header[12:16] = enc.f32(sc)
    header[20:24] = enc.f32(rate_hz)
    frames = []
    for i in range(n):
        pts = np.concatenate([xyz[i], w4[i][:, None]], axis=1).reshape(-1)
        if float_data:
            frames.append(enc.f32(pts) + enc.f32(np.zeros(analog_per_frame)))
        else:
            v = np.concatenate([np.round(xyz[i] / abs(scale)), w4[i][:, None]], axis=1).reshape(-1)
            frames.append(enc.i16(v) + enc.i16(np.zeros(analog_per_frame)))
    Path(path).write_bytes(bytes(header) + section + b"".join(frames))
    return Path(path)
