"""The heading stage in a session: calibration recordings first, then every later recording.

A calibration session fits each sensor's magnetometer offsets on all its recordings
(:func:`~ergocap.heading.prior.fit_magnetometer_prior`) and corrects them with that
prior; the prior is kept with the body calibration and every later recording of the
session starts from it (:func:`apply_heading`).

A sensor that never gets trustworthy evidence in a functional calibration recording is
passed through in its own frame there (flagged, with a warning): its functional axis comes
from the motion relative to a still proximal segment, which does not depend on the
heading. Sensors that do get evidence keep the ``"gap"`` start (NaN until the first
trusted estimate), so that no recording mixes orientations of two frames for one sensor,
and a static pose is in the common frame or not used at all.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Sequence

import numpy as np

from ..io.recording import Recording
from .config import HeadingConfig, config_of
from .estimator import _segments_of, estimate_headings, estimate_headings_offline
from .prior import MagnetometerPrior, fit_magnetometer_prior
from .report import HeadingFlag, HeadingReport

__all__ = ["apply_heading", "headings_for_calibration"]


def apply_heading(
    recording: Recording,
    suit: Any,
    prior: MagnetometerPrior | None = None,
    config: HeadingConfig | None = None,
    constraints: Any = None,
    offline: bool = False,
) -> tuple[Recording, HeadingReport]:
    """Correct one recording with the suit's heading configuration (``method = "none"``: unchanged).

    ``offline`` selects :func:`~ergocap.heading.estimator.estimate_headings_offline`
    (constant offsets from the whole recording; no constraints) instead of the online
    estimator. Returns the recording in the common frame (``source["ecs"]`` the frame
    tag, ``source["heading"]`` the report) and the report.
    """
    cfg = config if config is not None else config_of(suit)
    if cfg.method == "none":
        return recording, HeadingReport("none", str(recording.source.get("ecs", "")))
    res = _estimate(recording, suit, cfg, prior, constraints, offline)
    return res.recording, res.report


def _estimate(recording, suit, cfg, prior, constraints, offline):
    if offline:
        return estimate_headings_offline(recording, suit, cfg, prior)
    return estimate_headings(recording, suit, cfg, prior, constraints)


def headings_for_calibration(
    suit: Any,
    static: Sequence[Recording],
    functional: Sequence[Recording],
    extra: Sequence[Recording] = (),
    config: HeadingConfig | None = None,
    offline: bool = False,
) -> tuple[list[Recording], list[Recording], MagnetometerPrior | None, list[str]]:
    """Fit the session prior on every recording given and correct the calibration recordings.

    Parameters
    ----------
    suit : Suit
    static, functional : sequence of Recording
        Whole recordings (cut the static windows afterwards: the estimate is causal, so a
        window of the corrected recording is what the live stage would have given).
    extra : sequence of Recording
        Further recordings of the session that only feed the magnetometer prior (e.g.
        shoulder movements that turn the upper-arm sensor, which the elbow and wrist
        movements do not).
    config : HeadingConfig, optional
        The suit's by default.
    offline : bool
        Use the whole-recording variant (see :func:`apply_heading`).

    Returns
    -------
    static, functional : list of Recording
        Corrected, in the given order.
    prior : MagnetometerPrior or None
        ``None`` when the configuration uses no magnetometer.
    notes : list of str
        Warnings for the user: recordings left out of the prior, spans without
        trustworthy heading evidence.
    """
    cfg = config if config is not None else config_of(suit)
    if cfg.method == "none":
        return list(static), list(functional), None, []
    ref = cfg.reference or suit.vcs_segment
    prior = None
    notes: list[str] = []
    if cfg.uses_magnetometer:
        pool = [*static, *functional, *extra]
        prior = fit_magnetometer_prior(pool, [_segments_of(r, suit) for r in pool], cfg, reference=ref)
        notes += [f"heading prior: left out {e}" for e in prior.excluded]
        for seg, sp in prior.sensors.items():
            if sp.excitation_s < cfg.hard_iron_prior_weight_s:
                notes.append(f"heading prior: the {seg} sensor hardly turned in these recordings ({sp.excitation_s:.1f} s "
                             "of rotation-equivalent data); its magnetometer offset stays near zero (add a recording that "
                             "turns it, e.g. arm movements, with --heading-trial)")
    out_static, out_func = [], []
    for rec in static:
        r, rep = apply_heading(rec, suit, prior, cfg, offline=offline)
        out_static.append(r)
        notes += [f"{rec.source.get('path', 'recording')}: {w}" for w in rep.warnings]
    for rec in functional:
        res = _estimate(rec, suit, cfg, prior, None, offline)
        r = res.recording
        never = np.all((res.flags & HeadingFlag.NO_EVIDENCE) != 0, axis=0)
        if never.any():
            q = r.quat.copy()
            q[:, never] = rec.quat[:, never]
            r = replace(r, quat=q)
        out_func.append(r)
        where = rec.source.get("path", "recording")
        for w in res.report.warnings:
            own = never[_col(r, w.sensor, suit)]
            notes.append(f"{where}: {w}" + ("; its own frame is used for the functional axis" if own else ""))
    return out_static, out_func, prior, notes


def _col(rec: Recording, name: str, suit: Any) -> int:
    """Column of a segment name (or ``"column j"``) in a recording."""
    if name.startswith("column "):
        return int(name.split()[1])
    return suit.match(rec)[name]
