"""Hostile traffic on a live MVN UDP service (issue 11), end to end over loopback.

Two real suits stream; then, in separate runs:

- **the counter-wrap datagram**: one well-formed MXTP02 datagram for avatar 0 with the
  counter 2³²−1 (it added 4,294,958,095 lost frames and shifted the export by 497 days);
- **a sender restart** within its first 2,000 frames: avatar 1's counter returns to 0
  (every new frame used to be dropped as a duplicate);
- **a garbage flood**: random bytes, well-formed datagrams of avatars that do not stream,
  counters far from the stream, exact replays of real datagrams.

Each run must leave every real worker's record complete and its figures right: the
frames, the lost count, the posture-exposure counts and the running OCRA equal a clean
run of the same samples; the recording read back is exactly the samples sent; no
worker is made of garbage.
"""

from __future__ import annotations

import asyncio
import random
import struct
import threading
import time

import numpy as np
import pytest

from ergocap.io.live_recording import read_live_recording_trial
from ergocap.live.sources import mvn
from ergocap.live.sources.sim import SimSource
from ergocap.live.types import SourceStats
from ergocap.pipeline import Pipeline
from ergocap.service import LiveService, ServiceSettings

N = 700  # samples per real suit
RATE = 100.0


@pytest.fixture(scope="module")
def suit(tmp_path_factory):
    from ergocap.body.model import FULL_SUIT

    p = tmp_path_factory.mktemp("suit") / "sim_suit.toml"
    p.write_text('name = "sim17"\necs = "ENU"\n[vcs]\nsegment = "pelvis"\n[segments]\n'
                 + "".join(f'{s} = "{s}"\n' for s in FULL_SUIT))
    return p


def _datagrams(counters: dict[int, list[int]]) -> dict[int, list[bytes]]:
    """Real datagrams: avatar -> one per sample k = 0..N-1, with the given counter for each."""
    sim = SimSource(2, rate_hz=RATE)
    out = {}
    for av, cs in counters.items():
        dg = []
        for k, c in enumerate(cs):
            p = sim.make_packet(av, k, 0.0)
            ids = [mvn.segment_id(s) for s in p.sensors]
            dg += mvn.encode_pose(c, int(round(k * 1000 / RATE)), av, ids, p.quat)
        out[av] = dg
    return out


def _reference(suit, real: dict[int, list[bytes]]):
    """A clean run of the same samples (every counter in order, no fault), frame by frame."""
    pl = Pipeline.from_files(suit).live()
    pl.config.rate_hz = RATE
    asm = mvn.MvnAssembler(SourceStats())
    clean = {}
    for av, dgs in real.items():
        clean[av] = [asm.feed(d, 0.0) for d in dgs]
    for k in range(N):
        for av in sorted(clean):
            p = clean[av][k]
            p.counter = k  # the clean stream counts straight on
            pl.ingest(p)
        pl.flush()
    pl.finish_stages()
    return pl


async def _serve(suit, record, plan, settle_s=1.0):
    src = mvn.MvnUdpSource(0)
    svc = LiveService(ServiceSettings(suit=suit, source="test", token="hostile-test-token-0123", record=record),
                      source=src)
    svc.pipeline.config.rate_hz = RATE
    await svc.start()
    done = threading.Event()
    th = threading.Thread(target=plan, args=(src.port, done), daemon=True)
    th.start()
    while not done.is_set():
        await asyncio.sleep(0.05)
    t_end = time.monotonic() + 20
    while time.monotonic() < t_end and svc.pipeline.stats.frames < 2 * N:
        await asyncio.sleep(0.05)
    await asyncio.sleep(settle_s)
    await svc.stop()  # drains, finishes the stages, closes the recording
    return svc, src


def _paced(tx, items, per_s=3000.0):
    t0 = time.perf_counter()
    for i, d in enumerate(items):
        dt = t0 + i / per_s - time.perf_counter()
        if dt > 0:
            time.sleep(dt)
        tx.send_raw(d)


def _check(svc, ref, record, real):
    live = svc.pipeline
    assert set(live.workers) == {"mvn0", "mvn1"}, list(live.workers)  # no worker made of garbage
    for w in ("mvn0", "mvn1"):
        a, b = live.workers[w], ref.workers[w]
        assert a.frames == N and a.frames_lost == 0, (w, a.frames, a.frames_lost)
        ea, eb = a.exposure(), b.exposure()
        np.testing.assert_array_equal(ea.zone_frames, eb.zone_frames)
        np.testing.assert_array_equal(ea.covered_frames, eb.covered_frames)
        np.testing.assert_array_equal(ea.uncovered_frames, eb.uncovered_frames)
        for side in ("right", "left"):
            pa, pb = a.ocra[side]["posture"], b.ocra[side]["posture"]
            assert pa["multiplier"] == pytest.approx(pb["multiplier"], abs=1e-12), (w, side)
            assert pa["shares"] == pb["shares"]
    # The recording holds what was received; read back, each worker is exactly the samples sent.
    for av, w in ((0, "mvn0"), (1, "mvn1")):
        rec = read_live_recording_trial(record, worker=w)
        assert rec.n_samples == N and rec.valid.all()
        sent = np.stack([np.frombuffer(d, dtype=mvn._ITEM_DT, offset=24)["q"].astype(float) for d in real[av]])
        np.testing.assert_allclose(rec.quat, sent / np.linalg.norm(sent, axis=-1, keepdims=True), atol=1e-15)
        assert rec.time_s[-1] == pytest.approx((N - 1) / RATE)


def test_counter_wrap_datagram_and_sender_restart(suit, tmp_path):
    half = N // 2
    real = _datagrams({0: list(range(N)), 1: list(range(half)) + list(range(N - half))})  # avatar 1 restarts at 0
    wrap = mvn.encode_pose(2**32 - 1, 1234, 0, [mvn.segment_id("pelvis")], np.array([[1.0, 0, 0, 0]]))[0]

    def plan(port, done):
        tx = mvn.MvnSender(port)
        order = []
        for k in range(N):
            order += [real[0][k], real[1][k]]
            if k == 300:
                order.append(wrap)  # one datagram, mid-stream
        _paced(tx, order)
        tx.close()
        done.set()

    svc, src = asyncio.run(_serve(suit, tmp_path / "rec", plan))
    st = svc.pipeline.stats
    assert st.counter_rejected == 1 and st.counter_resets == 1, st
    _check(svc, _reference(suit, real), tmp_path / "rec", real)
    rec0 = read_live_recording_trial(tmp_path / "rec", worker="mvn0")
    assert rec0.source["counter_rejected"] == 1  # the batch reader drops it the same way
    assert read_live_recording_trial(tmp_path / "rec", worker="mvn1").source["epochs"] == 1


def test_garbage_flood_costs_no_valid_data(suit, tmp_path):
    real = _datagrams({0: list(range(N)), 1: list(range(N))})
    rng = random.Random(11)

    def garbage(i: int, sent: list[bytes]) -> bytes:
        r = rng.random()
        if r < 0.75:  # bytes that are not MVN at all (the kernel filter drops them)
            return bytes(rng.randrange(256) for _ in range(rng.choice((4, 30, 300, 600))))
        if r < 0.85:  # well-formed samples of avatars that do not stream
            return mvn.encode_pose(rng.randrange(2**32), 0, rng.randrange(2, 256), [1, 2],
                                   np.array([[1.0, 0, 0, 0], [0.0, 1, 0, 0]]))[0]
        if r < 0.93:  # an exact replay of a real datagram already sent (picked when it goes)
            return b"REPLAY"
        av = rng.randrange(2)  # a real avatar with a counter far from its stream
        return mvn.encode_pose(rng.randrange(10**6, 2**32), 0, av, [1], np.array([[1.0, 0, 0, 0]]))[0]

    order = [d for k in range(N) for d in (real[0][k], real[1][k])]
    pool = [garbage(i, []) for i in range(3000)]

    def plan(port, done):
        tx, junk = mvn.MvnSender(port), mvn.MvnSender(port)
        sent: list[bytes] = []
        stop = threading.Event()
        n_junk, interleaved = [0], [0]

        def flood():  # as fast as a thread can send, beside the real suits
            i = 0
            while not stop.is_set():
                d = pool[i % len(pool)]
                if d == b"REPLAY":
                    if not sent:
                        i += 1
                        continue
                    d = sent[(i * 7919) % len(sent)]
                junk.send_raw(d)
                i += 1
                n_junk[0] = i

        fl = threading.Thread(target=flood, daemon=True)
        fl.start()
        t0 = time.perf_counter()
        for i, d in enumerate(order):
            dt = t0 + i / 2000.0 - time.perf_counter()
            if dt > 0:
                time.sleep(dt)
            tx.send_raw(d)
            sent.append(d)
            # Four junk datagrams after each real one, from this thread: the free-running flood
            # shares the GIL with the service and sends few on a busy machine, these always go.
            for j in range(4):
                g = pool[(4 * i + j) % len(pool)]
                junk.send_raw(sent[(i * 7919 + j) % len(sent)] if g == b"REPLAY" else g)
                interleaved[0] += 1
        stop.set()
        fl.join()
        plan.n_junk = n_junk[0] + interleaved[0]
        tx.close()
        junk.close()
        done.set()

    svc, src = asyncio.run(_serve(suit, tmp_path / "rec", plan))
    assert plan.n_junk > 5000, plan.n_junk
    # The flood threads share the GIL with the service, which then reads in bursts with
    # pauses of ~0.1 s: what waits must fit in the socket buffer (8 MiB overflowed, losing
    # 16-80 real frames in a row in a third of the runs on a loaded machine).
    assert src.rcvbuf_bytes >= 32 * 2**20, (
        f"receive buffer {src.rcvbuf_bytes} B: run as root (SO_RCVBUFFORCE) or raise net.core.rmem_max")
    _check(svc, _reference(suit, real), tmp_path / "rec", real)
    st, ss = svc.pipeline.stats, src.stats
    assert st.dropped_duplicate > 0 and st.counter_rejected > 0  # replays and far counters: seen and dropped
    assert ss.extra.get("dropped_unconfirmed_worker", 0) + src.gate.holding > 0
    text = svc.metrics_text()
    assert "ergocap_source_kernel_drops_total" in text and 'ergocap_workers_refused_total{reason="unconfirmed"}' in text
    assert f"ergocap_source_receive_buffer_bytes {src.rcvbuf_bytes}" in text
    assert "ergocap_host_udp_rcvbuf_errors_total" in text and 'ergocap_source_dropped_total{reason="backlog"} 0' in text


def test_memory_per_worker_and_workers_are_bounded(suit):
    """Hours of hostile packets for one admitted worker (random counters near and far, random
    sensor subsets, NaN and huge quaternions, repeats) and thousands of would-be workers: the
    engine's memory stops growing, and the worker bound holds."""
    import tracemalloc

    from ergocap.io.packets import SensorPacket
    from ergocap.live.config import LiveConfig

    pl = Pipeline.from_files(suit, live_config=None).live()
    pl.config.max_workers = 8
    pl.config.max_gap_spans = 50  # the span lists fill to their bound within the warm-up
    segs = list(pl.segments)
    rng = np.random.default_rng(2)

    def burst(n, base):
        out = []
        for i in range(n):
            k = rng.integers(1, len(segs) + 1)
            names = tuple(rng.choice(segs, size=k, replace=False))
            q = rng.normal(size=(k, 4))
            q[rng.random(k) < 0.1] = np.nan
            q[rng.random(k) < 0.05] *= 1e300
            c = int(base + i + rng.choice([0, 0, 0, -3, 5, 10**6, -(10**6), 2**32 - 1]))
            worker = "mvn0" if rng.random() < 0.9 else f"fake{rng.integers(10**6)}"
            out.append(SensorPacket(worker, c / 100.0, 0.0, names, q, counter=c, segment_level=True))
        return out

    def run(n, base):
        for j, p in enumerate(burst(n, base)):
            pl.ingest(p)
            if j % 200 == 199:
                pl.flush()
        pl.flush()

    run(8_000, 0)
    tracemalloc.start()
    run(16_000, 8_000)  # the bounded structures fill (caches, windows, per-worker stages)
    a = tracemalloc.get_traced_memory()[0]
    run(16_000, 24_000)
    b = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    assert len(pl.workers) <= 8 and pl.stats.dropped_worker_limit > 0
    assert b - a < 1_000_000, f"{(b - a) / 1e6:.2f} MB more after 16,000 more hostile packets"
    w = pl.workers["mvn0"]
    assert len(w.partials) <= pl.config.assembly_frames + 2 and len(w.gap_spans) <= pl.config.max_gap_spans
    assert len(w.missing) <= pl.config.late_frames + 1 and w.counters.holding <= w.counters.max_held
    assert isinstance(LiveConfig().max_workers, int)
