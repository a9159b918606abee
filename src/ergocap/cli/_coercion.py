"""Option coercion without pydantic for the plain option types ergocap's commands use.

typer >= 0.2x converts every command-line value through a pydantic ``TypeAdapter``
(``typer._coercion.build_runtime_param``): importing pydantic and building the adapters
costs 0.15-0.25 CPU s in every command that runs, more than the work of a short
command. The values ergocap's options take are plain — ``str``, ``Path``, ``float``,
``int``, ``bool`` flags and lists of them, without typer's ``min``/``max``/``parser`` — and need no
pydantic to convert. :func:`install` puts a converter in front of typer's own: it
converts those plain values directly (the same result as typer's) and hands anything
else to typer's pydantic path — other types, constrained options, and every value the
direct conversion does not accept (so errors are typer's own messages, unchanged).

If typer's internals are not the ones this was written against (another version),
:func:`install` does nothing and typer converts as it always does.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any, get_args, get_origin

#: A decimal number as on a command line: what ``float`` and pydantic both read the same way.
_FLOAT = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_INT = re.compile(r"[+-]?[0-9]+")
_PLAIN = (str, Path, float, int, bool)
_installed = False


def _leaf(annotation: Any, info: Any) -> bool:
    """True if typer would convert ``annotation`` without options that need its own path."""
    if annotation not in _PLAIN or info.parser is not None:
        return False
    if annotation in (float, int) and (info.min is not None or info.max is not None or info.clamp):
        return False
    if annotation is Path and (info.path_type is not None or info.resolve_path or info.allow_dash):
        return False
    return True


def _convert(value: Any, annotation: Any, info: Any, param: Any, ctx: Any, coerce_path: Any) -> Any:
    """The converted value, or raise ``LookupError`` to hand it to typer's own path."""
    if annotation is bool:
        if isinstance(value, bool):  # a flag; a string (e.g. from an environment variable) goes to typer
            return value
        raise LookupError
    if not isinstance(value, str):
        if annotation is Path and isinstance(value, Path):
            return coerce_path(value, info, path_type=Path, param=param, ctx=ctx)
        raise LookupError
    if annotation is str:
        return value
    if annotation is Path:
        if not value:
            raise LookupError
        # typer's own checks (exists, file_okay, dir_okay, ...) on the Path, which is what
        # its pydantic adapter would have made of the string.
        return coerce_path(Path(value), info, path_type=Path, param=param, ctx=ctx)
    if annotation is float and _FLOAT.fullmatch(value):
        v = float(value)
        if math.isfinite(v):
            return v
    if annotation is int and _INT.fullmatch(value) and len(value) < 19:
        return int(value)
    raise LookupError


def install() -> None:
    """Convert plain option values without pydantic in this process (idempotent; see the module docstring)."""
    global _installed
    if _installed:
        return
    try:
        from typer import _coercion, core
        from typer._param_types import coerce_cli_path
    except ImportError:
        return
    base = getattr(_coercion, "RuntimeParam", None)
    original = getattr(core, "build_runtime_param", None)
    if base is None or original is None or not hasattr(base, "_coerce_value"):
        return

    class PlainRuntimeParam(base):  # type: ignore[misc, valid-type]
        """Direct conversion of plain values; typer's own runtime parameter for the rest."""

        def __init__(self, descriptor: Any, leaf: Any, container: Any) -> None:
            super().__init__(parameter_info=descriptor.parameter_info, annotation=descriptor.annotation)
            object.__setattr__(self, "_descriptor", descriptor)
            object.__setattr__(self, "_leaf", leaf)
            object.__setattr__(self, "_container", container)
            object.__setattr__(self, "_fallback", None)

        def _typer(self) -> Any:
            if self._fallback is None:
                object.__setattr__(self, "_fallback", original(self._descriptor))
            return self._fallback

        def _coerce_value(self, value: Any, param: Any, ctx: Any) -> Any:
            info = self.parameter_info
            try:
                if self._container is None:
                    return _convert(value, self._leaf, info, param, ctx, coerce_cli_path)
                if not isinstance(value, (list, tuple)):
                    raise LookupError
                return self._container(_convert(v, self._leaf, info, param, ctx, coerce_cli_path) for v in value)
            except LookupError:
                return self._typer()._coerce_value(value, param=param, ctx=ctx)

    def build_runtime_param(descriptor: Any) -> Any:
        annotation, info = descriptor.annotation, descriptor.parameter_info
        if descriptor.file_annotation is None:
            if get_origin(annotation) is list and len(get_args(annotation)) == 1 and _leaf(get_args(annotation)[0], info):
                return PlainRuntimeParam(descriptor, get_args(annotation)[0], list)
            if _leaf(annotation, info):
                return PlainRuntimeParam(descriptor, annotation, None)
        return original(descriptor)

    core.build_runtime_param = build_runtime_param
    _installed = True
