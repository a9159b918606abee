"""The package's layers point down only, and no module hides a missing one of its own.

Read from the source (``ast``), so the check covers every module, imported or not:

- a module imports only from its own layer or below (:data:`LAYERS`, bottom first);
- no ``try: from ergocap… import … except ImportError`` — a feature of the project is
  never silently switched off because another part of it failed to import.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "src" / "ergocap"

#: Layers, bottom first: a module may import its own layer and those before it.
LAYERS: list[set[str]] = [
    {"errors", "frames", "segments", "data", "_lazy"},  # _lazy: package names imported on first use (PEP 562)
    {"rotations"},
    {"io"},
    {"body", "imu_calibration", "fusion", "heading"},
    {"calibration"},
    {"kinematics"},
    {"loads", "export"},  # export: kinematics out to the field's tools (OpenSim, markers, BVH)
    {"ergonomics"},
    {"validation", "live", "muscles", "knee"},
    {"pipeline"},
    {"fleet"},  # many workers: engines (local, Ray) over the pipeline; the service's Ray engine builds on it
    {"service"},
    {"robot"},
    {"cli"},
]
_LEVEL = {pkg: i for i, layer in enumerate(LAYERS) for pkg in layer}


def _package(path: Path) -> str:
    rel = path.relative_to(SRC)
    return rel.parts[0].removesuffix(".py")


def _targets(tree: ast.AST, path: Path) -> list[tuple[int, str]]:
    """(line, ergocap top-level package) of every import in the module."""
    here = path.relative_to(SRC).parts[:-1]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = list(here[: len(here) - (node.level - 1)]) if node.level > 1 else list(here)
                parts = base + (node.module.split(".") if node.module else [])
                if not parts:  # from . import x at the package root
                    parts = [a.name for a in node.names]
                out.append((node.lineno, parts[0]))
            elif node.module and node.module.split(".")[0] == "ergocap":
                p = node.module.split(".")
                out.append((node.lineno, p[1] if len(p) > 1 else node.names[0].name))
        elif isinstance(node, ast.Import):
            for a in node.names:
                p = a.name.split(".")
                if p[0] == "ergocap" and len(p) > 1:
                    out.append((node.lineno, p[1]))
    return out


MODULES = sorted(p for p in SRC.rglob("*.py"))


def test_every_package_has_a_layer():
    pkgs = {_package(p) for p in MODULES} - {"__init__", "__main__"}
    assert pkgs <= set(_LEVEL), f"packages without a layer: {sorted(pkgs - set(_LEVEL))}"


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(SRC)))
def test_imports_point_down(path):
    pkg = _package(path)
    if pkg in ("__init__", "__main__"):
        return
    tree = ast.parse(path.read_text(), str(path))
    up = [(line, t) for line, t in _targets(tree, path) if t in _LEVEL and _LEVEL[t] > _LEVEL[pkg]]
    assert not up, f"{path.relative_to(SRC)} ({pkg}, layer {_LEVEL[pkg]}) imports upward: " + ", ".join(
        f"line {line}: {t} (layer {_LEVEL[t]})" for line, t in up)


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(SRC)))
def test_no_guarded_import_of_the_project(path):
    tree = ast.parse(path.read_text(), str(path))
    for node in ast.walk(tree):
        if not isinstance(node, ast.Try):
            continue
        catches = {getattr(h.type, "id", None) for h in node.handlers} | {
            getattr(e, "id", None) for h in node.handlers if isinstance(h.type, ast.Tuple) for e in h.type.elts}
        if not catches & {"ImportError", "ModuleNotFoundError"}:
            continue
        own = [n for n in ast.walk(ast.Module(body=node.body, type_ignores=[]))
               if isinstance(n, ast.ImportFrom) and (n.level or (n.module or "").startswith("ergocap"))]
        assert not own, f"{path.relative_to(SRC)}:{node.lineno}: an ImportError around ergocap's own modules"
