"""Bad input on the command line (issue 11): every case ends in one error line and its exit code.

Damaged or hostile suit, calibration and task files (not UTF-8, nested thousands of
levels deep, the wrong JSON shape), an output path that is a folder, under a file or on
a full device, a binary file where a CSV belongs, an impossible stature. None may print
a traceback; each names what was wrong.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from ergocap.cli.main import app

EX = Path(__file__).resolve().parents[1] / "examples" / "upperlimb_imu_optical"
T = EX / "trials"
runner = CliRunner()


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("hostile")
    cal = d / "cal.json"
    r = runner.invoke(app, ["calibrate-body", str(EX / "suit.toml"), "--static", f"npose={T / '01_N_cali'}:0-1",
                            "--functional", f"elbow_flexion={T / '02_eFlexCali'}", "-o", str(cal)])
    assert r.exit_code == 0, r.output
    good = json.loads(cal.read_text())
    suit_text = (EX / "suit.toml").read_text()
    bad: dict[str, Path] = {}

    def put(name: str, data: bytes | str) -> None:
        p = d / name
        p.write_bytes(data if isinstance(data, bytes) else data.encode())
        bad[name] = p

    put("suit_latin1.toml", suit_text.replace('name = "upperlimb_imu_optical"', 'name = "ergonomía"').encode("latin-1"))
    put("suit_nested.toml", suit_text + "\nextra = " + "[" * 5000 + "]" * 5000 + "\n")
    put("suit_segments_number.toml", 'name = "x"\nsegments = 5\n')
    put("suit_vcs_string.toml", suit_text.replace("[vcs]", 'vcs = "chest"\n[unused]'))
    put("suit_dotted.toml", suit_text + "\n" + ".".join(["a"] * 3000) + " = 1\n")
    put("cal_list.json", "[]")
    put("cal_number.json", "1")
    put("cal_latin1.json", json.dumps(good).replace('"npose"', '"npose\xe9"').encode("latin-1"))
    put("cal_nested.json", "[" * 100_000 + "]" * 100_000)
    put("cal_segment_number.json", json.dumps({**good, "segments": {"chest": 5}}))
    put("cal_quat_string.json", json.dumps({**good, "q_ECS_VCS": "identity"}))
    put("cal_quat_huge.json", json.dumps({**good, "q_ECS_VCS": [1e300, 0, 0, 0]}))
    put("cal_truncated.json", cal.read_text()[:200])
    put("cal_bigint.json", '{"format": ' + "9" * 5000 + "}")
    put("task_latin1.toml", (EX / "drinking_task.toml").read_text().encode() + b"\n# \xe9\xff\n")
    put("task_nested.toml", "x = " + "{a = " * 3000 + "1" + "}" * 3000 + "\n")
    put("task_tasks_number.toml", "tasks = 5\n[shift]\nrecovery_multiplier = 1.0\n")
    put("binary.csv", bytes(range(256)) * 40)
    put("empty.csv", b"")
    put("wrench_binary.csv", b"time_s,fx_N\n\x00\xff\xfe" * 50)
    (d / "a_file").write_text("x")
    return d, cal, bad


def _check(r, code: tuple[int, ...] = (2, 3, 4), mention: str | None = None) -> None:
    out = r.output  # stdout and stderr
    assert "Traceback" not in out, out
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    assert r.exit_code in code, (r.exit_code, out)
    errs = [ln for ln in out.splitlines() if ln.startswith("error:")]
    assert len(errs) == 1, out
    if mention is not None:
        assert mention in errs[0], errs[0]


def _kin(suit: Path, cal: Path, out: Path, trial: Path = T / "01_N_cali"):
    return runner.invoke(app, ["kinematics", str(trial), "--suit", str(suit), "--calibration", str(cal), "-o", str(out)])


SUITS = ["suit_latin1.toml", "suit_nested.toml", "suit_segments_number.toml", "suit_vcs_string.toml",
         "suit_dotted.toml"]
CALS = ["cal_list.json", "cal_number.json", "cal_latin1.json", "cal_nested.json", "cal_segment_number.json",
        "cal_quat_string.json", "cal_quat_huge.json", "cal_truncated.json", "cal_bigint.json"]


@pytest.mark.parametrize("name", SUITS)
def test_bad_suit_files(files, name):
    d, cal, bad = files
    _check(_kin(bad[name], cal, d / "k.csv"), mention=name)
    _check(runner.invoke(app, ["calibrate-body", str(bad[name]), "--static", f"npose={T / '01_N_cali'}:0-1",
                               "-o", str(d / "c.json")]), mention=name)


@pytest.mark.parametrize("name", CALS)
def test_bad_calibration_files(files, name):
    d, cal, bad = files
    _check(_kin(EX / "suit.toml", bad[name], d / "k.csv"), mention=name)
    _check(runner.invoke(app, ["assess", str(T / "01_N_cali"), "--suit", str(EX / "suit.toml"), "--calibration",
                               str(bad[name]), "--task", str(EX / "drinking_task.toml"), "-o", str(d / "r.html")]),
           mention=name)


@pytest.mark.parametrize("name", ["task_latin1.toml", "task_nested.toml", "task_tasks_number.toml"])
def test_bad_task_files(files, name):
    d, cal, bad = files
    _check(runner.invoke(app, ["ocra", str(bad[name])]), mention=name)


def test_outputs_that_cannot_be_written(files):
    d, cal, bad = files
    for out in (d, d / "a_file" / "k.csv", Path("/dev/full")):
        if out == Path("/dev/full") and not out.exists():
            continue
        _check(_kin(EX / "suit.toml", cal, out), code=(2,))
        _check(runner.invoke(app, ["calibrate-body", str(EX / "suit.toml"), "--static", f"npose={T / '01_N_cali'}:0-1",
                                   "-o", str(out)]), code=(2,))
        _check(runner.invoke(app, ["fuse", str(next((T / "01_N_cali").glob("*.csv.gz"))), "--mode", "6d", "-o",
                                   str(out)]), code=(2,))
    _check(runner.invoke(app, ["assess", str(T / "01_N_cali"), "--suit", str(EX / "suit.toml"), "--calibration",
                               str(cal), "--task", str(EX / "drinking_task.toml"), "-o", str(d)]), code=(2,))
    _check(runner.invoke(app, ["assess", str(T / "01_N_cali"), "--suit", str(EX / "suit.toml"), "--calibration",
                               str(cal), "--task", str(EX / "drinking_task.toml"), "-o", str(d / "r.html"),
                               "--json", str(d / "a_file" / "s.json")]), code=(2,))


def test_binary_and_empty_csv_inputs(files):
    d, cal, bad = files
    for name in ("binary.csv", "empty.csv"):
        _check(runner.invoke(app, ["fuse", str(bad[name]), "-o", str(d / "q.csv")]), code=(2,), mention=name)
        _check(_kin(EX / "suit.toml", cal, d / "k.csv", trial=bad[name]), code=(2,), mention=name)
    _check(runner.invoke(app, ["assess", str(T / "01_N_cali"), "--suit", str(EX / "suit.toml"), "--calibration",
                               str(cal), "--task", str(EX / "drinking_task.toml"), "-o", str(d / "r.html"),
                               "--wrench", str(bad["wrench_binary.csv"]), "--ft-pose", str(EX / "cup_pose.toml")]),
           code=(2,), mention="wrench_binary.csv")


@pytest.mark.parametrize("h", ["0", "-1", "nan", "inf", "100"])
def test_impossible_stature_is_refused(files, h):
    d, cal, bad = files
    _check(runner.invoke(app, ["calibrate-body", str(EX / "suit.toml"), "--static", f"npose={T / '01_N_cali'}:0-1",
                               "--height-m", h, "-o", str(d / "c.json")]), code=(2, 3), mention="stature")
    _check(_kin(EX / "suit.toml", cal, d / "k.csv") if h == "x" else
           runner.invoke(app, ["kinematics", str(T / "01_N_cali"), "--suit", str(EX / "suit.toml"), "--calibration",
                               str(cal), "-o", str(d / "k.csv"), "--height-m", h]), code=(2, 3), mention="stature")


def _commands(cmd, prefix=()):
    """Every leaf command of the app with its command-line prefix."""
    if hasattr(cmd, "commands"):
        for name, sub in cmd.commands.items():
            yield from _commands(sub, prefix + (name,))
    else:
        yield prefix, cmd


#: Damaged files every command must refuse in one line: binary bytes (not UTF-8), nothing,
#: a nesting bomb (also one 200,000-byte CSV field, past csv's limit).
DAMAGED = {"binary": bytes(range(256)) * 20, "empty": b"", "nested": b"[" * 100_000 + b"]" * 100_000}
SUFFIXES = (".csv", ".json", ".toml", ".c3d", ".ply", ".hdf5")


def test_every_command_refuses_damaged_files_in_one_line(tmp_path):
    """Walk the app: each command gets the same damaged file for every required path
    (outputs under tmp_path), for each damage and each suffix a reader dispatches on —
    no traceback (an exit code, or success where the path is an output), whatever the command reads first (calibrate-imu's session CSV and
    muscles' motion table printed UnicodeDecodeError and csv.Error before)."""
    from typer.main import get_command

    ran = 0
    for prefix, cmd in _commands(get_command(app)):
        if prefix[0] == "serve":  # runs until stopped; its inputs are tests/live/test_auth.py's
            continue
        paths = [p for p in cmd.params if p.required and "Path" in str(p.type_descriptor.annotation)]
        if not paths:
            continue
        for kind, data in DAMAGED.items():
            for suffix in SUFFIXES:
                f = tmp_path / f"{kind}{suffix}"
                f.write_bytes(data)
                args = list(prefix)
                for p in cmd.params:
                    if p in paths:
                        out = any(o in ("-o", "--output") for o in p.opts)
                        v = str(tmp_path / f"out_{kind}{suffix}") if out else str(f)
                    elif p.required:  # a required value that is not a path: a plausible stand-in
                        v = "1" if any(t in str(p.type_descriptor.annotation) for t in ("float", "int")) else "x"
                    else:
                        continue
                    args += [v] if p.param_type_name == "argument" else [p.opts[0], v]
                r = runner.invoke(app, args)
                ran += 1
                assert "Traceback" not in r.output, (args, r.output[-2000:])
                assert r.exception is None or isinstance(r.exception, SystemExit), (args, repr(r.exception))
    assert ran > 200, ran
