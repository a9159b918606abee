"""Every command of the README's bash blocks runs as written, in order, in one working
directory laid out like the repository (``examples/``, ``benchmarks/``, ``../shared``), with
the venv's ``ergocap`` on PATH — what a new user following the README top to bottom does.

Not run: the venv set-up and installs (this test runs inside the installed venv; CI installs
the extras), the test suite itself, franka-sim's own venv and the MuJoCo simulation
(``tests/robot`` runs both).
Commands on ``../shared/data`` are skipped when it is absent. ``ergocap serve`` is started,
must answer and raise a warning with the default rules (the README says the drinking
demo warns), then is stopped.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import shlex
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Commands the test does not run, and why.
NOT_RUN = (
    ("python3 -m venv", "sets up the venv this test runs in"),
    ("pip install", "installs (CI installs every extra the README uses)"),
    ("benchmarks/cobot_franka_sim.sh", "builds franka-sim in its own venv (tests/robot/test_franka_sim.py)"),
    ("ergocap cobot sim", "two minutes of MuJoCo; tests/robot/test_sim.py runs the same test 4.4"),
)


def readme_commands() -> list[str]:
    """The README's bash commands in order (continuation lines joined)."""
    text = (ROOT / "README.md").read_text()
    out = []
    for block in re.findall(r"```bash\n(.*?)```", text, re.S):
        for cmd in re.sub(r"\\\n\s*", " ", block).splitlines():
            if cmd.strip() and not cmd.lstrip().startswith("#"):
                out.append(cmd.strip())
    return out


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _serve(cmd: str, cwd: Path, env: dict) -> str | None:
    """Start the README's serve command (faster replay, a free port); None when it answered and warned."""
    import httpx

    port = _free_port()
    args = shlex.split(cmd.replace("18_drinking?loop=1", "18_drinking@4?loop=1")) + ["--port", str(port)]
    if "--token-file" in args:  # the token's file, written by the README's previous command
        token = (cwd / args[args.index("--token-file") + 1]).read_text().split()[0]
    else:
        token = args[args.index("--token") + 1]
    proc = subprocess.Popen(args, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        base, h = f"http://127.0.0.1:{port}", {"Authorization": f"Bearer {token}"}
        t_end = time.monotonic() + 90
        while time.monotonic() < t_end and proc.poll() is None:
            try:
                alerts = httpx.get(f"{base}/api/alerts", headers=h, timeout=1.0).json()
                if any(a["state"] == "raised" for a in alerts["recent"]):
                    return None
            except (httpx.HTTPError, ValueError, KeyError):
                pass
            time.sleep(0.5)
        return "no warning within 90 s" if proc.poll() is None else proc.stdout.read().decode()[-2000:]
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()


def test_the_readme_commands_run_in_order(tmp_path):
    work = tmp_path / "ergocap"
    work.mkdir()
    for d in ("examples", "benchmarks"):
        (work / d).symlink_to(ROOT / d)
    shared = (ROOT / ".." / "shared").resolve()
    if shared.is_dir():
        (tmp_path / "shared").symlink_to(shared)
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
               MPLBACKEND="Agg")
    cobot = all(importlib.util.find_spec(m) is not None for m in ("mujoco", "pinocchio"))
    ran, skipped, failed = [], [], []
    missing: set[str] = set()  # what skipped commands would have written (a later command may read it)
    for cmd in readme_commands():
        why = next((r for pat, r in NOT_RUN if pat in cmd), None)
        if why is None and "../shared" in cmd and not shared.is_dir():
            why = "../shared/data is absent"
        if why is None and cmd.startswith("ergocap cobot") and not cobot:
            why = "the cobot extra is not installed here (CI installs it)"
        words = shlex.split(cmd.split("#", 1)[0]) if "#" in cmd else shlex.split(cmd)
        if why is None and any(w in missing or any(w.startswith(m + "/") for m in missing) for w in words):
            why = "reads what a command skipped here writes"
        if why is not None:
            skipped.append((cmd, why))
            missing.update(words[i + 1] for i, w in enumerate(words[:-1]) if w in ("-o", "--output", ">"))
            continue
        if cmd.startswith("export "):
            continue  # the PATH line: this test puts the venv first on PATH itself
        if cmd.startswith("ergocap serve"):
            err = _serve(cmd, work, env)
            (failed if err else ran).append((cmd, err) if err else cmd)
            continue
        t0 = time.monotonic()
        r = subprocess.run(["bash", "-c", f"set -euo pipefail; {cmd}"], cwd=work, env=env, capture_output=True,
                           text=True, timeout=900)
        print(f"{time.monotonic() - t0:6.1f} s  {cmd[:110]}")
        if r.returncode:
            failed.append((cmd, r.returncode, (r.stderr or r.stdout)[-1500:]))
        else:
            ran.append(cmd)
            if "--json" in cmd.split() and "--json" == cmd.split()[-1]:
                json.loads(r.stdout)  # a --json result is JSON on stdout, nothing else
    assert not failed, json.dumps(failed, indent=1)
    assert len(ran) >= 10, (ran, skipped)
    # what the README promises the quick start writes
    assert (work / "out" / "upperlimb" / "drinking_report.html").stat().st_size > 10_000
