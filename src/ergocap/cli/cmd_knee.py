"""``ergocap knee``: bone frames, the knee PCA model, its validation and prediction (thesis ch. 5).

* ``ergocap knee frames MESH.ply --bone femur|tibia [--partial-mm 80] [--json]``
* ``ergocap knee train MESH_DIR -o MODEL`` (``<subject>_Femur.ply``, ``<subject>_Tibia.ply``)
* ``ergocap knee loocv MESH_DIR [--json]``
* ``ergocap knee predict --model MODEL (--markers MARKERS.csv | --from-mesh FEMUR.ply TIBIA.ply) -o OUT_DIR``
* ``ergocap knee markers --model MODEL FEMUR.ply TIBIA.ply -o MARKERS.csv`` — virtual skin markers
* ``ergocap knee misalignment BONES_DIR [--json]`` — Table 5 on full bones

Files are in millimetres; everything printed says its unit (``_mm``, ``_deg``). The
heavy imports (trimesh, scipy) happen inside the commands.
"""

from __future__ import annotations

import fnmatch
import json
import re
from pathlib import Path
from typing import Any, Optional

import typer

from ..errors import UsageError
from ._common import JSON_HELP, console, emit_json, errors
from .main import app

__all__ = ["knee_app"]

#: The noise ``predict --from-mesh`` assumes: its markers are placed exactly, a floor keeps
#: the regularised prediction away from fitting the markers' last micrometre.
EXACT_MARKER_NOISE_MM = 0.1

knee_app = typer.Typer(no_args_is_help=True, add_completion=False,
                       help="Subject-specific knee: bone frames, PCA shape model from skin markers, LOOCV (thesis ch. 5).")
app.add_typer(knee_app, name="knee")


def _mm(x: Any) -> Any:
    """Metres → millimetres at the edge: every key ending ``_m`` (or ``_m2``) becomes ``_mm`` (``_mm2``)."""
    import numpy as np

    if isinstance(x, dict):
        out = {}
        for k, v in x.items():
            if isinstance(k, str) and k.endswith("_m"):
                out[k[:-2] + "_mm"] = (np.asarray(v, float) * 1e3).tolist()
            elif isinstance(k, str) and k.endswith("_m2"):
                out[k[:-3] + "_mm2"] = (np.asarray(v, float) * 1e6).tolist()
            else:
                out[k] = _mm(v)
        return out
    if isinstance(x, (list, tuple)):
        return [_mm(v) for v in x]
    return x


def _side_of(path: Path, side: Optional[str]) -> str:
    """``--side`` if given, else from a ``_r``/``_l`` (``_right``/``_left``) suffix of the file name, else right."""
    if side is not None:
        return side
    stem = path.stem.lower()
    if re.search(r"(_l|_left)$", stem):
        return "left"
    return "right"


def _hint(text: str):
    import numpy as np

    axes = {"x": 0, "y": 1, "z": 2}
    m = re.fullmatch(r"([+-]?)([xyz])", text.strip().lower())
    if not m:
        raise UsageError(f"--up {text!r}: expected one of +x, -x, +y, -y, +z, -z")
    v = np.zeros(3)
    v[axes[m[2]]] = -1.0 if m[1] == "-" else 1.0
    return tuple(v)


def _select_subjects(all_subjects: tuple[str, ...], spec: Optional[str]) -> Optional[list[str]]:
    """``--subjects``: comma-separated names, globs (``S0[0-5]?``) or ranges ``FIRST:LAST`` (sorted order)."""
    if spec is None:
        return None
    ordered = sorted(all_subjects)
    chosen: list[str] = []
    for part in (p.strip() for p in spec.split(",") if p.strip()):
        if ":" in part:
            a, b = part.split(":", 1)
            if a not in ordered or b not in ordered:
                raise UsageError(f"--subjects {part!r}: {a if a not in ordered else b} is not a subject of the folder")
            chosen += ordered[ordered.index(a): ordered.index(b) + 1]
        else:
            hits = [s for s in ordered if fnmatch.fnmatchcase(s, part)]
            if not hits:
                raise UsageError(f"--subjects {part!r}: matches no subject of the folder")
            chosen += hits
    return list(dict.fromkeys(chosen))


def _knee_set(folder: Path, subjects: Optional[str]):
    import re as _re

    from ..knee.mesh_io import load_knee_dir

    names: list[str] = []
    if folder.is_dir():
        pat = _re.compile(r"^(.+)_femur\.ply$", _re.IGNORECASE)
        names = [m[1] for p in folder.iterdir() if (m := pat.match(p.name))]
    return load_knee_dir(folder, _select_subjects(tuple(names), subjects))


@knee_app.command("frames")
def frames_cmd(
    mesh: Path = typer.Argument(..., metavar="MESH.ply", help="Bone mesh (mm)."),
    bone: str = typer.Option(..., "--bone", help="femur or tibia."),
    partial_mm: Optional[float] = typer.Option(None, "--partial-mm", help="First cut the bone to its distal (femur) / "
                                               "proximal (tibia) N mm along its principal axis, as a knee MRI holds it."),
    side: Optional[str] = typer.Option(None, "--side", help="right or left (default: from a _r/_l file suffix, else right)."),
    femur: Optional[Path] = typer.Option(None, "--femur", help="Tibia only: the femur of the same knee, whose origin "
                                         "the tibial origin is projected from (Table 2)."),
    up: str = typer.Option("+z", "--up", help="Roughly proximal axis of the mesh's coordinates (+z in MRI/CT and the SSM)."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON to stdout."),
) -> None:
    """Automatic frame of a partial femur or tibia (thesis 5.1, Tables 1-2)."""
    import numpy as np

    from ..knee.mesh_io import read_mesh
    from ..knee.partial_frames import femur_partial_frame, tibia_partial_frame
    from ..knee.slicing import cut_to_knee
    from ..rotations import from_matrix

    with errors():
        if bone not in ("femur", "tibia"):
            raise UsageError(f"--bone {bone!r}: expected femur or tibia")
        s = _side_of(mesh, side)
        hint = _hint(up)
        m = read_mesh(mesh)
        if partial_mm is not None:
            m = cut_to_knee(m, bone, partial_mm * 1e-3, hint)
        if bone == "femur":
            res = femur_partial_frame(m, s, proximal_hint=hint)
        else:
            fo = None
            if femur is not None:
                fm = read_mesh(femur)
                if partial_mm is not None:
                    fm = cut_to_knee(fm, "femur", partial_mm * 1e-3, hint)
                fo = femur_partial_frame(fm, s, proximal_hint=hint).frame.origin
            res = tibia_partial_frame(m, s, proximal_hint=hint, femur_origin=fo)
    d = res.to_dict()
    fr = res.frame
    d["frame"]["q_MESH_BONE"] = from_matrix(fr.axes).tolist() if fr.handedness > 0 else None
    out = {"mesh": str(mesh), "partial_mm": partial_mm, "unit": "mm", **_mm(d)}
    if as_json:
        typer.echo(json.dumps(out, indent=2))
        return
    o = 1e3 * fr.origin
    typer.echo(f"{bone} ({s}) {mesh}: origin {o[0]:.2f} {o[1]:.2f} {o[2]:.2f} mm, {int(res.slices.valid.sum())} slices")
    for k, name in enumerate("xyz"):
        a = fr.axes[:, k]
        typer.echo(f"  {name} = ({a[0]:+.4f}, {a[1]:+.4f}, {a[2]:+.4f})")
    if bone == "femur":
        for nm, sp in (("lateral", res.lateral_sphere), ("medial", res.medial_sphere)):
            c = 1e3 * sp.centre
            typer.echo(f"  {nm} condyle sphere: centre {c[0]:.2f} {c[1]:.2f} {c[2]:.2f} mm, radius {1e3 * sp.radius:.2f} mm "
                       f"(fit RMS {1e3 * sp.rms:.2f} mm)")
    else:
        n = res.mean_plane.normal
        typer.echo(f"  plateau plane normal ({n[0]:+.4f}, {n[1]:+.4f}, {n[2]:+.4f}), "
                   f"centroids {np.round(1e3 * res.lateral_centroid, 2).tolist()} / {np.round(1e3 * res.medial_centroid, 2).tolist()} mm")


@knee_app.command("train")
def train_cmd(
    mesh_dir: Path = typer.Argument(..., metavar="MESH_DIR", help="Folder of <subject>_Femur.ply and <subject>_Tibia.ply (mm)."),
    output: Path = typer.Option(..., "-o", "--output", metavar="MODEL", help="Model artifact to write (.npz)."),
    markers: str = typer.Option("knee6", "--markers", help="Marker set: knee6 (epicondyles, tuberosity, posterior shank, "
                                "tibial condyles) or thesis4 (the thesis's four)."),
    side: str = typer.Option("right", "--side", help="Side of the training knees."),
    subjects: Optional[str] = typer.Option(None, "--subjects", help="Only these: names, globs or FIRST:LAST, comma-separated."),
    noise_mm: float = typer.Option(0.5, "--noise-mm", help="Marker noise the prediction assumes (regularisation), mm."),
    components: Optional[int] = typer.Option(None, "--components", help="Principal components kept (all by default)."),
    method: str = typer.Option("map", "--method", help="Score prediction: map (regularised), pinv (Eq. 5-6), min (Eq. 7)."),
    as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
) -> None:
    """Train the PCA knee model: markers → femur and tibia meshes (thesis 5.5)."""
    import time

    from ..knee.model import KneeModelConfig, train_knee_model

    with errors():
        t0 = time.perf_counter()
        knees = _knee_set(mesh_dir, subjects)
        t1 = time.perf_counter()
        cfg = KneeModelConfig(marker_set=markers, side=side, noise_sd_m=noise_mm * 1e-3, n_components=components,
                              method=method)
        # A licence next to the meshes (knee_ssm: GPL-3.0 one folder up) travels with the model.
        licences = sorted({f.name for d in (mesh_dir, mesh_dir.parent) for f in d.glob("LICENSE*")})
        model = train_knee_model(knees, cfg, {"folder": str(mesh_dir), "licence_files": licences})
        t2 = time.perf_counter()
        model.save(output)
    ev = model.pca.explained_ratio
    console.print(f"read {len(knees.subjects)} knees in {t1 - t0:.2f} s, trained in {t2 - t1:.2f} s; "
                  f"{len(ev)} components, the first 5 explain {100 * ev[:5].sum():.1f} %")
    if licences:
        console.print(f"[yellow]note:[/] the model is derived from meshes under {', '.join(licences)}: "
                      "distribute it under their terms")
    if as_json:
        emit_json({"model": str(output), "side": side, "knees": list(knees.subjects),
                   "markers": list(model.marker_names), "n_vertices": dict(model.n_vertices),
                   "explained_ratio": ev, "licence_files": licences,
                   "read_s": t1 - t0, "train_s": t2 - t1})
        return
    typer.echo(f"{output}: {len(knees.subjects)} {side} knees, markers {', '.join(model.marker_names)}, "
               f"femur {model.n_vertices['femur']} / tibia {model.n_vertices['tibia']} vertices")


@knee_app.command("loocv")
def loocv_cmd(
    mesh_dir: Path = typer.Argument(..., metavar="MESH_DIR", help="Folder of <subject>_Femur.ply and <subject>_Tibia.ply (mm)."),
    markers: str = typer.Option("knee6", "--markers", help="Marker set (knee6, thesis4)."),
    side: str = typer.Option("right", "--side"),
    subjects: Optional[str] = typer.Option(None, "--subjects", help="Only these: names, globs or FIRST:LAST."),
    noise_mm: Optional[float] = typer.Option(None, "--noise-mm", help="Marker noise the prediction assumes, mm "
                                             "(default: what the markers have, 0.1 for exact ones)."),
    scatter_mm: float = typer.Option(0.0, "--scatter-mm", help="Scatter the test markers: isotropic noise SD, mm."),
    tissue_sd_mm: float = typer.Option(0.0, "--tissue-sd-mm", help="Scatter the test markers: tissue thickness SD, mm."),
    palpation_sd_mm: float = typer.Option(0.0, "--palpation-sd-mm", help="Scatter the test markers: tangential SD, mm."),
    repeats: int = typer.Option(3, "--repeats", help="Draws of the scatter per knee."),
    seed: int = typer.Option(0, "--seed"),
    as_json: bool = typer.Option(False, "--json", help="Print JSON to stdout."),
) -> None:
    """Leave-one-out cross-validation: vertex RMS of the femur and tibia predicted from markers only."""
    from rich.progress import Progress

    from ..knee.loocv import Condition, loocv
    from ..knee.markers import SkinModel
    from ..knee.model import KneeModelConfig

    with errors():
        knees = _knee_set(mesh_dir, subjects)
        cfg = KneeModelConfig(marker_set=markers, side=side)
        skin = SkinModel(tissue_sd_m=tissue_sd_mm * 1e-3, palpation_sd_m=palpation_sd_mm * 1e-3, noise_sd_m=scatter_mm * 1e-3)

        def told(sk: SkinModel) -> float:
            return noise_mm * 1e-3 if noise_mm is not None else sk.equivalent_noise_sd_m(EXACT_MARKER_NOISE_MM * 1e-3)

        conds = [Condition("exact", noise_sd_m=told(SkinModel()))]
        if not skin.is_exact:
            conds.append(Condition("scattered", skin, noise_sd_m=told(skin)))
        with Progress(console=console.rich(), transient=True) as prog:
            task = prog.add_task("LOOCV", total=len(knees.subjects))
            res = loocv(knees, cfg, conds, repeats, seed, progress=lambda i, n: prog.update(task, completed=i))
    s = res.summary()
    out = {"mesh_dir": str(mesh_dir), "marker_set": markers,
           "assumed_noise_mm": {c.name: 1e3 * c.noise_sd_m for c in conds},
           "scatter": {"noise_sd_mm": scatter_mm, "tissue_sd_mm": tissue_sd_mm, "palpation_sd_mm": palpation_sd_mm,
                       "repeats": repeats, "seed": seed},
           **s, "per_subject_mm": {subj: {k: (1e3 * v[i].mean(0)).round(3).tolist() for k, v in res.rms_m.items()}
                                   for i, subj in enumerate(res.subjects)}}
    if as_json:
        typer.echo(json.dumps(out, indent=2))
        return
    typer.echo(f"LOOCV over {s['n_subjects']} knees, markers {markers} (vertex RMS, mm: median / p90 / max)")
    rows = [(k, v) for k, v in s["conditions"].items()] + [("mean shape as it stands", s["mean_as_is"]),
                                                           ("mean shape rigidly on the truth", s["mean_rigid_to_truth"])]
    for name, v in rows:
        typer.echo(f"  {name:34s} femur {v['femur']['median_mm']:6.2f} / {v['femur']['p90_mm']:6.2f} / {v['femur']['max_mm']:6.2f}"
                   f"   tibia {v['tibia']['median_mm']:6.2f} / {v['tibia']['p90_mm']:6.2f} / {v['tibia']['max_mm']:6.2f}")


@knee_app.command("predict")
def predict_cmd(
    model_path: Path = typer.Option(..., "--model", metavar="MODEL", help="Model artifact (ergocap knee train)."),
    markers: Optional[Path] = typer.Option(None, "--markers", metavar="MARKERS.csv", help="marker,x_mm,y_mm,z_mm (or x_m)."),
    from_mesh: Optional[tuple[Path, Path]] = typer.Option(None, "--from-mesh", metavar="FEMUR.ply TIBIA.ply",
                                                          help="Place the model's markers on these bones as training "
                                                               "does and predict from those markers alone."),
    output: Path = typer.Option(..., "-o", "--output", metavar="OUT_DIR", help="Writes femur.ply, tibia.ply (mm), markers.csv."),
    noise_mm: Optional[float] = typer.Option(None, "--noise-mm", help="Marker noise assumed, mm (default: the model's "
                                             "for --markers, 0.1 for --from-mesh, whose markers are exact)."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON to stdout."),
) -> None:
    """Femur and tibia meshes from markers, in the markers' frame, with the training vertex order."""
    import time

    import numpy as np

    from ..knee.loocv import vertex_rms
    from ..knee.markers import read_markers_csv, write_markers_csv
    from ..knee.mesh_io import read_mesh, write_mesh
    from ..knee.model import KneeModel

    truth = None
    with errors():
        if (markers is None) == (from_mesh is None):
            raise UsageError("give exactly one of --markers MARKERS.csv and --from-mesh FEMUR.ply TIBIA.ply")
        model = KneeModel.load(model_path)
        if markers is not None:
            mk = model.marker_array(read_markers_csv(markers), str(markers))
            src = str(markers)
        else:
            fp, tp = from_mesh
            meshes = {"femur": read_mesh(fp), "tibia": read_mesh(tp)}
            for b, path in (("femur", fp), ("tibia", tp)):
                model.check_topology(b, meshes[b].faces, str(path))
            truth = {b: np.asarray(m.vertices) for b, m in meshes.items()}
            mk = model.markers_on(truth["femur"], truth["tibia"])
            src = f"{fp} {tp}"
            if noise_mm is None:
                noise_mm = EXACT_MARKER_NOISE_MM
        t0 = time.perf_counter()
        pred = model.predict(mk, noise_sd_m=None if noise_mm is None else noise_mm * 1e-3)
        dt = time.perf_counter() - t0
        output.mkdir(parents=True, exist_ok=True)
        write_mesh(output / "femur.ply", pred.femur, model.faces["femur"])
        write_mesh(output / "tibia.ply", pred.tibia, model.faces["tibia"])
        write_markers_csv(output / "markers.csv", dict(zip(model.marker_names, mk)), f"markers predicted from ({src})")
    out: dict[str, Any] = {"model": str(model_path), "source": src, "output": str(output), "predict_ms": 1e3 * dt,
                           "marker_fit_rms_mm": 1e3 * pred.marker_fit_rms_m, "files_unit": "mm"}
    if truth is not None:
        out["vertex_rms_vs_input_mm"] = {b: float(1e3 * vertex_rms(getattr(pred, b), truth[b])) for b in ("femur", "tibia")}
    if as_json:
        typer.echo(json.dumps(out, indent=2))
        return
    typer.echo(f"{output}/femur.ply, tibia.ply: predicted from {len(mk)} markers in {1e3 * dt:.1f} ms "
               f"(markers {1e3 * pred.marker_fit_rms_m:.2f} mm RMS from the model's reference after the rigid fit)")
    if truth is not None:
        v = out["vertex_rms_vs_input_mm"]
        typer.echo(f"vertex RMS against the input bones: femur {v['femur']:.2f} mm, tibia {v['tibia']:.2f} mm")


@knee_app.command("markers")
def markers_cmd(
    model_path: Path = typer.Option(..., "--model", metavar="MODEL", help="Model artifact (its marker set and landmarks)."),
    femur: Path = typer.Argument(..., metavar="FEMUR.ply"),
    tibia: Path = typer.Argument(..., metavar="TIBIA.ply"),
    output: Path = typer.Option(..., "-o", "--output", metavar="MARKERS.csv"),
    scatter_mm: float = typer.Option(0.0, "--scatter-mm", help="Isotropic noise SD, mm."),
    tissue_sd_mm: float = typer.Option(0.0, "--tissue-sd-mm", help="Tissue thickness SD, mm."),
    palpation_sd_mm: float = typer.Option(0.0, "--palpation-sd-mm", help="Tangential placement SD, mm."),
    seed: int = typer.Option(0, "--seed"),
    as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
) -> None:
    """Virtual skin markers on bones with the model's vertex order (the skin model of ergocap.knee.markers)."""
    import numpy as np

    from ..knee.markers import SkinModel, write_markers_csv
    from ..knee.mesh_io import read_mesh
    from ..knee.model import KneeModel

    with errors():
        model = KneeModel.load(model_path)
        skin = SkinModel(tissue_sd_m=tissue_sd_mm * 1e-3, palpation_sd_m=palpation_sd_mm * 1e-3, noise_sd_m=scatter_mm * 1e-3)
        fm, tm = read_mesh(femur), read_mesh(tibia)
        model.check_topology("femur", fm.faces, str(femur))
        model.check_topology("tibia", tm.faces, str(tibia))
        mk = model.markers_on(fm.vertices, tm.vertices, None if skin.is_exact else skin, np.random.default_rng(seed))
        write_markers_csv(output, dict(zip(model.marker_names, mk)),
                          f"virtual markers on {femur.name}, {tibia.name}; skin {skin.to_dict()}, seed {seed}")
    if as_json:
        emit_json({"markers_csv": str(output), "seed": seed, "skin": skin.to_dict(),
                   "markers_m": {n: m for n, m in zip(model.marker_names, mk)}})
        return
    typer.echo(f"{output}: {', '.join(model.marker_names)}")


@knee_app.command("misalignment")
def misalignment_cmd(
    bones_dir: Path = typer.Argument(..., metavar="BONES_DIR", help="Full bones: <leg>_femur_<r|l>.ply with <leg>_tibia_<r|l>.ply "
                                     "(and optionally <leg>_fibula_<r|l>.ply), mm."),
    partial_mm: float = typer.Option(100.0, "--partial-mm", help="The knee MRI's share of each bone."),
    up: str = typer.Option("+z", "--up", help="Roughly proximal axis of the meshes' coordinates."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON to stdout."),
) -> None:
    """Misalignment of the automatic frames (cut bones) against the standard ones (full bones), Table 5."""
    import re as _re

    import numpy as np

    from ..errors import InputError
    from ..knee.mesh_io import read_mesh
    from ..knee.misalignment import MisalignmentConfig, leg_misalignment, mean_misalignment

    with errors():
        if not bones_dir.is_dir():
            raise InputError(f"bone folder {bones_dir} does not exist")
        pat = _re.compile(r"^(?P<leg>.+)_femur_(?P<s>[rl])\.ply$", _re.IGNORECASE)
        legs = sorted((m["leg"], m["s"].lower(), p) for p in bones_dir.iterdir() if (m := pat.match(p.name)))
        res = []
        for leg, s, fp in legs:
            tp = fp.with_name(f"{leg}_tibia_{s}.ply")
            if not tp.is_file():
                continue
            fib = fp.with_name(f"{leg}_fibula_{s}.ply")
            r = leg_misalignment(f"{leg}_{s}", read_mesh(fp), read_mesh(tp), "right" if s == "r" else "left",
                                 read_mesh(fib) if fib.is_file() else None, _hint(up),
                                 MisalignmentConfig(partial_m=partial_mm * 1e-3))
            res.append(r)
        if not res:
            raise InputError(f"bone folder {bones_dir}: no <leg>_femur_<r|l>.ply with its <leg>_tibia_<r|l>.ply")
    rows = [{"leg": r.name, "side": r.side, "lateral_malleolus_from": r.lateral_malleolus_from,
             "femur": _mm(r.femur.to_dict()), "tibia": _mm(r.tibia.to_dict()),
             "femur_platonic_mm": 1e3 * r.femur_dp_m, "tibia_platonic_mm": 1e3 * r.tibia_dp_m} for r in res]
    mean = {b: _mm(mean_misalignment([getattr(r, b) for r in res]).to_dict()) for b in ("femur", "tibia")}
    if as_json:
        typer.echo(json.dumps({"bones_dir": str(bones_dir), "partial_mm": partial_mm, "platonic_radius_mm": 50.0,
                               "legs": rows, "mean": mean}, indent=2))
        return
    typer.echo(f"{'leg':16s} {'bone':6s} {'q_AUTO_STD (w, x, y, z)':38s} {'angle °':>8s}  p_AUTO_STD (mm)")
    for r in rows + [{"leg": "mean", **mean}]:
        for b in ("femur", "tibia"):
            q, p = r[b]["q_AUTO_STD"], np.asarray(r[b]["p_AUTO_STD_mm"])
            typer.echo(f"{r['leg']:16s} {b:6s} ({q[0]:+.4f}, {q[1]:+.4f}, {q[2]:+.4f}, {q[3]:+.4f})   "
                       f"{r[b]['angle_deg']:8.2f}  ({p[0]:+.2f}, {p[1]:+.2f}, {p[2]:+.2f})")
