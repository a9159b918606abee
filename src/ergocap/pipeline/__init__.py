"""The one pipeline every entry point shares (CLI, live service, Python API): :class:`Pipeline`."""

from .pipeline import DEFAULT_HEIGHT_M, DEFAULT_MASS_KG, Pipeline

__all__ = ["Pipeline", "DEFAULT_HEIGHT_M", "DEFAULT_MASS_KG"]
