"""The muscle section of the assessment report: the force multiplier per limb and the muscles that drive it."""

from __future__ import annotations

import html
from typing import Mapping

from .force_multiplier import MuscleForce

__all__ = ["muscles_html"]


def muscles_html(forces: Mapping[str, MuscleForce]) -> str:
    """HTML fragment (``<h2>`` section) for :func:`ergocap.ergonomics.report.write_html`."""
    E = html.escape
    parts = ["<h2>Force multiplier from muscle activity</h2>",
             "<p>Muscle activations by static optimisation (Σ a², thesis Eq. 9 with p = 2) on an open "
             "musculoskeletal model, from the recorded joint angles and hand load; %MVC of a joint = time mean of "
             "its most active muscle (thesis Eq. 10); the limb's FoM is its worst joint's (Table 12).</p>"]
    for limb, f in forces.items():
        parts.append(f"<h3>{E(limb)} limb — FoM {f.multiplier:.2f} ({E(f.joint)})</h3>")
        parts.append("<table><tr><th>joint</th><th>mean %MVC</th><th>FoM</th></tr>")
        for j, v in f.joint_mvc_pct.items():
            b = "<b>" if j == f.joint else ""
            parts.append(f"<tr><td>{b}{E(j)}</td><td class='n'>{v:.1f}</td>"
                         f"<td class='n'>{f.joint_multiplier[j]:.2f}</td></tr>")
        parts.append("</table><table><tr><th>driving muscle</th><th>mean %MVC</th><th>peak %MVC</th>"
                     "<th>most active of the joint (% of time)</th></tr>")
        for d in f.drivers:
            parts.append(f"<tr><td>{E(d['muscle'])}</td><td class='n'>{d['mean_pct']:.1f}</td>"
                         f"<td class='n'>{d['peak_pct']:.1f}</td><td class='n'>{100 * d['share_most_active']:.0f}</td></tr>")
        parts.append(f"</table><p class='src'>{E(f.model)}; {E(f.how)}</p>")
        for n in f.notes:
            parts.append(f"<p class='src'>{E(n)}</p>")
    return "".join(parts)
