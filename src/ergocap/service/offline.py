"""A recording through the live service's own path, offline: ``kinematics --live``, ``assess --live``.

:func:`run_offline` builds the :class:`~ergocap.service.live_service.LiveService` that
``ergocap serve`` builds (the pipeline's live engine, its stages, the warnings), feeds it
the take as a replay at full speed (a source, the only part that differs from a real
suit on the wire), and collects every processed frame. :class:`OfflineRun` turns them
into the batch commands' outputs — joint angles, positions, torques, the assessment —
so a live configuration can be tried on a recording, and anyone can check that live
equals batch (``tests/pipeline/test_parity.py``).

A hand F/T recording is replayed as the F/T stream would arrive: each frame's wrench
(the batch path's resampling onto the frame clock) reaches the loads stage just before
the frame, as a sensor sampling with the suit would deliver it.
"""

from __future__ import annotations

import asyncio
import math
import secrets
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, AsyncIterator

import numpy as np
from numpy.typing import NDArray

from ..errors import UsageError
from ..io.packets import SensorPacket, recording_packets
from ..io.recording import Recording
from ..kinematics import KinematicsResult
from ..live.frames import FrameResult
from ..live.types import SourceStats
from ..loads import LoadsResult, WrenchSeries, read_wrench_csv, resample_wrench
from ..pipeline import Pipeline
from .live_service import LiveService
from .settings import ServiceSettings

__all__ = ["OfflineRun", "run_offline", "MemoryReplay"]

Array = NDArray[np.float64]


class MemoryReplay:
    """A take as a live source, as fast as the service takes it (``replay:PATH@0``, in memory).

    Parameters
    ----------
    recording : Recording
    worker : str
    on_packet : callable, optional
        Called with each packet just before it is handed over (the F/T replay hook).
    """

    def __init__(self, recording: Recording, worker: str = "offline", on_packet: Any = None) -> None:
        self.recording = recording
        self.rate_hz = float(recording.rate_hz)
        self.stats = SourceStats()
        self.worker = worker
        self.on_packet = on_packet
        self._closed = False

    async def packets(self) -> AsyncIterator[SensorPacket]:
        """Every sample once, in order; the event loop turns every 64 packets (service ticks)."""
        for i, p in enumerate(recording_packets(self.recording, self.worker)):
            if self._closed:
                return
            if i % 64 == 63:
                await asyncio.sleep(0)
            self.stats.received += 1
            p = replace(p, arrival_time_s=time.monotonic())
            if self.on_packet is not None:
                self.on_packet(i, p)
            yield p

    async def close(self) -> None:
        """Stop the replay."""
        self._closed = True


@dataclass
class OfflineRun:
    """The frames a take produced through the live service, and the batch outputs built from them.

    Attributes
    ----------
    pipeline : Pipeline
    recording : Recording
        The take as read (time axis of every output).
    service : LiveService
        After the run (its engine, stages, warnings).
    frames : list of FrameResult
        One per sample, in counter order.
    """

    pipeline: Pipeline
    recording: Recording
    service: LiveService
    frames: list[FrameResult] = field(default_factory=list)

    @property
    def worker(self) -> Any:
        """The replayed worker's state in the engine."""
        return next(iter(self.service.pipeline.workers.values()))

    def _stack(self, attr: str, shape: tuple[int, ...]) -> Array:
        out = np.full((len(self.frames),) + shape, np.nan)
        for i, f in enumerate(self.frames):
            v = getattr(f, attr)
            if v is not None:
                out[i] = v
        return out

    def kinematics(self) -> KinematicsResult:
        """The joint angles, orientations and positions of every frame, as :func:`compute_kinematics` returns them."""
        eng = self.service.pipeline
        w = self.worker
        if w.model is None:
            raise UsageError("the offline run had no calibration: no kinematics")
        m = w.model
        k, d, p = len(m.segments), len(m.angle_names), len(m.point_names)
        q = self._stack("q_ECS", (k, 4))
        return KinematicsResult(
            time_s=self.recording.time_s.copy(), segments=m.segments, q_VCS_BCS=self._stack("q_VCS_BCS", (k, 4)),
            angle_names=m.angle_names, angles_rad=self._stack("angles_rad", (d,)), point_names=m.point_names,
            positions_m=self._stack("positions_m", (p, 3)), valid=np.all(np.isfinite(q), axis=-1),
            source={**self.recording.source, "live": {"frames": len(self.frames), "stats": dict(vars(eng.stats))}})

    def loads(self) -> LoadsResult:
        """The joint moments the live loads stage wrote on the frames."""
        st = self.service.loads_stage
        if st is None:
            raise UsageError("the offline run had no loads stage (no wrench)")
        tq = self._stack("torques_Nm", (len(st.names),))
        return LoadsResult(self.recording.time_s.copy(), st.names, tq, st.model.force_names,
                           np.full((len(self.frames), len(st.model.force_names)), np.nan),
                           ["joint moments from the live loads stage (ergocap.live.loads_stage)"],
                           external_torques_Nm=self._stack("torques_external_Nm", (len(st.names),)))

    def assessment(self, torque_limits: str | Path | None = None, trial: str | None = None) -> Any:
        """The assessment from the live stages' state (OCRA posture/force, RULA/REBA per side)."""
        from ..ergonomics.assessment import assessment_from_stages

        pl = self.pipeline
        if pl.task is None:
            raise UsageError("an assessment needs a task file (--task TASK.toml)")
        kin = self.kinematics()
        w = self.worker
        ocra = self.service.ocra_stage
        limbs = ocra.limb_stages(w.name)
        posture = {side: st[0] for side, st in limbs.items()}
        rula_stage, reba_stage = (next(s for s in self.service.pipeline.score_stages if getattr(s, "name", "") == n)
                                  for n in ("rula", "reba"))
        rula = {side: r for side, (_, r) in rula_stage.collected(w.name).items()}
        reba = {side: r for side, (_, r) in reba_stage.collected(w.name).items()}
        tq = None
        force = {}
        if self.service.loads_stage is not None:
            res = self.loads()
            tq = {"time_s": res.time_s, "names": list(res.names), "torques_Nm": res.torques_Nm,
                  "external_Nm": res.external_torques_Nm, "limits_Nm": pl.torque_limits(res.names, torque_limits),
                  "mvc_pct": {side: self._mvc(side) for side in limbs},
                  "force_from": pl.task.force_from_torques}
            force = {side: st[1] for side, st in limbs.items() if st[1].frames or st[1].gap_frames}
        label = trial or Path(str(self.recording.source.get("path", "recording"))).name
        return assessment_from_stages(label, pl.task, kin.time_s, kin.angle_names, kin.angles_rad, posture, force,
                                      rula, reba, tq)

    def _mvc(self, side: str) -> Array:
        key = f"mvc_pct:{side}"
        return np.array([f.scores.get(key, math.nan) for f in self.frames])


def run_offline(pipeline: Pipeline, recording: Recording, wrench: WrenchSeries | str | Path | None = None,
                rules: str | Path | None = None) -> OfflineRun:
    """Run a take through the live service's path (see the module docstring).

    Parameters
    ----------
    pipeline : Pipeline
        With its calibration (and task, for an assessment).
    recording : Recording
        As read: the service gives it the calibration's heading treatment live.
    wrench : WrenchSeries or path, optional
        Hand F/T recording on the take's clock (``--wrench``).
    rules : path, optional
        Warning rules (default the service's).

    Returns
    -------
    OfflineRun
    """
    if pipeline.calibration is None:
        raise UsageError("--live needs a body calibration (--calibration)")
    ws = read_wrench_csv(wrench) if isinstance(wrench, (str, Path)) else wrench
    settings = ServiceSettings(suit=pipeline.suit.path or Path(pipeline.suit.name), source="offline",
                               token="offline-" + secrets.token_hex(12),  # no HTTP here; a token all the same
                               rules=Path(rules) if rules is not None else None, collect=True)
    holder: dict[str, Any] = {}
    per_frame = resample_wrench(ws, recording.time_s).wrench if ws is not None else None

    def push_wrench(i: int, p: SensorPacket) -> None:
        st = holder["svc"].loads_stage
        if st is not None and per_frame is not None:
            st.push_wrench(p.worker, per_frame[i, :3], per_frame[i, 3:], p.arrival_time_s)

    source = MemoryReplay(recording, on_packet=push_wrench)
    # The service mutates its live config (the source's rate): give it a copy.
    live_config = replace(pipeline.live_config)
    if ws is not None and live_config.loads is None:
        # Each frame's wrench arrives with it: the hold never goes stale.
        live_config.loads = {"worker": source.worker, "max_age_s": math.inf}
    pipeline = replace(pipeline, live_config=live_config)
    svc = LiveService(settings, source=source, pipeline=pipeline)
    holder["svc"] = svc
    frames: list[FrameResult] = []
    svc.on_frames.append(frames.extend)

    async def main() -> None:
        await svc.run_source()
        svc.flush()

    try:
        asyncio.run(main())
    finally:
        for s in svc.sinks:
            s.close()
        if svc.recorder is not None:
            svc.recorder.close()
    frames.sort(key=lambda f: f.counter)
    return OfflineRun(pipeline, recording, svc, frames)
