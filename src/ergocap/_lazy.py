"""A package's public names, imported on first use (PEP 562 module ``__getattr__``).

A stage package's ``__init__`` exports its entry points. Written as ``from .x import A``
lines, importing the package imports every module of it — every reader of
``ergocap.io``, the whole live engine for ``LiveConfig`` — and a command pays for what it
never runs (``docs/performance.md``: 0.01-0.07 CPU s per package). With
:func:`lazy_exports`, ``import ergocap.io`` costs nothing and ``ergocap.io.read_trial``
(or ``from ergocap.io import read_trial``) imports ``ergocap.io.trial`` alone, once.

The package keeps the same names: ``__all__``, ``dir()``, ``from package import *`` and
every submodule as an attribute, as an ``__init__`` that imported them all gave. Its
``if TYPE_CHECKING:`` block holds the same ``from .x import A`` lines for type checkers
and for ``tests/architecture/test_layers.py``; ``tests/architecture/test_lazy_exports.py``
holds the two equal.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from typing import Any, Callable, Mapping, Sequence

__all__ = ["lazy_exports"]


def lazy_exports(package: str, modules: Mapping[str, Sequence[str]]) -> tuple[
        list[str], Callable[[str], Any], Callable[[], list[str]]]:
    """``__all__``, ``__getattr__`` and ``__dir__`` of a package whose names are imported on first use.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    modules : mapping of str to sequence of str
        Module, relative to the package as in a ``from`` import (``".trial"``,
        ``"..io.packets"``) → the names the package exports from it.

    Returns
    -------
    all : list of str
        Every exported name, in the order given.
    getattr : callable
        The module ``__getattr__``: an exported name is imported from its module and
        kept on the package (the next access is a plain attribute); a submodule name
        imports the submodule; anything else is an ``AttributeError``.
    dir : callable
        The module ``__dir__``: the package's attributes and every exported name.
    """
    where = {name: mod for mod, names in modules.items() for name in names}

    def __getattr__(name: str) -> Any:
        mod = where.get(name)
        if mod is not None:
            value = getattr(importlib.import_module(mod, package), name)
        elif not name.startswith("__") and importlib.util.find_spec(f"{package}.{name}") is not None:
            value = importlib.import_module(f"{package}.{name}")  # a submodule, as after an eager __init__
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(where))

    return list(where), __getattr__, __dir__
