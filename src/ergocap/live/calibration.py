"""Live calibration: record pose and movement windows from the stream, then the batch calibration.

The windows are the frames' orientations **after** the worker's heading stream (the
suit's heading method), so the calibration is computed in the frame that the worker's
later frames are in, and records it (:class:`ergocap.calibration.CalibrationDomain`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Sequence

import numpy as np

from ..body.model import SEGMENTS
from ..calibration.artifact import BodyCalibration
from ..errors import CalibrationError, UsageError
from ..io.jsonable import finite_or_none
from ..io.recording import Recording
from ..io.suit import Suit
from .frames import FrameResult

__all__ = ["CalibrationStep", "CalibrationSession", "default_calibration_steps", "calibration_steps", "calibration_quality"]


@dataclass
class CalibrationStep:
    """One step of a live calibration.

    Attributes
    ----------
    name : str
        A static pose (``npose``, ``tpose``, ``cpose``) or a movement of
        :data:`ergocap.calibration.MOVEMENTS`.
    kind : {"static", "functional"}
    duration_s : float
        Suggested capture length (the dashboard counts it down).
    instructions : str
    """

    name: str
    kind: str
    duration_s: float
    instructions: str


_INSTRUCTIONS = {
    "npose": "Stand upright, arms hanging along the body, palms facing the thighs, thumbs forward. Hold still.",
    "tpose": "Stand upright, arms stretched out sideways at shoulder height, palms down. Hold still.",
    "cpose": "Stand upright, arms forward, palms pressed together in front of the chest. Hold still.",
    "elbow_flexion": "Arms along the body, thumbs forward: bend and straighten the elbows fully, about once a second.",
    "elbow_pronation": "Elbows bent at 90°: turn the palms up and down, about once a second.",
    "wrist_flexion": "Forearms still: bend the wrists so the palms move towards and away from the forearm.",
    "wrist_deviation": "Forearms still, palms down: tilt the hands side to side (thumb side, little-finger side).",
    "knee_flexion": "Holding on to something, swing each lower leg: bend and straighten the knee.",
    "ankle_flexion": "Seated, feet free: point the toes up and down.",
    "ankle_inversion": "Seated, feet free: turn the soles inwards and outwards.",
}


def default_calibration_steps(suit: Suit) -> list[CalibrationStep]:
    """N-pose, then the movements the suit needs (its heading movement) and can use (elbow).

    The heading movement named by ``vcs.heading`` is mandatory for :func:`calibrate`;
    elbow flexion is added when the suit has a forearm, as the usual first functional axis.
    """
    from ..calibration import MOVEMENTS

    kinds = {SEGMENTS[s].kind for s in suit.segments}
    steps = [CalibrationStep("npose", "static", 3.0, _INSTRUCTIONS["npose"])]
    names: list[str] = []
    if suit.vcs_heading:
        names.append(suit.vcs_heading)
    if "forearm" in kinds and "elbow_flexion" not in names:
        names.append("elbow_flexion")
    for n in names:
        if MOVEMENTS[n].segment_kind in kinds:
            steps.append(CalibrationStep(n, "functional", 10.0, _INSTRUCTIONS.get(n, n)))
    return steps


def calibration_steps(suit: Suit, names: Sequence[str] | None = None) -> list[CalibrationStep]:
    """The steps of a live calibration: the default ones, or those named (poses and movements).

    Raises
    ------
    UsageError
        A name that is neither a pose nor a movement.
    """
    from ..calibration import MOVEMENTS, POSES

    default = default_calibration_steps(suit)
    if not names:
        return default
    by = {s.name: s for s in default}
    steps = []
    for n in names:
        if n in by:
            steps.append(by[n])
        elif n in POSES:
            steps.append(CalibrationStep(n, "static", 3.0, _INSTRUCTIONS[n]))
        elif n in MOVEMENTS:
            steps.append(CalibrationStep(n, "functional", 10.0, _INSTRUCTIONS.get(n, n)))
        else:
            raise UsageError(f"unknown calibration step {n!r}: poses {list(POSES)}, movements {list(MOVEMENTS)}")
    return steps


class CalibrationSession:
    """A live calibration of one worker: windows captured from the stream, then :func:`calibrate`.

    Parameters
    ----------
    pipeline : ergocap.live.LivePipeline
    worker : str
    steps : sequence of CalibrationStep, optional
        Default :func:`default_calibration_steps`.
    """

    def __init__(self, pipeline: Any, worker: str, steps: Sequence[CalibrationStep] | None = None) -> None:
        self.pipeline = pipeline
        self.worker = worker
        self.steps = list(steps) if steps is not None else default_calibration_steps(pipeline.suit)
        self.windows: dict[str, list[FrameResult]] = {}
        self.current: str | None = None
        self.result: BodyCalibration | None = None
        self.error: str | None = None

    def step(self, name: str) -> CalibrationStep:
        """The step called ``name``."""
        for s in self.steps:
            if s.name == name:
                return s
        raise UsageError(f"calibration step {name!r} is not one of {[s.name for s in self.steps]}")

    def start_capture(self, name: str) -> None:
        """Start recording the frames of a step (replacing an earlier take of it)."""
        self.step(name)
        w = self.pipeline.worker(self.worker)
        self.current = name
        w.capture = []

    def stop_capture(self) -> int:
        """Stop recording; returns the number of frames kept for the step."""
        w = self.pipeline.worker(self.worker)
        frames = w.capture or []
        w.capture = None
        if self.current is None:
            raise UsageError("no calibration step is being captured")
        self.windows[self.current] = frames
        self.current = None
        return len(frames)

    def _recording(self, name: str) -> Recording:
        frames = self.windows.get(name) or []
        if len(frames) < 3:
            raise CalibrationError(f"calibration step {name!r}: {len(frames)} frames captured; record the step again")
        frames = sorted(frames, key=lambda f: f.counter)
        t, q, last = [], [], None
        for f in frames:
            if last is not None and f.sample_time_s <= last:
                continue  # a Recording needs strictly increasing times
            last = f.sample_time_s
            t.append(f.sample_time_s)
            q.append(f.q_ECS if f.q_ECS is not None else f.q_in)
        w = self.pipeline.worker(self.worker)
        rate = w.rate_hz or self.pipeline.config.rate_hz or 100.0
        # In the worker's heading frame already: the calibration's treatment is done.
        return Recording(np.asarray(t) - t[0], self.pipeline.segments, np.stack(q), float(rate),
                         source={"path": f"live:{self.worker}:{name}", "window_offset_s": 0.0}, earth=frames[-1].earth)

    def compute(self) -> BodyCalibration:
        """Run :func:`ergocap.calibration.calibrate` on the captured windows (not installed yet).

        Raises
        ------
        UsageError, CalibrationError
            A step is missing or its data cannot calibrate (the message says which).
        """
        from ..calibration import calibrate

        missing = [s.name for s in self.steps if s.name not in self.windows]
        if missing:
            raise UsageError(f"calibration steps not captured yet: {missing}")
        live_suit = replace(self.pipeline.suit, segments={s: s for s in self.pipeline.segments})
        statics = {s.name: self._recording(s.name) for s in self.steps if s.kind == "static"}
        funcs = {s.name: self._recording(s.name) for s in self.steps if s.kind == "functional"}
        spec = self.pipeline.worker(self.worker).heading_spec
        cal = calibrate(live_suit, statics, funcs, body=self.pipeline.body, heading=spec)
        self.result = cal
        return cal

    def install(self) -> None:
        """Use the computed calibration for this worker from the next frame on."""
        if self.result is None:
            raise UsageError("no calibration computed yet")
        self.pipeline.set_calibration(self.worker, self.result)

    def status(self) -> dict[str, Any]:
        """JSON-ready progress and, once computed, the quality figures."""
        return {
            "worker": self.worker,
            "steps": [{"name": s.name, "kind": s.kind, "duration_s": s.duration_s, "instructions": s.instructions,
                       "frames": len(self.windows.get(s.name, []))} for s in self.steps],
            "capturing": self.current,
            "done": self.result is not None,
            "error": self.error,
            "quality": calibration_quality(self.result) if self.result is not None else None,
        }


def calibration_quality(cal: BodyCalibration) -> dict[str, Any]:
    """The quality figures of a calibration, flattened for display (as ``calibrate-body`` prints)."""
    segs = {}
    for seg, sc in cal.segments.items():
        q = sc.quality
        st = q.get("static", q)
        segs[seg] = {
            "method": sc.method,
            "static_spread_deg": finite_or_none(st.get("spread_deg", float("nan"))),
            "planarity": {k: finite_or_none(v["planarity"]) for k, v in q.items() if isinstance(v, dict) and "planarity" in v},
            "change_deg": finite_or_none(q["change_deg"]) if "change_deg" in q else None,
        }
    vq = cal.vcs.get("quality", {})
    return {"segments": segs, "vcs": {k: (finite_or_none(v) if isinstance(v, (int, float)) else v) for k, v in vq.items()}}
