"""All suits of a tick in one vectorised pass = each suit on its own, to the last bit.

The service processes the frames of every worker that arrived in the same tick together
(one ``solve`` call, one exposure update, one RULA and one REBA call for all of them).
These tests run the same MVN datagrams of several simulated 17-segment suits through two
services: one flushing once per tick (all suits together, as ``ergocap serve`` does), one
flushing after every suit's datagram (one suit per pass). Every frame's orientations,
angles, positions and scores, every worker's running figures, exposure counts and
running OCRA figures, and every warning must be identical — with the array forms of the
motion kernel and of RULA/REBA and with the compiled ones. A lost and a late frame are in the stream.
"""

from __future__ import annotations

import functools
import json
import math

import numpy as np
import pytest

import ergocap.live.engine as engine_module
import ergocap.live.scores as scores_module
from ergocap.body.model import FULL_SUIT
from ergocap.ergonomics import _compiled as scorers_compiled
from ergocap.kinematics.motion import solve
from ergocap.live.sources.mvn import MvnUdpSource, encode_pose, segment_id
from ergocap.live.sources.sim import SimSource
from ergocap.service import LiveService, ServiceSettings

SUITS = 3
RATE_HZ = 100.0
LOST = (1, 500)  # (suit, tick) never sent
LATE = (2, 700, 3)  # (suit, tick, ticks later it arrives)


def _datagrams(ticks: int) -> list[list[tuple[int, bytes]]]:
    """Per tick, the (suit, datagram) pairs that arrive in it."""
    sim = SimSource(n_workers=SUITS, rate_hz=RATE_HZ)
    ids = [segment_id(s) for s in sim.make_packet(0, 0, 0.0).sensors]
    out: list[list[tuple[int, bytes]]] = [[] for _ in range(ticks + LATE[2] + 1)]
    for k in range(ticks):
        for w in range(SUITS):
            if (w, k) == LOST:
                continue
            pk = sim.make_packet(w, k, 0.0)
            (dg,) = encode_pose(k, int(round(k * 1000 / RATE_HZ)), w, ids, pk.quat)
            at = k + LATE[2] if (w, k) == LATE[:2] else k
            out[at].append((w, dg))
    return out


def _service(tmp_path):
    suit = tmp_path / "sim_suit.toml"
    suit.write_text('name = "sim17"\necs = "ENU"\n[vcs]\nsegment = "pelvis"\n[segments]\n'
                    + "".join(f'{s} = "{s}"\n' for s in FULL_SUIT))
    src = MvnUdpSource(0)
    svc = LiveService(ServiceSettings(suit=suit, source="mvn-udp:0", token="test-token-0123456789abc"), source=src)
    svc.pipeline.config.rate_hz = RATE_HZ
    return svc, src


def _run(tmp_path, per_suit: bool, ticks: int, compiled: bool) -> tuple[LiveService, dict, int]:
    svc, src = _service(tmp_path)
    for stage in svc.pipeline.score_stages:  # RULA/REBA: the compiled scorers of every side, or the array form
        if hasattr(stage, "compiled"):
            stage.compiled = compiled
    frames: dict[tuple[str, int], object] = {}
    passes = 0

    def feed(dgs: list[bytes], t: float) -> None:
        nonlocal passes
        for pkts, quat, _ in src.assembler.feed_bursts(dgs, [t] * len(dgs)):
            through = src.gate.passes(pkts)
            svc.pipeline.ingest_many(pkts if through is None else through, quat if through is None else None)
        out = svc.flush()
        passes += bool(out)
        for f in out:
            frames[(f.worker, f.counter)] = f

    try:
        for k, arrivals in enumerate(_datagrams(ticks)):
            t = k / RATE_HZ
            if per_suit:
                for _, dg in arrivals:
                    feed([dg], t)
            elif arrivals:
                feed([dg for _, dg in arrivals], t)
        svc.pipeline.finish_stages()
    finally:
        src._sock.close()
    return svc, frames, passes


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return a == b


# The compiled kernel (what `serve` runs) over 21 s: past the band rules' 20 s, several OCRA
# chunks and cycle detections; the array form over 8 s (posture warnings, OCRA chunks).
@pytest.mark.parametrize("compiled, ticks", [(False, 800), (True, 2100)], ids=["array-form", "compiled"])
def test_one_pass_per_tick_gives_exactly_the_per_suit_results(tmp_path, monkeypatch, compiled, ticks):
    monkeypatch.setattr(engine_module, "solve", functools.partial(solve, compiled=compiled))
    if compiled:
        assert scorers_compiled.preload()
    # The batched pass keeps its score bookkeeping as arrays, the one-suit passes in plain
    # Python (what a tick of a few frames does): the two forms must agree too.
    monkeypatch.setattr(scores_module, "_FEW", 0)
    tick, tf, tick_passes = _run(tmp_path, False, ticks, compiled)
    monkeypatch.setattr(scores_module, "_FEW", 4)
    single, sf, single_passes = _run(tmp_path, True, ticks, compiled)
    # The batched service really ran all suits in one pass per tick, the other one per suit.
    assert tick_passes <= ticks + LATE[2] + 1 < single_passes
    assert tf.keys() == sf.keys() and len(tf) == SUITS * ticks - 1
    late = [f for f in tf.values() if f.late]
    assert [(f.worker, f.counter) for f in late] == [(f"mvn{LATE[0]}", LATE[1])]
    for key, f in tf.items():
        g = sf[key]
        for name in ("q_VCS_BCS", "angles_rad", "positions_m", "valid"):
            assert np.array_equal(getattr(f, name), getattr(g, name), equal_nan=True), (key, name)
        assert _same(f.scores, g.scores), key
    assert tick.pipeline.stats.frames_lost == single.pipeline.stats.frames_lost == 1  # LOST; LATE filled its gap
    for name, w in tick.pipeline.workers.items():
        v = single.pipeline.workers[name]
        assert _same(w.scores_running, v.scores_running), name
        assert np.array_equal(w.exposure().zone_frames, v.exposure().zone_frames)
        assert np.array_equal(w.exposure().uncovered_frames, v.exposure().uncovered_frames)
        assert w.ocra and _same(w.ocra, v.ocra), name
    strip = [{k: v for k, v in a.to_dict().items() if k != "wall_time"} for a in tick.alerts.recent]
    assert strip and strip == [{k: v for k, v in a.to_dict().items() if k != "wall_time"} for a in single.alerts.recent]
    # And the dashboard's message says the same of every worker, whether built at once or
    # one worker per step between ticks, as the broadcast loop builds it.
    steps = list(single.display_slices(SUITS))
    assert len(steps) == SUITS and steps[:-1] == [None] * (SUITS - 1)
    sliced, whole = json.loads(steps[-1]), tick.display_frame()
    assert sliced["type"] == "frame" and sliced.keys() == whole.keys()
    assert json.dumps(sliced["workers"]) == json.dumps(whole["workers"])
    assert any("ocra" in d for d in whole["workers"].values())
