"""The ``ergocap`` command runs numpy's BLAS on one thread unless the user chose a count.

OpenBLAS starts a worker per further core when numpy is imported, and the workers spin
before they sleep: 0.06-0.09 CPU s per command for 3×3 products (``docs/performance.md``).
The command sets ``OPENBLAS_NUM_THREADS=1`` before anything imports numpy; a count given
by the user, under any name OpenBLAS reads, is left alone.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from ergocap.cli.main import BLAS_THREAD_VARIABLES, one_blas_thread

REPO = Path(__file__).resolve().parents[2]
MT = REPO / "tests/fixtures/opensense_walking/xsens_mt_export"
SUIT = REPO / "examples/opensense_walking/suit.toml"


def test_one_thread_unless_the_user_chose():
    env: dict[str, str] = {"PATH": "/bin"}
    one_blas_thread(env)
    assert env == {"PATH": "/bin", "OPENBLAS_NUM_THREADS": "1"}
    for k in BLAS_THREAD_VARIABLES:
        env = {k: "4"}
        one_blas_thread(env)
        assert env == {k: "4"}, k


def _probe(tmp_path: Path, env: dict[str, str]) -> dict:
    probe = ("import atexit, json, os, sys, runpy\n"
             "atexit.register(lambda: print('PROBE', json.dumps({'var': os.environ.get('OPENBLAS_NUM_THREADS'),"
             " 'threads': len(os.listdir('/proc/self/task')), 'numpy': 'numpy' in sys.modules})))\n"
             f"sys.argv = ['ergocap', 'calibrate-body', {str(SUIT)!r}, '--static', 'npose={MT}:0-1', '-o', "
             f"{str(tmp_path / 'cal.json')!r}]\n"
             "runpy.run_module('ergocap', run_name='__main__')\n")
    r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=tmp_path, env=env)
    assert r.returncode == 0, r.stderr
    return json.loads([ln for ln in r.stdout.splitlines() if ln.startswith("PROBE ")][-1][len("PROBE "):])


def test_the_command_sets_it_before_numpy_loads(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in BLAS_THREAD_VARIABLES}
    got = _probe(tmp_path, env)
    assert got["numpy"] and got["var"] == "1"
    assert got["threads"] == 1  # no BLAS worker was started
    mine = _probe(tmp_path, dict(env, OMP_NUM_THREADS="2"))
    assert mine["var"] is None  # the user's choice stands (OpenBLAS reads OMP_NUM_THREADS)
