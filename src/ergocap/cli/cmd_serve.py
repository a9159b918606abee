"""``ergocap serve``: the live service (a thin shell over :mod:`ergocap.service`)."""

from __future__ import annotations

import ipaddress
import os
from pathlib import Path
from typing import Optional

import typer

from ._common import console, errors, fail, warn
from .main import app


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _engine_options(record_format: str, engine: str, ray_address: Optional[str], ray_actors: Optional[int]) -> dict:
    """``--record-format`` and ``--engine`` as the service's ``settings.extra`` (ergocap.service.ray_engine)."""
    from ..errors import UsageError

    if record_format not in ("ecr", "parquet"):
        raise UsageError(f"--record-format {record_format!r}: expected ecr or parquet")
    if engine not in ("local", "ray"):
        raise UsageError(f"--engine {engine!r}: expected local or ray")
    if engine == "local" and (ray_address or ray_actors):
        raise UsageError("--ray-address and --ray-actors go with --engine ray")
    out: dict = {"engine": engine, "record_archive": "parquet" if record_format == "parquet" else None}
    if engine == "ray":
        out.update(ray_address=ray_address, ray_actors=ray_actors)
    return out


@app.command("serve")
def serve(
    suit: Path = typer.Option(..., "--suit", help="Suit file."),
    source: str = typer.Option(..., "--source", help="replay:PATH (or replay:PATH@SPEED), mvn-udp:PORT, motion-sdk:HOST:PORT, lsl:NAME or sim:N_WORKERS."),
    calibration: Optional[Path] = typer.Option(None, "--calibration", help="Body calibration JSON (else calibrate live from the dashboard)."),
    record: Optional[Path] = typer.Option(None, "--record", help="Folder of the append-only recording of everything received."),
    host: str = typer.Option("127.0.0.1", "--host", help="Address to bind (loopback unless told otherwise)."),
    port: int = typer.Option(8000, "--port", help="HTTP port."),
    token: Optional[str] = typer.Option(None, "--token", help="Bearer token (visible in the process list: prefer --token-file or $ERGOCAP_TOKEN; at least 16 characters)."),
    token_file: Optional[Path] = typer.Option(None, "--token-file", help="File whose first line is the bearer token."),
    rules: Optional[Path] = typer.Option(None, "--rules", help="Warning rules, TOML or JSON."),
    task: Optional[Path] = typer.Option(None, "--task", help="OCRA task file (TOML): the running OCRA index per limb."),
    config: Optional[Path] = typer.Option(None, "--config", help="Pipeline settings and posture zones, TOML or JSON."),
    mqtt: Optional[str] = typer.Option(None, "--mqtt", help="HOST:PORT of an MQTT broker for the warnings."),
    mqtt_prefix: str = typer.Option("ergocap", "--mqtt-prefix", help="Topic prefix: PREFIX/WORKER/alerts."),
    lsl_markers: Optional[str] = typer.Option(None, "--lsl-markers", help="Publish the warnings as an LSL marker stream of this name."),
    ft: Optional[str] = typer.Option(None, "--ft", help="F/T sensor stream for the joint loads: udp:[HOST:]PORT or lsl:NAME (overrides [loads] ft of --config)."),
    height_m: Optional[float] = typer.Option(None, "--height-m", help="Stature (segment lengths of the skeleton)."),
    record_format: str = typer.Option("ecr", "--record-format", help="ecr (append-only parts) or parquet (the parts, "
                                      "once closed, as a Parquet archive by worker/date/hour; same crash safety)."),
    engine: str = typer.Option("local", "--engine", help="local (this process) or ray (the workers' pipelines as Ray "
                               "actors; extra 'fleet')."),
    ray_address: Optional[str] = typer.Option(None, "--ray-address", help="With --engine ray: a running cluster "
                                              "(default a local one)."),
    ray_actors: Optional[int] = typer.Option(None, "--ray-actors", help="With --engine ray: actors (default the cluster's CPUs)."),
    as_json: bool = typer.Option(False, "--json", help="Print the dashboard address as one JSON line on stdout once ready."),
) -> None:
    """Serve live monitoring: stream in, same stages as the batch path, dashboard and warnings out."""
    from ..service import ServiceSettings, create_app

    if token is not None and token_file is not None:
        fail("give --token or --token-file, not both")
    given = token is not None or token_file is not None or os.environ.get("ERGOCAP_TOKEN") is not None
    settings = ServiceSettings(suit=suit, source=source, calibration=calibration, record=record, host=host, port=port,
                               token=token, token_file=token_file, rules=rules, task=task, pipeline_config=config,
                               mqtt=mqtt, mqtt_prefix=mqtt_prefix, lsl_markers=lsl_markers, height_m=height_m, ft=ft)
    with errors():
        settings.extra.update(_engine_options(record_format, engine, ray_address, ray_actors))
        settings.resolved_token()  # a blank or short token is refused before anything starts
        application = create_app(settings)
    if token is not None:
        warn("--token is visible to every user of this machine in the process list; prefer --token-file or "
             "$ERGOCAP_TOKEN")
    if not _is_loopback(host):
        console.print(f"[yellow]warning:[/] binding to {host}: the service is reachable from other machines "
                      "(every endpoint but /health needs the token)")
    url = f"http://{host if ':' not in host else '[' + host + ']'}:{port}/dashboard/"
    console.print(f"dashboard: {url}?token={settings.token}" if not given else f"dashboard: {url}?token=<your token>")
    if as_json:
        import json

        typer.echo(json.dumps({"dashboard": url, "token": None if given else settings.token, "host": host, "port": port}))
    import uvicorn

    uvicorn.run(application, host=host, port=port, log_level="warning", ws_max_size=settings.max_request_bytes)
