"""The report stands alone: what was not measured next to the verdict, both torque parts,
the tables it uses in an appendix with their provenance, no raw keys or confidence tags
in the body, nothing it cites that the reader does not have."""

import html
import re
from pathlib import Path

from ergocap.ergonomics import write_html

EX = Path(__file__).resolve().parents[2] / "examples" / "upperlimb_imu_optical"


def _body_text(page: str) -> str:
    body = page.split("Appendix: the tables used")[0]
    for rx in (r"<style>.*?</style>", r"<img[^>]*>", r"<code>.*?</code>"):
        body = re.sub(rx, "", body, flags=re.S)
    return html.unescape(re.sub(r"<[^>]+>", "\n", body))


def test_the_report_stands_alone(drinking, tmp_path):
    p, rec = drinking
    ass = p.assess(rec, EX / "cup_wrench.csv")
    out = tmp_path / "r.html"
    write_html(ass, out)
    page = out.read_text()
    body = _body_text(page)
    # no internal keys, no confidence tags or "recalled" caveats, no path the reader lacks, in the body
    assert not re.findall(r"[a-z]+_[a-z_]+", body), re.findall(r"[a-z]+_[a-z_]+", body)[:10]
    assert not re.search(r"\[(A-?|B|C)\]|recalled|shared/reference|ergonomics_tables", body)
    # what was not measured is stated next to the verdict, before the OCRA breakdown
    verdict = body[body.index("Verdict"):body.index("OCRA index per upper limb")]
    assert "Not measured" in verdict and "Trunk" in verdict and "neck flexion" in verdict
    assert "scored as neutral" in verdict
    # both torque parts
    assert "external load: mean |τ|" in body and "own weight and motion" in body
    # the appendix prints every table with its provenance
    app = page.split("Appendix: the tables used")[1]
    for h in ("A.1 Force multiplier", "A.2 Repetitiveness", "A.3 Awkward postures", "A.4 Additional", "A.5 Recovery",
              "A.6 Duration", "A.7 OCRA risk bands", "A.8 Reference frequency", "B.1 EN 1005-3 basic force limits",
              "B.2 Joint-torque limits used", "C. RULA and REBA action levels", "D. Body-region lights"):
        assert h in app, h
    assert app.count("Confidence") >= 10 and "0.85" in app and "17.9" in app  # FoM at 10 %, shoulder limit at 1.75 m
    # every appendix entry the body cites exists
    for ref in set(re.findall(r"appendix (A\.\d)", body)):
        assert f"<h3>{ref} " in page, ref
    # the JSON summary says the same
    s = ass.summary()
    assert s["not_measured"]["regions"] and s["regions"]["right_elbow"]["light"] == "red"
