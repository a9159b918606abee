"""One worker's assessment: the function every engine runs, locally or as a Ray task.

:func:`assess_worker` does what ``ergocap assess`` does for one take — the same
:class:`~ergocap.pipeline.Pipeline` built from the same files, the same
:meth:`~ergocap.pipeline.Pipeline.assess`, the same :func:`~ergocap.ergonomics.report.summary_json`
and :meth:`~ergocap.pipeline.Pipeline.write_report` — and returns the texts instead of
writing them, so an engine whose tasks run on other machines hands them back to the
driver. ``<name>.json`` is therefore byte for byte what ``assess --json`` writes for the
same options (``tests/fleet`` checks it).

An archive worker's packets come from partition reads (:func:`read_partition`, one task
each on the Ray engine), merged in recorded order with the journal parts not yet
converted; the take is assembled exactly as ``read_trial`` assembles a live recording.
"""

from __future__ import annotations

import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from ..errors import ErgocapError
from ..io.live_archive import read_archive_packets, read_archive_trial
from .manifest import WorkerSpec

__all__ = ["WorkerOutcome", "assess_worker", "read_partition", "time_in_red"]


@dataclass
class WorkerOutcome:
    """What one worker's assessment produced (or why it failed).

    Attributes
    ----------
    name, trial : str
    summary_json : str or None
        Exactly what ``ergocap assess --json`` writes.
    report_html : str or None
        The self-contained HTML report (``assess -o``).
    summary : dict or None
        ``summary_json`` parsed (for the fleet page).
    time_in_red : dict or None
        See :func:`time_in_red`.
    warnings : list of str
        What ``assess`` prints on stderr: defaults the pipeline took, torque notes.
    error : str or None
        The one-line error ``assess`` would have printed; ``exit_code`` its status.
    exit_code : int
        0 on success.
    wall_s, cpu_s : float
        Time of the task (reading, assessing, rendering).
    host : str
        Where it ran (host name and process id).
    """

    name: str
    trial: str
    summary_json: str | None = None
    report_html: str | None = None
    summary: dict[str, Any] | None = None
    time_in_red: dict[str, Any] | None = None
    warnings: list[str] = field(default_factory=list)
    error: str | None = None
    exit_code: int = 0
    wall_s: float = 0.0
    cpu_s: float = 0.0
    host: str = ""

    @property
    def ok(self) -> bool:
        return self.error is None


def time_in_red(assessment: Any) -> dict[str, Any] | None:
    """The largest share of the take spent in one awkward OCRA posture or movement.

    These are the red zones of the assessment report's angle figure (thesis Table 8):
    the share of frames beyond the threshold, for each limb, joint and movement; the
    largest one drives the posture multiplier. Returns ``{"share", "seconds", "limb",
    "joint", "movement", "label"}`` or None when no posture was measured.
    """
    best = None
    dur = float(assessment.time_s[-1] - assessment.time_s[0]) if assessment.time_s.size else 0.0
    for limb, pr in assessment.posture.items():
        for joint, mv in pr.shares.items():
            for key, share in mv.items():
                if share is not None and (best is None or share > best[0]):
                    best = (float(share), limb, joint, key, pr.labels.get(key, key))
    if best is None:
        return None
    share, limb, joint, key, label = best
    return {"share": share, "seconds": share * dur, "limb": limb, "joint": joint, "movement": key,
            "label": f"{limb} {joint}: {label}"}


def read_partition(folder: str | Path, files: Sequence[str | Path]) -> list[tuple[int, int, Any]]:
    """The packets of one worker-date-hour partition of an archive: ``(part, seq, packet)``."""
    return read_archive_packets(folder, files=[Path(f) for f in files])


def assess_worker(spec: WorkerSpec, *partitions: list[tuple[int, int, Any]]) -> WorkerOutcome:
    """Assess one worker as ``ergocap assess`` would (see the module docstring).

    Parameters
    ----------
    spec : WorkerSpec
    *partitions : list of (part, seq, packet)
        For an archive worker: the partition reads (:func:`read_partition`); none means
        read them here.

    Returns
    -------
    WorkerOutcome
        Never raises for what ``assess`` reports as an error: the outcome carries the
        message and exit code (an unreadable file, a bad calibration, too many gaps).
    """
    from ..ergonomics.report import summary_json
    from ..pipeline import Pipeline

    w0, c0 = time.perf_counter(), time.process_time()
    out = WorkerOutcome(spec.name, spec.trial, host=f"{os.uname().nodename}:{os.getpid()}")
    try:
        p = Pipeline.from_files(spec.suit, spec.calibration, task=spec.task, ft_pose=spec.ft_pose)
        out.warnings.extend(p.notes)
        if spec.archive is not None:
            a = spec.archive
            packets = [x for part in partitions for x in part] if partitions else None
            rec = read_archive_trial(a.path, a.worker, a.date, a.hours, packets=packets)
        else:
            rec = p.read(spec.recording)
        ass = p.assess(rec, spec.wrench, None, spec.torque_limits, trial=spec.trial, muscles=spec.muscles)
        if ass.torques is not None:
            out.warnings.extend(f"note: {n}" for n in ass.torques.get("notes", []) or [])
        out.summary_json = summary_json(ass)
        with tempfile.TemporaryDirectory(prefix="ergocap-fleet-") as tmp:
            html = Path(tmp) / "report.html"
            p.write_report(ass, html)  # as assess writes it (the muscle section included)
            out.report_html = html.read_text(encoding="utf-8")
        import json

        out.summary = json.loads(out.summary_json)
        out.time_in_red = time_in_red(ass)
    except ErgocapError as e:
        out.error, out.exit_code = str(e), e.exit_code
    except OSError as e:  # as the CLI reports it: the path and the reason
        where = f"{e.filename}: " if getattr(e, "filename", None) else ""
        out.error, out.exit_code = f"{where}{e.strerror or e}", 2
    out.wall_s, out.cpu_s = time.perf_counter() - w0, time.process_time() - c0
    return out
