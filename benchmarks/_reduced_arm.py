"""The reduced 7-DoF arm of the upperlimb_imu_optical subject, built from its optical trials (benchmarks, tests)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ergocap.kinematics.reduced_arm import DOFS, ReducedArm, build_reduced_arm, functional_axes
from ergocap.rotations import as_matrix
from ergocap.validation.optical import optical_joint_angles
from ergocap.validation.upperlimb import load_trial

#: The technical marker clusters, three per segment (the thesis's "3 virtual markers per segment").
CLUSTERS = {"UA1": "upper_arm", "UA2": "upper_arm", "UA3": "upper_arm", "LA1": "forearm", "LA2": "forearm",
            "LA3": "forearm", "HA1": "hand", "HA2": "hand", "HA3": "hand"}
#: Functional trials per movement, in order of preference; the first whose optical take spans
#: at least 40° of the movement is used (the optical take of 02_eFlexCali holds 2° of elbow flexion).
FUNCTIONAL = {"elbow_flexion": ((2, 6, 11), ("upper_arm", "forearm"), "right_elbow_flexion"),
              "elbow_pronation": ((3, 12), ("upper_arm", "forearm"), "right_elbow_pronation"),
              "wrist_flexion": ((4, 16), ("forearm", "hand"), "right_wrist_flexion"),
              "wrist_deviation": ((5, 17), ("forearm", "hand"), "right_wrist_deviation")}


def build_subject_arm(root: Path) -> tuple[ReducedArm, dict]:
    """Static trial 01 + functional trials (optical) → the subject's reduced arm, and which trials were used."""
    used, trials = {}, {}
    for mv, (nums, (p, c), dof) in FUNCTIONAL.items():
        for n in nums:
            tr = load_trial(root, n)
            a = optical_joint_angles(tr.optical)[dof]
            span = float(np.degrees(np.nanpercentile(a, 98) - np.nanpercentile(a, 2)))
            if span >= 40.0:
                trials[mv] = (tr.optical.segment(p), tr.optical.segment(c))
                used[mv] = {"trial": tr.name, "range_deg": span}
                break
    axes, quality = functional_axes(trials)
    st = load_trial(root, 1)
    m = st.markers.marker
    R = {k: as_matrix(st.optical.segment(k)) for k in ("upper_arm", "forearm", "hand")}
    arm = build_reduced_arm({n: m(n) for n in CLUSTERS}, R, m("GHJC"), 0.5 * (m("EL") + m("EM")),
                            0.5 * (m("US") + m("RS")), axes, CLUSTERS,
                            {"static": st.name, "functional": used, "axes_quality": quality})
    return arm, used


def fit_trial(arm: ReducedArm, root: Path, number: int, every: int = 1):
    """Fit one trial's markers (every ``every``-th frame); returns (fit, ISB angles (N, 7), trial)."""
    tr = load_trial(root, number)
    m = tr.markers.marker
    sl = slice(None, None, every)
    isb = optical_joint_angles(tr.optical)
    q_isb = np.stack([isb[f"right_{j}_{d}"] for j, d in DOFS], axis=1)[sl]
    R_th = as_matrix(tr.optical.segment("chest"))[sl]
    f = arm.fit({n: m(n)[sl] for n in CLUSTERS}, R_th, m("GHJC")[sl], q_isb)
    return f, q_isb, tr
