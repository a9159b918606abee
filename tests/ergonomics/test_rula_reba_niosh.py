"""RULA, REBA (tables, regression cells, per-frame scoring) and the NIOSH lifting equation."""

import json
import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from ergocap.cli.main import app
from ergocap.ergonomics.niosh import LiftingTask, lifting_index
from ergocap.ergonomics.reba import RebaConfig, reba_scores
from ergocap.ergonomics.rula import rula_scores
from ergocap.ergonomics.rula_reba_tables import REBA_A, REBA_B, REBA_C, RULA_A, RULA_B, RULA_C

REF = Path(__file__).resolve().parents[2] / ".." / "shared" / "reference"


def _md_rows(text: str, heading: str) -> list[list[int]]:
    sec = text.split(heading, 1)[1].split("\n### ", 1)[0].split("\n## ", 1)[0]
    rows = []
    for line in sec.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and cells and cells[0].isdigit():
            rows.append([int(re.sub(r"\D", "", c)) for c in cells])
    return rows


def test_tables_match_the_markdown_reference():
    md = REF / "ergonomics_tables.md"
    if not md.exists():
        pytest.skip("shared/reference not present")
    text = md.read_text()
    for r in _md_rows(text, "### 2.2 RULA Table A"):
        assert list(RULA_A[r[0] - 1, r[1] - 1].ravel()) == r[2:]
    for r in _md_rows(text, "### 2.3 RULA Table B"):
        assert list(RULA_B[r[0] - 1].ravel()) == r[1:]
    for r in _md_rows(text, "### 2.4 RULA Table C"):
        assert list(RULA_C[r[0] - 1]) == r[1:]
    for r in _md_rows(text, "### 3.2 REBA Table A"):
        assert list(REBA_A[r[0] - 1, r[1] - 1]) == r[2:]
    for r in _md_rows(text, "### 3.3 REBA Table B"):
        assert list(REBA_B[r[0] - 1].ravel()) == r[1:]
    for r in _md_rows(text, "### 3.4 REBA Table C"):
        assert list(REBA_C[r[0] - 1]) == r[1:]


def test_regression_cells():
    """Cells that public copies get wrong (ergonomics_tables.md §3)."""
    assert REBA_A[0, 3, 3] == 7 and REBA_A[0, 4, 3] == 8  # neck 1, legs 4, trunk 4/5 (swapped in ergo_prediction)
    assert REBA_C[10, 3] == 11                            # A = 11, B = 4 (12 in ergo_prediction)
    assert RULA_C[7, 6] == 7 and RULA_A[5, 2, 3, 1] == 9


def test_reba1_walking_is_bilateral():
    """§7 REBA-1: neck 10°, trunk 20° flexion, walking, knee 50° → Table A = 3 (rs9000's doctest says 4)."""
    names = ["neck_flexion", "trunk_flexion", "right_knee_flexion", "left_knee_flexion"]
    r = reba_scores(np.radians([[10.0, 20.0, 50.0, 20.0]]), names)
    assert (r.neck[0], r.trunk[0], r.legs[0], r.table_a[0]) == (1, 2, 2, 3)
    assert reba_scores(np.radians([[10.0, 20.0, 50.0, 20.0]]), names, RebaConfig(unilateral=True)).legs[0] == 3


def test_rula_known_postures():
    names = ["right_shoulder_flexion", "right_shoulder_abduction", "right_elbow_flexion", "right_elbow_pronation",
             "right_wrist_flexion", "right_wrist_deviation", "neck_flexion", "trunk_flexion"]
    # arm along the body, elbow at 80°, wrist neutral, upright: A = Table A(1,1,1,1) = 1, B = 1 → grand 1
    a = np.radians([[0, 0, 80, 0, 0, 0, 0, 0],
                    # arm raised 100° and abducted, elbow straight, wrist flexed 30° and deviated, neck 25°, trunk 30°
                    [100, 30, 0, 70, 30, 15, 25, 30]])
    r = rula_scores(a, names)
    assert (r.upper_arm[0], r.lower_arm[0], r.wrist[0], r.wrist_twist[0], r.score[0]) == (1, 1, 1, 1, 1)
    assert (r.upper_arm[1], r.lower_arm[1], r.wrist[1], r.wrist_twist[1]) == (5, 2, 4, 2)
    assert r.score_a[1] == RULA_A[4, 1, 3, 1] and (r.neck[1], r.trunk[1]) == (3, 3)
    assert r.score[1] == RULA_C[r.score_a[1] - 1, r.score_b[1] - 1]
    assert not r.assumed or set(r.assumed) <= {"neck_rotation", "neck_lateral_bending", "trunk_rotation",
                                               "trunk_lateral_bending"}


def test_gaps_withhold_the_score_and_one_frame_scores_as_in_the_batch():
    names = ["right_shoulder_flexion", "right_elbow_flexion", "right_wrist_flexion"]
    rng = np.random.default_rng(2)
    a = np.radians(rng.uniform(-40, 120, size=(300, 3)))
    a[10, 1] = np.nan
    r, e = rula_scores(a, names), reba_scores(a, names)
    assert not r.valid[10] and r.score[10] == 0 and e.score[10] == 0
    assert r.summary()["gap_share"] == pytest.approx(1 / 300)
    # Frame by frame (what a live tick of one frame runs) = the whole take at once.
    assert [int(rula_scores(f[None], names).score[0]) for f in a[:50]] == list(r.score[:50])
    assert [int(reba_scores(f[None], names).score[0]) for f in a[:50]] == list(e.score[:50])


def test_niosh1():
    """§7 NIOSH-1: formula RWL = 23 × 1 × 1 × 1 × 0.712 × 0.13 × 1 = 2.13 kg."""
    r = lifting_index(LiftingTask(load_kg=5, horizontal_cm=20, vertical_cm=75, travel_cm=20, asymmetry_deg=90,
                                  frequency_per_min=10, duration="long", coupling="fair"))
    assert r["rwl_kg"] == pytest.approx(2.12888, abs=1e-5)
    assert (r["am"], r["fm"], r["cm"]) == (pytest.approx(0.712), 0.13, 1.0)
    assert r["lifting_index"] == pytest.approx(5 / 2.12888)


def test_niosh_cli_and_bad_input(tmp_path):
    p = tmp_path / "l.toml"
    p.write_text('[[lifts]]\nload_kg = 10\nhorizontal_cm = 40\nvertical_cm = 30\ntravel_cm = 60\n'
                 'asymmetry_deg = 0\nfrequency_per_min = 1\nduration = "moderate"\ncoupling = "good"\n')
    r = CliRunner().invoke(app, ["niosh", str(p), "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)[0]
    assert d["hm"] == pytest.approx(0.625) and d["vm"] == pytest.approx(0.865) and d["fm"] == 0.88
    p.write_text(p.read_text().replace("load_kg = 10", "load_kg = -1"))
    r = CliRunner().invoke(app, ["niosh", str(p)])
    assert r.exit_code == 3 and "load_kg" in r.output  # ConfigError: a lifts file is configuration
    p.write_text(p.read_text().replace("load_kg = -1", "load_kg = 10").replace("horizontal_cm = 40", "horizontal_cm = 0"))
    r = CliRunner().invoke(app, ["niosh", str(p)])
    assert r.exit_code == 3 and "horizontal_cm: must be > 0" in r.output  # the issue: H = 0 was accepted
