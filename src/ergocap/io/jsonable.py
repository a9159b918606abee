"""Values as plain JSON: one converter for every artifact, summary and API payload.

JSON has no NaN: a gap, an unknown time or a missing score is ``null``. numpy arrays and
scalars become lists and numbers, paths strings, mapping keys strings.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["jsonable", "finite_or_none"]


def finite_or_none(x: Any) -> float | None:
    """A number as a float, or None when it is not finite (JSON has no NaN)."""
    x = float(x)
    return x if math.isfinite(x) else None


def jsonable(obj: Any) -> Any:
    """A copy of ``obj`` that :func:`json.dumps` writes as strict JSON.

    Non-finite floats become None; numpy arrays lists; numpy scalars Python numbers;
    tuples lists; ``Path`` strings; dictionary keys strings. Anything else is returned
    as it is.
    """
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return jsonable(obj.item())
    if isinstance(obj, Path):
        return str(obj)
    return obj
