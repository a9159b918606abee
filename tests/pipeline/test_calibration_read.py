"""``Pipeline.calibrate`` reads a static trial only up to its window's end (heading method ``none``), with the same result.

The calibration from the trial's path (read up to the window's end, ``read_trial(until_s=...)``)
must be the one from the whole take passed as a recording (never cut), in every number of
the saved artifact; under a heading method that runs over the take, nothing is cut.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ergocap.errors import InputError
from ergocap.pipeline import Pipeline

REPO = Path(__file__).resolve().parents[2]
MT = REPO / "tests/fixtures/opensense_walking/xsens_mt_export"
SUIT = REPO / "examples/opensense_walking/suit.toml"


def _saved(cal, path: Path) -> dict:
    cal.save(path)
    d = json.loads(path.read_text())
    d.pop("created")
    return d


@pytest.mark.parametrize("window", [(0.0, 0.5), (0.2, 0.6)])
def test_static_window_read_up_to_its_end(tmp_path, window, monkeypatch):
    seen = []
    p = Pipeline.from_files(SUIT)
    read = p.read
    monkeypatch.setattr(p, "read", lambda path, until_s=None: seen.append(until_s) or read(path, until_s=until_s))
    from_path = p.calibrate({"npose": (MT, window)})
    assert seen == [window[1]]
    q = Pipeline.from_files(SUIT)
    whole = q.calibrate({"npose": (q.read(MT), window)})  # a recording: used as it is, whole
    assert _saved(from_path, tmp_path / "a.json") == _saved(whole, tmp_path / "b.json")


def test_heading_methods_over_the_take_read_it_whole(monkeypatch):
    seen = []
    p = Pipeline.from_files(SUIT)
    read = p.read
    monkeypatch.setattr(p, "read", lambda path, until_s=None: seen.append(until_s) or read(path, until_s=until_s))
    with pytest.raises(InputError, match="needs the raw gyr, mag"):  # the excerpt has no raw gyr/mag: read, then refused
        p.calibrate({"npose": (MT, (0.0, 0.5))}, heading="vqf9d")
    assert seen == [None]
