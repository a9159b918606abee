"""The fleet page: every worker's verdict, OCRA index and time in red, ranked, in one HTML file.

Self-contained like the assessment report (inline CSS and SVG, no external asset); it
links each worker's own report and JSON summary in the same folder. :func:`fleet_table`
is the same content as data (``fleet.json``, and the CLI's table).

Ranking: the worst limb's OCRA index, highest first; ties by time in red. Time in red:
the largest share of the take spent in one awkward OCRA posture or movement (the red
zones of each report's angle figure, thesis Table 8), see
:func:`ergocap.fleet.worker.time_in_red`.
"""

from __future__ import annotations

import datetime as _dt
import html
import math
from pathlib import Path
from typing import Any, Sequence
from urllib.parse import quote

from ..ergonomics.assessment import BAND_ORDER
from ..ergonomics.report import _BAND_COLOUR as BAND_COLOUR  # the report's colours: one palette for both pages
from ..ergonomics.report import page_css
from .worker import WorkerOutcome

__all__ = ["fleet_table", "write_fleet_page"]


def _worst_ocra(summary: dict[str, Any]) -> tuple[float | None, str | None]:
    best: tuple[float | None, str | None] = (None, None)
    for limb, o in summary.get("ocra", {}).items():
        v = o.get("ocra_index")
        if v is not None and (best[0] is None or v > best[0]):
            best = (float(v), limb)
    return best


def fleet_table(outcomes: Sequence[WorkerOutcome]) -> list[dict[str, Any]]:
    """One row per worker, ranked (failed workers last, in their order).

    Returns
    -------
    list of dict
        ``rank, worker, trial, verdict, ocra (limb → index), worst_ocra, worst_limb,
        time_in_red, frames, duration_s, drivers, report, json, error``.
    """
    rows = []
    for o in outcomes:
        if not o.ok or o.summary is None:
            rows.append({"rank": None, "worker": o.name, "trial": o.trial, "verdict": None, "error": o.error,
                         "exit_code": o.exit_code})
            continue
        s = o.summary
        worst, limb = _worst_ocra(s)
        rows.append({"rank": None, "worker": o.name, "trial": o.trial, "verdict": s["verdict"],
                     "ocra": {k: v.get("ocra_index") for k, v in s.get("ocra", {}).items()},
                     "worst_ocra": worst, "worst_limb": limb, "time_in_red": o.time_in_red, "frames": s["frames"],
                     "duration_s": s["duration_s"], "drivers": s["drivers"], "report": f"{o.name}.html",
                     "json": f"{o.name}.json", "error": None})
    good = [r for r in rows if r["error"] is None]
    bad = [r for r in rows if r["error"] is not None]
    good.sort(key=lambda r: (-(r["worst_ocra"] if r["worst_ocra"] is not None else -math.inf),
                             -((r["time_in_red"] or {}).get("share") or 0.0), r["worker"]))
    for i, r in enumerate(good, 1):
        r["rank"] = i
    return good + bad


def _fmt(v: float | None, spec: str = ".2f") -> str:
    if v is None:
        return "—"
    return "∞" if math.isinf(v) else format(v, spec)


def _chart(rows: list[dict[str, Any]]) -> str:
    """Horizontal bars of the worst-limb OCRA index, with the ISO 11228-3 band limits."""
    good = [r for r in rows if r["error"] is None and r["worst_ocra"] is not None]
    if not good:
        return ""
    top = max(4.5, max(min(r["worst_ocra"], 50.0) for r in good) * 1.08)
    w, left, bar, gap = 760, 150, 18, 6
    h = 30 + len(good) * (bar + gap)
    x = lambda v: left + (w - left - 20) * min(v, top) / top  # noqa: E731
    E = html.escape
    parts = [f"<svg xmlns='http://www.w3.org/2000/svg' width='{w}' height='{h}' role='img' "
             "aria-label='worst-limb OCRA index per worker'>"]
    for i, r in enumerate(good):
        y = 22 + i * (bar + gap)
        v = r["worst_ocra"]
        parts.append(f"<text x='{left - 8}' y='{y + bar - 5}' font-size='12' text-anchor='end'>{E(r['worker'])}</text>"
                     f"<rect x='{left}' y='{y}' width='{max(x(v) - left, 1):.1f}' height='{bar}' "
                     f"fill='{BAND_COLOUR.get(r['verdict'], '#888')}'><title>{E(r['worker'])}: OCRA {_fmt(v)}</title></rect>"
                     f"<text x='{x(v) + 4:.1f}' y='{y + bar - 5}' font-size='11'>{_fmt(v)}</text>")
    for lim in (2.2, 3.5):  # over the bars: a bar past a limit shows where it crossed it
        parts.append(f"<line x1='{x(lim):.1f}' x2='{x(lim):.1f}' y1='16' y2='{h - 4}' stroke='#333' stroke-opacity='.6' "
                     f"stroke-dasharray='4 3'/><text x='{x(lim):.1f}' y='12' font-size='11' text-anchor='middle' "
                     f"fill='#555'>{lim:g}</text>")
    parts.append("</svg>")
    return "".join(parts)


def write_fleet_page(outcomes: Sequence[WorkerOutcome], path: str | Path, *, title: str = "",
                     engine: dict[str, Any] | None = None, elapsed_s: float | None = None) -> list[dict[str, Any]]:
    """Write the fleet page; returns :func:`fleet_table` (the rows it shows)."""
    E = html.escape
    rows = fleet_table(outcomes)
    good = [r for r in rows if r["error"] is None]
    counts = {b: sum(1 for r in good if r["verdict"] == b) for b in sorted(BAND_ORDER, key=BAND_ORDER.get)}
    limbs = sorted({k for r in good for k in r["ocra"]}, key=lambda k: (k != "right", k))
    parts: list[str] = []
    P = parts.append
    P(f"<!doctype html><html lang='en'><head><meta charset='utf-8'><title>ergocap fleet: {E(title)}</title>")
    P("<style>" + page_css(1100) + ".band{white-space:nowrap}"
      ".src{color:#666;font-size:12px}.err{color:#a00}.count{display:inline-block;margin-right:1.5em}</style>"
      "</head><body>")
    P(f"<h1>Fleet assessment — {E(title)}</h1>")
    eng = engine or {}
    info = f"{len(rows)} workers; engine <b>{E(str(eng.get('engine', '?')))}</b>"
    if eng.get("cpus"):
        info += f" ({eng['cpus']} CPUs" + (f", {eng['nodes']} node(s)" if eng.get("nodes") else "") + ")"
    if elapsed_s is not None:
        info += f"; {elapsed_s:.1f} s"
    P(f"<p>{info}. Generated by ergocap on {_dt.date.today().isoformat()}.</p>")
    P("<p>" + "".join(f"<span class='count'><span class='band' style='background:{BAND_COLOUR[b]}'>"
                      f"{E(b.replace('_', ' '))}</span> {n}</span>" for b, n in counts.items() if n or b in
                      ("green", "yellow", "red")) + (f"<span class='count err'>failed {len(rows) - len(good)}</span>"
                                                     if len(rows) > len(good) else "") + "</p>")
    chart = _chart(rows)
    if chart:
        P("<h2>OCRA index, worst limb</h2>" + chart + "<p class='src'>Dashed: the ISO 11228-3:2007 band limits "
          "(≤ 2.2 green, 2.3–3.5 yellow, &gt; 3.5 red).</p>")
    P("<h2>Ranking</h2><table><tr><th>rank</th><th>worker</th><th>verdict</th>"
      + "".join(f"<th>OCRA {E(limb)}</th>" for limb in limbs)
      + "<th>time in red</th><th>in</th><th>frames</th><th>duration</th><th>what drives it</th><th>files</th></tr>")
    for r in rows:
        name = E(r["worker"])
        if r["error"] is not None:
            P(f"<tr><td></td><td>{name}</td><td class='err' colspan='{6 + len(limbs)}'>failed: {E(str(r['error']))}"
              f"</td><td></td></tr>")
            continue
        tr = r["time_in_red"] or {}
        share = tr.get("share")
        red = "—" if share is None else f"{100 * share:.1f} % ({tr['seconds']:.1f} s)"
        href = quote(r["report"])
        P(f"<tr><td class='n'>{r['rank']}</td><td><a href='{href}'>{name}</a></td>"
          f"<td><span class='band' style='background:{BAND_COLOUR.get(r['verdict'], '#888')}'>"
          f"{E(r['verdict'].replace('_', ' '))}</span></td>"
          + "".join(f"<td class='n'>{_fmt(r['ocra'].get(limb))}</td>" for limb in limbs)
          + f"<td class='n' style='white-space:nowrap'>{red}</td><td>{E(tr.get('label', '—'))}</td>"
          f"<td class='n'>{r['frames']}</td><td class='n'>{r['duration_s']:.1f} s</td>"
          f"<td class='src'>{'<br>'.join(E(d) for d in r['drivers'])}</td>"
          f"<td><a href='{href}'>report</a> <a href='{quote(r['json'])}'>json</a></td></tr>")
    P("</table>")
    P("<h2>How to read it</h2><ul>"
      "<li>Verdict: the worst OCRA class (ISO 11228-3:2007 bands) of the worker's limbs, as in the worker's report.</li>"
      "<li>Rank: the worst limb's OCRA index, highest first; ties by time in red.</li>"
      "<li>Time in red: the largest share of the recording spent in one awkward OCRA posture or movement (thesis "
      "Table 8) — the red zones of the report's angle figure; it is what drives the posture multiplier.</li>"
      "<li>Each worker's numbers are those of <code>ergocap assess</code> on the same take with the same files "
      "(its JSON is byte for byte <code>assess --json</code>).</li></ul></body></html>")
    Path(path).write_text("".join(parts), encoding="utf-8")
    return rows
