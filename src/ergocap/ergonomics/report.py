"""The self-contained HTML report of an :class:`~ergocap.ergonomics.assessment.Assessment`.

:func:`write_html` renders it as one HTML file with the figures inlined as base64 PNG (no
external asset); :func:`summary_json` is its JSON summary (``assess --json``).

The report stands alone: the verdict says next to it what was not measured; every
multiplier names its source briefly and the appendix entry that prints the table it
comes from, with the full provenance and what its confidence means (the tables ship in
the package: :mod:`~ergocap.ergonomics.ocra_tables`, :mod:`~ergocap.ergonomics.en1005_3`,
:mod:`~ergocap.ergonomics.rula_reba_tables`). The body speaks in words, not in keys.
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
from .en1005_3 import ACTIVITIES, FB_SOURCE, TORQUE_SOURCE, fb_n
from .ocra_tables import CONFIDENCE, THESIS, Tagged, get_tables
from .regions import AXIAL_SOURCE
from .rula_reba_tables import SOURCE as RULA_REBA_SOURCE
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
        ax.set_ylabel(f"{limb.capitalize()} {joint}\n{dof} (°)", fontsize=8)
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
    fig, axes = plt.subplots(len(cols), 1, figsize=(10, 1.6 * len(cols)), sharex=True, squeeze=False)
    T = np.asarray(tq["torques_Nm"], float)
    E = tq.get("external_Nm")
    E = None if E is None else np.asarray(E, float)
    for ax, (j, n) in zip(axes[:, 0], cols):
        L = lim[n[:-3] if n.endswith("_Nm") else n]
        if E is not None:
            ax.plot(tq["time_s"], E[:, j], lw=1.2, color="#1f5fa8", label="external load")
            ax.plot(tq["time_s"], T[:, j] - E[:, j], lw=1, color="#888", ls="--", label="arm's own weight and motion")
        else:
            ax.plot(tq["time_s"], T[:, j], lw=1, color="#1f5fa8", label="joint moment")
        for sgn in (1, -1):
            ax.axhline(sgn * L, color="#d33a2c", ls=":", lw=1)
            ax.axhline(sgn * 0.5 * L, color="#e8b90c", ls=":", lw=1)
        ax.set_ylabel(_words(n.replace("_Nm", "")) + "\n(N·m)", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("time (s)   red: EN 1005-3 joint-torque limit, amber: half of it (the force multiplier's peak level)")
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
        return "∞" if math.isinf(v) else "–" if v != v else f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"
    return html.escape(str(v))


def _band(b: str) -> str:
    return (f'<span class="band" style="background:{_BAND_COLOUR.get(b, "#888")}">'
            f'{html.escape(b.replace("_", " "))}</span>')


def _words(key: str) -> str:
    """A key in words (``right_shoulder_flexion`` → ``Right shoulder flexion``)."""
    w = key.replace("_", " ").strip()
    return w[:1].upper() + w[1:]


def _text(s: str) -> str:
    """Escaped text; `backquoted` parts (file keys) as code."""
    parts = html.escape(s).split("`")
    return "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))


_MULT_LABELS = (("frequency_per_min", "frequency F (technical actions per minute)"),
                ("kf", "kf (reference actions per minute)"), ("force_multiplier", "force multiplier FoM"),
                ("posture_multiplier", "posture multiplier PoM"), ("repetitiveness_multiplier", "repetitiveness ReM"),
                ("additional_multiplier", "additional factors AdM"), ("recovery_multiplier", "recovery RcM"),
                ("duration_multiplier", "duration DuM"))
_CHECKLIST_ITEMS = {"frequency": "frequency", "force": "force", "posture": "posture", "stereotypy": "stereotypy",
                    "additional": "additional factors", "recovery_multiplier": "recovery multiplier",
                    "duration_multiplier": "duration multiplier"}
_LIGHT_COLOUR = {"green": "#2e9d4a", "yellow": "#e8b90c", "red": "#d33a2c", "not measured": "#bbb"}


def page_css(max_width_px: int) -> str:
    """The style an ergocap HTML page starts from: body, headings, tables, number cells and
    band chips (the report and the fleet page share it; each adds its own rules after it)."""
    return (f"body{{font:14px/1.45 system-ui,sans-serif;max-width:{max_width_px}px;margin:2em auto;color:#222;"
            "padding:0 1em}h1{font-size:1.5em}h2{font-size:1.2em;border-bottom:1px solid #ccc;margin-top:2em}"
            "h3{font-size:1.05em}table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;"
            "padding:3px 8px;text-align:left;vertical-align:top}th{background:#f3f3f3}"
            "td.n{text-align:right;font-variant-numeric:tabular-nums}"
            ".band{color:#fff;padding:2px 8px;border-radius:4px;font-weight:600}")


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
    P("<style>" + page_css(1000) +
      ".light{display:inline-block;width:64px;height:64px;border-radius:50%;vertical-align:middle;margin-right:16px;"
      "border:3px solid #333}.dot{display:inline-block;width:12px;height:12px;border-radius:50%;vertical-align:-1px;"
      "margin-right:6px;border:1px solid #555}.src{color:#666;font-size:12px}img{max-width:100%}.note{color:#7a4a00}"
      ".box{border:1px solid #d9c9a0;background:#fffaf0;padding:.4em 1em;border-radius:6px}</style></head><body>")
    P(f"<h1>Ergonomic assessment — {E(ass.trial)}</h1>")
    dur = float(ass.time_s[-1] - ass.time_s[0]) if ass.time_s.size else 0.0
    P(f"<p>Task file <code>{E(ass.task_source)}</code>; OCRA tables <b>{E(tb.title)}</b>; "
      f"recording {ass.time_s.size} frames, {dur:.1f} s. Generated by ergocap on {_dt.date.today().isoformat()}. "
      f"Methods: {E(THESIS)}, chapter 3. Every table used is printed in the appendix with its source.</p>")
    # ------------------------------------------------------------------ verdict and what it rests on
    P(f"<h2>Verdict</h2><p><span class='light' style='background:{_BAND_COLOUR[worst]}'></span>"
      f"<b style='font-size:1.3em'>{E(worst.upper())}</b> — the worst OCRA class of the limbs assessed "
      f"(ISO 11228-3:2007: ≤ 2.2 green, 2.3–3.5 yellow, > 3.5 red; appendix {E(tb.risk_bands_3.ref)}).</p><ul>")
    for d in drivers:
        P(f"<li>{E(d)}</li>")
    P("</ul>")
    nm = ass.not_measured()
    P("<div class='box'><p><b>What this verdict rests on.</b> Measured: "
      + E(", ".join(_words(n) for n in ass.angle_names)) + " (joint angles from the IMUs)")
    if ass.torques is not None:
        P("; joint moments from the force at the hand (Newton-Euler)")
    P(".</p>")
    if nm["regions"] or nm["scored_neutral"] or nm["taken_as_absent"]:
        P("<p><b>Not measured</b> — the verdict cannot see these:</p><ul>")
        items = []
        if nm["regions"]:
            items.append(f"body regions: {E('; '.join(nm['regions']))}")
        if nm["scored_neutral"]:
            items.append(f"scored as neutral (0°) by RULA and REBA, whose scores are therefore lower bounds: "
                         f"{E(', '.join(nm['scored_neutral']))}")
        if nm["taken_as_absent"]:
            items.append(f"OCRA postures taken as absent: {E('; '.join(nm['taken_as_absent']))}")
        # A list of clauses: ';' between them, '.' after the last.
        for i, it in enumerate(items):
            P(f"<li>{it}{'.' if i == len(items) - 1 else ';'}</li>")
        P("</ul>")
    P("</div>")
    if ass.regions:
        P("<h3>Body regions</h3><table><tr><th>region</th><th>light</th><th>why</th></tr>")
        for r in ass.regions.values():
            P(f"<tr><td>{E(r['label'])}</td><td><span class='dot' style='background:{_LIGHT_COLOUR[r['light']]}'></span>"
              f"{E(r['light'])}</td><td>{E(r['why'])}</td></tr>")
        P("</table><p class='src'>Arms: the joint's OCRA posture multiplier (1.0 green, 0.7 yellow, 0.6 or less red). "
          f"Trunk and neck: {E(AXIAL_SOURCE)} (appendix D).</p>")
    # ------------------------------------------------------------------ OCRA
    P("<h2>OCRA index per upper limb</h2><p>OCRA = ATA / RTA; ATA = Σ F·t (actual technical actions in the shift), "
      "RTA = [Σ kf·FoM·PoM·ReM·AdM·t]·RcM·DuM (reference technical actions; thesis Eq. 1–3).</p>")
    P("<table><tr><th>limb</th><th>OCRA index</th><th>3 bands (ISO 2007)</th><th>5 bands (ISO/TR 12295)</th>"
      "<th>actual actions</th><th>reference actions</th></tr>")
    for limb, r in ass.ocra.items():
        P(f"<tr><td>{limb}</td><td class='n'><b>{_fmt(r.ocra_index)}</b></td><td>{_band(r.risk_band)}</td>"
          f"<td>{_band(r.risk_band_5)}</td><td class='n'>{_fmt(r.ata)}</td><td class='n'>{_fmt(r.rta)}</td></tr>")
    P("</table>")
    for limb, r in ass.ocra.items():
        P(f"<h3>{limb.capitalize()} limb</h3><table><tr><th>factor</th><th>value</th><th>source</th></tr>")
        for k, lab in _MULT_LABELS:
            default = ("technical actions × 60 / the cycle time measured in the recording" if ass.cycles.get("measured")
                       else "technical actions × 60 / cycle time (task file)")
            src = r.sources.get(k, default if k == "frequency_per_min" else "")
            P(f"<tr><td>{lab}</td><td class='n'>{_fmt(r.multipliers[k])}</td><td class='src'>{_text(src)}</td></tr>")
        P("</table>")
        for n in r.notes:
            P(f"<p class='note'>⚠ {_text(n)}</p>")
    # ------------------------------------------------------------------ posture
    fig = _angles_figure(ass)
    if fig:
        P("<h2>Joint angles against the OCRA thresholds</h2><p>Shaded: the awkward zone of each posture (dotted "
          f"line: its threshold; appendix {E(tb.posture_movements.ref)}).</p>")
        P(f"<img alt='joint angles with OCRA thresholds' src='{fig}'>")
    if ass.posture:
        P("<h2>Time in each awkward zone</h2><table><tr><th>limb</th><th>joint</th><th>posture / movement</th>"
          "<th>% of time</th><th>joint multiplier</th></tr>")
        for limb, pr in ass.posture.items():
            for joint, mv in pr.shares.items():
                first = True
                for key, sh in mv.items():
                    jm = pr.joint_multipliers.get(joint)
                    P(f"<tr><td>{limb}</td><td>{joint}</td><td>{E(pr.labels.get(key, _words(key)))}</td>"
                      f"<td class='n'>{'not measured' if sh is None else f'{100 * sh:.1f}'}</td>"
                      f"<td class='n'>{(_fmt(jm) if jm is not None else '—') if first else ''}</td></tr>")
                    first = False
        P(f"</table><p class='src'>The limb's posture multiplier is the lowest joint multiplier. Shares of time to "
          f"multipliers: {E(tb.posture_schedules.cite())}.</p>")
    # ------------------------------------------------------------------ torques
    tf = _torque_figure(ass)
    if tf:
        tq = ass.torques
        from_ = tq.get("force_from", "total")
        P("<h2>Joint torques against their limits</h2>")
        if from_ == "external":
            P("<p>Each joint moment has two parts: the moment of the external load at the hand, and the moment of "
              "the arm's own weight and motion. The force level of OCRA is the first one over the EN 1005-3 "
              "joint-torque limits (the moments a basic force limit F_B at the hand produces; appendix B), the worst "
              "axis per frame (thesis Eq. 11). The arm's own weight is shown but not counted as a force exerted: "
              "F_B is a force at the hand, and holding the arm raised is scored by the posture multiplier.</p>")
        else:
            P("<p>The force level is the whole joint moment (the arm's own weight and motion included) over the "
              "EN 1005-3 joint-torque limits, the worst axis per frame (thesis Eq. 11), as the task file asks.</p>")
        P(f"<img alt='joint torques with limits' src='{tf}'>")
        axes = ass.summary()["torques"]["axes"]
        two = any("external" in v for v in axes.values())
        P("<table><tr><th>axis</th><th>limit (N·m)</th>"
          + ("<th>external load: mean |τ|</th><th>peak |τ|</th><th>own weight and motion: mean |τ|</th><th>peak |τ|</th>"
             if two else "") + "<th>whole moment: peak |τ|</th></tr>")
        for k, v in axes.items():
            P(f"<tr><td>{E(_words(k))}</td><td class='n'>{v['limit_Nm']:.1f}</td>"
              + ("".join(f"<td class='n'>{v[part][x]:.2f}</td>" for part in ("external", "body")
                         for x in ("mean_abs_Nm", "peak_abs_Nm")) if two else "")
              + f"<td class='n'>{v['total']['peak_abs_Nm']:.2f}</td></tr>")
        P("</table><table><tr><th>limb</th><th>mean force level (% of the limits)</th></tr>")
        for limb, m in tq["mvc_pct"].items():
            P(f"<tr><td>{limb}</td><td class='n'>{np.nanmean(m):.1f}</td></tr>")
        P("</table>")
    elif not ass.muscles:
        P("<h2>Joint torques</h2><p>No force sensor at the hand was given: the force multiplier comes from the task "
          "file (see its source above).</p>")
    for sec in extra_sections:  # sections of stages above this one (the muscles' force multiplier)
        P(sec)
    # ------------------------------------------------------------------ RULA/REBA
    sf = _score_figure(ass)
    if sf:
        P("<h2>RULA and REBA over the recording</h2>")
        P(f"<img alt='RULA and REBA score distributions' src='{sf}'>")
        for name, res, levels in (("RULA", ass.rula, RULA_LEVELS), ("REBA", ass.reba, REBA_LEVELS)):
            P(f"<table><tr><th>{name}</th><th>median</th><th>max</th>"
              + "".join(f"<th>{lo}–{hi} {E(lab)}</th>" if lo != hi else f"<th>{lo} {E(lab)}</th>" for lo, hi, lab in levels)
              + "</tr>")
            for side, r in res.items():
                sm = r.summary()
                P(f"<tr><td>{side}</td><td class='n'>{_fmt(sm['median'])}</td><td class='n'>{sm['max']}</td>"
                  + "".join(f"<td class='n'>{100 * sm['levels'][lab]:.1f} %</td>" for _, _, lab in levels) + "</tr>")
            P("</table>")
        P("<p class='src'>Action levels and tables: appendix C.</p>")
    # ------------------------------------------------------------------ checklist
    if ass.checklist:
        P("<h2>OCRA checklist (revised)</h2><table><tr><th>limb</th><th>score</th><th>band</th><th>items</th></tr>")
        for limb, c in ass.checklist.items():
            it = ", ".join(f"{_CHECKLIST_ITEMS.get(k, _words(k))} {_fmt(v)}" for k, v in c["items"].items()
                           if not isinstance(v, dict))
            P(f"<tr><td>{limb}</td><td class='n'>{c['score']:.1f}</td><td>{_band(c['band'])}</td><td>{E(it)}</td></tr>")
        P(f"</table><p class='src'>{E(tb.checklist.cite())}</p>")
    P("<h2>Notes and assumptions</h2><ul>")
    for n in ass.notes + [n for c in ass.checklist.values() for n in c["notes"]]:
        P(f"<li>{_text(n)}</li>")
    P("<li>Posture shares are shares of the recording's time, taken as representative of the cycle.</li></ul>")
    P(_appendix(ass))
    P("</body></html>")
    Path(path).write_text("".join(parts), encoding="utf-8")


def _prov(t: Tagged) -> str:
    return f"<p class='src'>Source: {html.escape(t.source)}. <b>Confidence {html.escape(t.confidence)}</b>: " \
           f"{html.escape(CONFIDENCE.get(t.confidence, ''))}.</p>"


def _schedule_rows(sched: Any) -> str:
    out = []
    for i, (lb, op, m) in enumerate(sched):
        nxt = sched[i + 1][0] if i + 1 < len(sched) else None
        lo = f"{'≥' if op == '>=' else '>'} {100 * lb:g} %" if lb > 0 else "from 0 %"
        hi = f" up to {'<' if sched[i + 1][1] == '>=' else '≤'} {100 * nxt:g} %" if nxt is not None else ""
        out.append(f"<tr><td>{lo}{hi}</td><td class='n'>{m:g}</td></tr>")
    return "".join(out)


def _appendix(ass: Assessment) -> str:
    """Every table the assessment used, with its source and confidence (the package's copies)."""
    E = html.escape
    tb = get_tables(ass.table_version)
    o: list[str] = [f"<h2>Appendix: the tables used ({E(tb.title)})</h2><p class='src'>These tables ship inside "
                    "ergocap with their provenance. The numbers are method facts; no standard text is reproduced. "
                    "Confidence: " + "; ".join(f"<b>{k}</b> {E(v)}" for k, v in CONFIDENCE.items()) + ".</p>"]
    f = tb.force
    o.append(f"<h3>A.1 {E(f.title)}</h3><table><tr><th>force level, % of MVC or of F_B</th>"
             + "".join(f"<td class='n'>{x:g}</td>" for x in f.value["mvc_pct"]) + "</tr><tr><th>Borg CR-10</th>"
             + "".join(f"<td class='n'>{x:g}</td>" for x in f.value["borg"]) + "</tr><tr><th>FoM</th>"
             + "".join(f"<td class='n'>{x:g}</td>" for x in f.value["multiplier"]) + "</tr></table>"
             f"<p>Peak rule: above {f.value['peak']['mvc_pct']:g} % for {100 * f.value['peak']['share']:g} % of the "
             f"cycle or more, FoM = {f.value['peak']['multiplier']:g}.</p>" + _prov(f))
    r = tb.repetitiveness
    rules = "; ".join(f"{m:g} when the same actions fill at least {100 * sm:g} % of the cycle or the cycle is at most "
                      f"{ct:.3g} s" for sm, ct, m in r.value["rules"])
    o.append(f"<h3>A.2 {E(r.title)}</h3><p>{E(rules)}; otherwise {r.value['default']:g}.</p>" + _prov(r))
    pm, ps = tb.posture_movements, tb.posture_schedules
    o.append(f"<h3>A.3 {E(pm.title)} and the posture multiplier</h3><table><tr><th>joint</th><th>posture or "
             "movement</th><th>schedule</th></tr>"
             + "".join(f"<tr><td>{E(m.joint)}</td><td>{E(m.name)}</td><td>{E(m.schedule)}</td></tr>" for m in pm.value)
             + "</table>" + _prov(pm))
    for name, sched in ps.value.items():
        o.append(f"<table><tr><th>schedule “{E(name)}”: share of the cycle</th><th>multiplier</th></tr>"
                 f"{_schedule_rows(sched)}</table>")
    o.append(_prov(ps))
    a = tb.additional
    o.append(f"<h3>A.4 {E(a.title)}</h3><table><tr><th>share of the cycle with additional factors</th>"
             f"<th>multiplier</th></tr>{_schedule_rows(a.value)}</table>" + _prov(a))
    rc = tb.recovery
    o.append(f"<h3>A.5 {E(rc.title)}</h3><table><tr><th>hours without adequate recovery</th>"
             + "".join(f"<td class='n'>{i}</td>" for i in range(len(rc.value))) + "</tr><tr><th>RcM</th>"
             + "".join(f"<td class='n'>{x:g}</td>" for x in rc.value) + "</tr></table>" + _prov(rc))
    du = tb.duration
    prev = 0.0
    rows = []
    for ub, m in du.value:
        rows.append(f"<tr><td>{prev:g}" + (f" to under {ub:g}" if math.isfinite(ub) else " or more") +
                    f" min</td><td class='n'>{m:g}</td></tr>")
        prev = ub
    o.append(f"<h3>A.6 {E(du.title)}</h3><table><tr><th>net repetitive minutes</th><th>DuM</th></tr>{''.join(rows)}"
             "</table>" + _prov(du))
    for k, t in (("3", tb.risk_bands_3), ("5", tb.risk_bands_5)):
        prev_s, rows = "", []
        for ub, band in t.value:
            rows.append(f"<tr><td>{prev_s}{'up to ' + format(ub, 'g') if math.isfinite(ub) else 'above'}"
                        f"{'' if math.isfinite(ub) else ' ' + format(prev, 'g')}</td><td>{_band(band)}</td></tr>")
            prev, prev_s = ub, ""
        o.append(f"<h3>A.7 {E(t.title)}</h3><table><tr><th>OCRA index</th><th>band</th></tr>{''.join(rows)}</table>"
                 + _prov(t))
    o.append(f"<h3>A.8 {E(tb.kf.title)}</h3><p>kf = {tb.kf.value:g}.</p>" + _prov(tb.kf))
    ck = tb.checklist
    if ck is not None:
        o.append(f"<h3>A.9 {E(ck.title)}</h3><p>Frequency score (actions/min → score): "
                 + E(", ".join(f"{a:g} → {b:g}" for a, b in ck.value["frequency"])) + "; posture (share of the cycle → "
                 "score), shoulder: " + E(", ".join(f"{100 * a:.0f} % → {b:g}" for a, b in ck.value["shoulder"]))
                 + "; elbow, wrist, hand: " + E(", ".join(f"{100 * a:.0f} % → {b:g}" for a, b in ck.value["joint"]))
                 + "; recovery multiplier by hours without recovery: "
                 + E(", ".join(f"{b:g}" for b in ck.value["recovery"])) + ".</p>" + _prov(ck))
    # B: EN 1005-3
    o.append("<h3>B.1 EN 1005-3 basic force limits F_B</h3><table><tr><th>activity</th><th>mean (N)</th><th>SD (N)</th>"
             "<th>F_B (N), printed</th><th>F_B (N), Eq. 4-7</th></tr>"
             + "".join(f"<tr><td>{E(x.activity)}</td><td class='n'>{x.mean_N:g}</td><td class='n'>{x.sd_N:g}</td>"
                       f"<td class='n'>{x.fb_table_N:g}</td><td class='n'>{fb_n(x.mean_N, x.sd_N):.1f}</td></tr>"
                       for x in ACTIVITIES) + "</table>"
             f"<p class='src'>Source: {E(FB_SOURCE[0])}. <b>Confidence {FB_SOURCE[1]}</b>: "
             f"{E(CONFIDENCE[FB_SOURCE[1]])}.</p>")
    if ass.torques is not None:
        lim = ass.torques["limits_Nm"]
        o.append("<h3>B.2 Joint-torque limits used</h3><table><tr><th>axis</th><th>limit (N·m)</th></tr>"
                 + "".join(f"<tr><td>{E(_words(k.removesuffix('_Nm')))}</td><td class='n'>{abs(float(v)):.2f}</td></tr>"
                           for k, v in lim.items() if k.startswith(tuple(ass.ocra)))
                 + f"</table><p class='src'>Source: {E(TORQUE_SOURCE[0])}. <b>Confidence {TORQUE_SOURCE[1]}</b>: "
                   f"{E(CONFIDENCE[TORQUE_SOURCE[1]])}.</p>")
    # C: RULA/REBA
    if ass.rula:
        o.append("<h3>C. RULA and REBA action levels</h3><table><tr><th>method</th><th>score</th><th>action level</th></tr>"
                 + "".join(f"<tr><td>{m}</td><td>{lo}" + (f"–{hi}" if hi != lo else "") + f"</td><td>{E(lab)}</td></tr>"
                           for m, levels in (("RULA", RULA_LEVELS), ("REBA", REBA_LEVELS)) for lo, hi, lab in levels)
                 + f"</table><p class='src'>Source: {E(RULA_REBA_SOURCE)}. <b>Confidence A</b>: {E(CONFIDENCE['A'])}.</p>")
    o.append(f"<h3>D. Body-region lights</h3><p>Arms: the joint multiplier of the posture multiplier (A.3): 1.0 "
             f"green, 0.7 yellow, 0.6 or less red. Trunk and neck: {E(AXIAL_SOURCE)}.</p>")
    return "".join(o)


def summary_json(ass: Assessment) -> str:
    """:meth:`Assessment.summary` as JSON (infinities written as null)."""
    return json.dumps(jsonable(ass.summary()), indent=2)
