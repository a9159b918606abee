"""CounterEpochs and the MVN source's worker gate against forged and replayed samples (issue 11).

The streams are built sample by sample with known truth (which samples are real, which
are forged or replayed) and the assertions are on that truth: every real sample accepted
once, at the effective counter a clean stream gives it; no forged or replayed one
accepted; a genuine restart confirmed and none of its samples lost.
"""

from __future__ import annotations

import random

from ergocap.io.counters import CounterEpochs
from ergocap.live.sources._base import WorkerGate
from ergocap.live.types import SensorPacket, SourceStats

RATE = 100.0


def _feed(ce: CounterEpochs, stream):
    """stream: (raw counter, sample time, arrival, tag). Returns {tag: effective counter} accepted,
    the tags dropped, and the number of new epochs."""
    accepted, dropped, epochs = {}, [], 0
    for raw, t, arr, tag in stream:
        pl = ce.place(raw, t, tag, lambda e: False, RATE, arr)
        for e, it in pl.accept:
            assert it not in accepted, f"{it} accepted twice"
            accepted[it] = e
        dropped += [it for _, it in pl.dropped]
        epochs += pl.new_epoch
    dropped += [it for _, it in ce.drop_held()]
    return accepted, dropped, epochs


def test_bursts_of_consecutive_replays_between_two_real_frames_open_no_epoch():
    """Replays of the stream's own past (older than the remembered pairs), four to ten
    consecutive counters between two real frames 1 ms apart: a new epoch used to be
    confirmed by four of them (frames counted twice, a gap of hundreds invented)."""
    rng = random.Random(3)
    stream, n = [], 3000
    for k in range(n):
        stream.append((k, k / RATE, k / 1000.0, ("real", k)))
        if k > 700 and k % 5 == 0:
            b = rng.randrange(0, k - 600)
            for j in range(rng.randrange(4, 11)):
                stream.append((b + j, (b + j) / RATE, k / 1000.0 + 1e-5 * (j + 1), ("replay", k, j)))
    ce = CounterEpochs()
    accepted, dropped, epochs = _feed(ce, stream)
    assert epochs == 0 and ce.epochs == 0
    assert {tag: e for tag, e in accepted.items()} == {("real", k): k for k in range(n)}
    assert all(tag[0] == "replay" for tag in dropped) and len(dropped) > 1000


def test_a_restart_among_forged_counters_is_confirmed_and_loses_nothing():
    """A sender restarts (counter back to 0, time code continuing) while forged samples with far
    counters arrive between its frames: each used to throw the held run away."""
    rng = random.Random(4)
    stream = [(k, k / RATE, k / RATE, ("a", k)) for k in range(350)]
    for j in range(350):
        k = 350 + j
        stream.append((j, k / RATE, k / RATE, ("b", j)))
        for _ in range(2):
            stream.append((rng.randrange(10**6, 2**32), 0.0, k / RATE + 1e-4, ("forged", k)))
    ce = CounterEpochs()
    accepted, dropped, epochs = _feed(ce, stream)
    assert epochs == 1
    assert accepted == {**{("a", k): k for k in range(350)}, **{("b", j): 350 + j for j in range(350)}}
    assert all(tag[0] == "forged" for tag in dropped)


def test_a_restart_that_looks_like_a_replay_waits_its_frame_periods_and_loses_nothing():
    """Counter and time code both start again from 0 (the new epoch lies on the old one's line, as
    replays do): it is confirmed once its samples have arrived over ``confirm_frames`` frame
    periods, i.e. at its 4th or 5th sample at the real rate, and every sample is kept."""
    first = [(k, k / RATE, k / RATE, ("a", k)) for k in range(1000)]
    again = [(j, j / RATE, 10.0 + j / RATE, ("b", j)) for j in range(300)]
    ce = CounterEpochs()
    confirmed_at = None
    accepted = {}
    for i, (raw, t, arr, tag) in enumerate(first + again):
        pl = ce.place(raw, t, tag, lambda e: False, RATE, arr)
        accepted.update({it: e for e, it in pl.accept})
        if pl.new_epoch:
            confirmed_at = tag
    assert confirmed_at in {("b", 3), ("b", 4)}
    assert accepted == {**{("a", k): k for k in range(1000)}, **{("b", j): 1000 + j for j in range(300)}}


def _pkt(worker: str, counter: int, t: float) -> SensorPacket:
    import numpy as np

    return SensorPacket(worker, t, t, ("pelvis",), np.array([[1.0, 0, 0, 0]]), counter=counter)


def test_the_worker_gate_keeps_a_real_avatars_first_samples_among_replays_and_forged_counters():
    """A replay of sample 0 and a forged far counter between the first real samples used to
    reset the avatar's probation, and its first samples were lost (the worker began at 1, 2, ...)."""
    st = SourceStats()
    gate = WorkerGate(st, None, 32, 3)
    real = [_pkt("mvn0", k, k / RATE) for k in range(10)]
    seq = [real[0], _pkt("mvn0", 0, 0.0), _pkt("mvn0", 3_000_000_000, 0.0), real[1], _pkt("mvn0", 1, 0.01),
           _pkt("mvn0", 777_777, 0.0), real[2]] + real[3:]
    out = gate.filter(seq)
    got = [p for p in out if p.counter < 10]
    assert [p.counter for p in got][:3] == [0, 1, 2] and sorted({p.counter for p in got}) == list(range(10))
    assert all(p.counter < 10 for p in out)  # no forged counter let through
    assert all(p in out for p in real)
    assert "mvn0" in gate.admitted and st.extra["dropped_unconfirmed_worker"] >= 2
    # Avatars that only ever send lone samples never get through.
    lone = [_pkt(f"mvn{a}", random.Random(a).randrange(2**32), 0.0) for a in range(2, 40)]
    assert gate.filter(lone) == [] and gate.admitted == {"mvn0"}


def _real_among_strays(gate: WorkerGate, n: int, strays) -> list[SensorPacket]:
    """mvn0's samples 0..n-1 through the gate, each followed by ``strays(k)``; what gets through."""
    out = []
    for k in range(n):
        out += gate.filter([_pkt("mvn0", k, k / RATE)])
        out += gate.filter(strays(k))
    return out


def test_a_spray_of_fake_avatars_does_not_push_a_real_one_out_of_probation():
    """196 fake avatars (ids 60-255, random counters, as benchmarks/live_flood.py sends them)
    between a real suit's samples: with room for 64 avatars on probation, the real one was
    pushed out and lost its first sample (each of 20 suits began at counter 1)."""
    rng = random.Random(5)
    gate = WorkerGate(SourceStats(), None, 32, 3)
    out = _real_among_strays(gate, 10, lambda k: [_pkt(f"mvn{rng.randrange(60, 256)}", rng.randrange(2**32), 0.0)
                                                  for _ in range(400)])
    assert [p.counter for p in out] == list(range(10)) and gate.admitted == {"mvn0"}
    assert gate.holding <= WorkerGate.MAX_PENDING * WorkerGate.MAX_RUNS


def test_held_runs_are_told_apart_by_identity_not_by_value():
    """Items are the engine's tuples of arrays, and runs are interleaved: an older run extended
    while another is the newest. Runs were once removed from their list by value, which compares
    the items (``ValueError: the truth value of an array ...``, found by the fuzz suite's MVN
    target on runs that began with the same sample); the fuzz suite holds that case, this one
    the interleaving."""
    import numpy as np

    ce = CounterEpochs()
    for k in range(100):
        ce.place(k, k / RATE, (np.zeros(4), k), lambda e: False, RATE, k / RATE)
    # Two interleaved held runs far ahead: the older one is extended while another is the newest.
    for j in range(3):
        for base in (10**6, 5 * 10**6):
            pl = ce.place(base + j, 0.0, (np.zeros(4), base + j), lambda e: False, RATE, 1.0 + j / RATE)
            assert not pl.accept
    assert ce.holding == 6
    pl = ce.place(100, 1.0, (np.zeros(4), 100), lambda e: False, RATE, 1.1)
    assert [e for e, _ in pl.accept] == [100] and len(pl.dropped) == 6 and ce.holding == 0


def test_a_burst_of_forged_counters_naming_the_avatar_does_not_evict_its_real_run():
    """Forty distinct forged counters of mvn0 between its first two real samples (a flood
    thread's burst): with eight candidate runs the real one was given up, once in ~25 runs of
    the flood test, and mvn0 began at counter 1. The held samples stay bounded all the same."""
    rng = random.Random(6)
    gate = WorkerGate(SourceStats(), None, 32, 3)
    out = _real_among_strays(gate, 3, lambda k: [_pkt("mvn0", rng.randrange(10**6, 2**32), 0.0)
                                                 for _ in range(40 if k < 2 else 0)])
    # Admitted at its third sample, with its first two; none of the 80 forged let through (once
    # admitted, the worker's samples go to the engine, whose counter epochs judge them).
    assert [p.counter for p in out] == [0, 1, 2] and gate.admitted == {"mvn0"}
    flood = [_pkt(f"w{rng.randrange(10**6)}", rng.randrange(2**32), 0.0) for _ in range(20_000)]
    assert gate.filter(flood) == [] and gate.holding <= WorkerGate.MAX_HELD
