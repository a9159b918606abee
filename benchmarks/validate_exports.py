#!/usr/bin/env python3
"""Validation of the exports (docs/exports.md): the Rajagopal .mot against OpenSense, the
OpenSim round trip on the virtual markers, the mapping tables and the BVH screenshot.

    python benchmarks/validate_exports.py [--ik-step N] [--skip-ik] [--only TAKES] [--causes] [--update-doc docs/exports.md]

1. ``opensense_walking``: our kinematics (benchmarks/_walking.py: N-pose on 0-2 s) as
   Rajagopal 2015 coordinates (``ergocap.export.MotionMapping``), against OpenSim 4.6
   OpenSense's ``ik_full.mot``: absolute RMS (no offset removed) and mean difference per
   coordinate over the whole trial, the standing part's mean difference (the two
   pipelines' neutral poses: our N-pose average over 0-2 s, IMUPlacer's frame 0), and the
   same with our calibration on frame 0 alone. Floors: hip_flexion ≤ 8°, knee_angle ≤ 5°,
   ankle_angle ≤ 5° RMS, both sides.
2. Round trip: OpenSim's ScaleTool + InverseKinematicsTool on the exported markers
   (``--opensim-dir``), every ``--ik-step``-th frame, for each ``--markers-follow``: the
   model (anatomical markers), ergocap's measured joint rotations (``joints``) and its
   measured segment orientations (``measured``), both on the weighted IK clusters; walking
   on Rajagopal, the bundled drinking trial on Rajagopal and Arm26 (``--only`` picks some:
   walking, drinking-rajagopal, drinking-arm26). Floor: ≤ 2° RMS per fitted coordinate.
   ``--causes`` adds the diagnosis of the measured markers' miss (the markers of the first
   round trip, on the same skeleton turned by the model's own orientations, the clusters
   with equal weights), every 40th frame.
3. Mapping tables (Rajagopal, full suit; Arm26, arm suit), the marker table, the BVH
   skeleton drawn from an independent parser's joint positions (bvhio), a figure of the
   walking coordinates.

Prints a summary, then ONE JSON line.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import REPO, SHARED, WALKING, emit, machine, read_mot  # noqa: E402
from _walking import load_opensense, load_recording, load_suit, run_pipeline  # noqa: E402

RAJAGOPAL = WALKING / "Rajagopal_2015.osim"
ARM26 = SHARED / "data" / "musculoskeletal" / "arm26" / "arm26.osim"
UPPER = REPO / "examples" / "upperlimb_imu_optical"
IMG = REPO / "docs" / "img" / "exports"
FLOORS_DEG = {"hip_flexion": 8.0, "knee_angle": 5.0, "ankle_angle": 5.0}
COMPARED = ["hip_flexion", "hip_adduction", "hip_rotation", "knee_angle", "ankle_angle"]
STANDING_S = (0.0, 4.5)  # OpenSense's angles move by < 1° until 4.5 s
TAKES = {"walking": "opensense_walking → Rajagopal 2015", "drinking-rajagopal": "drinking (bundled) → Rajagopal 2015",
         "drinking-arm26": "drinking (bundled) → Arm26"}


def walking_vs_opensense() -> dict:
    from ergocap.export import MotionMapping, read_osim

    rec, suit = load_recording(), load_suit()
    ref = load_opensense()
    model = read_osim(RAJAGOPAL)
    out = {}
    for tag, window, absorb in (("npose_0_2s", (0.0, 2.0), True), ("frame0", (0.0, 0.025), True),
                                ("fit_twist", (0.0, 2.0), False)):
        run = run_pipeline(rec, suit, window)
        res = run["result"]
        mp = MotionMapping.build(model, res.segments, absorb_twist=absorb)
        mot = mp.solve(res.q_VCS_BCS, res.time_s)
        cols = mot.file_columns()
        n = min(len(ref.time_s), res.time_s.size)
        stand = (ref.time_s[:n] >= STANDING_S[0]) & (ref.time_s[:n] < STANDING_S[1])
        rows = {}
        for side in "rl":
            for c in COMPARED + (["lumbar_extension", "lumbar_bending", "lumbar_rotation"] if side == "r" else []):
                name = c if c.startswith("lumbar") else f"{c}_{side}"
                d = cols[name][:n] - ref.columns[name][:n]
                rows[name] = {"rms_deg": float(np.sqrt(np.mean(d ** 2))), "mean_deg": float(np.mean(d)),
                              "standing_mean_deg": float(np.mean(d[stand])),
                              "r": float(np.corrcoef(cols[name][:n], ref.columns[name][:n])[0, 1])}
        out[tag] = {"window_s": list(window), "coordinates": rows,
                    "residual": mot.summary()["residual"], "pelvis_rotation_offset_deg":
                        float(np.mean(cols["pelvis_rotation"][:n] - ref.columns["pelvis_rotation"][:n]))}
        if tag == "npose_0_2s":
            out["_series"] = (ref.time_s[:n], {k: cols[k][:n] for k in cols}, {k: ref.columns[k][:n] for k in ref.columns})
            out["_take"] = (res, run["body"], mp, mot)
    floors = {}
    for c, lim in FLOORS_DEG.items():
        for s in "rl":
            v = out["npose_0_2s"]["coordinates"][f"{c}_{s}"]["rms_deg"]
            floors[f"{c}_{s}"] = {"rms_deg": v, "floor_deg": lim, "met": bool(v <= lim)}
    out["floors"] = floors
    return out


def _run_opensim(setup) -> float:
    code = ("import opensim as o, time; o.Logger.setLevelString('Error'); "
            f"o.ScaleTool({setup.scale_setup.name!r}).run(); t = time.perf_counter(); "
            f"o.InverseKinematicsTool({setup.ik_setup.name!r}).run(); print(time.perf_counter() - t)")
    r = subprocess.run([sys.executable, "-c", code], cwd=setup.ik_setup.parent, capture_output=True, text=True)
    if r.returncode != 0 or not setup.ik_motion.exists():
        raise SystemExit(f"validate_exports: OpenSim failed in {setup.ik_setup.parent}: {r.stderr[-800:]}")
    return float(r.stdout.strip().splitlines()[-1])


FOLLOWS = ("model", "joints", "measured")


def _ik_rms(st, name: str, ours: dict, fitted: list[str]) -> dict:
    ik_s = _run_opensim(st)
    _, ik, _ = read_mot(st.ik_motion)
    _, err, _ = read_mot(st.ik_motion.with_name(f"{name}_ik_ik_marker_errors.sto"))
    rms = {c: float(np.sqrt(np.mean((ik[c] - ours[c]) ** 2))) for c in fitted}
    worst = max(rms, key=rms.get)
    return {"rms_deg": rms, "max_rms_deg": rms[worst], "worst": worst, "ik_s": ik_s,
            "marker_error_rms_mm": float(1000 * np.sqrt(np.mean(err["marker_error_RMS"] ** 2))),
            "markers": len([n for n in st.markers.names if n in st.placed.locations])}


def round_trip(name: str, model_path: Path, body, segments, t, q, tmp: Path, follows=FOLLOWS, causes: bool = False) -> dict:
    from ergocap.export import MARKERS, MotionMapping, read_osim, write_opensim_setup

    mp = MotionMapping.build(read_osim(model_path), segments)
    mot = mp.solve(q, t)
    ours = mot.file_columns()
    fitted = mot.summary()["fitted"]
    out = {"model": mp.model.name, "frames": int(t.size), "fitted": fitted}
    for follow in follows:
        st = write_opensim_setup(tmp / f"{name}_{follow}", name, mp, body, q, t, follow=follow, motion=mot)
        out[follow] = _ik_rms(st, name, ours, fitted)
    out["residual"] = mot.summary()["residual"]
    out["clamped_frames"] = mot.summary()["clamped_frames"]
    if causes:  # what made the first round trip's measured markers miss, one change at a time
        variants = {
            "anatomical markers, equal weights (the first round trip)": dict(defs=MARKERS, weighted=False),
            "the same, skeleton turned by the model's own orientations": dict(defs=MARKERS, weighted=False,
                                                                               q=mot.segment_orientations()),
            "IK clusters, equal weights": dict(weighted=False),
            "IK clusters, weighted from the root down": dict(),
        }
        out["causes"] = {}
        for k, (label, kw) in enumerate(variants.items()):
            qq = kw.pop("q", q)
            st = write_opensim_setup(tmp / f"{name}_cause{k}", name, mp, body, qq, t, follow="measured", motion=mot, **kw)
            out["causes"][label] = _ik_rms(st, name, ours, fitted)
    return out


def upper_limb_take():
    from ergocap.pipeline import Pipeline

    tr = UPPER / "trials"
    p = Pipeline.from_files(UPPER / "suit.toml")
    p.calibrate({"npose": (tr / "01_N_cali", (0.0, 1.0))},
                {"elbow_flexion": tr / "02_eFlexCali", "elbow_pronation": tr / "03_eProCali",
                 "wrist_flexion": tr / "04_wFlexCali", "wrist_deviation": tr / "05_wDevCali"})
    return p, p.kinematics(p.read(tr / "18_drinking"))


def mapping_markdown(model_path: Path, segments) -> str:
    from ergocap.export import MotionMapping, read_osim

    mp = MotionMapping.build(read_osim(model_path), segments)
    lines = ["| coordinate | follows ergocap's | gain | cross-talk | N-pose | range | status | what it cannot follow |",
             "|---|---|---:|---:|---:|---|---|---|"]
    for r in mp.table():
        rng = r.get("range_deg") or r.get("range_m")
        unit = "°" if "range_deg" in r else " m"
        rng_txt = f"{rng[0]:.4g} … {rng[1]:.4g}{unit}" if max(abs(v) for v in rng) < 1e4 else "free"
        lines.append(f"| `{r['coordinate']}` | {('`' + r['ergocap'] + '`') if r['ergocap'] else '—'} | "
                     f"{r['gain']:+.3f} | {r['crosstalk']:.3f} | {r['npose']:.4g} | {rng_txt} | {r['status']} | {r['note']} |"
                     if r["gain"] is not None else
                     f"| `{r['coordinate']}` | — | | | {r['npose']:.4g} | {rng_txt} | {r['status']} | {r['note']} |")
    lines.append("")
    lines.append(f"ergocap angles no coordinate follows: {', '.join(f'`{a}`' for a in mp.unfollowed()) or 'none'}.")
    return "\n".join(lines)


def markers_markdown() -> str:
    from ergocap.export import MARKERS

    lines = ["| marker | segment | anchor | offset (anterior, lateral, up) × stature | where |", "|---|---|---|---|---|"]
    for m in MARKERS:
        lines.append(f"| `{m.name}` | {m.segment} | {m.anchor} | ({m.offset[0]:+.3f}, {m.offset[1]:+.3f}, {m.offset[2]:+.3f}) | {m.description} |")
    return "\n".join(lines)


def figure_walking(series, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, ours, ref = series
    fig, axes = plt.subplots(3, 2, figsize=(11, 7.5), sharex=True)
    for j, side in enumerate("rl"):
        for i, c in enumerate(("hip_flexion", "knee_angle", "ankle_angle")):
            ax = axes[i, j]
            name = f"{c}_{side}"
            ax.plot(t, ref[name], color="0.35", lw=1.6, label="OpenSense ik_full.mot")
            ax.plot(t, ours[name], color="tab:red", lw=1.0, label="ergocap → Rajagopal 2015")
            rms = float(np.sqrt(np.mean((ours[name] - ref[name]) ** 2)))
            ax.set_title(f"{name}: RMS {rms:.2f}° (absolute)", fontsize=10)
            ax.set_ylabel("deg")
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc="upper right")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def figure_bvh(res, body, path: Path, tmp: Path) -> dict:
    """Write the walking BVH, read it back with bvhio, draw its skeleton at four instants."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ergocap.export import Take, export_take

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PendingDeprecationWarning)
        import bvhio

    bvh = tmp / "walking.bvh"
    export_take(Take.from_result(res, body), bvh=bvh)
    root = bvhio.readAsHierarchy(str(bvh))
    joints = [j for j, _, _ in root.layout()]
    frames = [50, 760, 800, 840]
    fig = plt.figure(figsize=(13, 5.4))
    worst = 0.0
    for k, f in enumerate(frames):
        root.loadPose(f)
        P = {j.Name: np.array(j.PositionWorld) / 100.0 for j in joints}
        ax = fig.add_subplot(1, len(frames), k + 1, projection="3d")
        for j in joints:
            if j.Parent is not None and j.Parent.Name in P:
                a, b = P[j.Parent.Name], P[j.Name]
                ax.plot([a[0], b[0]], [a[1], b[1]], [a[2], b[2]], color="tab:blue", lw=2.5)
            ax.scatter(*P[j.Name], color="k", s=12)
        # bvhio keeps no End Site: the leaf segments' ends (toes, neck) are ergocap's own, dashed
        for pname, seg in (("right_toe", "right_foot"), ("left_toe", "left_foot"), ("neck", "chest")):
            if pname in res.point_names and seg in P:
                e = res.positions_m[f, res.point_names.index(pname)]
                a = P[seg]
                ax.plot([a[0], e[0]], [a[1], e[1]], [a[2], e[2]], color="tab:blue", lw=1.5, ls="--")
        for s, p0 in P.items():
            origin = next(pt for pt in body.points if pt.segment == s and not np.any(pt.offset_m))
            worst = max(worst, float(np.max(np.abs(p0 - res.positions_m[f, res.point_names.index(origin.name)]))))
        ax.set_xlim(-0.45, 0.45)
        ax.set_ylim(-0.45, 0.45)
        ax.set_zlim(-0.95, 0.55)
        ax.set_box_aspect((0.9, 0.9, 1.5))
        ax.view_init(elev=8, azim=-35)
        ax.set_title(f"t = {res.time_s[f]:.2f} s", fontsize=10)
        ax.set_xlabel("x anterior")
        ax.set_ylabel("y left")
        ax.set_zlabel("z up")
        ax.set_xticks([-0.4, 0.0, 0.4])  # three ticks: the default nine overlap on a narrow panel
        ax.set_yticks([-0.4, 0.0, 0.4])
        ax.tick_params(labelsize=7, pad=0)
    fig.suptitle("ergocap's BVH of opensense_walking, joint positions from bvhio (an independent parser)", fontsize=11)
    fig.subplots_adjust(left=0.0, right=0.97, bottom=0.0, top=0.95, wspace=0.05)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return {"frames": frames, "max_joint_difference_m": worst, "joints": [j.Name for j in joints]}


def update_blocks(path: Path, blocks: dict[str, str]) -> None:
    """Replace each ``<!-- BEGIN name -->…<!-- END name -->`` block of ``path``."""
    text = path.read_text()
    for name, body in blocks.items():
        pat = re.compile(rf"(<!-- BEGIN {re.escape(name)} -->\n).*?(<!-- END {re.escape(name)} -->)", re.S)
        if not pat.search(text):
            raise SystemExit(f"validate_exports: {path} has no block {name}")
        text = pat.sub(lambda m: m.group(1) + body.rstrip() + "\n" + m.group(2), text, count=1)
    path.write_text(text)


def walking_markdown(w: dict) -> str:
    a, b, f = w["npose_0_2s"]["coordinates"], w["frame0"]["coordinates"], w["fit_twist"]["coordinates"]
    lines = ["| coordinate | RMS (deg, absolute) | mean diff (deg) | standing 0-4.5 s mean diff | r | RMS, calibrated on frames 0-2 (IMUPlacer: frame 0) | RMS, `--fit-twist` | floor |",
             "|---|---:|---:|---:|---:|---:|---:|---|"]
    for c, r in a.items():
        fl = w["floors"].get(c)
        lines.append(f"| `{c}` | {r['rms_deg']:.2f} | {r['mean_deg']:+.2f} | {r['standing_mean_deg']:+.2f} | {r['r']:.3f} | "
                     f"{b[c]['rms_deg']:.2f} | {f[c]['rms_deg']:.2f} | {('≤ %g: ' % fl['floor_deg'] + ('met' if fl['met'] else 'NOT met')) if fl else '—'} |")
    return "\n".join(lines)


def round_trip_markdown(rts: dict) -> str:
    lines = ["| take → model | frames | coordinates fitted | markers follow | markers | max RMS (deg), coordinate | IK marker error RMS (mm) | ≤ 2° |",
             "|---|---:|---:|---|---:|---|---:|---|"]
    for name, r in rts.items():
        for follow in FOLLOWS:
            f = r[follow]
            lines.append(f"| {name} | {r['frames']} | {len(r['fitted'])} | {follow} | {f['markers']} | "
                         f"{f['max_rms_deg']:.2f} (`{f['worst']}`) | {f['marker_error_rms_mm']:.1f} | "
                         f"{'met' if f['max_rms_deg'] <= 2.0 else 'NOT met'} |")
    lines += ["", "Per coordinate (RMS, deg), and what the model's joints cannot follow (the mapping's residual per body, RMS):", "",
              "| take → model | markers follow | per coordinate RMS (deg) |", "|---|---|---|"]
    for name, r in rts.items():
        for follow in ("joints", "measured"):
            lines.append(f"| {name} | {follow} | " + ", ".join(f"`{c}` {v:.2f}" for c, v in r[follow]["rms_deg"].items()) + " |")
        lines.append(f"| {name} | *residual* | " + ", ".join(f"`{b}` {v['rms_deg']:.1f}" for b, v in r["residual"].items()
                                                      if v["rms_deg"] is not None) + " |")
    return "\n".join(lines)


def causes_markdown(rts: dict) -> str:
    lines = ["| take → model | measured markers | markers | per coordinate RMS (deg) | IK marker error RMS (mm) |",
             "|---|---|---:|---|---:|"]
    for name, r in rts.items():
        for label, f in r.get("causes", {}).items():
            lines.append(f"| {name} | {label} | {f['markers']} | " + ", ".join(f"`{c}` {v:.1f}" for c, v in f["rms_deg"].items())
                         + f" | {f['marker_error_rms_mm']:.1f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ik-step", type=int, default=20, help="every N-th frame goes through OpenSim's IK (default 20)")
    ap.add_argument("--skip-ik", action="store_true", help="leave the OpenSim round trip out")
    ap.add_argument("--only", default=",".join(TAKES), help=f"round-trip takes, comma-separated (default: all of {','.join(TAKES)}); "
                    "with --update-doc the round-trip block is written only when all run")
    ap.add_argument("--causes", action="store_true", help="also diagnose the measured markers' miss (every 40th frame)")
    ap.add_argument("--update-doc", type=Path, help="fill the generated blocks of this markdown file (docs/exports.md)")
    a = ap.parse_args(argv)
    from ergocap.segments import FULL_SUIT

    IMG.mkdir(parents=True, exist_ok=True)
    w = walking_vs_opensense()
    series, (res, body, mp, mot) = w.pop("_series"), w.pop("_take")
    figure_walking(series, IMG / "walking_vs_opensense.png")
    out = {"benchmark": "validate_exports", "walking": w, "all_floors_met": all(f["met"] for f in w["floors"].values())}
    with tempfile.TemporaryDirectory(prefix="ergocap_exports_") as tmpd:
        tmp = Path(tmpd)
        out["bvh"] = figure_bvh(res, body, IMG / "bvh_walking_bvhio.png", tmp)
        if not a.skip_ik:
            only = [x.strip() for x in a.only.split(",") if x.strip()]
            unknown = [x for x in only if x not in TAKES]
            if unknown:
                raise SystemExit(f"validate_exports: --only {unknown}: expected some of {list(TAKES)}")
            p, ul = upper_limb_take()
            s = a.ik_step
            takes = {"walking": (RAJAGOPAL, body, res), "drinking-rajagopal": (RAJAGOPAL, p.body, ul),
                     "drinking-arm26": (ARM26, p.body, ul)}
            rts, causes = {}, {}
            for key in only:
                model_path, b, r = takes[key]
                rts[TAKES[key]] = round_trip(key, model_path, b, r.segments, r.time_s[::s], r.q_VCS_BCS[::s], tmp)
                if a.causes:
                    causes[TAKES[key]] = round_trip(key + "_c", model_path, b, r.segments, r.time_s[::40],
                                                    r.q_VCS_BCS[::40], tmp, follows=(), causes=True)
            out["round_trip"] = rts
            out["round_trip_complete"] = set(only) == set(TAKES)
            out["round_trip_floor_met"] = all(r[f]["max_rms_deg"] <= 2.0 for r in rts.values() for f in ("model", "joints"))
            if causes:
                out["causes"] = causes
    print(walking_markdown(w))
    if "round_trip" in out:
        print(round_trip_markdown(out["round_trip"]))
    if "causes" in out:
        print(causes_markdown(out["causes"]))
    if a.update_doc:
        from ergocap.segments import SEGMENTS

        arm = [s for s in SEGMENTS if s in ("chest", "right_upper_arm", "right_forearm", "right_hand")]
        blocks = {"walking": walking_markdown(w), "mapping-rajagopal": mapping_markdown(RAJAGOPAL, FULL_SUIT),
                  "mapping-arm26": mapping_markdown(ARM26, arm), "markers": markers_markdown()}
        if out.get("round_trip_complete"):
            blocks["round-trip"] = round_trip_markdown(out["round_trip"])
        if "causes" in out and out.get("round_trip_complete"):
            blocks["round-trip-causes"] = causes_markdown(out["causes"])
        m = machine()
        blocks["measured"] = (f"Measured at commit `{m['ergocap'].get('commit')}` on {m['cpu']}, {m['nproc']} logical CPUs "
                              f"(load {m['loadavg']}), Python {m['python']}, numpy {m['numpy']}.")
        update_blocks(a.update_doc if a.update_doc.is_absolute() else REPO / a.update_doc, blocks)
    out["machine"] = machine()
    emit(out)
    return 0 if out["all_floors_met"] and out.get("round_trip_floor_met", True) else 1


if __name__ == "__main__":
    sys.exit(main())
