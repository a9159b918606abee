"""Start-up of the ``ergocap`` command, as whole processes (issue 15: ``--help`` ≤ 0.5 s, each command ≤ 1 s).

    python benchmarks/cli_startup.py [--repeat 7] [--peer /path/to/other/checkout]

Times, per process (``subprocess.run`` of ``python -m ergocap ...``, wall clock, and the
child's CPU time from ``os.wait4``):

- ``ergocap --help`` and ``ergocap <command> --help`` of every top-level command and group;
- the imports a command pays before it reads its first input (``import ergocap.pipeline``:
  calibrate-body, kinematics, loads, assess; ``ergocap.service.app``: serve);
- ``python -c pass`` (the interpreter's own start: the floor under every figure).

Medians of ``--repeat`` runs, interleaved (one round over every case, then the next), so a
burst of load on a shared machine spreads over every case. ``--peer DIR`` times the same
cases with the ``src/`` of another checkout first on ``PYTHONPATH`` (e.g. a ``git worktree``
of main) in the same rounds. Prints one JSON line.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import REPO, emit, machine  # noqa: E402

IMPORTS = {"import ergocap.pipeline": "import ergocap.pipeline",
           "import ergocap.service.app": "import ergocap.service.app"}


def commands(src: Path) -> list[str]:
    """The top-level commands and groups of the CLI (asked from the CLI itself, in a child)."""
    code = "import typer; from ergocap.cli.main import app; print(' '.join(sorted(typer.main.get_command(app).commands)))"
    out = subprocess.run([sys.executable, "-c", code], env=_env(src), capture_output=True, text=True, check=True)
    return out.stdout.split()


def _env(src: Path) -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=str(src), COLUMNS="100")
    env.pop("PYTHONPROFILEIMPORTTIME", None)
    # A user's install has its byte code cached; a shell with PYTHONDONTWRITEBYTECODE would
    # time the compilation of every module instead (0.5 s here). The warm-up run writes it.
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def run_once(argv: list[str], env: dict[str, str]) -> tuple[float, float]:
    """Wall and CPU seconds (user + system) of one child process."""
    t0 = time.perf_counter()
    p = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    p.returncode = os.waitstatus_to_exitcode(status)
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(argv)}: exit {p.returncode}")
    return wall, ru.ru_utime + ru.ru_stime


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--peer", type=Path, default=None, help="another checkout (its src/ is timed as the peer)")
    args = ap.parse_args()
    py = sys.executable
    sides = {"ours": REPO / "src"}
    if args.peer is not None:
        sides["peer"] = args.peer.resolve() / "src"
    cases: dict[str, list[str]] = {"python -c pass": [py, "-c", "pass"], "ergocap --help": [py, "-m", "ergocap", "--help"]}
    for name in commands(sides["ours"]):
        cases[f"ergocap {name} --help"] = [py, "-m", "ergocap", name, "--help"]
    for name, code in IMPORTS.items():
        cases[name] = [py, "-c", code]
    envs = {s: _env(src) for s, src in sides.items()}
    samples = {s: {c: ([], []) for c in cases} for s in sides}
    for s in sides:  # warm the byte-code caches once (not timed)
        run_once(cases["ergocap --help"], envs[s])
    load0 = os.getloadavg()
    for _ in range(args.repeat):
        for c, argv in cases.items():
            for s in sides:
                w, u = run_once(argv, envs[s])
                samples[s][c][0].append(w)
                samples[s][c][1].append(u)
    load1 = os.getloadavg()
    result = {"benchmark": "cli_startup", "repeat": args.repeat, "machine": machine(),
              "loadavg_start": load0, "loadavg_end": load1}
    for s in sides:
        result[s] = {c: {"wall_s_median": round(statistics.median(w), 4), "cpu_s_median": round(statistics.median(u), 4),
                         "wall_s_min": round(min(w), 4)} for c, (w, u) in samples[s].items()}
        helps = [c for c in cases if c.endswith("--help") and c != "ergocap --help"]
        result[s + "_summary"] = {
            "help_wall_s": result[s]["ergocap --help"]["wall_s_median"],
            "help_cpu_s": result[s]["ergocap --help"]["cpu_s_median"],
            "slowest_command_help": max(helps, key=lambda c: result[s][c]["wall_s_median"]),
            "slowest_command_help_wall_s": max(result[s][c]["wall_s_median"] for c in helps),
        }
    emit(result)


if __name__ == "__main__":
    main()
