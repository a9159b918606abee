"""The long fuzz run of every reader, loader and live decoder (issue 11); its figures go to docs/reliability.md.

The cases are those of the CI suite (``tests/fuzz``: mutations of the repository's real
files and of small files ergocap writes), many more of them: ``--cases`` per target
(default 20,000), run in ``--jobs`` worker processes, each under a memory limit, with a
per-case time limit. A case that the time limit or a crash interrupts is run again once
in a fresh worker, alone, with a longer limit (a shared machine can stall a process for
seconds): only if it fails again is it a hang or a crash.

    python benchmarks/fuzz_readers.py [--cases 20000] [--jobs 2] [--targets c3d mvnx ...] [--doc docs/reliability.md]

Prints ONE JSON line: per target the cases, the outcomes (``clean`` typed error naming
the file, ``accepted`` plausible result, and the defects ``unnamed``, ``violation``,
``unexpected``, ``hang``, ``crash``), the exception types, the slowest case and the
time; ``--doc`` rewrites the figures section of docs/reliability.md.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import machine  # noqa: E402

from tests.fuzz.engine import DEFECTS, Worker, interleave, run_cases  # noqa: E402
from tests.fuzz.targets import TARGETS  # noqa: E402


def _recheck(stats, timeout_s: float, memory_mb: int, seed: int) -> None:
    """Run every hang and crash again, alone in a fresh worker with 4x the time limit."""
    for st in stats.values():
        for d in list(st.defects):
            if d["outcome"] not in ("hang", "crash"):
                continue
            w = Worker(memory_mb, seed)
            try:
                again = w.run(d["target"], d["case"], 4 * timeout_s)
            finally:
                w.kill()
            d["rerun"] = again["outcome"]
            if again["outcome"] not in ("hang", "crash"):
                st.outcomes[d["outcome"]] -= 1
                st.outcomes[again["outcome"]] = st.outcomes.get(again["outcome"], 0) + 1
                st.outcomes["retried"] = st.outcomes.get("retried", 0) + 1
                st.defects.remove(d)


def _doc(path: Path, res: dict) -> None:
    rows = []
    for t in res["targets"]:
        o = t["outcomes"]
        rows.append(f"| `{t['target']}` | {t['cases']:,} | {o['clean']:,} | {o['accepted']:,} | "
                    + " | ".join(str(o[k]) for k in DEFECTS)
                    + f" | {o.get('retried', 0)} | {t['slowest_s']:.2f} |")
    tot = res["totals"]
    m = res["machine"]
    section = f"""<!-- fuzz-figures:start (written by benchmarks/fuzz_readers.py --doc) -->
Run: `python benchmarks/fuzz_readers.py --cases {res['cases_per_target']} --jobs {res['jobs']} --doc docs/reliability.md`
on {m['cpu']} ({m['nproc']} CPUs, load average {m['loadavg']}), commit `{m['ergocap'].get('commit', '?')}`,
{res['wall_s'] / 60:.1f} min wall time. Per-case limits: {res['timeout_s']:g} s, {res['memory_mb']} MB of address space.

| target | cases | clean error | accepted | unnamed | violation | unexpected | hang | crash | re-run | slowest s |
|---|---|---|---|---|---|---|---|---|---|---|
{chr(10).join(rows)}

Total: {tot['cases']:,} cases; {tot['clean']:,} clean typed errors naming the file, {tot['accepted']:,} plausible
results; defects: {', '.join(f"{tot[k]} {k}" for k in DEFECTS)}. "re-run": cases that hit the time limit once
on the shared machine and completed when run again alone (counted under their final outcome).
<!-- fuzz-figures:end -->"""
    text = path.read_text() if path.exists() else ""
    a, b = "<!-- fuzz-figures:start", "<!-- fuzz-figures:end -->"
    if a in text and b in text:
        text = text[:text.index(a)] + section + text[text.index(b) + len(b):]
    else:
        text = text.rstrip() + "\n\n" + section + "\n"
    path.write_text(text)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", type=int, default=20_000, help="Cases per target.")
    ap.add_argument("--start", type=int, default=0, help="First case number.")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--targets", nargs="*", default=None)
    ap.add_argument("--timeout-s", type=float, default=10.0)
    ap.add_argument("--memory-mb", type=int, default=3072)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--json", type=Path, default=None, help="Also write the full result (with the defects) here.")
    ap.add_argument("--doc", type=Path, default=None)
    args = ap.parse_args()
    names = args.targets or list(TARGETS)
    t0 = time.monotonic()

    def progress(stats):
        n = sum(s.cases for s in stats.values())
        bad = sum(s.n_defects for s in stats.values())
        print(f"# {n} cases, {bad} defects, {time.monotonic() - t0:.0f} s", file=sys.stderr, flush=True)

    stats = run_cases(interleave(names, range(args.start, args.start + args.cases)), jobs=args.jobs,
                      timeout_s=args.timeout_s, memory_mb=args.memory_mb, master_seed=args.seed, progress=progress)
    _recheck(stats, args.timeout_s, args.memory_mb, args.seed)
    wall = time.monotonic() - t0
    targets = [stats[n].to_dict() for n in names]
    totals = {k: sum(t["outcomes"].get(k, 0) for t in targets) for k in ("clean", "accepted", *DEFECTS)}
    totals["cases"] = sum(t["cases"] for t in targets)
    res = {"benchmark": "fuzz_readers", "cases_per_target": args.cases, "jobs": args.jobs, "timeout_s": args.timeout_s,
           "memory_mb": args.memory_mb, "seed": args.seed, "wall_s": round(wall, 1), "totals": totals,
           "targets": targets, "machine": machine()}
    if args.json:
        args.json.write_text(json.dumps(res, indent=1, default=str))
    if args.doc:
        _doc(args.doc, res)
    slim = dict(res, targets=[{k: v for k, v in t.items() if k != "defects"} | {"n_defects": len(t["defects"])}
                              for t in targets])
    print(json.dumps(slim, default=str))


if __name__ == "__main__":
    main()
