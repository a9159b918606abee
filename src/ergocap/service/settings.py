"""Everything the live service is configured with (the CLI builds it; tests replace it)."""

from __future__ import annotations

import os
import secrets
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import ConfigError

__all__ = ["ServiceSettings", "MIN_TOKEN_CHARS", "check_token"]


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
        Bearer token (at least :data:`MIN_TOKEN_CHARS` characters, no spaces); else read
        from ``token_file``, else ``ERGOCAP_TOKEN``; a random one is made if none is given.
    token_file : Path, optional
        File holding the token (its first line): keeps it out of the process list.
    allowed_origins : tuple of str
        Origins (``https://host:port``) whose pages may open the WebSocket besides the
        service's own; a browser page of any other origin is refused.
    allowed_hosts : tuple of str, optional
        ``Host`` header values the WebSocket accepts (``host`` or ``host:port``); by
        default the loopback names when bound to loopback (a DNS-rebinding page then
        cannot reach it), anything otherwise.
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
    token_file: Path | None = None
    allowed_origins: tuple[str, ...] = ()
    allowed_hosts: tuple[str, ...] | None = None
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
        """The token in force: the argument, else ``token_file``, else ``ERGOCAP_TOKEN``, else a
        random one (kept).

        Raises
        ------
        ConfigError
            A given token that is blank, shorter than :data:`MIN_TOKEN_CHARS`, or holds
            spaces or control characters; an unreadable token file.
        """
        if self.token is not None:
            self.token = check_token(self.token, "--token")
            return self.token
        if self.token_file is not None:
            try:
                text = Path(self.token_file).read_text(encoding="utf-8")
            except (OSError, UnicodeDecodeError) as e:
                raise ConfigError(f"token file {self.token_file}: cannot read: {e}") from None
            lines = text.splitlines()
            self.token = check_token(lines[0] if lines else "", f"token file {self.token_file}")
            return self.token
        env = os.environ.get("ERGOCAP_TOKEN")
        if env is not None:
            self.token = check_token(env, "ERGOCAP_TOKEN")
            return self.token
        self.token = secrets.token_urlsafe(24)
        return self.token


#: Shortest token accepted: a guessable token is no authentication.
MIN_TOKEN_CHARS = 16


def check_token(token: str, where: str) -> str:
    """The token if it can authenticate, else :class:`~ergocap.errors.ConfigError` naming ``where``."""
    t = token.strip()
    if not t:
        raise ConfigError(f"{where}: the token is empty; give at least {MIN_TOKEN_CHARS} characters")
    if len(t) < MIN_TOKEN_CHARS:
        raise ConfigError(f"{where}: the token has {len(t)} characters; at least {MIN_TOKEN_CHARS} are needed")
    if any(c.isspace() or ord(c) < 32 or ord(c) == 127 for c in t):
        raise ConfigError(f"{where}: the token holds spaces or control characters")
    if t != token:
        raise ConfigError(f"{where}: the token starts or ends with spaces")
    return t
