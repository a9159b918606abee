"""Which ergocap segment drives which body of an OpenSim model, and the model's N-pose.

ergocap's joint angles are zero in the **N-pose** (standing, arms along the body, palms
facing the thighs, thumbs forward; ``docs/conventions.md``). An OpenSim model's zero is
its **default pose** (every coordinate at ``default_value``), which is not always the
N-pose: the Rajagopal 2015 model stands with its palms forward (forearm fully supinated,
``pro_sup = 0``), so ergocap's N-pose is ``pro_sup = 90°`` there. A profile records,
per model, the segment → body map and the coordinate values of the N-pose where they
differ from the defaults, with what each coordinate cannot follow. The motion mapping
(:mod:`ergocap.export.model_motion`) puts every mapped body at its N-pose orientation
when ergocap's segment is at its neutral orientation, as OpenSense's IMUPlacer puts the
model in its default pose for the calibration frame.

Models without a profile get the body map from :data:`BODY_CANDIDATES` (the body names
OpenSim's gait and upper-limb models use) and their default pose as the N-pose (a note
says so).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

from ..segments import SEGMENTS
from .osim_model import OsimModel

__all__ = ["ModelProfile", "PROFILES", "BODY_CANDIDATES", "profile_for"]


@dataclass(frozen=True)
class ModelProfile:
    """How ergocap's body drives one OpenSim model.

    Attributes
    ----------
    name : str
        The profile's name (``"Rajagopal2015"``, ``"arm26"``, ``"generic"``).
    body_map : dict of str to str
        ergocap segment → model body; segments absent from the map drive nothing.
    npose_deg : dict of str to float
        Coordinate values in the N-pose where they differ from the defaults (degrees for
        rotational coordinates, metres for translational ones).
    notes : dict of str to str
        What a coordinate (or a joint, by the ergocap joint's name) cannot follow.
    generic : bool
        True when the map was guessed from body names and the N-pose is the default pose.
    """

    name: str
    body_map: Mapping[str, str]
    npose_deg: Mapping[str, float] = field(default_factory=dict)
    notes: Mapping[str, str] = field(default_factory=dict)
    generic: bool = False


def _sides(template: Mapping[str, str]) -> dict[str, str]:
    """``{"right_thigh": "femur_r", "left_thigh": "femur_l", …}`` from ``{"thigh": "femur_{s}"}``."""
    out = {}
    for kind, body in template.items():
        for side, s in (("right", "r"), ("left", "l")):
            out[f"{side}_{kind}"] = body.format(s=s)
    return out


_RAJAGOPAL_NOTES = {
    "knee_angle": "one coordinate: the tibia's ab/adduction, rotation and translations are splines of the "
                  "flexion (walker knee); ergocap's knee abduction and rotation are not followed",
    "ankle_angle": "one coordinate about an oblique talocrural axis; subtalar and MTP are locked in the model, "
                   "so ergocap's ankle inversion and rotation are not followed",
    "pro_sup": "0° is full supination (the model's default pose, palms forward) and 90° is ergocap's neutral "
               "(thumbs forward); its range ends there, so pronation past neutral is clamped",
    "wrist_flex": "locked in the model (unlock it to follow ergocap's wrist flexion)",
    "wrist_dev": "locked in the model (unlock it to follow ergocap's wrist deviation)",
    "elbow_flex": "one coordinate about the model's oblique humero-ulnar axis; ergocap's carrying-angle "
                  "change is not followed",
    "pelvis_tx": "ergocap estimates no translation of the root: the model's default",
    "pelvis_ty": "ergocap estimates no translation of the root: the model's default",
    "pelvis_tz": "ergocap estimates no translation of the root: the model's default",
}

#: Profiles of the models the project validates against, by a lower-case fragment of the model's name.
PROFILES: dict[str, ModelProfile] = {
    "rajagopal": ModelProfile(
        "Rajagopal2015",
        {"pelvis": "pelvis", "chest": "torso",
         **_sides({"thigh": "femur_{s}", "shank": "tibia_{s}", "foot": "calcn_{s}",
                   "upper_arm": "humerus_{s}", "forearm": "radius_{s}", "hand": "hand_{s}"})},
        {"pro_sup_r": 90.0, "pro_sup_l": 90.0},
        {f"{k}_{s}" if not k.startswith("pelvis") else k: v for k, v in _RAJAGOPAL_NOTES.items() for s in "rl"},
    ),
    "arm26": ModelProfile(
        "arm26",
        {"chest": "base", "right_upper_arm": "r_humerus", "right_forearm": "r_ulna_radius_hand"},
        {},
        {"r_shoulder_elev": "one coordinate (elevation in a near-sagittal plane, i.e. flexion); ergocap's "
                            "shoulder abduction and rotation are not followed",
         "r_elbow_flex": "one coordinate; the forearm and hand are one body with no pronation, so ergocap's "
                         "pronation and wrist are not followed, and the model's default forearm (which cannot "
                         "pronate) stands for ergocap's neutral forearm"},
    ),
}

#: Body names tried, in order, for each segment kind of a model without a profile.
BODY_CANDIDATES: dict[str, tuple[str, ...]] = {
    "pelvis": ("pelvis", "Pelvis", "hips"),
    "chest": ("torso", "thorax", "Thorax", "trunk", "chest"),
    "head": ("head", "skull"),
    "upper_arm": ("humerus_{s}", "{s}_humerus", "humerus{s}", "upperarm_{s}"),
    "forearm": ("radius_{s}", "{s}_radius", "{s}_ulna_radius_hand", "ulna_radius_{s}", "ulna_{s}", "{s}_ulna", "forearm_{s}"),
    "hand": ("hand_{s}", "{s}_hand", "hand{s}"),
    "thigh": ("femur_{s}", "{s}_femur", "femur{s}", "thigh_{s}"),
    "shank": ("tibia_{s}", "{s}_tibia", "tibia{s}", "shank_{s}"),
    "foot": ("calcn_{s}", "{s}_calcn", "foot_{s}", "{s}_foot"),
}


def profile_for(model: OsimModel) -> ModelProfile:
    """The profile of ``model``: a known one by name, else a body map guessed from body names.

    A known profile keeps only the bodies the model has (a trimmed or renamed copy of a
    known model still maps what it can).
    """
    lname = model.name.lower()
    for key, prof in PROFILES.items():
        if key in lname:
            bm = {s: b for s, b in prof.body_map.items() if b in model.joints}
            return ModelProfile(prof.name, bm, {k: v for k, v in prof.npose_deg.items() if k in model.coordinates},
                                prof.notes, False)
    bm: dict[str, str] = {}
    for seg, d in SEGMENTS.items():
        for cand in BODY_CANDIDATES.get(d.kind, ()):
            name = cand.format(s=d.side[:1]) if d.side else cand
            if name in model.joints and name not in bm.values():
                bm[seg] = name
                break
    return ModelProfile("generic", bm, {}, {}, True)
