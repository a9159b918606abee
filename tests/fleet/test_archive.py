"""The Parquet shift archive: what the recorder writes, what every reader gets back, and SIGKILL.

The oracle is the plain append-only recording (``.ecr`` parts) of the same packets: the
archive must give back the same packets, the same take, in the same order — across
rotations, across an hour boundary, when a conversion was cut short, and after the
recorder is killed mid-stream.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from ergocap.errors import InputError
from ergocap.io import read_trial
from ergocap.io.live_archive import (archive_partitions, archive_workers, read_archive_packets, read_archive_trial,
                                     write_archive_part)
from ergocap.io.live_recording import read_live_recording, read_live_recording_trial
from ergocap.io.packets import recording_packets
from ergocap.live.recorder import Recorder
from ergocap.live.sources import SimSource, mvn

from .conftest import EX, T, make_archive


def _takes_packets():
    from ergocap.pipeline import Pipeline

    p = Pipeline.from_files(EX / "suit.toml")
    rec = p.read(T / "18_drinking")
    out = []
    for w, off in (("anna", 0), ("bo", 500)):
        out += list(recording_packets(rec.window(off / rec.rate_hz, rec.time_s[-1]), w, t0=100.0))
    return sorted(out, key=lambda x: x.arrival_time_s)


def _same(a, b):
    assert [(x.worker, x.counter, x.sensors, x.sample_time_s, x.arrival_time_s) for x in a] == \
           [(x.worker, x.counter, x.sensors, x.sample_time_s, x.arrival_time_s) for x in b]
    for x, y in zip(a, b):
        for k in ("quat", "acc", "gyr", "mag"):
            u, v = getattr(x, k), getattr(y, k)
            assert (u is None) == (v is None)
            if u is not None:
                np.testing.assert_array_equal(u, v)


def test_the_recorder_archives_every_closed_part(tmp_path):
    pk = _takes_packets()
    with Recorder(tmp_path / "ecr") as r:
        for p in pk:
            r.write_packet(p)
    arch = tmp_path / "parquet"
    with Recorder(arch, archive="parquet", rotate_s=0.05, flush_s=0.01) as r:
        for i, p in enumerate(pk):
            r.write_packet(p)
            if i % 1500 == 1499:
                time.sleep(0.08)  # let parts rotate mid-stream
        r.write_warning({"rule": "elbow_up", "worker": "anna"})
    assert r.archived_parts >= 3 and r.archive_error is None
    assert not list(arch.glob("part-*.ecr"))  # every part converted, journal files gone
    assert archive_workers(arch) == ["anna", "bo"]
    assert {x["worker"] for x in archive_partitions(arch)} == {"anna", "bo"}
    plain, archived = read_live_recording(tmp_path / "ecr"), read_live_recording(arch)
    _same(plain.packets, archived.packets)
    assert [e.data["rule"] for e in archived.events if e.kind == "W"] == ["elbow_up"]
    for w in ("anna", "bo"):
        a, b = read_live_recording_trial(tmp_path / "ecr", w), read_archive_trial(arch, w)
        np.testing.assert_array_equal(a.quat, b.quat)
        np.testing.assert_array_equal(a.time_s, b.time_s)
        np.testing.assert_array_equal(a.packet_counter, b.packet_counter)
    # A new session in the folder continues after the archived parts (no index reused).
    with Recorder(arch, archive="parquet") as r2:
        r2.write_packet(pk[0])
    assert len(read_live_recording(arch).packets) == len(pk) + 1


def test_partitions_follow_the_utc_hour(tmp_path):
    arch = make_archive(tmp_path / "a", {"anna": T / "18_drinking"})  # from 10:59:50 UTC, 25 s
    parts = archive_partitions(arch)
    assert [(x["date"], x["hour"]) for x in parts] == [("2026-03-02", 10), ("2026-03-02", 11)]
    assert len(parts[0]["files"]) == 1 and len(parts[1]["files"]) == 2  # 2 parts: the second all after 11:00
    whole = read_archive_trial(arch, "anna")
    late = read_archive_trial(arch, "anna", hours=[11])
    pk = read_archive_packets(arch, "anna")
    after = sum(1 for _, _, x in pk if x.arrival_time_s - 5000.0 >= 10.0)  # 10 s after 10:59:50
    assert late.n_samples == after and 0 < after < whole.n_samples
    np.testing.assert_array_equal(late.quat, whole.quat[-after:])
    with pytest.raises(InputError, match="no packets of worker 'anna' in the date/hours given"):
        read_archive_trial(arch, "anna", date="2026-03-03")
    # Any Arrow reader sees the same partitions (Hive layout).
    import pyarrow.dataset as ds

    t = ds.dataset(arch / "archive", format="parquet", partitioning="hive", exclude_invalid_files=True,
                   ignore_prefixes=["events"]).to_table(filter=ds.field("hour") == 11)
    assert t.num_rows == after and set(t.column("worker").to_pylist()) == {"anna"}


def test_a_cut_short_conversion_reads_from_the_journal(tmp_path):
    """Killed between writing the Parquet files and deleting the .ecr part: the .ecr part wins, no duplicates."""
    pk = _takes_packets()
    d = tmp_path / "rec"
    with Recorder(d) as r:
        for p in pk:
            r.write_packet(p)
    before = read_live_recording(d).packets
    write_archive_part(d, 0, [p for p in before if p.worker == "anna"], [], 0.0)  # half a conversion
    assert (d / "part-000000.ecr").exists()
    _same(before, read_live_recording(d).packets)
    assert archive_workers(d) == ["anna", "bo"]
    np.testing.assert_array_equal(read_archive_trial(d, "bo").quat, read_live_recording_trial(d, "bo").quat)
    # The next recorder in the folder finishes the job.
    Recorder(d, archive="parquet").close()
    assert not list(d.glob("part-*.ecr"))
    _same(before, read_live_recording(d).packets)


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_sigkill_during_archiving_loses_at_most_the_last_second(tmp_path):
    d = tmp_path / "killed"
    port = _free_udp_port()
    proc = subprocess.Popen([sys.executable, "-m", "ergocap", "record", "--source", f"mvn-udp:{port}", "-o", str(d),
                             "--format", "parquet", "--rotate-min", "0.01"],  # a part every 0.6 s
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert json.loads(line)["pid"] == proc.pid, proc.stderr.read()
        tx = mvn.MvnSender(port)
        sim = SimSource(1)
        rate = 100.0
        archived = lambda: list(d.glob("archive/worker=*/date=*/hour=*/part-*.parquet"))  # noqa: E731
        t0, k = time.perf_counter(), 0
        # At least 3 s, and on until a closed part has been archived (the converter thread's first
        # pyarrow import can take seconds on a loaded machine), then killed mid-stream.
        while k < 300 or (not archived() and time.perf_counter() - t0 < 120):
            delay = t0 + k / rate - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            tx.send(sim.make_packet(0, k, 0.0))
            k += 1
        n = k
        time.sleep(0.005)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(5)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert archived()  # parts were archived while it ran
    got = [p.counter for p in read_live_recording(d).packets]
    assert got == list(range(len(got))) and n - len(got) <= 100  # a prefix, in order; ≤ 1 s lost
    # Restarted in the same folder, the recorder archives what the kill left as journal parts.
    Recorder(d, archive="parquet").close()
    assert not list(d.glob("part-*.ecr"))
    assert [p.counter for p in read_live_recording(d).packets] == got
    assert read_trial(d).n_samples == len(got)


def test_record_and_serve_refuse_an_unknown_format(tmp_path):
    from typer.testing import CliRunner

    from ergocap.cli.main import app

    run = CliRunner().invoke  # in process: the same command functions, without three interpreter start-ups
    r = run(app, ["record", "--source", "sim:1", "-o", str(tmp_path / "x"), "--format", "csv"])
    assert r.exit_code == 2 and "--format 'csv': expected ecr or parquet" in r.stderr
    r = run(app, ["serve", "--suit", str(EX / "suit.toml"), "--source", "sim:1", "--record-format", "csv"])
    assert r.exit_code == 2 and "--record-format 'csv'" in r.stderr
    r = run(app, ["serve", "--suit", str(EX / "suit.toml"), "--source", "sim:1", "--ray-actors", "2"])
    assert r.exit_code == 2 and "go with --engine ray" in r.stderr


def test_a_failed_conversion_is_kept_and_retried_not_hidden_by_a_later_success(tmp_path, monkeypatch):
    """A part whose conversion fails stays an .ecr part (read as such) and stays reported until it
    converts; the next part converting does not clear the report, and the retry archives it."""
    import threading

    import ergocap.live.recorder as recorder_mod

    real = recorder_mod.convert_journal_part
    calls: list[str] = []
    failed, seen = threading.Event(), threading.Event()

    def flaky(folder, part):
        calls.append(os.path.basename(part))
        if len(calls) == 1:
            failed.set()
            raise OSError(28, "No space left on device")
        seen.wait(10)  # the archiver holds here until the test has looked at the report
        return real(folder, part)

    monkeypatch.setattr(recorder_mod, "convert_journal_part", flaky)
    pk = _takes_packets()[:1500]
    r = Recorder(tmp_path, archive="parquet", rotate_s=0.05, flush_s=0.01)
    for i, p in enumerate(pk):
        r.write_packet(p)
        if i == 700:
            assert failed.wait(10)  # a rotation closed part 0 and its conversion failed
            time.sleep(0.05)
            first = dict(r.archive_failures)
            assert list(first) == ["part-000000.ecr"] and "No space left" in first["part-000000.ecr"]
            assert "part-000000.ecr" in r.archive_error
            assert (tmp_path / "part-000000.ecr").exists()  # the data is kept as the journal part
            seen.set()
    r.close()
    # Before the next part was converted the failed one was tried again, and converted.
    assert calls[0] == calls[1] == "part-000000.ecr" and len(calls) >= 3
    assert r.archive_failures == {} and r.archive_error is None
    assert not list(tmp_path.glob("part-*.ecr"))
    _same(read_live_recording(tmp_path).packets, pk)


def test_a_conversion_that_keeps_failing_stays_reported(tmp_path, monkeypatch):
    import ergocap.live.recorder as recorder_mod

    real = recorder_mod.convert_journal_part

    def fails_on_part0(folder, part):
        if os.path.basename(part) == "part-000000.ecr":
            raise OSError(5, "Input/output error")
        return real(folder, part)

    monkeypatch.setattr(recorder_mod, "convert_journal_part", fails_on_part0)
    pk = _takes_packets()[:1200]
    with Recorder(tmp_path, archive="parquet", rotate_s=0.05, flush_s=0.01) as r:
        for i, p in enumerate(pk):
            r.write_packet(p)
            if i % 400 == 399:
                time.sleep(0.1)
    assert r.archived_parts >= 2  # later parts converted...
    assert list(r.archive_failures) == ["part-000000.ecr"]  # ...and the failure is still reported
    assert r.archive_error.startswith("part-000000.ecr: OSError")
    assert (tmp_path / "part-000000.ecr").exists()
    _same(read_live_recording(tmp_path).packets, pk)  # journal part + archive: every packet
