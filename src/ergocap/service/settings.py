"""Everything the live service is configured with (the CLI builds it; tests replace it)."""

from __future__ import annotations

import os
import secrets
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["ServiceSettings"]


@dataclass
class ServiceSettings:
    """Everything the service is configured with (the CLI builds it; tests replace it).

    Attributes
    ----------
    suit : Path
    source : str
        ``replay:PATH[@SPEED]``, ``mvn-udp:PORT``, ``motion-sdk:HOST:PORT``, ``lsl:NAME``, ``sim:N``.
    calibration : Path, optional
        Body calibration JSON; without one, workers are calibrated live from the dashboard
        (segment-level streams such as MVN need none).
    record : Path, optional
        Folder of the append-only recording.
    host, port : str, int
        Loopback unless told otherwise.
    token : str, optional
        Bearer token; ``ERGOCAP_TOKEN`` when None; a random one is made (and logged) if neither.
    rules : Path, optional
        Warning rules (TOML/JSON); default :data:`~ergocap.live.alerts.DEFAULT_RULES`.
    task : Path, optional
        OCRA task file: with it, the running OCRA index per limb (and its warnings).
    pipeline_config : Path, optional
        Zones and pipeline settings (TOML/JSON).
    mqtt : str, optional
        ``HOST:PORT`` of an MQTT broker for the warnings.
    mqtt_prefix : str
    lsl_markers : str, optional
        Name of an LSL marker stream for the warnings.
    ft : str, optional
        F/T sensor stream (``udp:[HOST:]PORT`` or ``lsl:NAME``) for the loads stage; the
        same as ``ft`` in the config's ``[loads]`` table, which it overrides.
    height_m : float, optional
    display_hz : float
        Rate of the frames pushed to dashboards.
    gather_ms : float
        Burst sources (MVN UDP): queued frames wait at most this long for the other
        active workers' frames of the same tick, so that one kernel pass serves them all
        (0: process every burst at once). See :meth:`LivePipeline.ready_to_flush`.
    max_request_bytes : int
        Largest accepted HTTP request body / WebSocket message from a client.
    collect : bool
        Keep every frame's RULA/REBA results (offline ``assess --live``; not for a
        long-running service).
    """

    suit: Path
    source: str
    calibration: Path | None = None
    record: Path | None = None
    host: str = "127.0.0.1"
    port: int = 8000
    token: str | None = None
    rules: Path | None = None
    task: Path | None = None
    pipeline_config: Path | None = None
    mqtt: str | None = None
    mqtt_prefix: str = "ergocap"
    lsl_markers: str | None = None
    ft: str | None = None
    height_m: float | None = None
    display_hz: float = 20.0
    gather_ms: float = 1.0
    max_request_bytes: int = 64 * 1024
    collect: bool = False
    extra: dict[str, Any] = field(default_factory=dict)

    def resolved_token(self) -> str:
        """The token in force (argument, then ``ERGOCAP_TOKEN``, then a random one, kept)."""
        if not self.token:
            self.token = os.environ.get("ERGOCAP_TOKEN") or secrets.token_urlsafe(18)
        return self.token
