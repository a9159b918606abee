"""The running OCRA index live: posture, force, frequency, the task's other multipliers,
warnings on bands with the shipped default rules (the README's live demo), and band
rules' semantics (raise, change of band, clear, one episode)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from ergocap.ergonomics.task import task_from_dict
from ergocap.live.alerts import DEFAULT_RULES, AlertEngine, rules_from_dicts
from ergocap.pipeline import Pipeline
from ergocap.service.offline import run_offline

EX = Path(__file__).resolve().parents[2] / "examples" / "upperlimb_imu_optical"
T = EX / "trials"


@pytest.fixture(scope="module")
def drinking():
    p = Pipeline.from_files(EX / "suit.toml", task=EX / "drinking_task.toml")
    p.calibrate({"npose": (T / "01_N_cali", (0.0, 1.0))},
                {"elbow_flexion": T / "02_eFlexCali", "elbow_pronation": T / "03_eProCali",
                 "wrist_flexion": T / "04_wFlexCali", "wrist_deviation": T / "05_wDevCali"})
    rec = p.read(T / "18_drinking")
    return p, rec, run_offline(p, rec)


def test_the_running_index_is_the_batch_index_at_the_end(drinking):
    p, rec, run = drinking
    batch = p.assess(rec).ocra["right"]
    w = run.worker
    assert w.scores_running["ocra_index:right"] == pytest.approx(batch.ocra_index, abs=1e-9)
    assert w.scores_running["ocra_band:right"] == 2.0 and batch.risk_band == "red"
    idx = w.ocra["index"]["right"]
    assert idx["multipliers"] == pytest.approx(batch.multipliers, abs=1e-12)
    # the work cycle detected live (the last window, decimated) is the batch one
    assert w.scores_running["cycle_period_s"] == pytest.approx(4.8, abs=0.2)
    # body-region lights: the elbow's movements (91 % of the time) are red, the unmeasured left arm is not green
    assert w.scores_running["region:right_elbow"] == 2.0
    assert w.ocra["regions"]["left_elbow"]["light"] == "not measured"
    assert np.isnan(w.scores_running["region:trunk"])


def test_the_readme_demo_warns_with_the_default_rules(drinking):
    """The drinking trial, which batch assess rates red, raises warnings with DEFAULT_RULES
    (no rules file): the running index's red band and the elbow's red light."""
    _, _, run = drinking
    raised = {a.rule: a for a in run.service.alerts.recent if a.state == "raised"}
    assert "right_ocra_index" in raised and raised["right_ocra_index"].severity == "danger"
    assert "red band" in raised["right_ocra_index"].message and "ocra_index" not in raised["right_ocra_index"].message
    assert raised["right_elbow_posture"].band == "red"
    # judged only after min_time_s of running figures (not on the first second's shares)
    assert raised["right_ocra_index"].sample_time_s >= 20.0
    # one episode per warning, ids unique
    ids = [a.id for a in run.service.alerts.recent]
    assert len(ids) == len(set(ids))


def test_a_measured_cycle_time_sets_the_frequency(drinking):
    p, rec, _ = drinking
    d = tomllib.loads((EX / "drinking_task.toml").read_text())
    d["tasks"][0]["cycle_time_s"] = "measured"
    task = task_from_dict(d, "measured.toml")
    from dataclasses import replace

    q = replace(p, task=task)
    a = q.assess(rec)
    r = a.ocra["right"]
    assert r.multipliers["frequency_per_min"] == pytest.approx(6 * 60 / a.cycles["period_s"])
    assert a.cycles["measured"] and any("cycle time measured" in n for n in a.notes)
    run = run_offline(q, rec)
    assert run.worker.scores_running["ocra_index:right"] == pytest.approx(r.ocra_index, rel=0.05)
    assert run.assessment().ocra["right"].ocra_index == pytest.approx(r.ocra_index, abs=1e-9)


class _W:
    def __init__(self):
        self.name, self.rate_hz, self.scores_running = "w", 10.0, {}
        self.model = type("M", (), {"angle_names": ("right_elbow_flexion",)})()


class _F:
    def __init__(self, t, **scores):
        self.sample_time_s, self.late, self.angles_rad, self.scores = t, False, np.zeros(1), scores


def test_band_rules_raise_change_band_and_clear_in_one_episode():
    (rule,) = rules_from_dicts([{"id": "idx", "kind": "band", "score": "ocra_index:right", "bands": [2.2, 3.5],
                                 "names": ["yellow", "red"], "min_time_s": 1.0, "for_s": 0.2}])
    eng = AlertEngine([rule])
    w = _W()
    vals = [1.0] * 5 + [3.0] * 10 + [5.0] * 10 + [1.0] * 10
    got = []
    for i, v in enumerate(vals):
        w.scores_running["ocra_index:right"] = v
        got += eng.evaluate(w, [_F(i / 10)])
    assert [(a.state, a.band, a.severity) for a in got] == [("raised", "yellow", "warning"), ("raised", "red", "danger"),
                                                           ("cleared", "", "warning")]
    assert len({a.episode for a in got}) == 1 and got[0].episode == got[0].id
    assert got[0].sample_time_s >= 1.0  # min_time_s of figures first
    assert got[0].label == "OCRA index (running), right arm"
    assert eng.active() == []


def test_default_rules_speak_words():
    for r in DEFAULT_RULES:
        text = r.describe(8.4, 2) if r.kind == "band" else r.describe()
        assert ":" not in r.target or r.target not in text, text
        assert "_" not in text, text


@pytest.mark.parametrize("bands, match", [([], "list of increasing numbers"), ([3, 1], "increasing"),
                                          ("x", "list of"), ([1, 2, 3], "one name and one severity per band")])
def test_band_rule_errors_name_the_rule(bands, match):
    with pytest.raises(ValueError, match=match) as e:
        rules_from_dicts([{"id": "b", "kind": "band", "score": "ocra_index:right", "bands": bands,
                           "names": ["yellow", "red"]}])
    assert str(e.value).count("rule[0] (b)") == 1
