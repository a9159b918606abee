"""C3D reading speed: ergocap's bounds-checked parser against ezc3d, in process and in a subprocess.

ezc3d in a subprocess with a time limit was the last-resort way to survive ezc3d's
crashes and hangs on damaged files (issue 11); this measures what it would cost. Same
files for all three: the repository's 120-frame fixture and, when ../shared/data is
there, the 18 upper-limb trials (600-3234 frames, 35 markers).

    python benchmarks/c3d_reader.py [--repeat 5]

Prints ONE JSON line: median milliseconds per file for each reader, and whether the
positions agree bit for bit.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import REPO, SHARED, machine  # noqa: E402

_CHILD = "import sys, ezc3d; ezc3d.c3d(sys.argv[1])"


def _time(fn, repeat: int) -> float:
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts) * 1e3


def main() -> None:
    import ezc3d

    from ergocap.io import read_c3d

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    files = [REPO / "tests/fixtures/upperlimb_imu_optical/13.shoulderFlexion_first120.c3d"]
    files += sorted((SHARED / "data/upperlimb_imu_optical/trials").glob("*/*.c3d"))
    rows = []
    for f in files:
        ours = _time(lambda: read_c3d(f), args.repeat)
        ez = _time(lambda: ezc3d.c3d(str(f)), args.repeat)
        sub = _time(lambda: subprocess.run([sys.executable, "-c", _CHILD, str(f)], check=True, timeout=60),
                    max(1, args.repeat // 2))
        m = read_c3d(f)
        c = ezc3d.c3d(str(f))
        pts = np.transpose(c["data"]["points"][:3], (2, 1, 0)) * 1e-3
        res = c["data"]["meta_points"]["residuals"][0].T
        pts[(res < 0) | np.all(pts == 0, axis=-1)] = np.nan
        rows.append({"file": f.name, "frames": m.positions_m.shape[0], "ergocap_ms": round(ours, 2),
                     "ezc3d_ms": round(ez, 2), "ezc3d_subprocess_ms": round(sub, 1),
                     "same_bits": bool(np.array_equal(m.positions_m, pts, equal_nan=True))})
    med = {k: round(statistics.median(r[k] for r in rows), 2) for k in ("ergocap_ms", "ezc3d_ms", "ezc3d_subprocess_ms")}
    print(json.dumps({"benchmark": "c3d_reader", "files": len(rows), "median": med,
                      "all_same_bits": all(r["same_bits"] for r in rows), "rows": rows, "machine": machine()}))


if __name__ == "__main__":
    main()
