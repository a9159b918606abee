"""OCRA index (thesis 3.1.1, Eq. 1-3; ISO 11228-3:2007 Annex C) per upper limb.

The index is ``ATA / RTA`` with ``ATA = sum_j F_j t_j`` (``F_j = NTC_j 60 / CT_j`` technical
actions per minute, ``t_j`` net minutes of task ``j``) and
``RTA = [sum_j kf FoM_j PoM_j ReM_j AdM_j t_j] RcM DuM``.

The measured parts are stages (a config object, a per-frame ``step`` and a vectorised
``update`` that the batch path calls on whole chunks):

- :class:`PostureExposure` — share of time in each awkward posture of Table 8 from the
  joint angles (static thresholds, and the elbow's flexion-extension *movements* of at
  least 60°, found as zig-zag excursions with a hysteresis), then the posture multiplier
  of each joint and the lowest one.
- :class:`ForceExposure` — %MVC per frame (joint torque over its limit, Eq. 11, or
  muscle activity, Eq. 10) → time-weighted mean → Table 12, with the peak rule.

:func:`compute_ocra` combines them with the task description (:mod:`.task`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigError, InputError, UsageError
from .ocra_tables import OcraTables, PostureMovement, get_tables

if TYPE_CHECKING:  # task.py imports the tables only; kept out of the import graph at run time
    from .task import TaskFile

__all__ = [
    "force_multiplier", "force_multiplier_from_borg", "mvc_from_actions", "mvc_from_activity",
    "mvc_from_torques", "torques_for_force", "ForceExposure", "PostureConfig", "PostureExposure", "PostureResult",
    "schedule_multiplier", "risk_band", "repetitiveness_multiplier", "additional_multiplier",
    "recovery_multiplier", "duration_multiplier", "detect_cycles", "compute_ocra", "ocra_checklist",
    "LimbOcra",
]

Array = NDArray[np.float64]
LIMBS = ("right", "left")
#: How the force table was read, in words.
_HOW = {"linear": "interpolated between the table's columns", "column": "the table's column at or below it"}


# --------------------------------------------------------------------------- force
def force_multiplier(mvc_pct: float, tables: OcraTables | None = None, interpolation: str = "linear") -> float:
    """Force multiplier FoM of Table 12 from a time-weighted mean %MVC (or % of F_B).

    Parameters
    ----------
    mvc_pct : float
        Mean force level over the cycle, percent of MVC.
    tables : OcraTables, optional
    interpolation : {"linear", "column"}
        ``"linear"`` between the columns, as the table's note allows (thesis 3.4.4 uses
        it: 0.6368); ``"column"`` takes the column at or below the value, which is what
        the thesis's 3.3.3 figure does (22.5 %MVC → 0.65).

    Returns
    -------
    float
        1.0 at or below 5 %, 0.01 from 50 % up.
    """
    t = (tables or get_tables()).force.value
    x, y = np.asarray(t["mvc_pct"]), np.asarray(t["multiplier"])
    if not math.isfinite(mvc_pct) or mvc_pct < 0:
        raise UsageError(f"%MVC must be a finite number >= 0, got {mvc_pct}")
    if interpolation == "linear":
        return float(np.interp(mvc_pct, x, y))
    if interpolation == "column":
        i = int(np.searchsorted(x, mvc_pct, side="right")) - 1
        return float(y[max(i, 0)])
    raise ConfigError(f"interpolation must be 'linear' or 'column', got {interpolation!r}")


def force_multiplier_from_borg(borg: float, tables: OcraTables | None = None, interpolation: str = "linear") -> float:
    """FoM from a CR-10 Borg rating (the second row of Table 12: Borg b ↔ 10·b %MVC)."""
    t = (tables or get_tables()).force.value
    if not math.isfinite(borg) or not 0 <= borg <= 10:
        raise ConfigError(f"Borg CR-10 rating must be within 0..10, got {borg}")
    # The two rows are proportional (Borg 0.5..5 ↔ 5..50 %), so one interpolation serves both.
    return force_multiplier(float(np.interp(borg, t["borg"], t["mvc_pct"], left=borg * 10, right=borg * 10)),
                            tables, interpolation)


def mvc_from_actions(durations_s: ArrayLike, max_activity: ArrayLike, cycle_time_s: float) -> float:
    """Mean %MVC of a cycle from technical actions (thesis Eq. 10).

    Parameters
    ----------
    durations_s : array_like, shape (n,)
        Exposure ``Δt_j`` of each technical action.
    max_activity : array_like, shape (n,)
        Activity (0..1, muscle force over its maximal isometric force, or EMG over MVC)
        of the most active muscle of the joint during action ``j``.
    cycle_time_s : float

    Returns
    -------
    float
        ``100/T · Σ Δt_j max(A_j)``.
    """
    d, a = np.asarray(durations_s, float), np.asarray(max_activity, float)
    if d.shape != a.shape:
        raise UsageError(f"durations {d.shape} and activities {a.shape} differ in shape")
    if cycle_time_s <= 0:
        raise ConfigError(f"cycle time must be > 0, got {cycle_time_s}")
    return float(100.0 * np.sum(d * a) / cycle_time_s)


def mvc_from_activity(activity: ArrayLike) -> Array:
    """Per-frame %MVC from muscle activities: the most active muscle (Eq. 10 per frame).

    Parameters
    ----------
    activity : array_like, shape (N, M) or (N,)
        Activity 0..1 of ``M`` muscles (NaN where missing).

    Returns
    -------
    numpy.ndarray, shape (N,)
    """
    a = np.asarray(activity, float)
    if a.ndim == 1:
        return 100.0 * a
    with np.errstate(all="ignore"):
        out = 100.0 * np.nanmax(np.where(np.isnan(a), -np.inf, a), axis=1)
    out[~np.isfinite(out)] = np.nan
    return out


def mvc_from_torques(torques_Nm: ArrayLike, names: Sequence[str], limits_Nm: Mapping[str, float],
                     side: str) -> tuple[Array, list[str]]:
    """Per-frame %MVC of one limb from joint torques over their limits (thesis Eq. 11).

    The thesis takes "the worst case among the seven upper-limb axes": each frame's
    level is the largest ``|τ| / |T_L|`` of the limb's axes that have a limit.

    Parameters
    ----------
    torques_Nm : array_like, shape (N, J)
    names : sequence of str
        Column names ``<side>_<joint>_<axis>_Nm``.
    limits_Nm : mapping
        Limit per column name (with or without the ``_Nm`` suffix); its sign is ignored.
    side : {"right", "left"}

    Returns
    -------
    mvc_pct : numpy.ndarray, shape (N,)
    used : list of str
        The columns that entered (the limb's columns with a limit).
    """
    tau = np.asarray(torques_Nm, float)
    lim = {k[:-3] if k.endswith("_Nm") else k: abs(float(v)) for k, v in limits_Nm.items()}
    cols, den, used = [], [], []
    for j, n in enumerate(names):
        key = n[:-3] if n.endswith("_Nm") else n
        if key.startswith(side + "_") and key in lim and lim[key] > 0:
            cols.append(j)
            den.append(lim[key])
            used.append(n)
    if not cols:
        raise ConfigError(f"no {side} torque column has a limit (columns {list(names)}, limits {sorted(lim)})")
    r = np.abs(tau[:, cols]) / np.asarray(den)
    with np.errstate(all="ignore"):
        out = 100.0 * np.max(np.where(np.isnan(r), -np.inf, r), axis=1)
    out[~np.isfinite(out)] = np.nan
    return out, used


def torques_for_force(total_Nm: ArrayLike, external_Nm: ArrayLike | None, part: str, where: str = "torques") -> Array:
    """The joint torques whose share of the limits is the force level (``force_from_torques``).

    Parameters
    ----------
    total_Nm : array_like, shape (N, J)
        Whole Newton-Euler joint moments.
    external_Nm : array_like, shape (N, J), or None
        Their part due to the external wrench alone (:attr:`ergocap.loads.LoadsResult.external_torques_Nm`).
    part : {"external", "total"}
        ``external`` (default of task files): the EN 1005-3 limits of Table 14 are the joint
        moments of a force F_B at the hand of a massless arm, so the external wrench's
        moments are what they bound; the arm's own weight is not in F_B (the strength tests
        behind it carried the arm too). ``total``: thesis 3.4.4's reading (Eq. 11 on the
        whole moment), which scores an empty hand held forward as a heavy load.
    where : str
        Names the input in errors.

    Raises
    ------
    InputError
        ``external`` asked for torques given without their external part.
    """
    if part == "total":
        return np.asarray(total_Nm, float)
    if part != "external":
        raise ConfigError(f"force_from_torques = {part!r}: expected 'external' or 'total'")
    if external_Nm is None:
        raise InputError(f"{where}: the joint torques come without their external-wrench part, which the force "
                         "multiplier uses (force_from_torques = 'external'); compute them from a wrench "
                         "(--wrench, or ergocap loads --external), or set force_from_torques = 'total' in the task file")
    return np.asarray(external_Nm, float)


def torque_part_summary(names: Sequence[str], total_Nm: ArrayLike, external_Nm: ArrayLike | None,
                        limits_Nm: Mapping[str, float]) -> dict[str, dict[str, Any]]:
    """Mean and peak |torque| of each limited axis, for the whole moment and its two parts.

    Returns
    -------
    dict
        ``{name: {"limit_Nm", "total": {"mean_abs_Nm", "peak_abs_Nm"}, "external": {...}, "body": {...}}}``
        (``external``/``body`` absent without an external part); ``body`` is the arm's own
        weight and motion (total − external).
    """
    T = np.asarray(total_Nm, float)
    E = None if external_Nm is None else np.asarray(external_Nm, float)
    lim = {k[:-3] if k.endswith("_Nm") else k: abs(float(v)) for k, v in limits_Nm.items()}
    out: dict[str, dict[str, Any]] = {}

    def stats(x: Array) -> dict[str, float]:
        ok = np.isfinite(x)
        return {"mean_abs_Nm": float(np.mean(np.abs(x[ok]))) if ok.any() else float("nan"),
                "peak_abs_Nm": float(np.max(np.abs(x[ok]))) if ok.any() else float("nan")}

    for j, n in enumerate(names):
        key = n[:-3] if n.endswith("_Nm") else n
        if key not in lim:
            continue
        row: dict[str, Any] = {"limit_Nm": lim[key], "total": stats(T[:, j])}
        if E is not None:
            row["external"] = stats(E[:, j])
            row["body"] = stats(T[:, j] - E[:, j])
        out[key] = row
    return out


@dataclass
class ForceExposure:
    """Force stage: accumulates per-frame %MVC and gives the force multiplier.

    Parameters
    ----------
    tables : OcraTables, optional
    interpolation : {"linear", "column"}

    Notes
    -----
    Frames are equally weighted (uniform sampling); NaN frames (gaps) are left out of
    both the mean and the peak share and counted in :attr:`gap_frames`.
    """

    tables: OcraTables = field(default_factory=get_tables)
    interpolation: str = "linear"
    frames: int = 0
    gap_frames: int = 0
    total: float = 0.0
    peak_frames: int = 0

    def update(self, mvc_pct: ArrayLike) -> None:
        """Add a chunk of per-frame %MVC (vectorised)."""
        m = np.asarray(mvc_pct, float).ravel()
        ok = np.isfinite(m)
        self.frames += int(ok.sum())
        self.gap_frames += int((~ok).sum())
        self.total += float(m[ok].sum())
        self.peak_frames += int((m[ok] > self.tables.force.value["peak"]["mvc_pct"]).sum())

    def step(self, mvc_pct: float) -> None:
        """Add one frame."""
        self.update(np.array([mvc_pct]))

    @property
    def mean_pct(self) -> float:
        """Time-weighted mean %MVC (NaN before any valid frame)."""
        return self.total / self.frames if self.frames else float("nan")

    @property
    def peak_share(self) -> float:
        """Share of time above the peak level (50 %MVC)."""
        return self.peak_frames / self.frames if self.frames else float("nan")

    def multiplier(self) -> tuple[float, str]:
        """``(FoM, how it was obtained)``; the peak rule overrides the mean."""
        if not self.frames:
            raise InputError("no valid force frame (all gaps)")
        pk = self.tables.force.value["peak"]
        if self.peak_share >= pk["share"]:
            return pk["multiplier"], (f"peak rule: {100 * self.peak_share:.1f} % of the time above "
                                      f"{pk['mvc_pct']:.0f} %MVC (>= {100 * pk['share']:.0f} %)")
        return (force_multiplier(self.mean_pct, self.tables, self.interpolation),
                f"mean force level {self.mean_pct:.2f} % ({_HOW[self.interpolation]})")


# --------------------------------------------------------------------------- posture
def schedule_multiplier(share: float, schedule: Sequence[tuple[float, str, float]]) -> float:
    """Multiplier of a share of cycle time in a ``((lower bound, ">=" | ">", multiplier), …)`` schedule.

    The last entry whose condition holds applies: the tables' "25 %-50 %" column is
    ``>= 0.25`` and "51 %-80 %" is ``> 0.50`` (shares are continuous here).
    """
    out = float(schedule[0][2])
    for lb, op, m in schedule:
        if share > lb or (op == ">=" and share == lb):
            out = float(m)
    return out


def _excursion_marks(x: Array, state: dict, offset: int, hyst: float, amp: float) -> int:
    """Zig-zag over ``x`` (one chunk, NaN-free), continuing ``state``; returns frames counted.

    A *movement* is a monotone run between turning points, a reversal being a return of
    at least ``hyst`` from the last extreme (so sensor noise does not split a movement).
    Frames ``[start, turning point)`` of a completed run of amplitude >= ``amp`` count
    as awkward. Only local extrema (and the chunk's ends) can change the state, so the
    loop runs over those: the same turning points as a per-sample pass.
    """
    n = x.size
    if n == 0:
        return 0
    if n > 2:
        d = np.diff(x)
        s = np.sign(d)
        cand = np.flatnonzero(s[1:] * s[:-1] <= 0) + 1
        idx = np.concatenate(([0], cand, [n - 1]))
    else:
        idx = np.arange(n)
    counted = 0
    st = state
    for i in idx:
        v = float(x[i])
        g = offset + int(i)
        if st["dir"] is None:
            st.update(dir=0, ext=v, iext=g, start=g, vstart=v, last=g)
            continue
        dr, e = st["dir"], st["ext"]
        if dr == 0:  # direction not known yet: the first move of at least `hyst` sets it
            if abs(v - st["vstart"]) >= hyst:
                st["dir"] = 1 if v > st["vstart"] else -1
                st["ext"], st["iext"] = v, g
            continue
        if (dr > 0 and v >= e) or (dr < 0 and v <= e):
            st["ext"], st["iext"] = v, g
        elif abs(v - e) >= hyst:
            if abs(e - st["vstart"]) >= amp:
                counted += st["iext"] - st["start"]
            st.update(dir=-dr, start=st["iext"], vstart=e, ext=v, iext=g)
    st["last"] = offset + n - 1
    return counted


@dataclass(frozen=True)
class PostureConfig:
    """Configuration of the posture stage of one limb.

    Attributes
    ----------
    side : {"right", "left"}
    angle_names : tuple of str
        Column order of the angle frames passed to the stage (``KinematicsResult.angle_names``).
    tables : OcraTables
    hysteresis_deg : float
        Reversal size that ends a movement in the excursion detector (5°: above the
        ~1-2° noise of IMU joint angles, well below the 60° movement threshold).
    max_bridged_gap_frames : int
        Gaps of at most this many frames do not interrupt a movement: the excursion
        detector continues over them on the valid frames (a few lost packets inside an
        elbow swing are not the end of the swing; ending it there would make the
        movement share collapse under random packet loss). Longer gaps end the movement.
        12 frames = 0.1 s at 120 Hz.
    """

    side: str
    angle_names: tuple[str, ...]
    tables: OcraTables = field(default_factory=get_tables)
    hysteresis_deg: float = 5.0
    max_bridged_gap_frames: int = 12

    def movements(self) -> list[tuple[PostureMovement, int | None]]:
        """The version's movements with the column index of their angle (None if absent or a grip)."""
        out = []
        for m in self.tables.posture_movements.value:
            col = None
            if m.dof is not None:
                name = f"{self.side}_{m.joint}_{m.dof}"
                col = self.angle_names.index(name) if name in self.angle_names else None
            out.append((m, col))
        return out


@dataclass
class PostureResult:
    """Posture multiplier of one limb with its breakdown.

    Attributes
    ----------
    shares : dict
        Joint → movement key (:attr:`~ergocap.ergonomics.ocra_tables.PostureMovement.key`,
        e.g. ``"abduction_ge_45_deg"``) → share of valid time (0..1), or None when not
        measured; :attr:`labels` gives each key's label.
    labels : dict
        Movement key → its label (``"abduction >= 45°"``), for reports.
    gap_share : dict
        Joint-angle name → share of frames with a gap (excluded from its shares).
    joint_multipliers : dict
        Joint → lowest multiplier of its movements (None when none was measured).
    multiplier : float
        Lowest joint multiplier.
    driver : str
        ``"<joint>: <movement>"`` that sets it.
    missing : list of str
        Movements not measured (angle absent), assumed absent: stated in reports.
    """

    shares: dict[str, dict[str, float | None]]
    gap_share: dict[str, float]
    joint_multipliers: dict[str, float | None]
    multiplier: float
    driver: str
    missing: list[str]
    source: str
    labels: dict[str, str] = field(default_factory=dict)


class PostureExposure:
    """Posture stage of one limb: time in each awkward posture, then PoM (Table 8).

    Parameters
    ----------
    config : PostureConfig

    Examples
    --------
    >>> pe = PostureExposure(PostureConfig("right", res.angle_names))   # doctest: +SKIP
    >>> pe.update(res.angles_rad)          # batch, vectorised (any number of chunks)
    >>> pe.step(angles_rad_frame)          # live, one frame
    >>> pe.result().multiplier
    """

    def __init__(self, config: PostureConfig) -> None:
        self.config = config
        self._mv = config.movements()
        self.frames = 0
        self._valid = np.zeros(len(self._mv), dtype=np.int64)
        self._awk = np.zeros(len(self._mv), dtype=np.int64)
        self._zz: dict[int, dict] = {}
        self._cols = sorted({c for _, c in self._mv if c is not None})
        self._gaps = {c: 0 for c in self._cols}

    def update(self, angles_rad: ArrayLike) -> None:
        """Add a chunk of frames ``(n, D)`` in ``config.angle_names`` order."""
        a = np.asarray(angles_rad, float)
        if a.ndim != 2 or a.shape[1] != len(self.config.angle_names):
            raise UsageError(f"angle chunk must be (n, {len(self.config.angle_names)}), got {a.shape}")
        n = a.shape[0]
        deg = {c: np.degrees(a[:, c]) for c in self._cols}
        fin = {c: np.isfinite(deg[c]) for c in self._cols}
        for c in self._cols:
            self._gaps[c] += int(n - fin[c].sum())
        for k, (m, c) in enumerate(self._mv):
            if c is None:
                continue
            ok = fin[c]
            self._valid[k] += int(ok.sum())
            if m.kind == "static":
                self._awk[k] += int(np.count_nonzero(m.sign * deg[c][ok] >= m.threshold_deg))
            else:
                self._awk[k] += self._excursion(k, deg[c], ok, m.threshold_deg)
        self.frames += n

    def _excursion(self, k: int, x: Array, ok: NDArray[np.bool_], amp: float) -> int:
        # The detector runs on *valid* frames, indexed by their count ("vcount"), so its
        # frame counts are in the same unit as ``_valid`` (gaps are excluded from shares).
        st = self._zz.setdefault(k, {"dir": None, "vcount": 0, "gap": 0})
        h = self.config.hysteresis_deg
        counted = 0
        gap = st["gap"]  # a gap that began at the end of the previous chunk
        edges = np.flatnonzero(np.diff(np.concatenate(([0], ok.view(np.int8), [0]))))
        i = 0
        for a, b in zip(edges[::2], edges[1::2]):
            gap += int(a) - i
            if gap > self.config.max_bridged_gap_frames:
                counted += self._close(st, amp)  # a long gap ends the movement in progress
            counted += _excursion_marks(x[a:b], st, st["vcount"], h, amp)
            st["vcount"] += int(b - a)
            gap, i = 0, int(b)
        st["gap"] = gap + (x.size - i)
        return counted

    @staticmethod
    def _close(st: dict, amp: float) -> int:
        """Count the open movement up to its last valid frame, then reset the detector."""
        n = 0
        if st.get("dir") not in (None, 0) and abs(st["ext"] - st["vstart"]) >= amp:
            n = st["last"] - st["start"] + 1
        vcount = st.get("vcount", 0)
        st.clear()
        st.update(dir=None, vcount=vcount, gap=0)
        return n

    def step(self, angles_rad: ArrayLike) -> None:
        """Add one frame ``(D,)``."""
        self.update(np.asarray(angles_rad, float)[None, :])

    def result(self, grip_shares: Mapping[str, float] | None = None) -> PostureResult:
        """Shares, joint multipliers and the limb's PoM so far.

        Parameters
        ----------
        grip_shares : mapping, optional
            ``{"pinch": s, "palmar": s, "hook": s}`` shares of cycle time (task file).
        """
        tb = self.config.tables
        sched = tb.posture_schedules.value
        grips = dict(grip_shares or {})
        shares: dict[str, dict[str, float | None]] = {}
        labels: dict[str, str] = {}
        jm: dict[str, float | None] = {}
        missing: list[str] = []
        best = (2.0, "")
        for k, (m, c) in enumerate(self._mv):
            sh: float | None
            if m.kind == "grip":
                key = m.name.split()[0]
                sh = float(grips[key]) if key in grips else None
            elif c is None or self._valid[k] == 0:
                sh = None
            else:
                sh = float(self._awk[k]) / float(self._valid[k])
                if m.kind == "excursion":
                    sh += self._open_share(k, m.threshold_deg)
                    sh = min(sh, 1.0)
            shares.setdefault(m.joint, {})[m.key] = sh
            labels[m.key] = m.name
            if sh is None:
                if m.kind != "grip":
                    missing.append(f"{m.joint} {m.name}")
                jm.setdefault(m.joint, None)
                continue
            mult = schedule_multiplier(sh, sched[m.schedule])
            jm[m.joint] = mult if jm.get(m.joint) is None else min(jm[m.joint], mult)
            if mult < best[0]:
                best = (mult, f"{m.joint}: {m.name} for {100 * sh:.1f} % of the time")
        measured = [v for v in jm.values() if v is not None]
        if not measured:
            raise InputError(f"{self.config.side} limb: no posture could be measured "
                             f"(no {self.config.side}_shoulder/elbow/wrist angle and no grip share)")
        pom = min(measured)
        driver = best[1] if pom < 1.0 else "no awkward posture for 25 % of the time or more"
        gap = {self.config.angle_names[c]: (self._gaps[c] / self.frames if self.frames else 0.0) for c in self._cols}
        return PostureResult(shares, gap, jm, pom, driver, missing, tb.posture_schedules.cite(), labels)

    def _open_share(self, k: int, amp: float) -> float:
        """Frames of a still-open movement at least ``amp`` wide (counted at the end of data)."""
        st = self._zz.get(k)
        if not st or st.get("dir") in (None, 0) or not self._valid[k]:
            return 0.0
        if abs(st["ext"] - st["vstart"]) >= amp:
            return (st["last"] - st["start"] + 1) / float(self._valid[k])
        return 0.0


# --------------------------------------------------------------------------- task multipliers
def risk_band(index: float, bands: Sequence[tuple[float, str]]) -> str:
    """Band of an index in a ``((upper bound inclusive, name), …)`` table.

    The tables' bands are written with one decimal (2.3-3.5); a continuous index is
    assigned by the upper bounds: 2.25 is above 2.2, so yellow.
    """
    for ub, name in bands:
        if index <= ub:
            return name
    return bands[-1][1]


def repetitiveness_multiplier(tables: OcraTables, cycle_time_s: float, same_actions_share: float | None) -> tuple[float, str]:
    """ReM from the cycle time and the share of the cycle repeating the same actions."""
    rules = tables.repetitiveness.value
    share = same_actions_share if same_actions_share is not None else 0.0
    for smin, ct_max, m in rules["rules"]:
        if share >= smin or cycle_time_s <= ct_max:
            why = (f"cycle {cycle_time_s:g} s <= {ct_max:g} s" if cycle_time_s <= ct_max
                   else f"same actions {100 * share:.0f} % of the cycle >= {100 * smin:.0f} %")
            return float(m), why
    why = f"cycle {cycle_time_s:g} s"
    why += (f", same actions {100 * share:.0f} % of the cycle" if same_actions_share is not None
            else ", same_actions_share not given (only the cycle-time rule applied)")
    return float(rules["default"]), why


def additional_multiplier(tables: OcraTables, share: float | None) -> tuple[float, str]:
    """AdM from the share of the cycle with additional factors (1.0 when none is given)."""
    if share is None:
        return 1.0, "no additional factor given (additional_factors_share): 1.0"
    return schedule_multiplier(share, tables.additional.value), f"additional factors {100 * share:.0f} % of the cycle"


def recovery_multiplier(tables: OcraTables, hours: float) -> float:
    """RcM from hours without adequate recovery (0-8); fractional hours interpolate linearly."""
    row = tables.recovery.value
    if not 0 <= hours <= len(row) - 1:
        raise ConfigError(f"hours without adequate recovery must be within 0..{len(row) - 1}, got {hours}")
    return float(np.interp(hours, np.arange(len(row)), row))


def duration_multiplier(tables: OcraTables, minutes: float) -> float:
    """DuM from the net minutes of repetitive work in the shift (upper bounds exclusive)."""
    for ub, m in tables.duration.value:
        if minutes < ub:
            return float(m)
    return float(tables.duration.value[-1][1])


# --------------------------------------------------------------------------- cycles
def detect_cycles(time_s: ArrayLike, signals: ArrayLike, min_period_s: float = 1.0,
                  max_period_s: float | None = None) -> dict[str, Any]:
    """Estimate the work-cycle period of a recording from joint-angle signals.

    The standardised signals' autocorrelations are averaged (gaps filled by the mean so
    they add nothing); the period is the lag of the first peak after the first zero
    crossing that reaches 90 % of the highest one (the fundamental, not a multiple),
    within ``[min_period_s, max_period_s]``.

    Parameters
    ----------
    time_s : array_like, shape (N,)
    signals : array_like, shape (N, k)
    min_period_s : float
    max_period_s : float, optional
        Defaults to half the recording (two cycles are needed to see one repeat).

    Returns
    -------
    dict
        ``period_s`` (None when no repetition is found), ``n_cycles``, ``strength``
        (autocorrelation at the period, 0..1; below 0.3 the period is not reported).
    """
    t = np.asarray(time_s, float)
    x = np.asarray(signals, float)
    if x.ndim == 1:
        x = x[:, None]
    n = t.size
    if n < 8:
        return {"period_s": None, "n_cycles": 0, "strength": 0.0}
    dt = float(np.median(np.diff(t)))
    seen = np.isfinite(x).any(axis=0)
    if not seen.any():  # every signal a gap: nothing to detect
        return {"period_s": None, "n_cycles": 0, "strength": 0.0}
    mu = np.full(x.shape[1], np.nan)
    sd = np.full(x.shape[1], np.nan)
    mu[seen] = np.nanmean(x[:, seen], axis=0)
    sd[seen] = np.nanstd(x[:, seen], axis=0)
    keep = np.isfinite(sd) & (sd > 1e-9)
    if not keep.any():
        return {"period_s": None, "n_cycles": 0, "strength": 0.0}
    z = (x[:, keep] - mu[keep]) / sd[keep]
    z[~np.isfinite(z)] = 0.0
    nfft = 1 << int(np.ceil(np.log2(2 * n)))
    f = np.fft.rfft(z, nfft, axis=0)
    ac = np.fft.irfft((f * np.conj(f)).real, nfft, axis=0)[:n].mean(axis=1)
    ac = ac / ac[0] * n / (n - np.arange(n))  # unbiased: each lag over its own overlap
    hi = int((max_period_s or (t[-1] - t[0]) / 2) / dt)
    hi = min(max(hi, 2), n - 1)
    lo = max(int(min_period_s / dt), 1)
    zc = np.flatnonzero(ac[1:hi] < 0)
    start = max(lo, int(zc[0]) + 1 if zc.size else lo)
    if start >= hi:
        return {"period_s": None, "n_cycles": 0, "strength": 0.0}
    seg = ac[start:hi]
    peaks = np.flatnonzero((seg[1:-1] > seg[:-2]) & (seg[1:-1] >= seg[2:])) + 1
    if peaks.size == 0:
        return {"period_s": None, "n_cycles": 0, "strength": 0.0}
    # The fundamental, not a multiple: the earliest peak nearly as high as the highest (an
    # unbiased autocorrelation can peak a little higher at two periods than at one).
    top = float(np.max(seg[peaks]))
    best = int(peaks[np.flatnonzero(seg[peaks] >= top - 0.1 * abs(top))[0]])
    strength = float(seg[best])
    if strength < 0.3:
        return {"period_s": None, "n_cycles": 0, "strength": max(strength, 0.0)}
    period = (start + best) * dt
    return {"period_s": float(period), "n_cycles": int((t[-1] - t[0] + dt) // period), "strength": strength}


# --------------------------------------------------------------------------- index
@dataclass
class LimbOcra:
    """OCRA result of one upper limb.

    Attributes
    ----------
    ocra_index, ata, rta : float
    risk_band, risk_band_5 : str
    multipliers : dict
        The limb-level multipliers (for several tasks, FoM/PoM/ReM/AdM are their
        duration-weighted means, for reading only; RTA uses each task's own).
    sources : dict
        Multiplier → where its value comes from.
    tasks : list of dict
        Per-task breakdown.
    notes : list of str
        Assumptions and checks (missing angles, gaps, cycle detection, …).
    """

    ocra_index: float
    ata: float
    rta: float
    risk_band: str
    risk_band_5: str
    multipliers: dict[str, float]
    sources: dict[str, str]
    tasks: list[dict[str, Any]]
    notes: list[str]
    table_version: str

    def to_dict(self) -> dict[str, Any]:
        """Flat JSON-ready form (the ``ergocap ocra --json`` object of one limb)."""
        d: dict[str, Any] = {"ocra_index": self.ocra_index, "ata": self.ata, "rta": self.rta,
                             "risk_band": self.risk_band, "risk_band_5": self.risk_band_5}
        d.update(self.multipliers)
        d.update({"table_version": self.table_version, "sources": self.sources, "tasks": self.tasks,
                  "notes": self.notes})
        return d


def compute_ocra(task: "TaskFile", posture: Mapping[str, PostureResult] | None = None,
                 force: Mapping[str, tuple[float, str]] | None = None, measured_task: str | None = None,
                 notes: Mapping[str, list[str]] | None = None) -> dict[str, LimbOcra]:
    """OCRA index per upper limb (Eq. 1-3) from a task file and optional measurements.

    Parameters
    ----------
    task : TaskFile
    posture : mapping, optional
        Limb → measured :class:`PostureResult` (used where the task gives no posture_multiplier).
    force : mapping, optional
        Limb → ``(FoM, how)`` measured (e.g. :meth:`ForceExposure.multiplier`), used where
        the task gives no force_multiplier.
    measured_task : str, optional
        Name of the task the measurements belong to (default: the first task).
    notes : mapping, optional
        Limb → extra notes to carry into the result.

    Returns
    -------
    dict
        ``{"right": LimbOcra, "left": LimbOcra}`` for the limbs present in the task file.

    Raises
    ------
    ConfigError
        When a multiplier has neither a value nor the inputs to compute it.
    """
    tb = get_tables(task.table_version)
    kf = tb.kf.value
    mname = measured_task or task.tasks[0].name
    _need_cycle_times(task)
    if mname not in [t.name for t in task.tasks]:
        raise ConfigError(f"measured task {mname!r} is not in {task.source}")
    posture, force = posture or {}, force or {}
    total_min = sum(t.net_duration_min for t in task.tasks)
    sh = task.shift
    out: dict[str, LimbOcra] = {}
    for limb in LIMBS:
        rows = [(t, t.limbs[limb]) for t in task.tasks if limb in t.limbs]
        if not rows:
            continue
        src: dict[str, str] = {}
        lnotes: list[str] = list((notes or {}).get(limb, []))
        if sh.recovery_multiplier is not None:
            rcm, src["recovery_multiplier"] = sh.recovery_multiplier, "task file [shift] recovery_multiplier"
        else:
            h = float(sh.hours_without_adequate_recovery)  # validated: one of the two is given
            rcm = recovery_multiplier(tb, h)
            src["recovery_multiplier"] = f"{h:g} h without adequate recovery; {tb.recovery.cite()}"
        limb_min = sum(t.net_duration_min for t, _ in rows)
        if sh.duration_multiplier is not None:
            dum, src["duration_multiplier"] = sh.duration_multiplier, "task file [shift] duration_multiplier"
        else:
            # DuM depends on the whole shift's repetitive time: every task counts, not only this limb's.
            dum = duration_multiplier(tb, total_min)
            src["duration_multiplier"] = f"{total_min:g} net min of repetitive work; {tb.duration.cite()}"
        ata = 0.0
        rsum = 0.0
        per: list[dict[str, Any]] = []
        wsum = {k: 0.0 for k in ("force_multiplier", "posture_multiplier", "repetitiveness_multiplier",
                                 "additional_multiplier")}
        for t, lt in rows:
            where = f"{task.source}: task {t.name!r}, {limb}"
            freq = lt.technical_actions * 60.0 / t.cycle_time_s
            tsrc: dict[str, str] = {}
            # Force: a given multiplier wins, then a measurement, then %MVC, then Borg.
            if lt.force_multiplier is not None:
                fom, tsrc["force_multiplier"] = lt.force_multiplier, "task file"
            elif t.name == mname and limb in force:
                fom, how = force[limb]
                tsrc["force_multiplier"] = f"recording: {how}; {tb.force.cite()}"
            elif lt.mvc_pct is not None:
                fom = force_multiplier(lt.mvc_pct, tb, task.force_interpolation)
                tsrc["force_multiplier"] = f"force level {lt.mvc_pct:g} % of MVC (task file; {_HOW[task.force_interpolation]}); {tb.force.cite()}"
            elif lt.borg is not None:
                fom = force_multiplier_from_borg(lt.borg, tb, task.force_interpolation)
                tsrc["force_multiplier"] = f"Borg CR-10 rating {lt.borg:g} (task file; {_HOW[task.force_interpolation]}); {tb.force.cite()}"
            else:
                raise ConfigError(f"{where}: no force information: give force_multiplier, mvc_pct or borg, "
                                 "or a recording with joint torques (--wrench) or muscle activity")
            pk = tb.force.value["peak"]
            if lt.borg_peak_share is not None and lt.borg_peak_share >= pk["share"] and lt.force_multiplier is None:
                fom = pk["multiplier"]
                tsrc["force_multiplier"] = (f"peak rule: Borg >= 5 for {100 * lt.borg_peak_share:.0f} % of the cycle; "
                                            f"{tb.force.cite()}")
            if lt.posture_multiplier is not None:
                pom, tsrc["posture_multiplier"] = lt.posture_multiplier, "task file"
            elif t.name == mname and limb in posture:
                pr = posture[limb]
                pom = pr.multiplier
                tsrc["posture_multiplier"] = f"recording: {pr.driver}; {pr.source}"
                if pr.missing:
                    lnotes.append(f"{limb}: not measured, taken as absent: {', '.join(pr.missing)}")
            else:
                raise ConfigError(f"{where}: no posture information: give posture_multiplier or a recording")
            if lt.repetitiveness_multiplier is not None:
                rem, tsrc["repetitiveness_multiplier"] = lt.repetitiveness_multiplier, "task file"
            else:
                rem, why = repetitiveness_multiplier(tb, t.cycle_time_s, lt.same_actions_share)
                tsrc["repetitiveness_multiplier"] = f"{why}; {tb.repetitiveness.cite()}"
            if lt.additional_multiplier is not None:
                adm, tsrc["additional_multiplier"] = lt.additional_multiplier, "task file"
            else:
                adm, why = additional_multiplier(tb, lt.additional_factors_share)
                tsrc["additional_multiplier"] = f"{why}; {tb.additional.cite()}"
            ata += freq * t.net_duration_min
            rsum += kf * fom * pom * rem * adm * t.net_duration_min
            for k, v in (("force_multiplier", fom), ("posture_multiplier", pom),
                         ("repetitiveness_multiplier", rem), ("additional_multiplier", adm)):
                wsum[k] += v * t.net_duration_min
            per.append({"name": t.name, "net_duration_min": t.net_duration_min, "cycle_time_s": t.cycle_time_s,
                        "technical_actions": lt.technical_actions, "frequency_per_min": freq,
                        "force_multiplier": fom, "posture_multiplier": pom, "repetitiveness_multiplier": rem,
                        "additional_multiplier": adm, "additional_factors": lt.additional_factors,
                        "sources": tsrc})
        rta = rsum * rcm * dum
        # RcM = 0 (8 h without recovery) makes RTA zero: the index is unbounded, i.e. red.
        idx = ata / rta if rta > 0 else float("inf")
        if rta <= 0:
            lnotes.append(f"{limb}: RTA is 0 (a zero multiplier): the index is infinite")
        mult = {"frequency_per_min": ata / limb_min, "kf": kf}
        mult.update({k: v / limb_min for k, v in wsum.items()})
        mult.update({"recovery_multiplier": rcm, "duration_multiplier": dum})
        if len(rows) == 1:
            src.update(per[0]["sources"])
        else:
            lnotes.append(f"{limb}: {len(rows)} tasks: FoM/PoM/ReM/AdM shown are duration-weighted means; "
                          "RTA uses each task's own (ISO 11228-3:2007 time-weighted sum)")
        src["kf"] = tb.kf.cite()
        src["risk_band"] = tb.risk_bands_3.cite()
        src["risk_band_5"] = tb.risk_bands_5.cite()
        out[limb] = LimbOcra(
            ocra_index=float(idx), ata=float(ata), rta=float(rta),
            risk_band=risk_band(idx, tb.risk_bands_3.value), risk_band_5=risk_band(idx, tb.risk_bands_5.value),
            multipliers=mult, sources=src, tasks=per, notes=lnotes, table_version=tb.version,
        )
    return out


def _need_cycle_times(task: "TaskFile") -> None:
    for t in task.tasks:
        if t.cycle_time_s is None:
            raise ConfigError(f"{task.source}: task {t.name!r}: cycle_time_s = 'measured' needs a recording whose cycle "
                              "is detected (ergocap assess), or a cycle time in seconds")


def _interp_score(x: float, table: Sequence[tuple[float, float]]) -> float:
    xs = np.array([a for a, _ in table])
    ys = np.array([b for _, b in table])
    if x > xs[-1]:
        return float(ys[-1])
    return float(np.interp(x, np.concatenate(([0.0], xs)), np.concatenate(([0.0], ys))))


def ocra_checklist(task: "TaskFile", posture: Mapping[str, PostureResult] | None = None) -> dict[str, dict[str, Any]]:
    """Revised OCRA checklist score per limb (tables file §1.9), from the same inputs.

    ``(frequency + force + posture + additional) × recovery multiplier × duration multiplier``,
    for the longest task of each limb. Item scores are interpolated between the table's
    anchor points; posture scores need measured shares (a given posture_multiplier has no
    checklist equivalent and scores 0 with a note); force uses the Borg rating when given.

    Returns
    -------
    dict
        Limb → ``{"score", "band", "items": {...}, "notes": [...], "source"}``.
    """
    tb = get_tables(task.table_version)
    ck = tb.checklist.value
    _need_cycle_times(task)
    out: dict[str, dict[str, Any]] = {}
    total_min = sum(t.net_duration_min for t in task.tasks)
    for limb in LIMBS:
        rows = [(t, t.limbs[limb]) for t in task.tasks if limb in t.limbs]
        if not rows:
            continue
        t, lt = max(rows, key=lambda r: r[0].net_duration_min)
        notes: list[str] = []
        freq = lt.technical_actions * 60.0 / t.cycle_time_s
        f_score = _interp_score(max(freq - 20.0, 0.0) + 20.0, ck["frequency"]) if freq > 20 else 0.0
        if lt.borg is not None and 3 <= lt.borg < 5:
            force_s = ck["force_moderate"][-1][1]  # moderate force through the cycle
        elif lt.borg is not None and lt.borg >= 5:
            force_s = 24.0
            notes.append("Borg >= 5 through the cycle: strong-force item at its top (> 10 % of the cycle; a recalled score, see the appendix)")
        else:
            force_s = 0.0
            if lt.borg is None:
                notes.append("no Borg rating: force item scored 0")
        p_items: dict[str, float] = {}
        pr = (posture or {}).get(limb)
        if pr is not None:
            for joint, mv in pr.shares.items():
                shs = [s for s in mv.values() if s is not None]
                if not shs:
                    continue
                s = max(shs)
                tab = ck["shoulder"] if joint == "shoulder" else ck["joint"]
                p_items[joint] = 0.0 if s < tab[0][0] * 0.999 else _interp_score(s, tab)
        else:
            notes.append("no measured posture shares: posture items scored 0")
        same = lt.same_actions_share or 0.0
        stereo = (ck["stereotypy"]["high"] if same > 0.8 or t.cycle_time_s < 8
                  else ck["stereotypy"]["moderate"] if same > 0.5 or t.cycle_time_s <= 15 else 0.0)
        posture_s = (max(p_items.values()) if p_items else 0.0) + stereo
        add_s = 0.0
        if lt.additional_factors_share:
            add_s = 0.0 if lt.additional_factors_share < 1 / 3 else (3.0 if lt.additional_factors_share >= 2 / 3 else 2.0)
        hrs = task.shift.hours_without_adequate_recovery
        if hrs is None:
            rec_m = 1.0
            notes.append("recovery given as a multiplier only: checklist recovery multiplier taken as 1.0")
        else:
            rec_m = float(np.interp(hrs, np.arange(len(ck["recovery"])), ck["recovery"]))
        dur_m = next(m for ub, m in ck["duration"] if total_min < ub)
        score = (f_score + force_s + posture_s + add_s) * rec_m * dur_m
        out[limb] = {
            "score": float(score), "band": risk_band(score, ck["bands"]), "task": t.name,
            "items": {"frequency": f_score, "force": force_s, "posture": posture_s, "posture_joints": p_items,
                      "stereotypy": stereo, "additional": add_s, "recovery_multiplier": rec_m,
                      "duration_multiplier": dur_m},
            "notes": notes, "source": tb.checklist.cite(),
        }
    return out
