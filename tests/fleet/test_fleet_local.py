"""``fleet assess`` with the local engine: worker by worker, the numbers and files of ``assess`` run alone.

Oracles: ``ergocap assess --json`` run as its own command (byte for byte), and
:meth:`Pipeline.assess` called alone per take (the OCRA index of every limb to the
last bit). Takes the calibration never saw: trials 11-18 of ``../shared`` (skipped
without it) and, always, the bundled drinking trial and the trimmed trial-13 fixture.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from ergocap.errors import ConfigError, InputError
from ergocap.fleet import assess_fleet, load_manifest, make_engine
from ergocap.pipeline import Pipeline

from .conftest import EX, bundled_trials, shared_trials, write_manifest

ERGOCAP = [sys.executable, "-m", "ergocap"]


def _assess_alone(trial: Path, calibration: Path):
    p = Pipeline.from_files(EX / "suit.toml", calibration, task=EX / "drinking_task.toml")
    return p.assess(p.read(trial), trial=trial.name)


def _check_against_alone(res, trials, calibration):
    for o, t in zip(res.outcomes, trials):
        assert o.ok, o.error
        alone = _assess_alone(t, calibration)
        assert set(o.summary["ocra"]) == set(alone.ocra)
        for limb, r in alone.ocra.items():
            assert o.summary["ocra"][limb]["ocra_index"] == r.ocra_index  # the same float, not close
        assert o.summary["verdict"] == alone.verdict()[0]


def test_bundled_takes_equal_assess_alone_and_the_command_byte_for_byte(tmp_path, calibration_file):
    trials = bundled_trials()
    m = load_manifest(write_manifest(tmp_path / "fleet.toml", trials, calibration_file))
    out = tmp_path / "out"
    res = assess_fleet(m, make_engine("local"), out)
    _check_against_alone(res, trials, calibration_file)
    # The command itself, on the drinking trial, with the same files: the same bytes.
    alone = tmp_path / "alone.json"
    r = subprocess.run(ERGOCAP + ["assess", str(trials[0]), "--suit", str(EX / "suit.toml"), "--calibration",
                                  str(calibration_file), "--task", str(EX / "drinking_task.toml"), "-o",
                                  str(tmp_path / "alone.html"), "--json", str(alone)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert (out / "w18.json").read_bytes() == alone.read_bytes()
    # Each worker's report is a full assessment report; the page ranks and links them.
    for o in res.outcomes:
        assert (out / f"{o.name}.html").read_text().startswith("<!doctype html>")
        assert json.loads((out / f"{o.name}.json").read_text()) == o.summary
    page = (out / "index.html").read_text()
    assert not re.search(r"(src|href)=['\"]?(https?:|//)", page)  # self-contained: no external asset
    for o in res.outcomes:
        assert f"href='{o.name}.html'" in page and o.summary["verdict"] in page
    ranks = [r["worker"] for r in res.rows]
    key = {o.name: (-max(v["ocra_index"] for v in o.summary["ocra"].values()), -o.time_in_red["share"], o.name)
           for o in res.outcomes}
    assert ranks == sorted(key, key=key.get)  # worst-limb OCRA first, ties by time in red
    assert [r["rank"] for r in res.rows] == list(range(1, len(ranks) + 1))
    doc = json.loads((out / "fleet.json").read_text())
    assert [w["worker"] for w in doc["workers"]] == ranks and doc["engine"]["engine"] == "local"


def test_time_in_red_is_the_largest_awkward_share_of_the_report(tmp_path, calibration_file):
    trials = bundled_trials()[:1]
    res = assess_fleet(load_manifest(write_manifest(tmp_path / "f.toml", trials, calibration_file)),
                       make_engine("local"), tmp_path / "out")
    o = res.outcomes[0]
    shares = [v for limb in o.summary["posture"].values() for mv in limb["shares"].values() for v in mv.values()
              if v is not None]
    assert o.time_in_red["share"] == max(shares) > 0
    assert o.time_in_red["seconds"] == pytest.approx(max(shares) * o.summary["duration_s"])
    # The posture driver of the report names the same movement and share.
    driver = o.summary["posture"][o.time_in_red["limb"]]["driver"]
    assert f"{100 * o.time_in_red['share']:.1f} %" in driver


def test_unseen_shared_trials_equal_assess_alone(tmp_path, calibration_file):
    trials = shared_trials()
    m = load_manifest(write_manifest(tmp_path / "fleet.toml", trials, calibration_file))
    res = assess_fleet(m, make_engine("local"), tmp_path / "out")
    assert len(res.outcomes) == 8 and not res.failed
    _check_against_alone(res, trials, calibration_file)


def test_a_failing_worker_is_reported_and_the_others_are_written(tmp_path, calibration_file):
    bad = tmp_path / "not_a_take"
    bad.mkdir()
    (bad / "notes.txt").write_text("no sensor files here\n")
    trials = [bundled_trials()[0], bad]
    man = write_manifest(tmp_path / "fleet.toml", trials, calibration_file, names=["ok", "bad"])
    r = subprocess.run(ERGOCAP + ["fleet", "assess", str(man), "-o", str(tmp_path / "out"), "--json"],
                       capture_output=True, text=True)
    assert r.returncode == InputError.exit_code, r.stderr
    assert "1 of 2 workers failed; first: wbad:" in r.stderr and "Traceback" not in r.stderr
    doc = json.loads(r.stdout)  # --json: fleet.json on stdout, and nothing else there
    assert doc == json.loads((tmp_path / "out" / "fleet.json").read_text())
    assert [(w["worker"], w["error"] is None) for w in doc["workers"]] == [("wok", True), ("wbad", False)]
    assert (tmp_path / "out" / "wok.json").is_file() and not (tmp_path / "out" / "wbad.json").exists()
    assert "failed: " in (tmp_path / "out" / "index.html").read_text()


def test_manifest_errors_name_the_field(tmp_path, calibration_file):
    good = write_manifest(tmp_path / "g.toml", bundled_trials()[:1], calibration_file).read_text()
    cases = {
        good.replace('name = "w18"', 'name = "w18"\nrecordng = "x"'): (ConfigError, "workers[0]: unknown key(s) ['recordng']"),
        good.replace("[defaults]\n", "[defaults]\n").replace(f'task = "{EX / "drinking_task.toml"}"', ""):
            (ConfigError, "workers[0] (w18): no 'task'"),
        good + '[[workers]]\nname = "w18"\nrecording = "' + str(bundled_trials()[0]) + '"\n':
            (ConfigError, "workers[1]: worker name 'w18' is also"),
        good.replace('name = "w18"', 'name = "../evil"'): (ConfigError, "worker name '../evil'"),
        good.replace('name = "w18"', 'name = "index"'): (ConfigError, "reserved"),
        good.replace(str(bundled_trials()[0]), "no/such/take"): (InputError, "workers[0].recording"),
        good.replace('name = "w18"', 'name = "w18"\nft_pose = "' + str(EX / "cup_pose.toml") + '"'):
            (ConfigError, "workers[0].ft_pose (w18): an F/T pose needs a wrench"),
        good + '[[archives]]\npath = "' + str(tmp_path) + '"\nhours = [25]\n': (ConfigError, "archives[0].hours"),
        "": (ConfigError, "nothing to assess"),
    }
    for i, (text, (cls, msg)) in enumerate(cases.items()):
        f = tmp_path / f"m{i}.toml"
        f.write_text(text)
        with pytest.raises(cls) as e:
            load_manifest(f)
        assert msg in str(e.value) and str(f) in str(e.value), (msg, str(e.value))
    # The command says it in one line with the class's exit code.
    f = tmp_path / "m0.toml"
    r = subprocess.run(ERGOCAP + ["fleet", "assess", str(f), "-o", str(tmp_path / "o")], capture_output=True, text=True)
    assert r.returncode == ConfigError.exit_code and "unknown key(s) ['recordng']" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_relative_paths_are_the_manifests(tmp_path, calibration_file):
    import shutil

    d = tmp_path / "site"
    shutil.copytree(bundled_trials()[0], d / "takes" / "18_drinking")
    shutil.copy(EX / "suit.toml", d / "suit.toml")
    shutil.copy(EX / "drinking_task.toml", d / "task.toml")
    shutil.copy(calibration_file, d / "cal.json")
    (d / "fleet.toml").write_text('[defaults]\nsuit = "suit.toml"\ncalibration = "cal.json"\ntask = "task.toml"\n\n'
                                  '[[workers]]\nname = "ana"\nrecording = "takes/18_drinking"\n')
    m = load_manifest(d / "fleet.toml")
    assert m.workers[0].recording == d / "takes" / "18_drinking" and m.workers[0].task == d / "task.toml"


def test_relative_paths_go_through_a_linked_folder_lexically(tmp_path, calibration_file):
    """``link/../takes`` is the folder next to ``link`` (as ``cd`` takes it), even when ``link`` points elsewhere."""
    import shutil

    d = tmp_path / "site"
    shutil.copytree(bundled_trials()[0], d / "takes" / "18_drinking")
    (tmp_path / "elsewhere" / "manifests").mkdir(parents=True)
    (d / "link").symlink_to(tmp_path / "elsewhere" / "manifests")
    (d / "link" / "fleet.toml").write_text(
        f'[defaults]\nsuit = "{EX / "suit.toml"}"\ncalibration = "{calibration_file}"\ntask = "{EX / "drinking_task.toml"}"\n'
        '[[workers]]\nname = "ana"\nrecording = "../takes/18_drinking"\n')
    m = load_manifest(d / "link" / "fleet.toml")
    assert m.workers[0].recording == d / "takes" / "18_drinking"


def test_a_worker_with_muscles_equals_assess_with_muscles_byte_for_byte(tmp_path, calibration_file):
    """``muscles = "myoarm"`` in the manifest is ``assess --muscles myoarm``: the same JSON, the muscle section."""
    task = tmp_path / "task.toml"  # without the task's Borg rating, the force multiplier comes from the muscles
    task.write_text((EX / "drinking_task.toml").read_text().replace("borg = 1.0", ""))
    take = EX / "trials" / "18_drinking"
    (tmp_path / "fleet.toml").write_text(
        f'[defaults]\nsuit = "{EX / "suit.toml"}"\ncalibration = "{calibration_file}"\ntask = "{task}"\n'
        f'muscles = "myoarm"\n[[workers]]\nname = "cup"\nrecording = "{take}"\n'
        f'wrench = "{EX / "cup_wrench.csv"}"\nft_pose = "{EX / "cup_pose.toml"}"\n')
    m = load_manifest(tmp_path / "fleet.toml")
    assert m.workers[0].muscles == "myoarm"
    res = assess_fleet(m, make_engine("local"), tmp_path / "out")
    assert res.outcomes[0].ok, res.outcomes[0].error
    alone = tmp_path / "alone.json"
    r = subprocess.run(ERGOCAP + ["assess", str(take), "--suit", str(EX / "suit.toml"), "--calibration",
                                  str(calibration_file), "--task", str(task), "--muscles", "myoarm",
                                  "--wrench", str(EX / "cup_wrench.csv"), "--ft-pose", str(EX / "cup_pose.toml"),
                                  "-o", str(tmp_path / "alone.html"), "--json", str(alone)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "out" / "cup.json").read_bytes() == alone.read_bytes()
    s = json.loads(alone.read_text())
    assert s["ocra"]["right"]["sources"]["force_multiplier"].startswith("recording: muscle activity (MyoArm")
    assert "Force multiplier from muscle activity" in (tmp_path / "out" / "cup.html").read_text()


def test_a_muscle_model_that_is_neither_known_nor_osim_names_the_field(tmp_path, calibration_file):
    bad = tmp_path / "arm.xml"
    bad.write_text("<mujoco/>")
    (tmp_path / "fleet.toml").write_text(
        f'[defaults]\nsuit = "{EX / "suit.toml"}"\ncalibration = "{calibration_file}"\n'
        f'task = "{EX / "drinking_task.toml"}"\n[[workers]]\nname = "a"\nrecording = "{EX / "trials" / "18_drinking"}"\n'
        f'muscles = "arm.xml"\n')
    with pytest.raises(ConfigError, match=r"workers\[0\]\.muscles: 'arm.xml': expected 'myoarm' or an OpenSim model"):
        load_manifest(tmp_path / "fleet.toml")
