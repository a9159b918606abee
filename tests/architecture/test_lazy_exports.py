"""Packages whose names are imported on first use (``ergocap._lazy``) export what an eager ``__init__`` did.

For each ``__init__.py`` that calls ``lazy_exports``: its map and its ``if TYPE_CHECKING:``
imports name the same (module, names) — what type checkers and the layer test read is
what runs —; in a fresh interpreter, importing the package imports none of the modules
it exports from, every name of ``__all__`` resolves to its module's object, ``from
package import *`` and ``dir()`` give them all, a submodule is still an attribute and an
unknown name is an ``AttributeError``.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "src" / "ergocap"


def _lazy_inits() -> list[Path]:
    return sorted(p for p in SRC.rglob("__init__.py") if "lazy_exports(" in p.read_text())


def _declared(path: Path) -> tuple[dict[str, tuple[str, ...]], dict[str, tuple[str, ...]]]:
    """(the map given to lazy_exports, the TYPE_CHECKING imports) of one ``__init__``."""
    tree = ast.parse(path.read_text())
    given: dict[str, tuple[str, ...]] = {}
    typed: dict[str, tuple[str, ...]] = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Call) and getattr(
                node.value.func, "id", None) == "lazy_exports":
            given = {k: tuple(v) for k, v in ast.literal_eval(node.value.args[1]).items()}
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
            for imp in node.body:
                assert isinstance(imp, ast.ImportFrom) and all(a.asname is None for a in imp.names)
                typed["." * imp.level + (imp.module or "")] = tuple(a.name for a in imp.names)
    return given, typed


LAZY = _lazy_inits()


def _name(path: Path) -> str:
    return ".".join(("ergocap", *path.parent.relative_to(SRC).parts))


def test_the_stage_packages_are_lazy():
    assert {_name(p) for p in LAZY} >= {"ergocap.io", "ergocap.live", "ergocap.ergonomics", "ergocap.loads",
                                        "ergocap.calibration"}


@pytest.mark.parametrize("path", LAZY, ids=_name)
def test_map_and_type_checking_imports_agree(path):
    given, typed = _declared(path)
    assert given, f"{path}: no literal map given to lazy_exports"
    assert {m: sorted(n) for m, n in given.items()} == {m: sorted(n) for m, n in typed.items()}


_PROBE = """
import importlib, json, sys
pkg_name, given = sys.argv[1], json.loads(sys.argv[2])
before = set(sys.modules)
pkg = importlib.import_module(pkg_name)
loaded = sorted(importlib.util.resolve_name(m, pkg_name) for m in given
                if importlib.util.resolve_name(m, pkg_name) in set(sys.modules) - before)
wrong = [n for m, names in given.items() for n in names
         if getattr(pkg, n) is not getattr(importlib.import_module(m, pkg_name), n)]
star = {}
exec(f"from {pkg_name} import *", star)
try:
    pkg.no_such_name
    unknown = "no error"
except AttributeError as e:
    unknown = str(e)
sub = sorted(m.rsplit(".", 1)[-1] for m in given if m.startswith(".") and not m.startswith(".."))
print(json.dumps({"loaded": loaded, "wrong": wrong, "all": list(pkg.__all__), "star": sorted(set(star) - {"__builtins__"}),
                  "dir": sorted(set(pkg.__all__) - set(dir(pkg))), "unknown": unknown,
                  "submodules": [s for s in sub if not hasattr(pkg, s) or not hasattr(getattr(pkg, s), "__file__")],
                  "shadowed": sorted(set(pkg.__all__) & set(sub))}))
"""


@pytest.mark.parametrize("path", LAZY, ids=_name)
def test_names_resolve_on_first_use(path):
    given, _ = _declared(path)
    r = subprocess.run([sys.executable, "-c", _PROBE, _name(path), json.dumps(given)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    names = [n for v in given.values() for n in v]
    assert got["loaded"] == [], f"importing the package imported {got['loaded']}"
    assert got["wrong"] == []
    assert got["all"] == names and got["star"] == sorted(names) and got["dir"] == []
    assert "no_such_name" in got["unknown"]
    assert got["submodules"] == [] and got["shadowed"] == []
