"""Round trips of every wire format: sender → bytes → parser, byte for byte, then over loopback."""

from __future__ import annotations

import asyncio
import struct
import threading
import time

import numpy as np
import pytest

from ergocap.live.sources import MAX_MESSAGE_BYTES
from ergocap.live.sources import motion_sdk as msdk
from ergocap.live.sources import mvn
from ergocap.live.sources.faults import wire_garbage
from ergocap.live.sources.ft import FT_MAX_BYTES, FtUdpSender, FtUdpSource, decode_ft, encode_ft
from ergocap.live.sources.sim import SimSource
from ergocap.live.types import SourceStats


def f32(a):
    return np.asarray(a, dtype=np.float32).astype(np.float64)


async def take(src, n, timeout=5.0, until=None):
    out = []

    async def go():
        async for p in src.packets():
            out.append(p)
            if len(out) >= n:
                return

    try:
        await asyncio.wait_for(go(), timeout)
    except asyncio.TimeoutError:
        pass
    return out


# ---------------------------------------------------------------------------- MVN

def test_mvn_header_layout_is_the_documented_struct():
    assert mvn.HEADER.format == ">6sIBBIBBBB2sH" and mvn.HEADER.size == 24 and mvn.ITEM.size == 32
    q = np.array([[0.5, 0.5, -0.5, 0.5]])
    (d,) = mvn.encode_pose(7, 1234, 3, [1], q, position_m=np.array([[1.0, 2.0, 3.0]]))
    ident, sc, dc, n, tc, av, nb, npr, nf, res, size = struct.unpack(">6sIBBIBBBB2sH", d[:24])
    assert (ident, sc, dc, n, tc, av, nb, size) == (b"MXTP02", 7, 0x80, 1, 1234, 3, 1, 32)
    assert struct.unpack(">i3f4f", d[24:]) == (1, 1.0, 2.0, 3.0, 0.5, 0.5, -0.5, 0.5)  # re, i, j, k; not degrees


def test_mvn_encode_decode_encode_is_byte_identical():
    sim = SimSource(1)
    pk = sim.make_packet(0, 42, 0.0)
    ids = [mvn.segment_id(s) for s in pk.sensors]
    dgs = mvn.encode_pose(42, 420, 0, ids, pk.quat)
    assert len(dgs) == 1 and len(dgs[0]) == 24 + 17 * 32
    pose = mvn.decode_datagram(dgs[0])
    np.testing.assert_array_equal(pose.quat, f32(pk.quat))
    assert [mvn.segment_name(i) for i in pose.segment_ids] == list(pk.sensors)
    assert mvn.encode_pose(pose.sample_counter, pose.time_code_ms, pose.avatar, pose.segment_ids, pose.quat,
                           pose.position_m) == dgs


def test_mvn_sample_split_over_datagrams_is_reassembled():
    stats = SourceStats()
    asm = mvn.MvnAssembler(stats)
    q = np.tile([1.0, 0, 0, 0], (23, 1))
    dgs = mvn.encode_pose(5, 50, 1, range(1, 24), q, max_items=10)
    assert len(dgs) == 3 and [d[10] for d in dgs] == [0, 1, 0x82]
    outs = [asm.feed(d, 0.0) for d in dgs]
    assert outs[:2] == [None, None] and outs[2] is not None
    p = outs[2]
    assert p.worker == "mvn1" and len(p.sensors) == 23 and p.raw == b"".join(dgs) and p.segment_level
    assert p.sensors[4] == "chest" and p.sensors[1] == "L5"


def test_mvn_over_udp_several_avatars_faults_and_burst():
    async def main():
        src = mvn.MvnUdpSource(0)
        assert src.rcvbuf_bytes > 212_992  # raised above the default that lost datagrams in a burst
        tx = mvn.MvnSender(src.port)
        sim = SimSource(2)
        sent: dict[tuple[str, int], bytes] = {}
        got = []

        async def consume():
            async for p in src.packets():
                got.append(p)
                if len(got) >= 1000:
                    return

        task = asyncio.create_task(consume())
        await asyncio.sleep(0.05)
        import random
        rng = random.Random(0)
        n_bad = {"oversize": 0, "malformed": 0}
        for k in range(500):  # a burst: 1000 samples as fast as the sender can, no pacing
            for w in range(2):
                pk = sim.make_packet(w, k, 0.0)
                (d,) = tx.send(pk, avatar=w)
                sent[(f"mvn{w}", k)] = d
            if k % 50 == 10:
                kind, bad = wire_garbage(rng, d, mvn.MVN_MAX_BYTES)
                tx.send_raw(bad)
                n_bad[kind] += 1
            if k % 100 == 20:  # a segment id MVN never sends: dropped, the rest of the sample kept
                tx.send_raw(mvn.encode_pose(10**6 + k, 0, 5, [1, 99], np.tile([1.0, 0, 0, 0], (2, 1)))[0])
            if k % 100 == 0:
                await asyncio.sleep(0)
        await asyncio.wait_for(task, 5.0)
        await asyncio.sleep(0.05)
        await src.close()
        tx.close()
        return src, got, sent, n_bad

    src, got, sent, n_bad = asyncio.run(main())
    st = src.stats
    real = [p for p in got if p.worker in ("mvn0", "mvn1")]
    assert len(real) == 1000, st  # no loss in the burst
    for p in real:
        assert p.raw == sent[(p.worker, p.counter)]  # byte for byte what was sent
    w1 = [p for p in real if p.worker == "mvn1"]
    assert [p.counter for p in w1] == list(range(500))
    # Garbage is dropped and counted: by the kernel's socket filter (what does not even look
    # like MXTP02) or by the decoder; nothing of it reaches the consumer.
    kernel = src.kernel_drops() or 0
    assert st.dropped_oversize == n_bad["oversize"]
    assert st.dropped_malformed + kernel == n_bad["malformed"] and (kernel > 0) == src.kernel_filter
    assert st.dropped_unknown_sensor == 5
    assert sum(n_bad.values()) == 10
    # Avatar 5's lone samples (counters 10**6 + k, a hundred apart) never make a worker.
    assert {p.worker for p in got} == {"mvn0", "mvn1"} and st.extra.get("dropped_unconfirmed_worker", 0) + src.gate.holding == 5


def test_mvn_burst_decoder_equals_one_by_one():
    """feed_many (one frombuffer per burst) gives feed's packets, also when the burst is mixed."""
    sim = SimSource(3)
    ids = lambda p: [mvn.segment_id(s) for s in p.sensors]  # noqa: E731
    clean = [mvn.encode_pose(k, 10 * k, w, ids(p), p.quat)[0]
             for k in range(4) for w in range(3) for p in [sim.make_packet(w, k, 0.0)]]
    split = mvn.encode_pose(9, 90, 1, ids(sim.make_packet(1, 9, 0.0)), sim.make_packet(1, 9, 0.0).quat, max_items=5)
    for burst in (clean, clean[:5] + [b"junk"] + split + clean[5:]):
        a_stats, b_stats = SourceStats(), SourceStats()
        asm_a, asm_b = mvn.MvnAssembler(a_stats), mvn.MvnAssembler(b_stats)
        one = [p for p in (asm_a.feed(d, 1.0) for d in burst) if p is not None]
        many, quat = asm_b.feed_many(burst, [1.0] * len(burst))
        assert len(one) == len(many) and (quat is not None) == (burst is clean)
        for x, y in zip(one, many):
            assert (x.worker, x.counter, x.sample_time_s, x.sensors, x.raw) == (y.worker, y.counter, y.sample_time_s,
                                                                                  y.sensors, y.raw)
            np.testing.assert_array_equal(x.quat, y.quat)
        assert a_stats == b_stats


def test_mvn_arrival_is_the_kernel_receive_time():
    async def main():
        src = mvn.MvnUdpSource(0)
        tx = mvn.MvnSender(src.port)
        sim = SimSource(1)
        it = src.batches()
        first = asyncio.ensure_future(it.__anext__())
        await asyncio.sleep(0.05)
        t_send = time.monotonic()
        for k in range(src.gate.confirm):  # a new avatar becomes a worker once it streams
            tx.send(sim.make_packet(0, k, 0.0))
        time.sleep(0.02)  # the loop is busy: the datagram waits in the socket buffer
        pkts, quat = await asyncio.wait_for(first, 5.0)
        t_read = time.monotonic()
        await it.aclose()
        await src.close()
        tx.close()
        return src, pkts, t_send, t_read

    src, pkts, t_send, t_read = asyncio.run(main())
    p = pkts[0]
    assert [x.counter for x in pkts] == list(range(src.gate.confirm))
    if src.kernel_timestamps:
        # Stamped on arrival, not when the busy loop got round to it 20 ms later.
        assert t_send - 0.002 <= p.arrival_time_s <= t_send + 0.010 < t_read
    else:
        assert t_send <= p.arrival_time_s <= t_read


# ----------------------------------------------------------------------- Motion SDK

def test_motion_sdk_configurable_round_trip_bytes():
    elems = {1: np.arange(10, dtype=float), 7: -np.arange(10, dtype=float) / 3}
    payload = msdk.encode_configurable(elems)
    assert payload[:8] == struct.pack("<II", 1, 10)
    dec = msdk.decode_configurable(payload)
    assert list(dec) == [1, 7] and np.array_equal(dec[7], f32(elems[7]))
    assert msdk.encode_configurable(dec) == payload
    msg = msdk.encode_message(payload)
    assert struct.unpack(">I", msg[:4])[0] == len(payload) and msg[4:] == payload
    assert msdk.parse_channel_request(msdk.channel_request(["Gq", "a", "g"])) == ["Gq", "a", "g"]
    with pytest.raises(ValueError):
        msdk.decode_configurable(payload[:-3])


def test_motion_sdk_over_tcp_with_faults_and_reconnect():
    sim = SimSource(1)
    keys = list(range(1, 18))

    async def main():
        srv = msdk.MotionSdkServer(0)
        src = msdk.MotionSdkSource("127.0.0.1", srv.port, names={k: s for k, s in zip(keys, sim.suit.sensors)})
        got = []
        sent = []

        async def consume():
            async for p in src.packets():
                got.append(p)
                if len(got) >= 60:
                    return

        task = asyncio.create_task(consume())
        await asyncio.to_thread(srv.connected.wait, 5.0)
        for k in range(30):
            pk = sim.make_packet(0, k, 0.0)
            srv.send(keys, pk.quat, pk.acc, pk.gyr)
            sent.append((pk, srv.payload(keys, ["Gq", "a", "g"], pk.quat, pk.acc, pk.gyr)))
            if k == 5:
                srv.send_raw(msdk.encode_message(b"\x01\x00\x00\x00\xff\x00\x00\x00"))  # declares 255 floats: malformed
                srv.send_raw(msdk.encode_message(bytes(MAX_MESSAGE_BYTES + 10)))  # oversize: skipped, stream stays in sync
                srv.send_raw(msdk.encode_message(msdk.encode_configurable({99: np.zeros(10)})))  # unknown node
            await asyncio.sleep(0.002)
        # The service goes away and comes back on the same port: the source reconnects.
        port = srv.port
        srv.close()
        await asyncio.sleep(0.3)
        srv = msdk.MotionSdkServer(port)
        await asyncio.to_thread(srv.connected.wait, 5.0)
        for k in range(30, 60):
            pk = sim.make_packet(0, k, 0.0)
            srv.send(keys, pk.quat, pk.acc, pk.gyr)
            sent.append((pk, srv.payload(keys, ["Gq", "a", "g"], pk.quat, pk.acc, pk.gyr)))
            await asyncio.sleep(0.002)
        await asyncio.wait_for(task, 5.0)
        await src.close()
        srv.close()
        return src, got, sent

    src, got, sent = asyncio.run(main())
    assert len(got) == 60
    for p, (pk, payload) in zip(got, sent):
        assert p.raw == payload
        assert p.sensors == pk.sensors
        np.testing.assert_array_equal(p.quat, f32(pk.quat))
        np.testing.assert_allclose(p.acc, pk.acc, rtol=1e-6, atol=1e-6)  # g on the wire, m/s² here
        np.testing.assert_allclose(p.gyr, pk.gyr, rtol=1e-5, atol=1e-6)  # deg/s on the wire, rad/s here
    st = src.stats
    assert st.dropped_malformed == 1 and st.dropped_oversize == 1 and st.dropped_unknown_sensor == 1
    assert src.connections == 2 and st.received == 60


# ---------------------------------------------------------------------------- LSL

def test_lsl_outlet_to_source_round_trip():
    pytest.importorskip("pylsl")
    from ergocap.live.sources.lsl import LslSource, LslSuitOutlet

    sim = SimSource(1)
    name = f"ergocap-test-{time.monotonic_ns()}"

    async def main():
        out = LslSuitOutlet(name, sim.suit.sensors, worker="lslworker")
        src = LslSource(name)
        got = []

        async def consume():
            async for p in src.packets():
                got.append(p)
                if len(got) >= 50:
                    return

        task = asyncio.create_task(consume())
        t0 = time.monotonic()
        while not out.have_consumers() and time.monotonic() - t0 < 8:
            await asyncio.sleep(0.05)
        await asyncio.sleep(0.2)
        pks = [sim.make_packet(0, k, 0.0) for k in range(50)]
        for pk in pks:
            out.send(pk)
        await asyncio.wait_for(task, 8.0)
        await src.close()
        return got, pks

    got, pks = asyncio.run(main())
    assert len(got) == 50
    for p, pk in zip(got, pks):
        assert p.worker == "lslworker" and p.sensors == pk.sensors and p.counter == pk.counter
        np.testing.assert_array_equal(p.quat, f32(pk.quat))
        np.testing.assert_array_equal(p.acc, f32(pk.acc))
        np.testing.assert_array_equal(p.gyr, f32(pk.gyr))


# ---------------------------------------------------------------------------- F/T

def test_ft_udp_round_trip_and_bad_datagrams():
    d = encode_ft([1.5, -2.0, 30.0], [0.1, 0.2, -0.3], counter=9)
    c, f, t = decode_ft(d)
    assert c == 9 and np.array_equal(f, f32([1.5, -2.0, 30.0])) and encode_ft(f, t, c) == d
    assert decode_ft(encode_ft(f, t))[0] is None

    async def main():
        src = FtUdpSource(0)
        tx = FtUdpSender(src.port)
        got = []

        async def consume():
            async for p in src.packets():
                got.append(p)
                if len(got) >= 20:
                    return

        task = asyncio.create_task(consume())
        await asyncio.sleep(0.05)
        sent = []
        for k in range(20):
            sent.append(tx.send([k, 0, -9.81], [0, k / 10, 0], counter=k))
            if k == 3:
                tx.send_raw(b"short")
                tx.send_raw(bytes(FT_MAX_BYTES + 5))
        await asyncio.wait_for(task, 5.0)
        await src.close()
        return src, got, sent

    src, got, sent = asyncio.run(main())
    assert [p.raw for p in got] == sent and [p.counter for p in got] == list(range(20))
    assert src.stats.dropped_malformed == 1 and src.stats.dropped_oversize == 1
