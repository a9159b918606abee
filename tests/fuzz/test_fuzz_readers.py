"""The bounded fuzz run of CI: every reader and live decoder, a few hundred mutated cases each.

The same cases as the long run (``benchmarks/fuzz_readers.py``, figures in
``docs/reliability.md``), its first ``ERGOCAP_FUZZ_CASES`` (default 250) per target, in
two worker processes under a memory limit. Floor: no unexpected exception type, no
crash, no hang, no garbage accepted, every error naming its file. A failure lists the
case numbers; ``python -m tests.fuzz.engine TARGET CASE`` writes a case out.
"""

from __future__ import annotations

import json
import os

import pytest

from .engine import DEFECTS, interleave, run_cases
from .targets import TARGETS

CASES = int(os.environ.get("ERGOCAP_FUZZ_CASES", "250"))


@pytest.fixture(scope="module")
def results():
    return run_cases(interleave(list(TARGETS), range(CASES)), jobs=2, timeout_s=30.0)


@pytest.mark.parametrize("target", list(TARGETS))
def test_no_defect(results, target):
    st = results[target]
    assert st.cases == CASES
    bad = {k: st.outcomes[k] for k in DEFECTS if st.outcomes[k]}
    assert not bad and not st.outcomes.get("harness"), json.dumps(
        {"defects": bad, "unexpected_types": st.unexpected_types, "harness": st.outcomes.get("harness", 0),
         "examples": [{k: d.get(k) for k in ("case", "outcome", "type", "message", "where", "mutators")}
                      for d in st.defects[:5]]}, indent=1, default=str)
    # The cases exercise both sides: some inputs are refused, some still read.
    if target not in ("mvn_datagrams_to_engine", "motion_sdk_to_engine"):
        assert st.outcomes["clean"] > 0, st.outcomes
