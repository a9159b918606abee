"""The readers and loaders under fuzz: how to call each, its seed files, and what a result must satisfy.

Seeds are the repository's real fixtures, trimmed so that a case reads in milliseconds
(the first rows of the Movella DOT, Xsens MT and OpenSim files, the C3D fixture), the
example configuration files, and small files written by ergocap's own writers (MVNX,
BVH, Parquet, a live recording, calibration artifacts). Each target's ``check`` is the
plausibility a returned result must have: a reader that returns garbage fails it.
"""

from __future__ import annotations

import gzip
import io
import json
import math
import random
import struct
import tempfile
import zlib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .engine import REPO

FIX = REPO / "tests" / "fixtures"
EX = REPO / "examples"
UPPER = FIX / "upperlimb_imu_optical"


def _head(path: Path, n_lines: int) -> bytes:
    text = path.read_bytes().decode("latin-1")
    return "\n".join(text.splitlines()[:n_lines]).encode("latin-1") + b"\n"


def _tmp_write(fn: Callable[[Path], Any], name: str) -> bytes:
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / name
        fn(p)
        return p.read_bytes()


# -- plausibility of results ----------------------------------------------------------------
def _rate_ok(r: float) -> str | None:
    from ergocap.io.recording import RATE_RANGE_HZ

    return None if RATE_RANGE_HZ[0] <= r <= RATE_RANGE_HZ[1] else f"rate {r} Hz"


def _unit_or_nan(q: np.ndarray, what: str) -> str | None:
    q = np.asarray(q, dtype=float)
    if q.size == 0:
        return None
    nan = np.isnan(q).all(axis=-1)
    part = np.isnan(q).any(axis=-1) & ~nan
    if part.any():
        return f"{what}: rows with some NaN components"
    with np.errstate(over="ignore", invalid="ignore"):
        n = np.linalg.norm(q[~nan], axis=-1)
    if n.size and not np.all(np.abs(n - 1) < 1e-6):
        return f"{what}: non-unit quaternions (norm {n[np.argmax(np.abs(n - 1))]})"
    return None


def check_recording(rec: Any, size: int) -> str | None:
    if (m := _rate_ok(rec.rate_hz)) is not None:
        return m
    if not np.all(np.isfinite(rec.time_s)):
        return "non-finite times"
    if rec.n_samples * max(len(rec.sensor_ids), 1) > 16 * size + 1000:
        return f"{rec.n_samples} samples × {len(rec.sensor_ids)} sensors from a {size}-byte input"
    if (m := _unit_or_nan(rec.quat, "quat")) is not None:
        return m
    for name in ("acc", "gyr", "mag"):
        a = getattr(rec, name)
        if a is not None and np.isinf(a).any():
            return f"{name}: infinite values"
    return None


def check_markers(m: Any, size: int) -> str | None:
    from ergocap.io.c3d import MARKER_RANGE_M

    if (r := _rate_ok(m.rate_hz)) is not None:
        return r
    p = m.positions_m
    if np.isinf(p).any() or (np.abs(p[np.isfinite(p)]) > MARKER_RANGE_M).any():
        return "marker positions out of range"
    if p.size > 4 * size + 1000:
        return f"{p.size} coordinates from a {size}-byte file"
    return None


def check_bvh(b: Any, size: int) -> str | None:
    if (r := _rate_ok(b.rate_hz)) is not None:
        return r
    if not np.all(np.isfinite(b.offsets_m)):
        return "non-finite offsets"
    return _unit_or_nan(b.q_VCS_BCS, "q_VCS_BCS")


def check_table(t: Any, size: int) -> str | None:
    if not np.all(np.isfinite(t.time_s)) or np.any(np.diff(t.time_s) <= 0):
        return "times not finite and increasing"
    return None


def check_rules(rules: Any, size: int) -> str | None:
    for r in rules:
        for v in (r.threshold, r.for_s, r.beyond_deg, r.min_time_s, r.clear if r.clear is not None else 0.0):
            if not math.isfinite(v):
                return f"rule {r.id}: non-finite number {v}"
    return None


def check_live_config(c: Any, size: int) -> str | None:
    for k in ("unit_tolerance", "assembly_frames", "late_frames", "reset_frames", "max_gap_spans"):
        v = getattr(c, k)
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) or v < 0:
            return f"{k} = {v!r}"
    if c.rate_hz is not None and _rate_ok(c.rate_hz) is not None:
        return f"rate_hz = {c.rate_hz}"
    return None


def check_wrench(w: Any, size: int) -> str | None:
    if not np.all(np.isfinite(w.time_s)) or np.isinf(w.wrench).any():
        return "non-finite wrench or times"
    return None


def check_calibration(c: Any, size: int) -> str | None:
    return _unit_or_nan(np.stack([c.q_ECS_VCS] + [s.q_TRF_BCS for s in c.segments.values()]), "calibration")


def check_imu_calibration(c: Any, size: int) -> str | None:
    for sid, inst in c.sensors.items():
        for k, v in inst.items():
            if not np.all(np.isfinite(v.model.matrix())):
                return f"{sid}.{k}: non-finite matrix"
    return None


def _none(x: Any, size: int) -> str | None:
    return None


# -- targets ----------------------------------------------------------------------------------
@dataclass
class Target:
    """One reader under fuzz.

    ``read(path)`` is called with the case's entry (the file, or the folder when the
    seed has several files); ``seeds()`` returns ``{seed name: {relative path: bytes}}``.
    """

    name: str
    read: Callable[[Path], Any]
    seeds: Callable[[], dict[str, dict[str, bytes]]]
    check: Callable[[Any, int], str | None] = _none
    kinds: dict[str, str] = field(default_factory=dict)  # file suffix -> mutator kind
    folder: bool = False
    mutable_files: tuple[str, ...] | None = None
    post: Callable[[random.Random, dict[str, bytes], str], None] | None = None

    def kind_of(self, rel: str) -> str:
        for suf, k in self.kinds.items():
            if rel.endswith(suf):
                return k
        return "binary"

    def mutable(self, files: dict[str, bytes]) -> list[str]:
        if self.mutable_files is None:
            return list(files)
        return [f for f in files if any(f.endswith(s) for s in self.mutable_files)] or list(files)

    def entry(self, root: Path) -> Path:
        """The path given to the reader for a case written under ``root``."""
        if self.folder:
            return root
        files = [p for p in root.rglob("*") if p.is_file()]
        return files[0]


def _single(name: str, data: bytes) -> dict[str, bytes]:
    return {name: data}


@lru_cache(maxsize=None)
def _dot_seeds() -> dict[str, dict[str, bytes]]:
    a = (FIX / "movella_dot" / "LFemur_20210820_202113_831.csv")
    b = UPPER / "1TRK_80710194DFC4_20230110_160121.csv"
    out = {"dot60": _single(a.name, _head(a, 45)), "dot120": _single(b.name, _head(b, 40))}
    out["dot120_gz"] = _single(b.name + ".gz", gzip.compress(_head(b, 40), mtime=0))
    return out


@lru_cache(maxsize=None)
def _dot_folder_seeds() -> dict[str, dict[str, bytes]]:
    files = sorted(UPPER.glob("*.csv"))[:3]
    return {"upperlimb3": {f.name: _head(f, 35) for f in files}}


@lru_cache(maxsize=None)
def _mt_seeds() -> dict[str, dict[str, bytes]]:
    f = sorted((FIX / "opensense_walking" / "xsens_mt_export").glob("*.txt"))[0]
    return {"mt": _single(f.name, _head(f, 40))}


@lru_cache(maxsize=None)
def _mt_folder_seeds() -> dict[str, dict[str, bytes]]:
    fs = sorted((FIX / "opensense_walking" / "xsens_mt_export").glob("*.txt"))[:2]
    return {"mt2": {f.name: _head(f, 30) for f in fs}}


@lru_cache(maxsize=None)
def _sto_seeds() -> dict[str, dict[str, bytes]]:
    f = FIX / "opensense_walking" / "walking_orientations_first200.sto"
    return {"sto": _single(f.name, _head(f, 20))}


@lru_cache(maxsize=None)
def _sto_table_seeds() -> dict[str, dict[str, bytes]]:
    from ergocap.io import write_mot

    t = np.arange(12) / 100.0
    data = _tmp_write(lambda p: write_mot(p, t, {"hip_flexion": np.linspace(0, 30, 12), "knee_angle": np.cos(t)}),
                      "x.mot")
    return {"mot": _single("ik.mot", data)}


@lru_cache(maxsize=None)
def _mvnx_seeds() -> dict[str, dict[str, bytes]]:
    from tests.io.mvnx_fixture import make_mvnx

    rng = np.random.default_rng(3)
    n, k = 6, 3
    q = rng.normal(size=(n, k, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    sq = rng.normal(size=(n, 2, 4))
    sq /= np.linalg.norm(sq, axis=-1, keepdims=True)
    data = _tmp_write(lambda p: make_mvnx(p, q.reshape(n, -1), rng.normal(size=(n, 3 * k)), sq.reshape(n, -1),
                                          ["Pelvis", "L5", "T8"], ["Pelvis", "T8"]), "take.mvnx")
    return {"mvnx": _single("take.mvnx", data)}


@lru_cache(maxsize=None)
def _c3d_seeds() -> dict[str, dict[str, bytes]]:
    from tests.io.c3d_files import write_c3d

    rng = np.random.default_rng(5)
    small = _tmp_write(lambda p: write_c3d(p, rng.uniform(-900, 900, (4, 3, 3)), ["A", "B", "C"],
                                            residual_word=np.zeros((4, 3)), float_data=False), "s.c3d")
    dec = _tmp_write(lambda p: write_c3d(p, rng.uniform(-900, 900, (3, 2, 3)), ["A", "B"], processor="dec",
                                          analog_per_frame=2), "d.c3d")
    return {"fixture": _single("m.c3d", (UPPER / "13.shoulderFlexion_first120.c3d").read_bytes()),
            "int16": _single("s.c3d", small), "dec_analog": _single("d.c3d", dec)}


@lru_cache(maxsize=None)
def _bvh_seeds() -> dict[str, dict[str, bytes]]:
    from ergocap.io import write_bvh

    rng = np.random.default_rng(2)
    q = rng.normal(size=(5, 3, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    data = _tmp_write(lambda p: write_bvh(p, np.arange(5) / 60, ["pelvis", "chest", "head"], [None, "pelvis", "chest"],
                                          np.array([[0, 0, 0], [0, 0, 0.3], [0, 0, 0.4]]), q), "m.bvh")
    return {"bvh": _single("m.bvh", data)}


def _small_recording():
    from ergocap.io import read_movella_dot

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "3RUA_0A8BB2DFBE36_20230110_160121.csv"
        p.write_bytes(_head(UPPER / p.name, 12))
        return read_movella_dot(p)


@lru_cache(maxsize=None)
def _parquet_seeds() -> dict[str, dict[str, bytes]]:
    from ergocap.io import write_recording_parquet

    rec = _small_recording()
    return {"recording": _single("r.parquet", _tmp_write(lambda p: write_recording_parquet(p, rec), "r.parquet"))}


@lru_cache(maxsize=None)
def _parquet_table_seeds() -> dict[str, dict[str, bytes]]:
    from ergocap.io import write_table_parquet

    return {"table": _single("t.parquet", _tmp_write(
        lambda p: write_table_parquet(p, {"time_s": np.arange(5.0), "a_deg": np.ones(5)}, {"unit": "deg"}), "t.parquet"))}


@lru_cache(maxsize=None)
def _live_seeds() -> dict[str, dict[str, bytes]]:
    from ergocap.io.packets import SensorPacket
    from ergocap.live.recorder import Recorder

    with tempfile.TemporaryDirectory() as d:
        r = Recorder(Path(d) / "rec", meta={"rate_hz": 100.0, "ecs": "ENU"})
        q = np.array([[1.0, 0, 0, 0], [0.0, 1, 0, 0]])
        for i in range(6):
            r.write_packet(SensorPacket("w1", i / 100, 10 + i / 100, ("pelvis", "chest"), q, counter=i,
                                        acc=np.ones((2, 3)), gyr=np.zeros((2, 3))))
        r.write_warning({"rule": "x", "worker": "w1"})
        r.close()
        out = {f.name: f.read_bytes() for f in sorted((Path(d) / "rec").iterdir())}
    return {"live": out}


def _live_post(rng: random.Random, files: dict[str, bytes], pick: str) -> None:
    """Re-frame a mutated part with valid CRCs half the time, so the decoder behind the CRC is fuzzed too."""
    if not pick.endswith(".ecr") or rng.random() < 0.5:
        return
    from ergocap.io.live_recording import MAGIC, SYNC, frame_record

    orig = _live_seeds()["live"][pick]
    recs, pos = [], len(MAGIC)
    while pos + 10 <= len(orig):
        _, n, _ = struct.unpack_from("<2sII", orig, pos)
        recs.append(orig[pos + 10:pos + 10 + n])
        pos += 10 + n
    i = rng.randrange(len(recs))
    from .engine import mutate

    kind = "json" if recs[i][:1] in (b"S", b"W", b"C", b"E") else "binary"
    body, _ = mutate(rng, recs[i][1:] if kind == "json" else recs[i], kind)
    recs[i] = (recs[i][:1] + body) if kind == "json" else body
    files[pick] = MAGIC + b"".join(frame_record(r) for r in recs)
    assert SYNC


@lru_cache(maxsize=None)
def _body_cal_seeds() -> dict[str, dict[str, bytes]]:
    from ergocap.calibration.artifact import BodyCalibration, SegmentCalibration

    ident = np.array([1.0, 0, 0, 0])
    cal = BodyCalibration(ident, {s: SegmentCalibration(ident, "npose", {"spread_deg": 0.5})
                                  for s in ("chest", "right_upper_arm", "right_forearm", "right_hand")},
                          vcs={"segment": "chest", "forward_axis": [0, 0, 1]}, body={"height_m": 1.75})
    return {"cal": _single("calibration.json", json.dumps(cal.to_dict(), indent=1).encode())}


@lru_cache(maxsize=None)
def _imu_cal_seeds() -> dict[str, dict[str, bytes]]:
    from ergocap.imu_calibration.artifact import ImuCalibration, InstrumentCalibration
    from ergocap.imu_calibration.error_model import SensorErrorModel

    m = SensorErrorModel(scale=np.array([1.01, 0.99, 1.0]), bias=np.array([0.1, -0.2, 0.05]), theta_yz=0.01,
                         theta_zy=-0.02, theta_zx=0.005, unit="m/s^2", raw_unit="m/s^2")
    g = SensorErrorModel.identity("rad/s", "deg/s", 180 / np.pi)
    cal = ImuCalibration({"S1": {"accelerometer": InstrumentCalibration(m, "ferraris_6_position"),
                                 "gyroscope": InstrumentCalibration(g, "unit")}})
    return {"imu": _single("imu.json", json.dumps(cal.to_dict(), indent=1).encode())}


_SEP = b"\n--datagram--\n"


@lru_cache(maxsize=None)
def _mvn_seeds() -> dict[str, dict[str, bytes]]:
    from ergocap.live.sources import mvn
    from ergocap.live.sources.sim import SimSource

    sim = SimSource(2)
    dgs = []
    for k in range(6):
        for w in range(2):
            p = sim.make_packet(w, k, 0.0)
            dgs += mvn.encode_pose(k, 10 * k, w, [mvn.segment_id(x) for x in p.sensors], p.quat,
                                   max_items=44 if k != 3 else 8)  # one sample split over datagrams
    return {"mvn": _single("burst.dg", _SEP.join(dgs))}


_ENGINE: dict[str, Any] = {}


def _engine():
    """One live engine per worker process: every case's packets go into the same long session."""
    if "pl" not in _ENGINE:
        from ergocap.body.model import FULL_SUIT
        from ergocap.io.suit import Suit
        from ergocap.pipeline import Pipeline

        suit = Suit("sim17", {s: s for s in FULL_SUIT}, vcs_segment="pelvis")
        _ENGINE["pl"] = Pipeline.create(suit).live()
    return _ENGINE["pl"]


def read_mvn_burst(path: Path) -> Any:
    """Datagrams -> the MVN decoder (burst and one by one) -> the live engine; nothing may raise."""
    from ergocap.live.sources import mvn
    from ergocap.live.sources._base import WorkerGate
    from ergocap.live.types import SourceStats

    dgs = path.read_bytes().split(_SEP)
    st = SourceStats()
    asm = mvn.MvnAssembler(st)
    gate = WorkerGate(st, None, 32, 1)
    pl = _engine()
    for pkts, quat, _ in asm.feed_bursts(dgs, [0.0] * len(dgs)):
        through = gate.passes(pkts)
        pl.ingest_many(pkts if through is None else through, quat if through is None else None)
    for d in dgs:
        p = mvn.MvnAssembler(st).feed(d, 0.0)
        if p is not None:
            pl.ingest(p)
    pl.flush()
    return pl


def read_motion_sdk(path: Path) -> Any:
    """A Configurable payload -> the Motion SDK decoder -> the live engine; nothing may raise."""
    from ergocap.live.sources.motion_sdk import MotionSdkSource

    src = _ENGINE.setdefault("msdk", MotionSdkSource("127.0.0.1", 9, names={i: s for i, s in enumerate(
        ("pelvis", "chest", "head", "right_upper_arm"))}))
    p = src._decode(path.read_bytes(), 0.0)
    pl = _engine()
    if p is not None:
        pl.ingest(p)
        pl.flush()
    return pl


@lru_cache(maxsize=None)
def _msdk_seeds() -> dict[str, dict[str, bytes]]:
    from ergocap.live.sources.motion_sdk import encode_configurable

    rng = np.random.default_rng(4)
    q = rng.normal(size=(4, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    elems = {i: np.concatenate([q[i], rng.normal(size=3), rng.normal(size=3)]) for i in range(4)}
    return {"configurable": _single("frame.msdk", encode_configurable(elems))}


def check_engine(pl: Any, size: int) -> str | None:
    if len(pl.workers) > pl.config.max_workers:
        return f"{len(pl.workers)} workers, above max_workers"
    for w in pl.workers.values():
        if not 0 <= w.frames_lost < 10_000_000:
            return f"worker {w.name}: frames_lost {w.frames_lost}"
        if w.frames < 0 or len(w.partials) > 10_000:
            return f"worker {w.name}: {w.frames} frames, {len(w.partials)} partial frames"
    return None


def _files(*paths: Path) -> Callable[[], dict[str, dict[str, bytes]]]:
    @lru_cache(maxsize=None)
    def seeds() -> dict[str, dict[str, bytes]]:
        return {p.stem: _single(p.name, p.read_bytes()) for p in paths}
    return seeds


_RULES = b'''[[rule]]
id = "arm"
kind = "posture"
angle = "right_shoulder_flexion"
above_deg = 60
for_s = 3
clear = 55
severity = "danger"

[[rule]]
kind = "exposure"
angle = "trunk_flexion"
beyond_deg = 20
max_share = 0.3
min_time_s = 60

[[rule]]
kind = "score"
score = "rula:right"
above = 5
'''
_LIVE_CONFIG = b'''rate_hz = 100.0
unit_tolerance = 0.01
assembly_frames = 2
late_frames = 200
reset_frames = 2000

[[zones]]
angle = "right_shoulder_flexion"
bounds_deg = [20, 60, 90]

[ocra]
chunk_frames = 100
'''
_WRENCH = (EX / "upperlimb_imu_optical" / "cup_wrench.csv")


def _text_seed(name: str, data: bytes) -> Callable[[], dict[str, dict[str, bytes]]]:
    return lambda: {Path(name).stem: _single(name, data)}


def _targets() -> dict[str, Target]:
    from ergocap.calibration.artifact import BodyCalibration
    from ergocap.ergonomics.niosh import load_lifting_tasks
    from ergocap.ergonomics.task import load_task
    from ergocap.imu_calibration.artifact import ImuCalibration
    from ergocap.io import (load_suit, read_bvh, read_c3d, read_movella_dot, read_mvnx, read_mvnx_segments,
                            read_quaternion_sto, read_recording_parquet, read_sto, read_table_parquet, read_trial,
                            read_xsens_mt)
    from ergocap.io.live_recording import read_live_recording_trial
    from ergocap.live.alerts import load_rules
    from ergocap.live.config import LiveConfig
    from ergocap.loads.wrench import read_ft_pose, read_wrench_csv

    text = {".csv": "text", ".gz": "binary", ".txt": "text", ".sto": "text", ".mot": "text", ".bvh": "text"}
    ts = [
        Target("movella_dot", read_movella_dot, _dot_seeds, check_recording, text),
        Target("dot_folder", read_trial, _dot_folder_seeds, check_recording, text, folder=True),
        Target("xsens_mt", read_xsens_mt, _mt_seeds, check_recording, text),
        Target("mt_folder", read_trial, _mt_folder_seeds, check_recording, text, folder=True),
        Target("opensim_quaternion_sto", read_quaternion_sto, _sto_seeds, check_recording, text),
        Target("opensim_table", read_sto, _sto_table_seeds, check_table, text),
        Target("mvnx", read_mvnx, _mvnx_seeds, check_recording, {".mvnx": "xml"}),
        Target("mvnx_segments", read_mvnx_segments, _mvnx_seeds, _none, {".mvnx": "xml"}),
        Target("c3d", read_c3d, _c3d_seeds, check_markers),
        Target("bvh", read_bvh, _bvh_seeds, check_bvh, text),
        Target("parquet_recording", read_recording_parquet, _parquet_seeds, check_recording),
        Target("parquet_table", read_table_parquet, _parquet_table_seeds),
        Target("live_recording", read_live_recording_trial, _live_seeds, check_recording, {".json": "json"},
               folder=True, post=_live_post),
        Target("suit", load_suit, _files(EX / "upperlimb_imu_optical" / "suit.toml", EX / "opensense_walking" / "suit.toml"),
               kinds={".toml": "toml"}),
        Target("body_calibration", BodyCalibration.load, _body_cal_seeds, check_calibration, {".json": "json"}),
        Target("imu_calibration", ImuCalibration.load, _imu_cal_seeds, check_imu_calibration, {".json": "json"}),
        Target("ocra_task", load_task, _files(EX / "tasks" / "assembly_ocra.toml", EX / "upperlimb_imu_optical" / "drinking_task.toml"),
               kinds={".toml": "toml"}),
        Target("niosh_lifts", load_lifting_tasks, _files(EX / "tasks" / "tote_lift.toml"), kinds={".toml": "toml"}),
        Target("wrench_csv", read_wrench_csv, _text_seed("FT.csv", _head(_WRENCH, 30)), check_wrench, text),
        Target("ft_pose", read_ft_pose, _files(EX / "upperlimb_imu_optical" / "cup_pose.toml"), kinds={".toml": "toml"}),
        Target("alert_rules", load_rules, _text_seed("rules.toml", _RULES), check_rules, {".toml": "toml"}),
        Target("live_config", LiveConfig.load, _text_seed("live.toml", _LIVE_CONFIG), check_live_config,
               {".toml": "toml"}),
        Target("mvn_datagrams_to_engine", read_mvn_burst, _mvn_seeds, check_engine),
        Target("motion_sdk_to_engine", read_motion_sdk, _msdk_seeds, check_engine),
    ]
    return {t.name: t for t in ts}


class _Lazy(dict):
    def _load(self) -> None:
        if not dict.__len__(self):
            self.update(_targets())

    def __getitem__(self, k):
        self._load()
        return dict.__getitem__(self, k)

    def __iter__(self):
        self._load()
        return dict.__iter__(self)

    def __len__(self):
        self._load()
        return dict.__len__(self)

    def keys(self):
        self._load()
        return dict.keys(self)

    def values(self):
        self._load()
        return dict.values(self)

    def items(self):
        self._load()
        return dict.items(self)


#: Every target by name (built on first use: the seeds import ergocap).
TARGETS: dict[str, Target] = _Lazy()
