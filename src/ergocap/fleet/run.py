"""``fleet assess``: every worker of a manifest through one engine, and the output folder.

OUT_DIR gets, per worker, ``<name>.json`` (exactly ``assess --json``) and ``<name>.html``
(the assessment report), then ``index.html`` (the fleet page) and ``fleet.json`` (its
table, with each worker's warnings and errors). A worker that fails does not stop the
others: its row on the page says why, and :class:`FleetResult` keeps the error.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from ..io.jsonable import jsonable
from .engines import LocalEngine, RayEngine, jobs_for
from .manifest import FleetManifest
from .page import write_fleet_page
from .worker import WorkerOutcome

__all__ = ["FleetResult", "assess_fleet"]


@dataclass
class FleetResult:
    """The outcomes of a fleet run and what was written.

    Attributes
    ----------
    outcomes : list of WorkerOutcome
        In manifest order.
    rows : list of dict
        The fleet page's table, ranked (:func:`~ergocap.fleet.page.fleet_table`).
    page : Path
    engine : dict
    elapsed_s : float
    doc : dict
        What ``fleet.json`` holds (``fleet assess --json`` prints it).
    """

    outcomes: list[WorkerOutcome]
    rows: list[dict[str, Any]]
    page: Path
    engine: dict[str, Any] = field(default_factory=dict)
    elapsed_s: float = 0.0
    doc: dict[str, Any] = field(default_factory=dict)

    @property
    def failed(self) -> list[WorkerOutcome]:
        return [o for o in self.outcomes if not o.ok]


def assess_fleet(manifest: FleetManifest, engine: LocalEngine | RayEngine, out_dir: str | Path, *,
                 title: str | None = None, on_outcome: Callable[[WorkerOutcome], None] | None = None) -> FleetResult:
    """Assess every worker of ``manifest`` with ``engine`` and write OUT_DIR (module docstring).

    Parameters
    ----------
    manifest : FleetManifest
    engine : LocalEngine or RayEngine
    out_dir : str or Path
        Created if missing; a worker's files are written as soon as its task returns.
    title : str, optional
        The page's title (default the manifest's file name).
    on_outcome : callable, optional
        Called with each outcome as it arrives (progress).

    Returns
    -------
    FleetResult
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    order = {w.name: i for i, w in enumerate(manifest.workers)}
    got: list[WorkerOutcome] = []
    for o in engine.run(jobs_for(manifest.workers)):
        if o.ok:
            (out / f"{o.name}.json").write_text(o.summary_json or "")
            (out / f"{o.name}.html").write_text(o.report_html or "", encoding="utf-8")
        got.append(o)
        if on_outcome is not None:
            on_outcome(o)
    got.sort(key=lambda o: order[o.name])
    elapsed = time.perf_counter() - t0
    info = engine.describe()
    page = out / "index.html"
    name = title or (manifest.path.name if manifest.path is not None else "fleet")
    rows = write_fleet_page(got, page, title=name, engine=info, elapsed_s=elapsed)
    extra = {o.name: {"warnings": o.warnings, "wall_s": o.wall_s, "cpu_s": o.cpu_s, "host": o.host} for o in got}
    doc = {"manifest": str(manifest.path) if manifest.path else None, "engine": info, "elapsed_s": elapsed,
           "workers": [dict(r, **extra[r["worker"]]) for r in rows]}
    doc = jsonable(doc)
    (out / "fleet.json").write_text(json.dumps(doc, indent=2))
    return FleetResult(got, rows, page, info, elapsed, doc)
