"""The fuzz worker: reads ``TARGET CASE`` lines on stdin, runs each case, writes one JSON line per case.

Run by :class:`tests.fuzz.engine.Worker` in its own process, under an address-space
limit (``ERGOCAP_FUZZ_MEMORY_MB``) so that a reader asking for terabytes fails with
MemoryError (an unexpected exception) instead of taking the machine down.
"""

from __future__ import annotations

import json
import os
import resource
import sys
import tempfile
import time
import traceback
import warnings
from pathlib import Path


def _limit_memory() -> None:
    mb = int(os.environ.get("ERGOCAP_FUZZ_MEMORY_MB", "0"))
    if mb > 0:
        resource.setrlimit(resource.RLIMIT_AS, (mb * 1024 * 1024, mb * 1024 * 1024))


def run_case(target, case, root: Path) -> dict:
    """Classify one case (see :mod:`tests.fuzz.engine`)."""
    from ergocap.errors import ErgocapError

    from .engine import write_case

    write_case(case, root)
    entry = target.entry(root)
    size = sum(len(b) for b in case.files.values())
    rec = {"target": case.target, "case": case.number, "seed": case.seed_name, "mutated": case.mutated,
           "mutators": case.mutators}
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            result = target.read(entry)
        except ErgocapError as e:
            msg = str(e)
            names = {str(entry), entry.name, case.mutated, Path(case.mutated).name, str(root)}
            rec["outcome"] = "clean" if any(n and n in msg for n in names) else "unnamed"
            rec["type"] = type(e).__name__
            rec["message"] = msg[:300]
        except BaseException as e:  # noqa: BLE001 - the point is to catch everything
            if isinstance(e, KeyboardInterrupt):
                raise
            rec["outcome"] = "unexpected"
            rec["type"] = type(e).__name__
            rec["message"] = str(e)[:300]
            rec["where"] = "".join(traceback.format_tb(e.__traceback__)[-3:])[-1200:]
        else:
            try:
                bad = target.check(result, size)
            except Exception as e:  # a check that cannot even look at the result: the result is broken
                bad = f"check raised {type(e).__name__}: {e}"
            rec["outcome"] = "violation" if bad else "accepted"
            if bad:
                rec["message"] = bad[:300]
    rec["elapsed_s"] = round(time.perf_counter() - t0, 4)
    rec["warnings"] = len(caught)
    return rec


def main() -> None:
    _limit_memory()
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 1000))
    from .engine import build_case
    from .targets import TARGETS

    seed = int(os.environ.get("ERGOCAP_FUZZ_SEED", "11"))
    out = sys.stdout
    with tempfile.TemporaryDirectory(prefix="ergocap-fuzz-") as d:
        root = Path(d) / "case"
        # Warm up before the clock runs: seeds, lazy imports (pyarrow, the live engine) and the
        # first call of every reader, so that a case's time is the reader's, not the setup's.
        for t in TARGETS.values():
            try:
                run_case(t, build_case(t, 0, seed), root)
            except Exception:  # noqa: BLE001 - the case itself is run (and judged) later
                pass
        out.write(json.dumps({"ready": True}) + "\n")
        out.flush()
        for line in sys.stdin:
            name, number = line.split()
            t = TARGETS[name]
            try:
                case = build_case(t, int(number), seed)
            except Exception as e:  # noqa: BLE001 - a fuzzer bug must not count against the reader
                rec = {"target": name, "case": int(number), "outcome": "harness", "type": type(e).__name__,
                       "message": str(e)[:200]}
                out.write(json.dumps(rec) + "\n")
                out.flush()
                continue
            try:
                rec = run_case(t, case, root)
            except MemoryError:
                rec = {"target": name, "case": int(number), "outcome": "unexpected", "type": "MemoryError",
                       "message": "while building or classifying the case"}
            out.write(json.dumps(rec, default=str) + "\n")
            out.flush()


if __name__ == "__main__":
    main()
