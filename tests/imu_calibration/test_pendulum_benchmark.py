"""benchmarks/pendulum_sensitivity.py: the doc update appends or replaces only its own section."""

import importlib.util
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"


def _load():
    sys.path.insert(0, str(BENCH))
    spec = importlib.util.spec_from_file_location("pendulum_sensitivity", BENCH / "pendulum_sensitivity.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_update_doc_keeps_other_sections(tmp_path):
    b = _load()
    doc = tmp_path / "validation.md"
    doc.write_text("# Validation\n\n## Other\n\ntheirs\n")
    b.update_doc(doc, b.SECTION + "\n\nfirst\n")
    b.update_doc(doc, b.SECTION + "\n\nsecond\n")
    text = doc.read_text()
    assert "## Other\n\ntheirs" in text and text.count(b.SECTION) == 1
    assert "second" in text and "first" not in text
