"""Words for the live figures: what the dashboard, the warnings and ``/api/model`` call them.

Every key the live stages write (joint angles, per-frame and running scores) has a
label a person reads (``"OCRA index (running), right arm"``, not ``ocra_index:right``) and a unit
that says how to print it. :func:`label` and :func:`unit` work on any key, known or not
(an unknown one is spelled out in words, never shown raw).
"""

from __future__ import annotations

import re
from typing import Iterable

__all__ = ["label", "unit", "labels_for"]

_SIDE = r"(?P<side>right|left)"
_METHOD_HIGH = {"rula": 5, "reba": 8}

#: (pattern, label template, unit) of the score keys of the live stages, in display order.
_SCORES: tuple[tuple[str, str, str], ...] = (
    (rf"ocra_index:{_SIDE}", "OCRA index (running), {side} arm", "index"),
    (rf"ocra_band:{_SIDE}", "OCRA band, {side} arm", "band"),
    (rf"ocra_pom:{_SIDE}", "Posture multiplier, {side} arm", "multiplier"),
    (rf"ocra_fom:{_SIDE}", "Force multiplier, {side} arm", "multiplier"),
    (rf"ocra_mvc_mean:{_SIDE}", "Mean force level, {side} arm", "% of limit"),
    (rf"ocra_frequency:{_SIDE}", "Technical actions, {side} arm", "per min"),
    (rf"mvc_pct:{_SIDE}", "Force level now, {side} arm", "% of limit"),
    (rf"torque_share:{_SIDE}_(?P<joint>\w+)", "Torque, {side} {joint}", "share of limit"),
    (r"region:(?P<region>\w+)", "{Region}", "light"),
    (r"cycle_period_s", "Work cycle (detected)", "s"),
    (r"(?P<m>rula|reba)", "{M} score now (worse arm)", "score"),
    (rf"(?P<m>rula|reba):{_SIDE}", "{M} score now, {side} arm", "score"),
    (r"(?P<m>rula|reba)_max", "{M} highest so far", "score"),
    (r"(?P<m>rula|reba)_mean", "{M} mean so far", "score"),
    (r"(?P<m>rula|reba)_high_share", "{M} {high} or more, share of time", "share"),
    (r"(?P<m>rula|reba)_uncovered_s", "{M} not scored (gaps)", "s"),
)
_COMPILED = tuple((re.compile(p + "$"), t, u) for p, t, u in _SCORES)

def _words(key: str) -> str:
    s = re.sub(r"[_:]+", " ", key).strip()
    return s[:1].upper() + s[1:]


def _fill(template: str, m: re.Match) -> str:
    g = {k: v for k, v in m.groupdict().items() if v is not None}
    vals: dict[str, str] = {}
    if "side" in g:
        vals["side"], vals["Side"] = g["side"], g["side"].capitalize()
    if "joint" in g:
        vals["joint"] = g["joint"].replace("_", " ")
    if "region" in g:
        r = g["region"].replace("_", " ")
        vals["Region"] = r[:1].upper() + r[1:]
    if "m" in g:
        vals["M"] = g["m"].upper()
        vals["high"] = str(_METHOD_HIGH[g["m"]])
    return template.format(**vals)


def label(key: str) -> str:
    """Words for a live key: a score key, an angle name (``right_shoulder_flexion``) or anything else."""
    for rx, tmpl, _ in _COMPILED:
        m = rx.match(key)
        if m:
            return _fill(tmpl, m)
    return _words(key.removesuffix("_deg"))


def unit(key: str) -> str:
    """How the value of a key reads: ``index``, ``multiplier``, ``share``, ``% of limit``, ``s``, ``°``, …"""
    for rx, _, u in _COMPILED:
        if rx.match(key):
            return u
    return "°" if re.match(r"^(right_|left_)?[a-z]+_[a-z]+$", key) else ""


def labels_for(keys: Iterable[str]) -> dict[str, dict[str, str]]:
    """``{key: {"label": …, "unit": …}}`` for the dashboard."""
    return {k: {"label": label(k), "unit": unit(k)} for k in keys}
