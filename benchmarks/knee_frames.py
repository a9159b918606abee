"""Bone frames on the three full legs of knee_full_bones: misalignment (Table 5), its stability
against where the slices start and how long the cut is (Fig. 2), and the 5.4 alignment of
a partial knee into marker frames (flexion recovered), plus the SSM frames' sensitivity
to where the segmentation ends.

For every leg: standard frames on the full bones (Tables 3-4, automatic landmarks), the
automatic frames (Tables 1-2) on the bones cut to their distal / proximal 100 mm,
``q_AUTO_STD`` and ``p_AUTO_STD`` (mm, in the automatic frame), Eq. 1 with R = 50 mm, and
the means over the legs (Markley). The lateral malleolus is the tibia files' fibula; the
ICL leg is also run with the fibular-notch proxy, to show what the proxy costs.

Stability (Fig. 2): slices from the distal-most point, 30, 40 (ergocap's default) and
50 mm above it (tibia: below its top), every slice up to the cut; the cut from 40 to
200 mm in 5 mm steps. A failed frame (a condyle sphere fit that is no sphere) is a gap.

Alignment (5.4): virtual skin markers GT, KNL, KNM, ANL, ANM on a leg whose tibia is
flexed by a known angle about the femur's condyle axis; the misalignment is the mean of
the *other* legs (leave one leg out); reported: the flexion found and how far the
partial femur and tibia land from where they are (vertex RMS).

    python benchmarks/knee_frames.py [--img docs/img] [--tables /tmp/knee_frames.md]

Prints one JSON line. About 2 minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import SHARED, machine  # noqa: E402

from ergocap.knee.marker_frames import align_knee, flexed_leg_markers  # noqa: E402
from ergocap.knee.mesh_io import load_knee_dir, read_mesh, split_tibia_fibula  # noqa: E402
from ergocap.knee.misalignment import MisalignmentConfig, leg_misalignment, mean_misalignment, stability  # noqa: E402
from ergocap.knee.partial_frames import femur_partial_frame  # noqa: E402
from ergocap.knee.slicing import cut_mesh, cut_to_knee  # noqa: E402
from ergocap.knee.thesis_tables import TABLE_5  # noqa: E402

FULL = SHARED / "data" / "knee_full_bones"
SSM = SHARED / "data" / "knee_ssm" / "meshes"
LEGS = (("ICL right (adult)", "ICL_MRI_{}_r", "right"), ("JIA right (adolescent)", "JIA_MRI_{}_r", "right"),
        ("JIA left (adolescent)", "JIA_MRI_{}_l", "left"))
CUTS_M = np.arange(0.040, 0.2001, 0.005)
STARTS_M = (0.0, 0.030, 0.040, 0.050)  # the thesis's three and ergocap's default (40 mm)


def _leg(name, pat, side):
    fem = read_mesh(FULL / (pat.format("femur") + ".ply"))
    tib = read_mesh(FULL / (pat.format("tibia") + ".ply"))
    return fem, tib


def _row(r) -> dict:
    return {"leg": r.name, "femur": r.femur.to_dict(), "tibia": r.tibia.to_dict(), "femur_dp_mm": 1e3 * r.femur_dp_m,
            "tibia_dp_mm": 1e3 * r.tibia_dp_m, "lateral_malleolus_from": r.lateral_malleolus_from,
            "head_radius_mm": 1e3 * r.details["femur_standard"].head.radius}


def alignment(legs, res) -> list[dict]:
    out = []
    for k, ((name, _, side), (fem, tib), r) in enumerate(zip(LEGS, legs, res)):
        others = [x for j, x in enumerate(res) if j != k]
        mf, mt = mean_misalignment([o.femur for o in others]), mean_misalignment([o.tibia for o in others])
        for flex in (0.0, 30.0, 60.0):
            mk, R, t, t_only = flexed_leg_markers(r, fem, tib, flex)
            al = align_knee(r.femur_auto, r.tibia_auto, mk, side, mf, mt)
            pf = cut_to_knee(fem, "femur", 0.1).vertices
            pt = cut_to_knee(t_only, "tibia", 0.1).vertices
            ef = np.sqrt(np.mean(np.sum((pf @ al.femur_R.T + al.femur_t - pf) ** 2, 1)))
            et = np.sqrt(np.mean(np.sum((pt @ al.tibia_R.T + al.tibia_t - (pt @ R.T + t)) ** 2, 1)))
            out.append({"leg": name, "flexion_true_deg": flex, "flexion_found_deg": al.flexion_deg,
                        "femur_placement_rms_mm": 1e3 * ef, "tibia_placement_rms_mm": 1e3 * et,
                        "tibia_dp_mm": 1e3 * al.tibia_dp_m})
    return out


def ssm_cut_sensitivity() -> dict:
    if not SSM.is_dir():
        return {}
    knees = load_knee_dir(SSM)
    out = {}
    for cut in (0.005, 0.010, 0.020):
        ang, org = [], []
        for i in range(0, 80, 4):
            fm = trimesh.Trimesh(knees.vertices_m["femur"][i], knees.faces["femur"], process=False)
            a = femur_partial_frame(fm, "right").frame
            top = fm.vertices[:, 2].max()
            b = femur_partial_frame(cut_mesh(fm, [0, 0, 1], [0, 0, top - cut]), "right").frame
            R = b.axes.T @ a.axes
            ang.append(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))
            org.append(1e3 * np.linalg.norm(b.origin - a.origin))
        out[f"{1e3 * cut:g} mm"] = {"angle_deg_median": float(np.median(ang)), "angle_deg_max": float(np.max(ang)),
                                    "origin_mm_median": float(np.median(org)), "origin_mm_max": float(np.max(org))}
    return out


def figure(img: Path, stab: dict) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    img.mkdir(parents=True, exist_ok=True)
    fig, axs = plt.subplots(2, len(STARTS_M), figsize=(14, 6.2), sharex=True, sharey="row")
    for r, bone in enumerate(("femur", "tibia")):
        for c, s in enumerate(STARTS_M):
            ax = axs[r, c]
            for name in stab:
                ax.plot(1e3 * CUTS_M, 1e3 * np.asarray(stab[name][bone][c]), "-o", ms=2.5, label=name)
            ax.axvline(80, color="k", lw=0.6, ls=":")
            ax.axhline(1e3 * np.sqrt(2 * 0.05**2 * 4 / 3), color="grey", lw=0.6, ls="--")  # a frame turned over
            ax.set_title(f"{bone}: slices from {1e3 * s:g} mm {'above the distal-most point' if bone == 'femur' else 'below the top'}",
                         fontsize=8)
            ax.grid(alpha=0.3)
            if c == 0:
                ax.set_ylabel("platonic distance, Eq. 1 (mm)")
            if r == 1:
                ax.set_xlabel("length of the cut bone (mm)")
    axs[0, 0].legend(fontsize=7)
    fig.suptitle("Automatic frame of the cut bone against the standard frame of the full bone (Fig. 2), R = 50 mm", fontsize=9)
    fig.tight_layout()
    fig.savefig(img / "knee_stability.png", dpi=110)
    plt.close(fig)
    return "knee_stability.png"


def tables_md(rows, mean_f, mean_t, icl_proxy, stab, al, cut) -> str:
    L = ["| leg | bone | q_AUTO_STD (w, x, y, z) | angle ° | axis × angle ° (x, y, z) | p_AUTO_STD mm (x, y, z) | Eq. 1 mm |",
         "|---|---|---|---|---|---|---|"]
    for r in rows + ([icl_proxy] if icl_proxy else []):
        for b in ("femur", "tibia"):
            m = r[b]
            q, rv, p = m["q_AUTO_STD"], m["rotvec_deg"], 1e3 * np.asarray(m["p_AUTO_STD_m"])
            leg = r["leg"] + (" — lateral malleolus: fibular-notch proxy" if r is icl_proxy and b == "tibia" else "")
            if r is icl_proxy and b == "femur":
                continue
            L.append(f"| {leg} | {b} | ({q[0]:.4f}, {q[1]:.4f}, {q[2]:.4f}, {q[3]:.4f}) | {m['angle_deg']:.2f} | "
                     f"({rv[0]:.1f}, {rv[1]:.1f}, {rv[2]:.1f}) | ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) | {r[b + '_dp_mm']:.2f} |")
    for b, m in (("femur", mean_f), ("tibia", mean_t)):
        q, p = m["q_AUTO_STD"], 1e3 * np.asarray(m["p_AUTO_STD_m"])
        L.append(f"| **mean of the 3 legs** | {b} | **({q[0]:.4f}, {q[1]:.4f}, {q[2]:.4f}, {q[3]:.4f})** | {m['angle_deg']:.2f} | "
                 f"({m['rotvec_deg'][0]:.1f}, {m['rotvec_deg'][1]:.1f}, {m['rotvec_deg'][2]:.1f}) | "
                 f"**({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f})** | |")
    for b in ("femur", "tibia"):
        q = np.asarray(TABLE_5[b]["q"])
        qc = q if q[0] >= 0 else -q
        ang = np.degrees(2 * np.arccos(min(1.0, abs(q[0]))))
        p = TABLE_5[b]["p_mm"]
        L.append(f"| thesis Table 5 (7 legs; printed w < 0, shown as −q) | {b} | ({qc[0]:.4f}, {qc[1]:.4f}, {qc[2]:.4f}, {qc[3]:.4f}) | "
                 f"{ang:.2f} | | ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) | |")
    L.append("")
    L.append("Eq. 1 distance (mm) after an 80 mm cut, mean of the 3 legs, by slice start (the thesis: 12.40, 11.64, 8.33 mm):")
    L.append("")
    L.append("| bone | " + " | ".join(f"slices from {1e3 * s:g} mm" for s in STARTS_M) + " |")
    L.append("|---|" + "---|" * len(STARTS_M))
    k80 = int(np.argmin(np.abs(CUTS_M - 0.080)))
    for b in ("femur", "tibia"):
        vals = [np.nanmean([np.asarray(stab[n][b][c])[k80:].mean() for n in stab]) for c in range(len(STARTS_M))]
        L.append(f"| {b} (mean over cuts ≥ 80 mm) | " + " | ".join(f"{1e3 * v:.2f}" for v in vals) + " |")
    L.append("")
    L.append("| leg | flexion set ° | flexion found ° | femur placed, RMS mm | tibia placed, RMS mm | Eq. 1 residual mm |")
    L.append("|---|---|---|---|---|---|")
    for a in al:
        L.append(f"| {a['leg']} | {a['flexion_true_deg']:.0f} | {a['flexion_found_deg']:.1f} | {a['femur_placement_rms_mm']:.2f} | "
                 f"{a['tibia_placement_rms_mm']:.2f} | {a['tibia_dp_mm']:.2f} |")
    L.append("")
    L.append("| top of the SSM femur cut off | frame rotation ° median / max | origin shift mm median / max |")
    L.append("|---|---|---|")
    for k, v in cut.items():
        L.append(f"| {k} | {v['angle_deg_median']:.2f} / {v['angle_deg_max']:.2f} | {v['origin_mm_median']:.2f} / {v['origin_mm_max']:.2f} |")
    return "\n".join(L) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--img", type=Path, default=None)
    ap.add_argument("--tables", type=Path, default=None)
    a = ap.parse_args()
    if not FULL.is_dir():
        print(json.dumps({"skipped": f"{FULL} not found"}))
        return
    t0 = time.perf_counter()
    legs = [_leg(*leg) for leg in LEGS]
    res = [leg_misalignment(name, f, t, side) for (name, _, side), (f, t) in zip(LEGS, legs)]
    rows = [_row(r) for r in res]
    mean_f = mean_misalignment([r.femur for r in res]).to_dict()
    mean_t = mean_misalignment([r.tibia for r in res]).to_dict()
    # The ICL leg without its fibula: the tibial proxy of the lateral malleolus.
    icl_t, _ = split_tibia_fibula(legs[0][1])
    icl_proxy = _row(leg_misalignment(LEGS[0][0], legs[0][0], icl_t, "right", config=MisalignmentConfig()))
    stab: dict = {}
    for (name, _, side), (fem, tib), r in zip(LEGS, legs, res):
        fs, ts = r.details["femur_standard"], r.details["tibia_standard"]
        t_only, _ = split_tibia_fibula(tib)
        stab[name] = {
            "femur": stability(fem, "femur", r.femur_std, side, fs.long_axis, CUTS_M, STARTS_M).tolist(),
            "tibia": stability(t_only, "tibia", r.tibia_std, side, ts.long_axis, CUTS_M, STARTS_M,
                               femur_origin=r.femur_auto.origin).tolist()}
    al = alignment(legs, res)
    cut = ssm_cut_sensitivity()
    files = [figure(a.img, stab)] if a.img else []
    if a.tables:
        a.tables.write_text(tables_md(rows, mean_f, mean_t, icl_proxy, stab, al, cut))
    print(json.dumps({"benchmark": "knee_frames", "machine": machine(), "legs": rows, "mean_femur": mean_f,
                      "mean_tibia": mean_t, "icl_fibular_notch_proxy": icl_proxy, "stability_cuts_mm": (1e3 * CUTS_M).tolist(),
                      "stability_starts_mm": [1e3 * s for s in STARTS_M], "stability_mm": stab, "alignment": al,
                      "ssm_cut_sensitivity": cut, "figures": files, "wall_s": time.perf_counter() - t0}))


if __name__ == "__main__":
    main()
