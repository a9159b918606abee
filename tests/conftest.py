"""Shared test helpers."""

from pathlib import Path

import pytest

#: ``../shared/data`` next to the repository root: real recordings, not in the repo.
SHARED_DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"


def shared_data_dir() -> Path:
    """Path of ``../shared/data``, or skip the calling test when it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"../shared/data not found: {SHARED_DATA.resolve()} (real data lives next to the repo)")
    return SHARED_DATA.resolve()


@pytest.fixture
def shared_data() -> Path:
    """``../shared/data`` as a fixture; skips the test when it is absent."""
    return shared_data_dir()


def pytest_collection_modifyitems(items):
    """Mark tests that use ``shared_data`` so ``-m "not shared_data"`` deselects them."""
    for item in items:
        if "shared_data" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.shared_data)
