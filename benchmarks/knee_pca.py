"""The knee PCA model on the 80 SSM knees: speed, LOOCV, held-out knees, marker noise, thesis tables.

Speed (medians of CPU seconds, so a loaded machine counts less): reading the 160 PLYs, training on 80 knees against the obvious PCA (a
full thin SVD of the same 80 × 39 597 matrix instead of the 80 × 80 Gram matrix), and one
prediction from markers against the thesis's pseudo-inverse prediction (Eq. 5-6) on the
same model. Floors: train ≤ 5 s, predict ≤ 50 ms.

Accuracy: LOOCV over the 80 knees and a held-out test (trained on S001-S060, tested on
S061-S080), vertex RMS of femur and tibia predicted from markers only, for both marker
sets, with the markers exact (as training places them) and scattered by the skin model
(isotropic noise; tissue-thickness and palpation scatter). The model is told the noise
level it gets (``predict --noise-mm``). Floor: median ≤ 2 mm.

The thesis's feature cases (Tables 8-9) with LOOCV (Eq. 9) like Tables 10-12 on the first
9 knees (the thesis's cohort size) and on all 80; MSE against the number of knees
(Fig. 10); variance explained (Fig. 9); a figure of a predicted knee over the truth.

    python benchmarks/knee_pca.py [--quick] [--img docs/img] [--tables /tmp/knee_tables.md]

Prints one JSON line. Takes about 6 minutes on 2 cores (``--quick``: 20 knees, 1 minute).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import SHARED, cpu_time, machine  # noqa: E402

from ergocap.knee.features import FEMUR_CASES, TIBIA_CASES, feature_loocv, knee_features  # noqa: E402
from ergocap.knee.loocv import Condition, holdout, loocv, vertex_rms  # noqa: E402
from ergocap.knee.markers import SkinModel  # noqa: E402
from ergocap.knee.mesh_io import load_knee_dir  # noqa: E402
from ergocap.knee.model import KneeModelConfig, train_knee_model  # noqa: E402
from ergocap.knee.pca import fit_pca  # noqa: E402
from ergocap.knee.thesis_tables import TABLE_10, TABLE_10_PRINTED_MEAN, TABLE_11, TABLE_11_PRINTED_MEAN  # noqa: E402

SSM = SHARED / "data" / "knee_ssm" / "meshes"
NOISE_MM = (0.0, 0.25, 0.5, 1.0, 2.0, 3.0)


def conditions() -> list[Condition]:
    """The marker conditions; the model is told the per-coordinate noise each amounts to."""
    skins = [(f"noise {s:g} mm", SkinModel(noise_sd_m=s * 1e-3)) for s in NOISE_MM]
    skins += [("tissue 2 mm + noise 0.5 mm", SkinModel(tissue_sd_m=0.002, noise_sd_m=0.0005)),
              ("tissue 2 + palpation 5 + noise 0.5 mm", SkinModel(tissue_sd_m=0.002, palpation_sd_m=0.005, noise_sd_m=0.0005))]
    return [Condition(name, sk, noise_sd_m=sk.equivalent_noise_sd_m()) for name, sk in skins]


def speed(knees, quick: bool) -> dict:
    t_load, _, _ = cpu_time(lambda: load_knee_dir(SSM, list(knees.subjects)), 1 if quick else 3)
    t_train, t_all, model = cpu_time(lambda: train_knee_model(knees), 2 if quick else 5)
    # The peer of the PCA step: a thin SVD of the very matrix our Gram eigen-solve diagonalises.
    n = len(knees.subjects)
    mk = model.markers_on(knees.vertices_m["femur"], knees.vertices_m["tibia"])
    X = np.concatenate([mk.reshape(n, -1), knees.vertices_m["femur"].reshape(n, -1), knees.vertices_m["tibia"].reshape(n, -1)], 1)
    t_gram, _, _ = cpu_time(lambda: fit_pca(X), 5)

    def svd_pca():
        Xc = X - X.mean(0)
        return np.linalg.svd(Xc, full_matrices=False)

    t_svd, _, _ = cpu_time(svd_pca, 3)
    m0 = mk[0]
    t_pred, _, _ = cpu_time(lambda: model.predict(m0), 200)
    t_pinv, _, _ = cpu_time(lambda: model.predict(m0, method="pinv", n_components=8), 200)
    return {"n_knees": n, "load_s": t_load, "train_s": t_train, "train_runs_s": t_all, "pca_gram_s": t_gram,
            "pca_full_svd_peer_s": t_svd, "predict_ms": 1e3 * t_pred, "predict_pinv_peer_ms": 1e3 * t_pinv,
            "floors": {"train_s": 5.0, "predict_ms": 50.0},
            "floor_met": bool(t_train <= 5.0 and 1e3 * t_pred <= 50.0)}


def _med(err: np.ndarray) -> list[float]:
    return [float(1e3 * np.median(err.reshape(-1, 2)[:, b])) for b in (0, 1)]


def accuracy(knees, quick: bool) -> dict:
    out: dict = {}
    n = len(knees.subjects)
    n_train = int(round(0.75 * n))
    for ms in ("knee6", "thesis4"):
        cfg = KneeModelConfig(marker_set=ms)
        lo = loocv(knees, cfg, conditions(), repeats=2 if quick else 3, seed=11)
        _, ho = holdout(knees.subset(np.arange(n_train)), knees.subset(np.arange(n_train, n)), cfg, conditions(),
                        repeats=2 if quick else 3, seed=12)
        out[ms] = {"loocv": {k: _med(v) for k, v in lo.rms_m.items()},
                   "loocv_p90_exact_mm": [float(1e3 * np.percentile(lo.rms_m["noise 0 mm"][..., b], 90)) for b in (0, 1)],
                   "holdout": {k: _med(v) for k, v in ho.rms_m.items()},
                   "holdout_split": f"train {knees.subjects[0]}-{knees.subjects[n_train - 1]}, "
                                    f"test {knees.subjects[n_train]}-{knees.subjects[-1]}",
                   "mean_as_is_mm": _med(lo.mean_as_is_m), "mean_rigid_to_truth_mm": _med(lo.mean_rigid_to_truth_m),
                   "n_loocv": n, "n_holdout": n - n_train}
    return out


def pinv_sweep(knees) -> dict:
    """Held-out median femur / tibia error of Eq. 5-6 (pseudo-inverse, k components) against the regularised one."""
    n = len(knees.subjects)
    n_train = int(round(0.75 * n))
    train, test = knees.subset(np.arange(n_train)), knees.subset(np.arange(n_train, n))
    out = {}
    for ms in ("thesis4", "knee6"):
        m = train_knee_model(train, KneeModelConfig(marker_set=ms))
        mk = m.markers_on(test.vertices_m["femur"], test.vertices_m["tibia"])
        row = {}
        for k in (2, 4, 6, 8, 12, 20, None):
            kw = {"method": "map", "noise_sd_m": 0.0001} if k is None else {"method": "pinv", "n_components": k}
            e = [(vertex_rms(p.femur, test.vertices_m["femur"][i]), vertex_rms(p.tibia, test.vertices_m["tibia"][i]))
                 for i, p in enumerate(m.predict(x, check_domain=False, **kw) for x in mk)]
            row["regularised" if k is None else f"pinv k={k}"] = [float(1e3 * v) for v in np.median(e, axis=0)]
        out[ms] = row
    return out


def pinv_md(sw: dict) -> str:
    keys = list(next(iter(sw.values())))
    L = ["| markers | " + " | ".join(keys) + " |", "|---|" + "---|" * len(keys)]
    for ms, row in sw.items():
        L.append(f"| {ms} | " + " | ".join(f"{row[k][0]:.2f} / {row[k][1]:.2f}" for k in keys) + " |")
    return "\n".join(L) + "\n"


def subjects_curve(knees, quick: bool) -> dict:
    """Mesh LOOCV median (exact markers) against the number of knees (Fig. 10 for the meshes)."""
    sizes = (9, 10, 11, 20) if quick else (9, 10, 11, 20, 40, 80)
    res = {}
    for k in sizes:
        if k > len(knees.subjects):
            continue
        r = loocv(knees.subset(np.arange(k)), KneeModelConfig(), [Condition("exact", noise_sd_m=1e-4)])
        res[k] = _med(r.rms_m["exact"])
    return res


def feature_tables(knees, quick: bool) -> dict:
    model = train_knee_model(knees, KneeModelConfig(marker_set="thesis4"))
    feat = knee_features(knees, model)
    n = len(knees.subjects)
    rng = np.random.default_rng(5)
    out: dict = {"n9": {}, "all": {}, "curve": {}, "table12": {}}
    nine = np.arange(9)
    for cases in (FEMUR_CASES, TIBIA_CASES):
        for c in cases.values():
            key = f"{c.bone} case {c.number}"
            out["n9"][key] = {m: feature_loocv(feat, c, nine, m, noise_sd=0.5).mse.tolist() for m in ("pinv", "min", "map")}
            out["all"][key] = {"pinv8": float(feature_loocv(feat, c, None, "pinv", 8).mse.mean()),
                               "map": float(feature_loocv(feat, c, None, "map", noise_sd=0.5).mse.mean())}
    for key, c in (("femur case 1", FEMUR_CASES[1]), ("tibia case 3", TIBIA_CASES[3])):
        r = feature_loocv(feat, c, nine, "pinv")
        worst, best = int(np.argmax(r.mse)), int(np.argmin(r.mse))
        out["table12"][key] = {"labels": r.labels, "worst": [worst + 1, r.abs_error[worst].tolist()],
                               "best": [best + 1, r.abs_error[best].tolist()],
                               "mean_abs": r.abs_error.mean(0).tolist(), "sd_abs": r.abs_error.std(0).tolist(),
                               "explained_ratio": r.explained_ratio.tolist()}
    sizes = [k for k in (9, 10, 11, 20, 40, 80) if k <= n]
    for k in sizes:
        draws = [np.arange(k)] + ([] if k == n or quick else [np.sort(rng.choice(n, k, replace=False)) for _ in range(4)])
        out["curve"][k] = {m: float(np.mean([feature_loocv(feat, FEMUR_CASES[1], d, m, noise_sd=0.5).mse.mean()
                                             for d in draws])) for m in ("pinv", "map")}
    return out


def _save(fig, img: Path, name: str, files: list[str]) -> None:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(img / name, dpi=110)
    plt.close(fig)
    files.append(name)


def _figures(img: Path, acc: dict, curve: dict, feats: dict, knees, model_ev: np.ndarray) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    img.mkdir(parents=True, exist_ok=True)
    files = []
    # Error against marker noise.
    fig, axs = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    for b, ax in enumerate(axs):
        for ms, st in (("knee6", "-o"), ("thesis4", "--s")):
            lo = acc[ms]["loocv"]
            ax.plot(NOISE_MM, [lo[f"noise {s:g} mm"][b] for s in NOISE_MM], st, label=f"{ms} LOOCV")
            ho = acc[ms]["holdout"]
            ax.plot(NOISE_MM, [ho[f"noise {s:g} mm"][b] for s in NOISE_MM], st, alpha=0.45, label=f"{ms} held-out")
        ax.axhline(2.0, color="k", lw=0.8, ls=":", label="floor 2 mm")
        ax.axhline(acc["knee6"]["mean_rigid_to_truth_mm"][b], color="grey", lw=0.8, ls="-.",
                   label="mean shape rigidly on the truth")
        ax.set_title(("femur", "tibia")[b])
        ax.set_xlabel("marker noise SD per coordinate (mm)")
        ax.grid(alpha=0.3)
    axs[0].set_ylabel("median vertex RMS (mm)")
    axs[1].legend(fontsize=7)
    _save(fig, img, "knee_noise.png", files)
    # Fig. 9: variance explained.
    fig, axs = plt.subplots(1, 3, figsize=(11, 3.4))
    for ax, (title, ev) in zip(axs, (("mesh model, 80 knees", model_ev),
                                     ("femur case 1, 9 knees", np.array(feats["table12"]["femur case 1"]["explained_ratio"])),
                                     ("tibia case 3, 9 knees", np.array(feats["table12"]["tibia case 3"]["explained_ratio"])))):
        k = min(len(ev), 20)
        ax.bar(np.arange(1, k + 1), 100 * ev[:k], color="tab:blue", label="per component")
        ax.plot(np.arange(1, k + 1), 100 * np.cumsum(ev[:k]), "-o", color="tab:orange", ms=3, label="cumulative")
        ax.axhline(90, color="k", lw=0.6, ls=":")
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("principal component")
    axs[0].set_ylabel("variance explained (%)")
    axs[0].legend(fontsize=7)
    _save(fig, img, "knee_variance.png", files)
    # Fig. 10: error against the number of knees.
    fig, axs = plt.subplots(1, 2, figsize=(10, 3.6))
    ks = sorted(feats["curve"], key=int)
    for m, st in (("pinv", "-o"), ("map", "-s")):
        axs[0].plot([int(k) for k in ks], [feats["curve"][k][m] for k in ks], st,
                    label={"pinv": "classic PCA (Eq. 5-6)", "map": "regularised"}[m])
    axs[0].set_xscale("log")
    axs[0].set_xlabel("knees in the LOOCV")
    axs[0].set_ylabel("mean MSE, femur case 1 (mm²)")
    axs[0].legend(fontsize=8)
    cs = sorted(curve, key=int)
    axs[1].plot([int(k) for k in cs], [curve[k][0] for k in cs], "-o", label="femur")
    axs[1].plot([int(k) for k in cs], [curve[k][1] for k in cs], "-s", label="tibia")
    axs[1].axhline(2.0, color="k", lw=0.8, ls=":")
    axs[1].set_xscale("log")
    axs[1].set_xlabel("knees in the LOOCV")
    axs[1].set_ylabel("median vertex RMS, knee6 exact (mm)")
    axs[1].legend(fontsize=8)
    for ax in axs:
        ax.grid(alpha=0.3, which="both")
    _save(fig, img, "knee_subjects.png", files)
    files.append(_prediction_figure(img, knees))
    return files


def _prediction_figure(img: Path, knees) -> str:
    """The held-out knee with the median error, predicted from its markers, over its truth."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import cm, colors
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    n = len(knees.subjects)
    n_train = int(round(0.75 * n))
    train, test = knees.subset(np.arange(n_train)), knees.subset(np.arange(n_train, n))
    model = train_knee_model(train)
    mk = model.markers_on(test.vertices_m["femur"], test.vertices_m["tibia"])
    preds = [model.predict(m) for m in mk]
    rms = np.array([vertex_rms(p.femur, f) + vertex_rms(p.tibia, t)
                    for p, f, t in zip(preds, test.vertices_m["femur"], test.vertices_m["tibia"])])
    i = int(np.argsort(rms)[len(rms) // 2])
    p = preds[i]
    import trimesh
    from matplotlib.collections import LineCollection

    norm = colors.Normalize(0.0, 5.0)
    fig = plt.figure(figsize=(12, 6.4))
    gs = fig.add_gridspec(2, 4, width_ratios=[1.25, 1.25, 1, 1], hspace=0.35, wspace=0.3)
    marks = 1e3 * mk[i]
    for k, (az, title) in enumerate(((90, "front"), (0, "lateral side"))):
        ax = fig.add_subplot(gs[:, k], projection="3d")
        for b in ("femur", "tibia"):
            truth = 1e3 * test.vertices_m[b][i]
            pred = 1e3 * getattr(p, b)
            F = model.faces[b]
            err = np.linalg.norm(pred - truth, axis=1)[F].mean(1)
            pc = Poly3DCollection(pred[F], edgecolor="none")
            nrm = np.cross(pred[F][:, 1] - pred[F][:, 0], pred[F][:, 2] - pred[F][:, 0])
            nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
            light = np.array([np.cos(np.radians(az)), np.sin(np.radians(az)), 0.6])
            shade = 0.45 + 0.55 * np.clip(nrm @ (light / np.linalg.norm(light)), 0, 1)
            pc.set_facecolor(cm.viridis(norm(err))[:, :3] * shade[:, None])
            ax.add_collection3d(pc)
        ax.scatter(*marks.T, color="red", s=18, depthshade=False)
        ax.set_xlim(-50, 50)
        ax.set_ylim(-50, 50)
        ax.set_zlim(-120, 80)
        ax.set_box_aspect((1, 1, 2.0), zoom=1.15)
        ax.view_init(4, az)
        ax.set_title(f"predicted, {title}", fontsize=8)
        ax.set_axis_off()
    # Sections through the truth (black) and the prediction (red): sagittal through each
    # condyle, coronal through the knee.
    lat_x = 1e3 * np.mean(test.vertices_m["femur"][i][:, 0][test.vertices_m["femur"][i][:, 0] > 0.01])
    med_x = 1e3 * np.mean(test.vertices_m["femur"][i][:, 0][test.vertices_m["femur"][i][:, 0] < -0.01])
    cuts = (("sagittal, lateral condyle", [1, 0, 0], [lat_x, 0, 0], (1, 2), "anterior y (mm)"),
            ("sagittal, medial condyle", [1, 0, 0], [med_x, 0, 0], (1, 2), "anterior y (mm)"),
            ("coronal, through the condyles", [0, 1, 0], [0, 10, 0], (0, 2), "lateral x (mm)"),
            ("coronal, anterior", [0, 1, 0], [0, 25, 0], (0, 2), "lateral x (mm)"))
    for k, (name, n_, o_, (u, v), xl) in enumerate(cuts):
        ax = fig.add_subplot(gs[k // 2, 2 + k % 2])
        for b in ("femur", "tibia"):
            for verts, col, lw in ((1e3 * test.vertices_m[b][i], "k", 1.4), (1e3 * getattr(p, b), "red", 0.9)):
                seg = trimesh.intersections.mesh_plane(trimesh.Trimesh(verts, model.faces[b], process=False), n_, o_)
                ax.add_collection(LineCollection(seg[:, :, [u, v]], colors=col, linewidths=lw))
        ax.set_aspect("equal")
        ax.autoscale()
        ax.set_title(name, fontsize=8)
        ax.set_xlabel(xl, fontsize=7)
        ax.set_ylabel("proximal z (mm)", fontsize=7)
        ax.tick_params(labelsize=6)
    fig.axes[2].plot([], [], "k", label="truth")
    fig.axes[2].plot([], [], "r", label="predicted")
    fig.axes[2].legend(fontsize=7, loc="lower left")
    sm = cm.ScalarMappable(norm=norm, cmap="viridis")
    fig.colorbar(sm, ax=fig.axes[:2], shrink=0.5, pad=0.02, label="vertex error (mm); red dots: the markers")
    subj = test.subjects[i]
    fig.suptitle(f"{subj}, held out (the median of the {len(test.subjects)} held-out knees), predicted from its 6 skin markers "
                 f"alone: vertex RMS femur {1e3 * vertex_rms(p.femur, test.vertices_m['femur'][i]):.2f} mm, "
                 f"tibia {1e3 * vertex_rms(p.tibia, test.vertices_m['tibia'][i]):.2f} mm", fontsize=9)
    fig.savefig(img / "knee_prediction.png", dpi=110)
    plt.close(fig)
    return "knee_prediction.png"


def tables_md(sp: dict, acc: dict, curve: dict, feats: dict) -> str:
    L = []
    L.append("| | knees | read 160 PLYs | train | PCA step (Gram) | PCA peer (thin SVD) | predict | predict peer (pinv, 8 PCs) |")
    L.append("|---|---|---|---|---|---|---|---|")
    L.append(f"| median | {sp['n_knees']} | {sp['load_s']:.2f} s | {sp['train_s']:.2f} s | {sp['pca_gram_s']:.3f} s | "
             f"{sp['pca_full_svd_peer_s']:.3f} s | {sp['predict_ms']:.2f} ms | {sp['predict_pinv_peer_ms']:.2f} ms |")
    L.append("")
    for ms in ("knee6", "thesis4"):
        a = acc[ms]
        L.append(f"**{ms}** — median vertex RMS femur / tibia (mm); held-out: {a['holdout_split']}")
        L.append("")
        L.append(f"| markers | LOOCV ({a['n_loocv']}) | held-out ({a['n_holdout']}) |")
        L.append("|---|---|---|")
        for k in a["loocv"]:
            lo, ho = a["loocv"][k], a["holdout"][k]
            L.append(f"| {k} | {lo[0]:.2f} / {lo[1]:.2f} | {ho[0]:.2f} / {ho[1]:.2f} |")
        L.append(f"| mean shape as it stands | {a['mean_as_is_mm'][0]:.2f} / {a['mean_as_is_mm'][1]:.2f} | |")
        L.append(f"| mean shape rigidly on the truth | {a['mean_rigid_to_truth_mm'][0]:.2f} / {a['mean_rigid_to_truth_mm'][1]:.2f} | |")
        L.append("")
    L.append("| knees in LOOCV | " + " | ".join(str(k) for k in sorted(curve, key=int)) + " |")
    L.append("|---|" + "---|" * len(curve))
    L.append("| knee6 exact, femur / tibia (mm) | " + " | ".join(f"{curve[k][0]:.2f} / {curve[k][1]:.2f}"
                                                              for k in sorted(curve, key=int)) + " |")
    L.append("")
    # Table 10 like.
    L.append("Femur (Table 10 layout), MSE per left-out knee of S001-S009 (mm², Eq. 9):")
    L.append("")
    L.append("| knee | " + " | ".join(f"case {c} {m}" for c in (1, 2, 3) for m in ("classic", "min", "reg.")) + " |")
    L.append("|---|" + "---|" * 9)
    n9 = feats["n9"]
    for j in range(9):
        L.append(f"| {j + 1} | " + " | ".join(f"{n9[f'femur case {c}'][m][j]:.2f}" for c in (1, 2, 3)
                                              for m in ("pinv", "min", "map")) + " |")
    L.append("| mean | " + " | ".join(f"**{np.mean(n9[f'femur case {c}'][m]):.2f}**" for c in (1, 2, 3)
                                       for m in ("pinv", "min", "map")) + " |")
    L.append("| thesis mean (printed) | " + " | ".join(f"{TABLE_10_PRINTED_MEAN[(c, m)]:g}" if m != "reg." else "—"
                                                       for c in (1, 2, 3) for m in ("classic", "min", "reg.")) + " |")
    L.append("| thesis mean (its rows) | " + " | ".join(f"{np.mean(TABLE_10[(c, m)]):.2f}" if m != "reg." else "—"
                                                        for c in (1, 2, 3) for m in ("classic", "min", "reg.")) + " |")
    L.append("| all 80 knees: classic (8 PCs) / reg. | " + " | ".join(
        (f"{feats['all'][f'femur case {c}']['pinv8']:.2f} / {feats['all'][f'femur case {c}']['map']:.2f}" if m == "classic" else "")
        for c in (1, 2, 3) for m in ("classic", "min", "reg.")) + " |")
    L.append("")
    L.append("Tibia (Table 11 layout), classic PCA and regularised, S001-S009:")
    L.append("")
    L.append("| knee | " + " | ".join(f"case {c} classic | case {c} reg." for c in (1, 2, 3, 4)) + " |")
    L.append("|---|" + "---|" * 8)
    for j in range(9):
        L.append(f"| {j + 1} | " + " | ".join(f"{n9[f'tibia case {c}']['pinv'][j]:.2f} | {n9[f'tibia case {c}']['map'][j]:.2f}"
                                              for c in (1, 2, 3, 4)) + " |")
    L.append("| mean | " + " | ".join(f"**{np.mean(n9[f'tibia case {c}']['pinv']):.2f}** | **{np.mean(n9[f'tibia case {c}']['map']):.2f}**"
                                       for c in (1, 2, 3, 4)) + " |")
    L.append("| thesis mean | " + " | ".join(f"{TABLE_11_PRINTED_MEAN[c]:g} (rows {np.mean(TABLE_11[c]):.2f}) | —"
                                            for c in (1, 2, 3, 4)) + " |")
    L.append("| all 80: classic (8 PCs) / reg. | " + " | ".join(
        f"{feats['all'][f'tibia case {c}']['pinv8']:.2f} | {feats['all'][f'tibia case {c}']['map']:.2f}" for c in (1, 2, 3, 4)) + " |")
    L.append("")
    L.append("Table 12 layout: absolute error |P_real − P_pred| (mm, °) of the worst and best S001-S009 knee, classic PCA:")
    L.append("")
    t12f, t12t = feats["table12"]["femur case 1"], feats["table12"]["tibia case 3"]
    L.append(f"| feature | femur case 1 worst (knee {t12f['worst'][0]}) | best (knee {t12f['best'][0]}) | "
             f"tibia case 3 worst (knee {t12t['worst'][0]}) | best (knee {t12t['best'][0]}) |")
    L.append("|---|---|---|---|---|")
    for k, lab in enumerate(t12t["labels"]):
        f = (f"{t12f['worst'][1][k]:.2f} | {t12f['best'][1][k]:.2f}" if k < len(t12f["labels"]) else " | ")
        L.append(f"| {lab} | {f} | {t12t['worst'][1][k]:.2f} | {t12t['best'][1][k]:.2f} |")
    L.append("")
    L.append("Mean ± SD of the absolute errors over the nine LOOCV knees (the thesis's conclusions quote these for femur case 1):")
    L.append("")
    L.append("| " + " | ".join(t12f["labels"]) + " |")
    L.append("|" + "---|" * len(t12f["labels"]))
    L.append("| " + " | ".join(f"{m:.2f} ± {s:.2f}" for m, s in zip(t12f["mean_abs"], t12f["sd_abs"])) + " |")
    return "\n".join(L) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="20 knees, fewer repeats (smoke run)")
    ap.add_argument("--img", type=Path, default=None, help="write the figures here (docs/img)")
    ap.add_argument("--tables", type=Path, default=None, help="write the markdown tables here")
    a = ap.parse_args()
    if not SSM.is_dir():
        print(json.dumps({"skipped": f"{SSM} not found"}))
        return
    subjects = None
    knees = load_knee_dir(SSM)
    if a.quick:
        knees = knees.subset(np.arange(20))
        subjects = list(knees.subjects)
    t0 = time.perf_counter()
    sp = speed(knees, a.quick)
    acc = accuracy(knees, a.quick)
    curve = subjects_curve(knees, a.quick)
    sweep = pinv_sweep(knees)
    feats = feature_tables(knees, a.quick)
    model_ev = train_knee_model(knees).pca.explained_ratio
    files = _figures(a.img, acc, curve, feats, knees, model_ev) if a.img else []
    if a.tables:
        a.tables.write_text(tables_md(sp, acc, curve, feats) + "\n" + pinv_md(sweep))
    floor = {ms: {"loocv_exact_mm": acc[ms]["loocv"]["noise 0 mm"], "holdout_exact_mm": acc[ms]["holdout"]["noise 0 mm"],
                  "loocv_0.5mm_mm": acc[ms]["loocv"]["noise 0.5 mm"], "holdout_0.5mm_mm": acc[ms]["holdout"]["noise 0.5 mm"]}
             for ms in acc}
    print(json.dumps({"benchmark": "knee_pca", "machine": machine(), "subjects": subjects or f"{len(knees.subjects)} SSM knees",
                      "speed": sp, "accuracy": acc, "subjects_curve_mm": curve, "pinv_sweep_mm": sweep, "floor": floor,
                      "features_mean_mse": {k: {m: float(np.mean(v)) for m, v in d.items()} for k, d in feats["n9"].items()},
                      "features_all": feats["all"], "figures": files, "wall_s": time.perf_counter() - t0}))


if __name__ == "__main__":
    main()
