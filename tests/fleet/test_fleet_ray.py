"""``fleet assess --engine ray``: the same bytes as ``assess`` alone, per worker, from Ray tasks.

One Ray cluster for the module, in a loopback-only network namespace (``conftest.py``).
Takes the calibration never saw: trials 11-18 of ``../shared`` (skipped without it) and
the bundled ones; a shift archive whose partitions are read as tasks of their own.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from ergocap.ergonomics.report import summary_json
from ergocap.fleet import assess_fleet, jobs_for, load_manifest, make_engine
from ergocap.io.live_recording import read_live_recording_trial
from ergocap.live.recorder import Recorder
from ergocap.pipeline import Pipeline

from .conftest import EX, bundled_trials, live_suit, make_archive, shared_trials, write_manifest


def _alone_json(trial, calibration) -> str:
    """What ``ergocap assess --json`` writes for the take (its own code: Pipeline.assess + summary_json)."""
    p = Pipeline.from_files(EX / "suit.toml", calibration, task=EX / "drinking_task.toml")
    return summary_json(p.assess(p.read(trial), trial=trial.name))


def test_ray_tasks_give_assess_alone_on_unseen_shared_trials(ray_cluster, tmp_path, calibration_file):
    ray, _ = ray_cluster
    trials = shared_trials()
    m = load_manifest(write_manifest(tmp_path / "fleet.toml", trials, calibration_file))
    res = assess_fleet(m, make_engine("ray", ray), tmp_path / "out")
    assert not res.failed and res.engine["engine"] == "ray" and res.engine["cpus"] == 2
    hosts = {o.host.split(":")[1] for o in res.outcomes}
    assert len(hosts) >= 2  # run by Ray's worker processes, not the driver, and in parallel
    for o, t in zip(res.outcomes, trials):
        alone = _alone_json(t, calibration_file)
        assert (tmp_path / "out" / f"{o.name}.json").read_text() == alone  # byte for byte
        a = json.loads(alone)
        for limb in a["ocra"]:
            assert o.summary["ocra"][limb]["ocra_index"] == a["ocra"][limb]["ocra_index"]


def test_the_command_joins_a_running_cluster(ray_cluster, tmp_path, calibration_file):
    _, addr = ray_cluster
    trials = bundled_trials()
    man = write_manifest(tmp_path / "fleet.toml", trials, calibration_file)
    r = subprocess.run([sys.executable, "-m", "ergocap", "fleet", "assess", str(man), "--engine", "ray",
                        "--ray-address", addr, "-o", str(tmp_path / "out")], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "out" / "fleet.json").read_text())
    assert doc["engine"]["engine"] == "ray" and doc["engine"]["cpus"] == 2
    for w, t in zip(("w18", "wupperlimb_imu_optical"), trials):
        assert (tmp_path / "out" / f"{w}.json").read_text() == _alone_json(t, calibration_file)
    assert "rank\tworker\tverdict" in r.stdout  # the table on stdout, piped: TSV


def test_a_shift_archive_is_assessed_as_tasks_over_its_partitions(ray_cluster, tmp_path, calibration_file):
    ray, _ = ray_cluster
    takes = {"anna": bundled_trials()[0], "bo": bundled_trials()[1]}
    arch = make_archive(tmp_path / "archive", takes)
    # The same packets as a plain journal (the default .ecr recording), the oracle's input.
    journal = tmp_path / "journal"
    from ergocap.io.live_archive import read_archive_packets

    with Recorder(journal) as rec:
        for _, _, pk in read_archive_packets(arch):
            rec.write_packet(pk)
    (tmp_path / "fleet.toml").write_text(
        f'[[archives]]\npath = "{arch}"\nsuit = "{live_suit(tmp_path)}"\ncalibration = "{calibration_file}"\n'
        f'task = "{EX / "drinking_task.toml"}"\n')
    m = load_manifest(tmp_path / "fleet.toml")
    assert [w.name for w in m.workers] == ["anna", "bo"]
    jobs = {j.spec.name: j for j in jobs_for(m.workers)}
    assert len(jobs["anna"].partitions) == 2  # 10:59:50 + 25 s: hours 10 and 11, one read task each
    res = ray_res = assess_fleet(m, make_engine("ray", ray), tmp_path / "out_ray")
    loc = assess_fleet(m, make_engine("local"), tmp_path / "out_local")
    assert not res.failed and not loc.failed
    p = Pipeline.from_files(live_suit(tmp_path), calibration_file, task=EX / "drinking_task.toml")
    p_files = Pipeline.from_files(EX / "suit.toml", calibration_file, task=EX / "drinking_task.toml")
    for o in ray_res.outcomes:
        # Ray = local, byte for byte; = assess on the same packets recorded as a journal.
        assert (tmp_path / "out_ray" / f"{o.name}.json").read_bytes() == (tmp_path / "out_local" / f"{o.name}.json").read_bytes()
        alone = p.assess(read_live_recording_trial(journal, o.name), trial=o.name)
        assert summary_json(alone) == o.summary_json
        # And the OCRA index of the original take, read from its sensor files.
        direct = p_files.assess(p_files.read(takes[o.name]))
        for limb, r in direct.ocra.items():
            assert o.summary["ocra"][limb]["ocra_index"] == pytest.approx(r.ocra_index, abs=1e-9)
