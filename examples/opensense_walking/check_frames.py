#!/usr/bin/env python3
"""Evidence for the frame fields of ``suit.toml`` (``ecs`` and ``vcs.forward_axis``).

    python examples/opensense_walking/check_frames.py [DATA_DIR]

Self-contained (numpy and scipy only) so that it checks the raw export, not our reader:

1. ``Mat[i][j]`` of the MT Manager export is ``R_ECS_TRF[i-1, j-1]`` (``v_ECS = R v_TRF``)
   and the fusion frame is z up: during the standing start ``R @ acc`` = (0, 0, +9.8).
2. The pelvis IMU's anterior axis: the walking direction from zero-velocity-update dead
   reckoning of the two calcaneus IMUs, compared with the horizontal projection of each
   pelvis IMU axis. The axis whose projection follows the steps (cosine near +1) is the
   anterior one.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from scipy.ndimage import uniform_filter1d

DATA = Path(__file__).resolve().parents[3] / "shared" / "data" / "opensense_walking"
PELVIS, FEET = "00B42279", {"right": "00B421EF", "left": "00B421E6"}
G = 9.81


def read_mt(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Packet counter, acc (N, 3) in TRF and matrices (N, 3, 3) with M[:, i-1, j-1] = Mat[i][j]."""
    lines = path.read_text().splitlines()
    h = next(i for i, ln in enumerate(lines) if not ln.startswith("//"))
    cols = lines[h].split("\t")
    rows = [ln.split("\t") for ln in lines[h + 1:] if ln.strip()]
    get = lambda name: np.array([float(r[cols.index(name)]) for r in rows])  # noqa: E731
    acc = np.stack([get(f"Acc_{a}") for a in "XYZ"], 1)
    mat = np.stack([get(f"Mat[{i}][{j}]") for i in (1, 2, 3) for j in (1, 2, 3)], 1).reshape(-1, 3, 3)
    return np.array([int(r[0]) for r in rows]), acc, mat


def foot_track(acc: np.ndarray, mat: np.ndarray, rate_hz: float = 100.0) -> np.ndarray:
    """Horizontal foot positions (N, 2) by dead reckoning with zero-velocity updates at stance."""
    a = np.einsum("nij,nj->ni", mat, acc) - [0.0, 0.0, G]
    rel = np.einsum("nji,njk->nik", mat[:-1], mat[1:])
    rate = np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1)) * rate_hz
    rate = np.r_[rate, rate[-1]]
    still = (uniform_filter1d(np.linalg.norm(a, axis=1), 15) < 1.0) & (uniform_filter1d(rate, 15) < 0.8)
    vel = np.zeros_like(a)
    for i in range(1, len(a)):
        vel[i] = 0.0 if still[i] else vel[i - 1] + a[i] / rate_hz
    i, n = 0, len(a)
    while i < n:  # remove the linear velocity drift of each swing (it must end at zero)
        if still[i]:
            i += 1
            continue
        j = i
        while j < n and not still[j]:
            j += 1
        if j < n:
            vel[i:j] -= np.outer(np.arange(1, j - i + 1) / (j - i), vel[j - 1])
        i = j
    return (np.cumsum(vel, 0) / rate_hz)[:, :2]


def main(data: Path) -> dict:
    files = {p.stem.split("_")[-1]: p for p in sorted((data / "xsens_mt_export").glob("*.txt"))}
    out: dict = {"gravity_in_ecs_first_0.5s": {}, "forward_axis_cosines": {}}
    for dev, p in files.items():
        _, acc, mat = read_mt(p)
        out["gravity_in_ecs_first_0.5s"][dev] = np.round(np.einsum("nij,nj->ni", mat, acc)[:50].mean(0), 2).tolist()
    _, _, mp = read_mt(files[PELVIS])
    # A heading axis must be roughly horizontal: an axis near vertical (the pelvis IMU's x
    # here) has a short, tilt-driven horizontal projection that says nothing about heading.
    horiz = {ax: float(np.median(np.linalg.norm(mp[:, :2, k], axis=1))) for k, ax in enumerate("xyz")}
    out["pelvis_axis_horizontal_fraction"] = {ax: round(v, 3) for ax, v in horiz.items()}
    for side, dev in FEET.items():
        _, acc, mat = read_mt(files[dev])
        pos = foot_track(acc, mat)
        cos = {f"{s}{ax}": [] for ax in "xyz" for s in "+-"}
        for t in range(0, len(pos) - 50, 50):
            d = pos[t + 50] - pos[t]
            if np.linalg.norm(d) < 0.2:  # standing or turning on the spot
                continue
            d = d / np.linalg.norm(d)
            for k, ax in enumerate("xyz"):
                h = mp[t:t + 50, :2, k].mean(0)
                c = float(d @ (h / np.linalg.norm(h)))
                cos[f"+{ax}"].append(c)
                cos[f"-{ax}"].append(-c)
        out["forward_axis_cosines"][side] = {
            k: {"median": round(float(np.median(v)), 3), "windows": len(v), "positive": int(np.sum(np.array(v) > 0))}
            for k, v in cos.items()
        }
    best = {
        side: max((k for k in c if horiz[k[1]] > 0.7), key=lambda k: c[k]["median"])
        for side, c in out["forward_axis_cosines"].items()
    }
    out["pelvis_forward_axis"] = best
    return out


if __name__ == "__main__":
    print(json.dumps(main(Path(sys.argv[1]) if len(sys.argv) > 1 else DATA), indent=1))
