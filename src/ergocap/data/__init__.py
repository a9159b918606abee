"""Tables shipped with the package (anthropometry, segment inertia): CSV copies, sources in ``README.md``."""

from __future__ import annotations

import csv
import io
import pkgutil

__all__ = ["read_csv"]


def read_csv(name: str) -> list[dict[str, str]]:
    """The rows of one of the package's CSV tables, as ``csv.DictReader`` gives them.

    Read through the package's loader (``pkgutil.get_data``: a source tree, an installed
    wheel or a zip alike). ``importlib.resources`` reads the same bytes but costs every
    command that builds a body model ~0.007 CPU s of imports (its readers import ``zipfile``).
    """
    data = pkgutil.get_data(__name__, name)
    if data is None:  # a loader that cannot read data files
        raise FileNotFoundError(f"ergocap.data: {name}")
    return list(csv.DictReader(io.StringIO(data.decode("utf-8"))))
