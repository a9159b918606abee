"""The ``ergocap`` command starts without the heavy libraries (issue 15: ``--help`` ≤ 0.5 s).

Not a timing test (timings live in ``benchmarks/cli_startup.py``): it checks, in a fresh
interpreter, which modules ``import ergocap.cli.main`` loads — every command module is
imported there, so one top-level ``import scipy.optimize`` in any of them (or in what they
import at module level) puts seconds back on every invocation, ``--help`` included.
"""

from __future__ import annotations

import json
import subprocess
import sys

# Each costs 0.1-2 s of import on the CI machine; a command imports what it runs inside its body.
HEAVY = ("numpy", "scipy", "scipy.optimize", "scipy.signal", "matplotlib", "fastapi", "pandas", "pyarrow",
         "trimesh", "numba", "pinocchio", "mujoco", "asyncio")


def _modules_after(code: str) -> set[str]:
    probe = f"import sys\n{code}\nimport json\nprint(json.dumps(sorted(sys.modules)))"
    res = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return set(json.loads(res.stdout.strip().splitlines()[-1]))


def test_cli_import_loads_no_heavy_library():
    loaded = _modules_after("import ergocap.cli.main")
    assert "ergocap.cli.cmd_body" in loaded, "the probe must see the command modules being registered"
    assert not loaded & set(HEAVY), f"`import ergocap.cli.main` imports {sorted(loaded & set(HEAVY))}"


def test_pipeline_import_leaves_scipy_for_the_stage_that_needs_it():
    # calibrate-body, kinematics, assess... import the pipeline: scipy.signal (the loads
    # filter) is imported when a loads stream is built, not with the package.
    loaded = _modules_after("import ergocap.pipeline")
    assert "numpy" in loaded  # the probe works: the pipeline needs numpy
    heavy = {m for m in loaded if m.split(".")[0] in ("scipy", "matplotlib", "fastapi", "pandas")}
    assert not heavy, f"`import ergocap.pipeline` imports {sorted(heavy)[:8]}"


def test_help_renders_every_command():
    # The lazy imports keep every command's options: --help of each one still works.
    import typer
    from typer.testing import CliRunner

    from ergocap.cli.main import app

    runner = CliRunner()
    assert runner.invoke(app, ["--help"]).exit_code == 0
    names = sorted(typer.main.get_command(app).commands)
    assert {"calibrate-body", "kinematics", "assess", "serve", "pendulum"} <= set(names)
    for name in names:
        r = runner.invoke(app, [name, "--help"])
        assert r.exit_code == 0, (name, r.output)
        assert "Usage" in r.output
