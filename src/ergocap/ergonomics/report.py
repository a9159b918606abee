"""The self-contained HTML report of an :class:`~ergocap.ergonomics.assessment.Assessment`.

:func:`write_html` renders it as one HTML file with the figures inlined as base64 PNG (no
external asset); :func:`summary_json` is its JSON summary (``assess --json``).
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..io.jsonable import jsonable
from .assessment import Assessment
from .ocra_tables import get_tables
from .reba import REBA_LEVELS
from .rula import RULA_LEVELS

__all__ = ["write_html", "summary_json"]

_BAND_COLOUR = {"green": "#2e9d4a", "yellow": "#e8b90c", "light_red": "#f08060", "red": "#d33a2c",
                "purple": "#7b3fa0"}


# --------------------------------------------------------------------------- HTML
def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def _angles_figure(ass: Assessment) -> str | None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tb = get_tables(ass.table_version)
    rows = []
    for limb in ass.posture:
        for dof_key in ("shoulder_flexion", "shoulder_abduction", "elbow_flexion", "elbow_pronation",
                        "wrist_flexion", "wrist_deviation"):
            n = f"{limb}_{dof_key}"
            if n in ass.angle_names:
                rows.append((limb, dof_key, n))
    if not rows:
        return None
    fig, axes = plt.subplots(len(rows), 1, figsize=(10, 1.7 * len(rows)), sharex=True, squeeze=False)
    for ax, (limb, dof_key, n) in zip(axes[:, 0], rows):
        joint, dof = dof_key.split("_", 1)
        y = np.degrees(ass.angles_rad[:, ass.angle_names.index(n)])
        ax.plot(ass.time_s, y, lw=1, color="#1f5fa8")
        for m in tb.posture_movements.value:
            if m.joint == joint and m.dof == dof and m.kind == "static":
                thr = m.sign * m.threshold_deg
                ax.axhline(thr, color="#d33a2c", ls=":", lw=1)
                lo, hi = (thr, max(np.nanmax(y), thr) + 5) if m.sign > 0 else (min(np.nanmin(y), thr) - 5, thr)
                ax.axhspan(lo, hi, color="#d33a2c", alpha=0.08)
                ax.text(ass.time_s[0], thr, f" {m.name}", color="#d33a2c", fontsize=7, va="bottom")
            elif m.joint == joint and m.dof == dof and m.kind == "excursion":
                ax.text(ass.time_s[0], np.nanmax(y), f" movements >= {m.threshold_deg:.0f}° count as awkward",
                        color="#d33a2c", fontsize=7, va="top")
        ax.set_ylabel(f"{limb[0].upper()} {joint}\n{dof} (°)", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    return _png(fig)


def _torque_figure(ass: Assessment) -> str | None:
    if ass.torques is None:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tq = ass.torques
    lim = {k[:-3] if k.endswith("_Nm") else k: abs(float(v)) for k, v in tq["limits_Nm"].items()}
    cols = [(j, n) for j, n in enumerate(tq["names"]) if (n[:-3] if n.endswith("_Nm") else n) in lim]
    if not cols:
        return None
    fig, axes = plt.subplots(len(cols), 1, figsize=(10, 1.5 * len(cols)), sharex=True, squeeze=False)
    T = np.asarray(tq["torques_Nm"], float)
    for ax, (j, n) in zip(axes[:, 0], cols):
        L = lim[n[:-3] if n.endswith("_Nm") else n]
        ax.plot(tq["time_s"], T[:, j], lw=1, color="#1f5fa8")
        for s in (1, -1):
            ax.axhline(s * L, color="#d33a2c", ls=":", lw=1)
            ax.axhline(s * 0.5 * L, color="#e8b90c", ls=":", lw=1)
        ax.set_ylabel(n.replace("_Nm", "") + "\n(N·m)", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)   red: limit, amber: 50 % (peak level of the force multiplier)")
    fig.tight_layout()
    return _png(fig)


def _score_figure(ass: Assessment) -> str | None:
    if not ass.rula:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.0))
    w = 0.8 / max(len(ass.rula), 1)
    for k, (name, res, top) in enumerate((("RULA", ass.rula, 7), ("REBA", ass.reba, 15))):
        ax = axes[k]
        for i, (side, r) in enumerate(res.items()):
            d = r.summary()["distribution"]
            xs = np.arange(1, top + 1) + (i - (len(res) - 1) / 2) * w
            ax.bar(xs, [100 * d[s] for s in range(1, top + 1)], width=w, label=side)
        ax.set_xticks(range(1, top + 1))
        ax.set_xlabel(f"{name} score")
        ax.set_ylabel("% of time")
        ax.grid(alpha=0.3, axis="y")
        ax.legend(fontsize=8)
    fig.tight_layout()
    return _png(fig)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "∞" if math.isinf(v) else f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"
    return html.escape(str(v))


def _band(b: str) -> str:
    return (f'<span class="band" style="background:{_BAND_COLOUR.get(b, "#888")}">'
            f'{html.escape(b.replace("_", " "))}</span>')


def write_html(ass: Assessment, path: str | Path, extra_sections: tuple[str, ...] = ()) -> None:
    """Write the self-contained HTML report of an assessment.

    ``extra_sections`` are HTML fragments placed after the torques (e.g.
    :func:`ergocap.muscles.report.muscles_html`): stages above the ergonomics package add
    their part without it importing them."""
    E = html.escape
    worst, drivers = ass.verdict()
    tb = get_tables(ass.table_version)
    parts: list[str] = []
    P = parts.append
    P(f"<!doctype html><html lang='en'><head><meta charset='utf-8'><title>ergocap assessment: {E(ass.trial)}</title>")
    P("<style>body{font:14px/1.45 system-ui,sans-serif;max-width:1000px;margin:2em auto;color:#222;padding:0 1em}"
      "h1{font-size:1.5em}h2{font-size:1.2em;border-bottom:1px solid #ccc;margin-top:2em}"
      "table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:3px 8px;text-align:left;"
      "vertical-align:top}th{background:#f3f3f3}td.n{text-align:right;font-variant-numeric:tabular-nums}"
      ".band{color:#fff;padding:2px 8px;border-radius:4px;font-weight:600}"
      ".light{display:inline-block;width:64px;height:64px;border-radius:50%;vertical-align:middle;margin-right:16px;"
      "border:3px solid #333}.src{color:#666;font-size:12px}img{max-width:100%}.note{color:#7a4a00}</style></head><body>")
    P(f"<h1>Ergonomic assessment — {E(ass.trial)}</h1>")
    dur = float(ass.time_s[-1] - ass.time_s[0]) if ass.time_s.size else 0.0
    P(f"<p>Task file <code>{E(ass.task_source)}</code>; OCRA tables <b>{E(tb.title)}</b> (<code>{E(tb.version)}</code>); "
      f"recording {ass.time_s.size} frames, {dur:.1f} s. Generated by ergocap on {_dt.date.today().isoformat()}.</p>")
    P(f"<h2>Verdict</h2><p><span class='light' style='background:{_BAND_COLOUR[worst]}'></span>"
      f"<b style='font-size:1.3em'>{E(worst.upper())}</b> — the worst OCRA class (ISO 11228-3:2007 bands: "
      "≤ 2.2 green, 2.3–3.5 yellow, > 3.5 red) of the limbs assessed.</p><ul>")
    for d in drivers:
        P(f"<li>{E(d)}</li>")
    P("</ul>")
    # OCRA breakdown
    P("<h2>OCRA index per upper limb</h2><p>OCRA = ATA / RTA; ATA = Σ F·t, RTA = [Σ kf·FoM·PoM·ReM·AdM·t]·RcM·DuM "
      "(thesis Eq. 1–3).</p>")
    P("<table><tr><th>limb</th><th>OCRA index</th><th>3-band (ISO 2007)</th><th>5-band (ISO/TR 12295)</th>"
      "<th>ATA</th><th>RTA</th></tr>")
    for limb, r in ass.ocra.items():
        P(f"<tr><td>{limb}</td><td class='n'><b>{_fmt(r.ocra_index)}</b></td><td>{_band(r.risk_band)}</td>"
          f"<td>{_band(r.risk_band_5)}</td><td class='n'>{_fmt(r.ata)}</td><td class='n'>{_fmt(r.rta)}</td></tr>")
    P("</table>")
    labels = [("frequency_per_min", "frequency F (actions/min)"), ("kf", "kf (reference actions/min)"),
              ("force_multiplier", "force FoM"), ("posture_multiplier", "posture PoM"),
              ("repetitiveness_multiplier", "repetitiveness ReM"), ("additional_multiplier", "additional AdM"),
              ("recovery_multiplier", "recovery RcM"), ("duration_multiplier", "duration DuM")]
    for limb, r in ass.ocra.items():
        P(f"<h3>{limb} limb</h3><table><tr><th>factor</th><th>value</th><th>source</th></tr>")
        for k, lab in labels:
            src = r.sources.get(k, "technical actions × 60 / cycle time (task file)" if k == "frequency_per_min" else "")
            P(f"<tr><td>{lab}</td><td class='n'>{_fmt(r.multipliers[k])}</td><td class='src'>{E(src)}</td></tr>")
        P("</table>")
        for n in r.notes:
            P(f"<p class='note'>⚠ {E(n)}</p>")
    # posture
    fig = _angles_figure(ass)
    if fig:
        P("<h2>Joint angles against the OCRA thresholds</h2><p>Shaded: awkward zone of thesis Table 8 / "
          "ergonomics_tables.md §1.3 (dotted line: threshold).</p>")
        P(f"<img alt='joint angles with OCRA thresholds' src='{fig}'>")
    if ass.posture:
        P("<h2>Time in each awkward zone</h2><table><tr><th>limb</th><th>joint</th><th>posture / movement</th>"
          "<th>% of time</th><th>joint PoM</th></tr>")
        for limb, pr in ass.posture.items():
            for joint, mv in pr.shares.items():
                first = True
                for key, sh in mv.items():
                    jm = pr.joint_multipliers.get(joint)
                    P(f"<tr><td>{limb}</td><td>{joint}</td><td>{E(pr.labels.get(key, key))}</td>"
                      f"<td class='n'>{'not measured' if sh is None else f'{100 * sh:.1f}'}</td>"
                      f"<td class='n'>{(_fmt(jm) if jm is not None else '—') if first else ''}</td></tr>")
                    first = False
        P("</table><p class='src'>PoM of a limb = the lowest joint multiplier. Share bands: "
          + E(tb.posture_schedules.cite()) + "</p>")
    # torques
    tf = _torque_figure(ass)
    if tf:
        P("<h2>Joint torques against their limits</h2><p>%MVC per frame = the worst |torque| / limit of the limb's "
          "axes (thesis Eq. 11).</p>")
        P(f"<img alt='joint torques with limits' src='{tf}'>")
        P("<table><tr><th>limb</th><th>mean %MVC</th></tr>")
        for limb, m in ass.torques["mvc_pct"].items():
            P(f"<tr><td>{limb}</td><td class='n'>{np.nanmean(m):.1f}</td></tr>")
        P("</table>")
    elif not ass.muscles:
        P("<h2>Joint torques</h2><p>No wrench given (<code>--wrench</code>): the force multiplier comes from the "
          "task file (see its source above).</p>")
    for sec in extra_sections:  # sections of stages above this one (the muscles' force multiplier)
        P(sec)
    # RULA/REBA
    sf = _score_figure(ass)
    if sf:
        P("<h2>RULA and REBA over the recording</h2>")
        P(f"<img alt='RULA and REBA score distributions' src='{sf}'>")
        for name, res, levels in (("RULA", ass.rula, RULA_LEVELS), ("REBA", ass.reba, REBA_LEVELS)):
            P(f"<table><tr><th>{name}</th><th>median</th><th>max</th>"
              + "".join(f"<th>{lo}–{hi} {E(lab)}</th>" if lo != hi else f"<th>{lo} {E(lab)}</th>" for lo, hi, lab in levels)
              + "</tr>")
            for side, r in res.items():
                s = r.summary()
                P(f"<tr><td>{side}</td><td class='n'>{_fmt(s['median'])}</td><td class='n'>{s['max']}</td>"
                  + "".join(f"<td class='n'>{100 * s['levels'][lab]:.1f} %</td>" for _, _, lab in levels) + "</tr>")
            P("</table>")
    # checklist and cycles
    if ass.checklist:
        P("<h2>OCRA checklist (revised)</h2><table><tr><th>limb</th><th>score</th><th>band</th><th>items</th></tr>")
        for limb, c in ass.checklist.items():
            it = ", ".join(f"{k} {_fmt(v)}" for k, v in c["items"].items() if not isinstance(v, dict))
            P(f"<tr><td>{limb}</td><td class='n'>{c['score']:.1f}</td><td>{_band(c['band'])}</td><td>{E(it)}</td></tr>")
        P(f"</table><p class='src'>{E(next(iter(ass.checklist.values()))['source'])}</p>")
    P("<h2>Notes and assumptions</h2><ul>")
    for n in ass.notes + [n for c in ass.checklist.values() for n in c["notes"]]:
        P(f"<li>{E(n)}</li>")
    P("<li>Posture shares are shares of the recording's time, taken as representative of the cycle.</li></ul>")
    P("<p class='src'>Tables are method facts with confidence tags ([A] verbatim in a public source … [C] recalled); "
      "verify [B]/[C] values against the purchased standards before relying on them.</p></body></html>")
    Path(path).write_text("".join(parts), encoding="utf-8")


def summary_json(ass: Assessment) -> str:
    """:meth:`Assessment.summary` as JSON (infinities written as null)."""
    return json.dumps(jsonable(ass.summary()), indent=2)
