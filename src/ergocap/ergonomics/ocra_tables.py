"""Versioned OCRA tables (ISO 11228-3:2007 Annex C / EN 1005-5 and the updated OCRA method).

Every table ships here with its source and a confidence tag (the report prints both in
its appendix, :func:`ergocap.ergonomics.report.write_html`; the body cites the short
source and the appendix entry):

- ``A``  seen verbatim in a public source and consistent with the thesis or a second source;
- ``A-`` numbers agree with the thesis, the rule text is public, the numbers were not seen;
- ``B``  structure public, numbers from the method literature (verify against the standard);
- ``C``  recalled, low certainty.

The numbers are method facts; no standard prose is copied. Two versions are shipped:

``iso11228-3:2007``
    The standard's tables: the posture multiplier of thesis Table 8 (two schedules, the
    second one a column later), ReM 0.7/1, the coarse duration table.
``ocra-updated:2008``
    Occhipinti & Colombini's update: one posture schedule for every joint, a three-level
    ReM, the one-step-per-hour duration table (it disagrees with ISO above 480 min).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = ["Tagged", "PostureMovement", "OcraTables", "TABLES", "DEFAULT_VERSION", "get_tables", "CONFIDENCE", "THESIS"]


#: What each confidence tag means, in words (the report's appendix).
CONFIDENCE = {
    "A": "checked: the numbers appear in a public source and agree with the thesis or a second source",
    "A-": "the numbers agree with the thesis and the rule is public; the numbers themselves were not seen in a "
          "public copy of the standard",
    "B": "the structure is public; the numbers come from the method's literature: check them against the "
         "standard before relying on them",
    "C": "recalled from the method's literature, low certainty: check them against the source before relying on them",
}

#: The thesis the methods come from.
THESIS = ("G. Avallone, Preventing workers' musculoskeletal disorders with wearable inertial sensors: ergonomics "
          "and modelling of physical human-robot interactions, PhD thesis, Università di Bologna, 2023")


@dataclass(frozen=True)
class Tagged:
    """A table (any Python value) with where it comes from.

    Attributes
    ----------
    value : Any
    source : str
        Full provenance (public sources, the standard, the thesis).
    confidence : str
        ``"A"``, ``"A-"``, ``"B"`` or ``"C"`` (see the module docstring, :data:`CONFIDENCE`).
    short : str
        Short citation for a report's body (default: ``source``).
    ref : str
        The report appendix entry that prints the table (``"A.1"``).
    title : str
        What the table is, for the appendix.
    """

    value: Any
    source: str
    confidence: str
    short: str = ""
    ref: str = ""
    title: str = ""

    def cite(self) -> str:
        """Short citation and appendix entry, for a report's body (``"ISO 11228-3:2007 Annex C, appendix A.1"``)."""
        s = self.short or self.source
        return f"{s}, appendix {self.ref}" if self.ref else s

    def provenance(self) -> str:
        """Full source and what its confidence tag means, for the appendix."""
        return f"{self.source}. Confidence {self.confidence}: {CONFIDENCE.get(self.confidence, '')}"


@dataclass(frozen=True)
class PostureMovement:
    """One awkward posture or movement of the OCRA posture multiplier.

    Attributes
    ----------
    joint : str
        ``"shoulder"``, ``"elbow"``, ``"wrist"`` or ``"hand"``.
    name : str
        Label, e.g. ``"flexion >= 80°"``.
    dof : str or None
        Joint-angle DOF (``"flexion"``, ``"abduction"``, ``"pronation"``, ``"deviation"``);
        None for the hand grips, which come from the task description.
    sign : float
        +1 when the posture is the positive direction of the DOF, -1 for the negative one
        (extension, supination, radial deviation are negative in ``docs/conventions.md``).
    threshold_deg : float
        Awkward when ``sign * angle >= threshold_deg`` (or, for an excursion, when the
        movement's amplitude is at least this).
    kind : str
        ``"static"`` (the angle) or ``"excursion"`` (the amplitude of a movement, the
        elbow's flexion-extension), or ``"grip"``.
    schedule : str
        Which share→multiplier schedule applies (a key of ``OcraTables.posture_schedules``).
    """

    joint: str
    name: str
    dof: str | None
    sign: float
    threshold_deg: float
    kind: str
    schedule: str

    @property
    def key(self) -> str:
        """A stable identifier for results and rules: ``flexion_ge_80_deg``,
        ``extension_ge_20_deg``, ``flexion_extension_movement_ge_60_deg``, ``pinch``, …
        (:attr:`name` is the label for people)."""
        if self.kind == "grip":
            return self.name.split()[0]
        words = self.name.split(" >= ")[0].replace("-", "_").replace(" ", "_")
        return f"{words}_ge_{self.threshold_deg:g}_deg"


@dataclass(frozen=True)
class OcraTables:
    """All tables of one OCRA version; see :data:`TABLES`."""

    version: str
    title: str
    kf: Tagged
    force: Tagged              # {"mvc_pct": [...], "borg": [...], "multiplier": [...], "peak": {...}}
    posture_movements: Tagged  # tuple[PostureMovement, ...]
    posture_schedules: Tagged  # {name: ((lower share bound, ">=" or ">", multiplier), ...)} share in [0, 1]
    repetitiveness: Tagged     # {"rules": ((same_share_min, ct_max_s, multiplier), ...), "default": 1.0}
    additional: Tagged         # ((lower share bound, ">=" or ">", multiplier), ...)
    recovery: Tagged           # multipliers for 0..8 h without adequate recovery
    duration: Tagged           # ((upper minutes bound, multiplier), ...) upper bound exclusive
    risk_bands_3: Tagged       # ((upper index bound inclusive, band), ...)
    risk_bands_5: Tagged
    checklist: Tagged = field(default=None)  # type: ignore[assignment]


_EPM = ("epmresearch.org, The OCRA index method "
        "(http://www.epmresearch.org/html/ocra-en/C-how_to_apply_the_OCRA_index-criteria_and_methods/the_OCRA_index_method.htm)")
_ISO = "ISO 11228-3:2007 Annex C / EN 1005-5:2007"
_THESIS_T12 = f"{_ISO} (force multiplier table; thesis Table 12); {_EPM}; {THESIS}"

_FORCE = Tagged(
    {
        "mvc_pct": (5.0, 10.0, 20.0, 30.0, 40.0, 50.0),
        "borg": (0.5, 1.0, 2.0, 3.0, 4.0, 5.0),
        "multiplier": (1.0, 0.85, 0.65, 0.35, 0.20, 0.01),
        # Peak rule: peaks above 50 %MVC (Borg >= 5) for about 10 % of the cycle -> 0.01.
        "peak": {"mvc_pct": 50.0, "share": 0.10, "multiplier": 0.01},
    },
    _THESIS_T12 + ". Linear interpolation between the columns is allowed by the method; the peak rule (FoM 0.01 "
    "when the level exceeds 50 % for about 10 % of the cycle) is from the same page",
    "A-", f"{_ISO}, force multiplier", "A.1", "Force multiplier FoM against the force level",
)

# Thesis Table 8: the first group (supination, wrist flexion/extension, hook/palmar grip)
# drops at 25 % of the cycle; the second (pronation, elbow flexion-extension, wrist
# deviation, pinch) one column later, at 51 %. The shoulder follows the first schedule.
_ISO_SCHEDULES = Tagged(
    {
        "early": ((0.0, ">=", 1.0), (0.25, ">=", 0.70), (0.50, ">", 0.60), (0.80, ">", 0.50)),
        "late": ((0.0, ">=", 1.0), (0.50, ">", 0.70), (0.80, ">", 0.60)),
    },
    f"{_ISO} (posture multiplier, thesis Table 8); the shoulder on the first schedule; {THESIS}",
    "B", f"{_ISO}, posture multiplier", "A.3", "Posture multiplier PoM against the share of the cycle",
)
_UPDATED_SCHEDULES = Tagged(
    {
        "early": ((0.0, ">=", 1.0), (0.25, ">=", 0.70), (0.50, ">", 0.60), (0.80, ">", 0.50)),
        "late": ((0.0, ">=", 1.0), (0.25, ">=", 0.70), (0.50, ">", 0.60), (0.80, ">", 0.50)),
    },
    f"Occhipinti & Colombini 2007 update (one schedule for every joint), Ergonomics 50:1727; {_EPM}",
    "B", "updated OCRA, posture multiplier", "A.3", "Posture multiplier PoM against the share of the cycle",
)


def _movements(late: str) -> tuple[PostureMovement, ...]:
    M = PostureMovement
    return (
        M("shoulder", "flexion >= 80°", "flexion", +1, 80.0, "static", "early"),
        M("shoulder", "abduction >= 45°", "abduction", +1, 45.0, "static", "early"),
        M("shoulder", "extension >= 20°", "flexion", -1, 20.0, "static", "early"),
        M("elbow", "supination >= 60°", "pronation", -1, 60.0, "static", "early"),
        M("elbow", "pronation >= 60°", "pronation", +1, 60.0, "static", late),
        M("elbow", "flexion-extension movement >= 60°", "flexion", +1, 60.0, "excursion", late),
        M("wrist", "flexion >= 45°", "flexion", +1, 45.0, "static", "early"),
        M("wrist", "extension >= 45°", "flexion", -1, 45.0, "static", "early"),
        M("wrist", "ulnar deviation >= 20°", "deviation", +1, 20.0, "static", late),
        M("wrist", "radial deviation >= 20°", "deviation", -1, 20.0, "static", late),
        M("hand", "hook grip", None, +1, 0.0, "grip", "early"),
        M("hand", "palmar grip (wide span)", None, +1, 0.0, "grip", "early"),
        M("hand", "pinch", None, +1, 0.0, "grip", late),
    )


_THRESH_SRC = (f"{_ISO} (awkward postures; thesis Table 8 and 3.1.1); shoulder flexion >= 80°, abduction >= 45°, "
               f"extension >= 20° from the OCRA manuals (Occhipinti & Colombini); {THESIS}")

_RISK3 = Tagged(
    ((2.2, "green"), (3.5, "yellow"), (float("inf"), "red")),
    f"{_ISO} risk bands (<= 2.2 acceptable, 2.3-3.5 borderline, > 3.5 not acceptable); thesis 3.1.1",
    "A", f"{_ISO}, risk bands", "A.7", "OCRA risk bands",
)
_RISK5 = Tagged(
    ((2.2, "green"), (3.5, "yellow"), (4.5, "light_red"), (9.0, "red"), (float("inf"), "purple")),
    "ISO/TR 12295:2014; Colombini & Occhipinti 2017 (five bands)",
    "B", "ISO/TR 12295:2014, five bands", "A.7", "OCRA risk bands (five-band reading)",
)
_RECOVERY = Tagged(
    (1.00, 0.90, 0.80, 0.70, 0.60, 0.45, 0.25, 0.10, 0.00),
    f"{_ISO} recovery multiplier (values as in the thesis); concept: IBV, Ergo/IBV FAQ id=12; adequate recovery = "
    "a work:recovery ratio of at least 5:1 within each hour",
    "A-", f"{_ISO}, recovery multiplier", "A.5", "Recovery multiplier RcM against the hours without adequate recovery",
)
_ADDITIONAL = Tagged(
    ((0.0, ">=", 1.00), (0.25, ">=", 0.95), (0.50, ">", 0.90), (0.80, ">", 0.80)),
    f"{_ISO} additional-factors multiplier; {_EPM}",
    "B", f"{_ISO}, additional factors", "A.4", "Additional-factors multiplier AdM against the share of the cycle",
)
_KF = Tagged(30.0, f"{_ISO}; {_EPM}; msdprevention.com ('base frequency of 30 actions per minute'); thesis Eq. 3", "A",
             f"{_ISO}, constant of frequency", "A.8", "Reference frequency kf (actions per minute)")

# Revised OCRA checklist item scores (§1.9); only what the index inputs can feed.
_CHECKLIST = Tagged(
    {
        "frequency": ((20.0, 0.0), (30.0, 1.0), (40.0, 3.0), (50.0, 4.0), (60.0, 6.0), (70.0, 8.0), (70.0001, 10.0)),
        "force_moderate": ((1 / 3, 2.0), (0.5, 4.0), (0.8, 6.0), (1.0, 8.0)),
        "shoulder": ((1 / 3, 6.0), (2 / 3, 12.0), (1.0, 24.0)),
        "joint": ((1 / 3, 2.0), (2 / 3, 4.0), (1.0, 8.0)),
        "stereotypy": {"high": 3.0, "moderate": 1.5},
        "additional": ((1 / 3, 2.0), (2 / 3, 3.0)),
        "recovery": (1.00, 1.05, 1.12, 1.20, 1.33, 1.48, 1.70, 2.00, 2.50),
        "duration": ((120.0, 0.5), (240.0, 0.75), (481.0, 1.0), (float("inf"), 1.5)),
        "bands": ((7.5, "green"), (11.0, "yellow"), (14.0, "light_red"), (22.5, "red"), (float("inf"), "purple")),
    },
    "revised OCRA checklist: Colombini et al., Med Lav 2011;102; Regione Lombardia guidelines, Tabella B.8 (recovery "
    "multipliers, seen verbatim); item scores from the OCRA checklist manuals (epmresearch.org); the strong-force "
    "and duration items are recalled values",
    "B", "revised OCRA checklist (Colombini et al. 2011)", "A.9", "OCRA checklist item scores",
)

TABLES: dict[str, OcraTables] = {
    "iso11228-3:2007": OcraTables(
        version="iso11228-3:2007",
        title="ISO 11228-3:2007 Annex C / EN 1005-5:2007",
        kf=_KF,
        force=_FORCE,
        posture_movements=Tagged(_movements("late"), _THRESH_SRC, "B", f"{_ISO}, awkward postures", "A.3",
                                 "Awkward postures and movements"),
        posture_schedules=_ISO_SCHEDULES,
        repetitiveness=Tagged(
            # same actions for >= 50 % of the cycle, or a cycle of 15 s or less -> 0.7
            {"rules": ((0.50, 15.0, 0.70),), "default": 1.0},
            f"{_ISO} repetitiveness multiplier (0.7 when the same actions fill half the cycle or more, or the cycle "
            "is 15 s or shorter); thesis 3.1.1",
            "A-", f"{_ISO}, repetitiveness multiplier", "A.2", "Repetitiveness multiplier ReM",
        ),
        additional=_ADDITIONAL,
        recovery=_RECOVERY,
        duration=Tagged(
            ((120.0, 2.0), (240.0, 1.5), (481.0, 1.0), (float("inf"), 0.5)),
            f"{_ISO} duration multiplier (coarse table)",
            "B", f"{_ISO}, duration multiplier", "A.6", "Duration multiplier DuM against the net repetitive minutes",
        ),
        risk_bands_3=_RISK3,
        risk_bands_5=_RISK5,
        checklist=_CHECKLIST,
    ),
    "ocra-updated:2008": OcraTables(
        version="ocra-updated:2008",
        title="Updated OCRA (Occhipinti & Colombini 2007, Ergonomics 50:1727; Med Lav 2008)",
        kf=_KF,
        force=_FORCE,
        posture_movements=Tagged(_movements("late"), _THRESH_SRC, "B", f"{_ISO}, awkward postures", "A.3",
                                 "Awkward postures and movements"),
        posture_schedules=_UPDATED_SCHEDULES,
        repetitiveness=Tagged(
            # > 80 % same actions or CT < 8 s -> 0.70; 51-80 % or CT 8-15 s -> 0.85
            {"rules": ((0.80, 8.0 - 1e-9, 0.70), (0.51, 15.0, 0.85)), "default": 1.0},
            "Occhipinti & Colombini 2007, Ergonomics 50:1727 (three-level repetitiveness multiplier)",
            "B", "updated OCRA, repetitiveness multiplier", "A.2", "Repetitiveness multiplier ReM",
        ),
        additional=_ADDITIONAL,
        recovery=_RECOVERY,
        duration=Tagged(
            ((60.0, 2.0), (120.0, 1.7), (180.0, 1.5), (240.0, 1.3), (300.0, 1.2), (360.0, 1.1),
             (420.0, 1.0), (480.0, 1.0), (540.0, 0.95), (600.0, 0.90), (660.0, 0.85), (720.0, 0.80),
             (float("inf"), 0.75)),
            "updated one-step-per-hour duration table (Occhipinti & Colombini 2007/2008; Med Lav 2008 confirms one "
            "step per hour, the values are recalled)",
            "C", "updated OCRA, duration multiplier", "A.6", "Duration multiplier DuM against the net repetitive minutes",
        ),
        risk_bands_3=_RISK3,
        risk_bands_5=_RISK5,
        checklist=_CHECKLIST,
    ),
}

DEFAULT_VERSION = "iso11228-3:2007"


def get_tables(version: str = DEFAULT_VERSION) -> OcraTables:
    """The tables of one version.

    Raises
    ------
    KeyError
        Naming the known versions.
    """
    try:
        return TABLES[version]
    except KeyError:
        raise KeyError(f"unknown OCRA table_version {version!r}; known: {', '.join(TABLES)}") from None
