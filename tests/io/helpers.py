"""Paths of the in-repo fixtures and small file-editing helpers for bad-input tests."""

from __future__ import annotations

import gzip
import shutil
from pathlib import Path

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
UPPERLIMB = FIXTURES / "upperlimb_imu_optical"
DOT60 = FIXTURES / "movella_dot"
WALKING = FIXTURES / "opensense_walking"
MT = WALKING / "xsens_mt_export"
STO = WALKING / "walking_orientations_first200.sto"


def edit_lines(src: Path, dst: Path, edits: dict[int, str | None]) -> Path:
    """Copy ``src`` to ``dst`` replacing (str) or deleting (None) lines by 1-based number."""
    lines = src.read_text(encoding="utf-8", errors="replace").splitlines()
    out = []
    for i, ln in enumerate(lines, 1):
        if i in edits:
            if edits[i] is not None:
                out.append(edits[i])
        else:
            out.append(ln)
    dst.write_text("\n".join(out) + "\n")
    return dst


def gzip_copy(src: Path, dst: Path) -> Path:
    with open(src, "rb") as fin, gzip.open(dst, "wb") as fout:
        shutil.copyfileobj(fin, fout)
    return dst
