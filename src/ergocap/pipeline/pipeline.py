"""The one pipeline object every entry point shares: CLI commands, the live service, the Python API.

:class:`Pipeline` is built once from a suit, a calibration and the optional task, loads
and live configuration, and decides every default in one place (stature, body model,
body mass, sensor pose, OCRA tables). Its batch methods run the stages over a whole
take; :meth:`Pipeline.live` builds the live engine with the **same** stages, which
``ergocap serve`` runs and ``kinematics --live`` / ``assess --live`` replay offline
(:mod:`ergocap.service.offline`). Each stage has one implementation whose batch call is
its online update over the whole recording, so a number is the same whichever entry
point computed it (``tests/pipeline/test_parity.py``).

Data flow::

    read ─► heading (calibration's method) ─► kinematics ─► loads ─► OCRA / RULA / REBA ─► report
                          │ batch: the method over the take;  live: its stream, frame by frame
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Mapping, Sequence

from ..body.model import BodyModel, build_body_model
from ..calibration.artifact import BodyCalibration
from ..calibration.domain import STAGE_METHODS, HeadingSpec, heading_method, prepare, suit_heading
from ..errors import ConfigError, InputError, UsageError
from ..io.recording import Recording
from ..io.suit import Suit, load_suit
from ..io.trial import read_trial
from ..kinematics.motion import KinematicsResult, compute_kinematics
from ..loads.config import LoadsConfig

if TYPE_CHECKING:  # imported where used: a command that computes no loads does not import the solver
    from ..live.config import LiveConfig
    from ..loads.newton_euler import LoadsResult
    from ..loads.wrench import FtPose, WrenchSeries

__all__ = ["Pipeline", "DEFAULT_HEIGHT_M", "DEFAULT_MASS_KG", "heading_notes", "kinematics_notes"]

#: Stature used when neither the command, the calibration nor the suit gives one (a note says so).
DEFAULT_HEIGHT_M = 1.75
#: Body mass used when neither the command, the calibration nor the suit gives one (a note says so).
DEFAULT_MASS_KG = 75.0


class _LiveConfigOrDefault:
    """The ``live_config`` field: the one given, else the default :class:`~ergocap.live.LiveConfig`, made on first use.

    The default configuration's posture zones come from the OCRA tables
    (``ergocap.live.exposure`` builds ``DEFAULT_ZONES`` from ``ergocap.ergonomics.ocra_tables``
    when imported): ~0.01 CPU s, paid by the commands that use the live configuration,
    not by every batch command that builds a pipeline.
    """

    def __set_name__(self, owner: type, name: str) -> None:
        self._slot = f"_{name}"

    def __get__(self, obj: Any, owner: type | None = None) -> Any:
        if obj is None:
            return None  # the dataclass default: resolved on first read
        value = obj.__dict__.get(self._slot)
        if value is None:
            from ..live.config import LiveConfig

            value = obj.__dict__[self._slot] = LiveConfig()
        return value

    def __set__(self, obj: Any, value: Any) -> None:
        obj.__dict__[self._slot] = value


def heading_notes(source: Mapping[str, Any]) -> list[str]:
    """What the heading method of a take could not correct (sensor, time span, reason), as
    report notes: a take where no evidence is trustworthy for a sensor says so."""
    q = source.get("heading_quality") or {}
    return [f"heading ({q.get('method', '')}): {w}" for w in q.get("warnings", [])]


def kinematics_notes(kin: KinematicsResult) -> list[str]:
    """What a reader of a take's angles must know: what the heading method could not
    correct, and the joints that came near their decomposition's gimbal lock (where two of
    their angles are ill-conditioned)."""
    from ..kinematics.conditioning import gimbal_lock_notes

    return heading_notes(kin.source) + gimbal_lock_notes(kin.time_s, kin.angle_names, kin.angles_rad)


@dataclass
class Pipeline:
    """Suit, body, calibration and stage settings, bound once.

    Build it with :meth:`create` (objects) or :meth:`from_files` (paths), not directly.

    Attributes
    ----------
    suit : Suit
    body : BodyModel
    calibration : BodyCalibration or None
        None until :meth:`calibrate` (or for a service that calibrates live).
    loads_config : LoadsConfig
        Body mass, inertia model, derivative cut-off, angular-velocity source.
    ft_pose : FtPose or None
        Pose of a hand F/T sensor; None: :func:`~ergocap.loads.default_ft_pose` when a
        wrench is given (one-arm bodies only).
    task : TaskFile or None
        The OCRA task (cycle, actions, shift) that ``assess`` scores against.
    live_config : LiveConfig
        Zones, frame assembly and the ``[loads]`` / ``[ocra]`` tables of the live engine.
    notes : list of str
        Defaults taken for want of a value (stature), and what the heading method found
        in the calibration trials.
    mass_note : str or None
        Set when the body mass is the default: the loads stage reports it.
    """

    suit: Suit
    body: BodyModel
    calibration: BodyCalibration | None = None
    loads_config: LoadsConfig = field(default_factory=LoadsConfig)
    ft_pose: FtPose | None = None
    task: Any = None
    live_config: Any = _LiveConfigOrDefault()
    notes: list[str] = field(default_factory=list)
    mass_note: str | None = None

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def create(cls, suit: Suit, calibration: BodyCalibration | None = None, *, height_m: float | None = None,
               body_model: str | None = None, mass_kg: float | None = None, loads_config: LoadsConfig | None = None,
               ft_pose: FtPose | None = None, task: Any = None, live_config: LiveConfig | None = None) -> "Pipeline":
        """Bind a suit (and a calibration) with every default decided here.

        Parameters
        ----------
        suit : Suit
        calibration : BodyCalibration, optional
        height_m : float, optional
            Stature; default the calibration's, else the suit's ``[subject] height_m``,
            else :data:`DEFAULT_HEIGHT_M` (with a note).
        body_model : str, optional
            ``drillis_contini`` (default), ``deleva_male``, ``deleva_female``; default the
            calibration's, else the suit's.
        mass_kg : float, optional
            Body mass for the loads; default the calibration's, else the suit's, else
            :data:`DEFAULT_MASS_KG` (with a note).
        loads_config : LoadsConfig, optional
            Inertia model, filter and angular-velocity source; its ``mass_kg`` is replaced
            by the resolved mass (pass ``mass_kg`` to set it).
        ft_pose : FtPose, optional
        task : TaskFile, optional
        live_config : LiveConfig, optional

        Raises
        ------
        ConfigError
            An impossible stature or mass, an unknown body model, or segment lengths
            that do not fit the suit.
        """
        notes: list[str] = []
        mass_note = None
        subj = dict(suit.subject or {})
        cb = dict(calibration.body) if calibration is not None else {}
        h = height_m if height_m is not None else (cb.get("height_m") or subj.get("height_m"))
        if h is None:
            notes.append(f"no stature given (--height-m or [subject] height_m in the suit): using {DEFAULT_HEIGHT_M} m")
            h = DEFAULT_HEIGHT_M
        if isinstance(h, bool) or not (isinstance(h, (int, float)) and 0.5 <= float(h) <= 2.6):
            raise ConfigError(f"stature {h!r} m: expected a height between 0.5 and 2.6 m")
        mdl = body_model or cb.get("model") or subj.get("model", "drillis_contini")
        lengths = dict(subj.get("lengths_m", {}))
        lengths.update(cb.get("lengths_m", {}) or {})
        try:
            body = build_body_model(list(suit.segments), float(h), str(mdl), lengths)
        except ValueError as e:
            raise ConfigError(f"suit {suit.path or suit.name}: {e}") from None
        m = mass_kg if mass_kg is not None else (cb.get("mass_kg") or subj.get("mass_kg"))
        if m is None:
            mass_note = f"no body mass given (--mass-kg or [subject] mass_kg in the suit): using {DEFAULT_MASS_KG} kg"
            m = DEFAULT_MASS_KG
        if isinstance(m, bool) or not (isinstance(m, (int, float)) and 10.0 <= float(m) <= 400.0):
            raise ConfigError(f"body mass {m!r} kg: expected a mass between 10 and 400 kg")
        base = loads_config or LoadsConfig()
        cfg = LoadsConfig(mass_kg=float(m), inertia_model=base.inertia_model, cutoff_hz=base.cutoff_hz,
                          angular_velocity=base.angular_velocity, gravity_m_s2=base.gravity_m_s2)
        suit_heading(suit)  # a bad [heading] table is refused now, not at the first take
        return cls(suit, body, calibration, cfg, ft_pose, task, live_config, notes, mass_note)

    @classmethod
    def from_files(cls, suit: str | Path, calibration: str | Path | None = None, *, height_m: float | None = None,
                   body_model: str | None = None, mass_kg: float | None = None, loads_config: LoadsConfig | None = None,
                   ft_pose: str | Path | None = None, task: str | Path | None = None,
                   live_config: str | Path | None = None) -> "Pipeline":
        """:meth:`create` from file paths (suit TOML, calibration JSON, F/T pose TOML, task TOML, live config)."""
        s = load_suit(suit)
        cal = BodyCalibration.load(calibration) if calibration is not None else None
        task_file = live = None
        if task is not None:  # imported when used: a batch command without a task does not pay for them
            from ..ergonomics.task import load_task

            task_file = load_task(task)
        if live_config is not None:
            from ..live.config import LiveConfig

            live = LiveConfig.load(live_config)
        pose = None
        if ft_pose is not None:
            from ..loads.wrench import read_ft_pose

            pose = read_ft_pose(ft_pose)
        return cls.create(s, cal, height_m=height_m, body_model=body_model, mass_kg=mass_kg, loads_config=loads_config,
                          ft_pose=pose, task=task_file, live_config=live)

    def _need_calibration(self, what: str) -> BodyCalibration:
        if self.calibration is None:
            raise UsageError(f"{what} needs a body calibration: give one (--calibration) or run calibrate first")
        return self.calibration

    # -- batch --------------------------------------------------------------------------------
    def read(self, path: str | Path, *, until_s: float | None = None) -> Recording:
        """Read a take (file or folder) with the suit's reader; its path is kept in ``source``.

        ``until_s``: only the samples up to this time are needed; the reader may stop
        after them (:func:`ergocap.io.trial.read_trial`).
        """
        rec = read_trial(path, format=self.suit.format, until_s=until_s)
        rec.source.setdefault("path", str(path))
        return rec

    def heading(self, override: HeadingSpec | str | None = None) -> HeadingSpec:
        """The heading method in force: an override, the calibration's, else the suit's."""
        if override is not None:
            return suit_heading(self.suit, override)
        if self.calibration is not None:
            return self.calibration.domain.heading
        return suit_heading(self.suit)

    def _take(self, spec: Any, heading: HeadingSpec, default_window: tuple[float, float] | None,
              kind: str) -> Recording:
        """A calibration trial: read, given its heading treatment over the **whole** take,
        then cut to its window (a causal heading method must not start at the window).

        Under heading method ``none`` nothing after the window is used: the take is read
        up to the window's end only (``read(until_s=...)``), which saves ``calibrate-body``
        most of its reading; rows after it are not checked."""
        window = default_window
        if isinstance(spec, tuple):
            spec, window = spec
        until = window[1] if window is not None and heading.method == "none" else None
        rec = spec if isinstance(spec, Recording) else self.read(spec, until_s=until)
        rec, quality = prepare(rec, heading, self.suit)
        where = rec.source.get("path", kind)
        self.notes += [f"{where}: heading: {w}" for w in quality.get("warnings", [])]
        if window is not None:
            t0, t1 = window
            rec = rec.window(t0, t1)
            rec.source["window_offset_s"] = float(t0)
        return rec

    def calibrate(self, static: Mapping[str, Any], functional: Mapping[str, Any] | None = None, *,
                  heading: HeadingSpec | str | None = None, use_accelerometer: bool = False,
                  heading_trials: Sequence[str | Path | Recording] = ()) -> BodyCalibration:
        """Sensor-to-segment calibration; the pipeline keeps it (:attr:`calibration`).

        Parameters
        ----------
        static : mapping of pose to trial
            ``{"npose": path}`` or ``{"npose": (path_or_recording, (t0_s, t1_s))}``; the
            window defaults to the first second.
        functional : mapping of movement to trial, optional
            Same form; no window means the whole take.
        heading : HeadingSpec or str, optional
            Heading method for every trial (default the suit's); recorded in the artifact.
        use_accelerometer : bool
            Take the vertical from the accelerometer instead of the fusion frame.
        heading_trials : sequence of trials, optional
            Further takes of the session that only feed the heading stage's magnetometer
            prior (movements that turn a sensor the calibration trials do not).

        Returns
        -------
        BodyCalibration
            Its ``domain`` holds the heading method with the session's prior, which every
            later take of the session starts from.
        """
        from ..calibration.sensor_to_segment import MOVEMENTS, POSES, calibrate

        if not static:
            raise UsageError("a body calibration needs at least one static pose (npose, tpose or cpose)")
        bad = [k for k in static if k not in POSES] + [k for k in (functional or {}) if k not in MOVEMENTS]
        if bad:
            raise UsageError(f"unknown pose or movement {bad}: poses {list(POSES)}, movements {list(MOVEMENTS)}")
        spec = self.heading(heading)
        functional = dict(functional or {})
        if spec.method in STAGE_METHODS:
            spec, static, functional = self._session_prior(spec, dict(static), functional, heading_trials)
        statics = {k: self._take(v, spec, (0.0, 1.0), k) for k, v in static.items()}
        funcs = {k: self._take(v, spec, None, k) for k, v in functional.items()}
        cal = calibrate(self.suit, statics, funcs, body=self.body, use_accelerometer=use_accelerometer, heading=spec)
        self.calibration = cal
        return cal

    def _session_prior(self, spec: HeadingSpec, static: dict[str, Any], functional: dict[str, Any],
                       extra: Sequence[Any]) -> tuple[HeadingSpec, dict[str, Any], dict[str, Any]]:
        """The heading stage over a calibration session: its magnetometer prior fitted on every
        whole take (:func:`ergocap.heading.headings_for_calibration`), the takes corrected
        with it; the prior goes into the heading spec the calibration records."""
        from ..heading import HeadingConfig, headings_for_calibration

        def whole(v: Any) -> tuple[Recording, Any]:
            src, win = v if isinstance(v, tuple) else (v, None)
            return (src if isinstance(src, Recording) else self.read(src)), win

        st = {k: whole(v) for k, v in static.items()}
        fu = {k: whole(v) for k, v in functional.items()}
        ex = [r if isinstance(r, Recording) else self.read(r) for r in extra]
        cfg = HeadingConfig.from_table(dict(spec.params.get("config", {})), where="heading method parameters")
        st_recs, fu_recs, prior, notes = headings_for_calibration(
            self.suit, [r for r, _ in st.values()], [r for r, _ in fu.values()], ex, cfg)
        self.notes += notes
        params = dict(spec.params)
        params["prior"] = prior.to_dict() if prior is not None else None
        spec = HeadingSpec(spec.method, params)
        earth = heading_method(spec.method).earth(self.suit.ecs, spec.params, self.suit)
        tag = lambda r: replace(r, earth=earth)  # noqa: E731  (corrected by the stage: in its frame)
        static = {k: (tag(r), st[k][1]) for k, r in zip(st, st_recs)}
        functional = {k: (tag(r), fu[k][1]) for k, r in zip(fu, fu_recs)}
        return spec, static, functional

    def kinematics(self, recording: Recording | str | Path) -> KinematicsResult:
        """Joint angles, segment orientations and positions of a take (the calibration's heading first)."""
        cal = self._need_calibration("kinematics")
        rec = recording if isinstance(recording, Recording) else self.read(recording)
        return compute_kinematics(rec, self.suit, cal, self.body)

    def loads(self, recording: Recording | str | Path, wrench: WrenchSeries | str | Path | None = None,
              kinematics: KinematicsResult | None = None) -> LoadsResult:
        """Upper-limb joint moments (Newton-Euler) with an optional hand F/T recording."""
        from ..loads.newton_euler import compute_loads
        from ..loads.wrench import read_wrench_csv

        cal = self._need_calibration("joint loads")
        rec = recording if isinstance(recording, Recording) else self.read(recording)
        if kinematics is None:
            kinematics = compute_kinematics(rec, self.suit, cal, self.body)
        ws = read_wrench_csv(wrench) if isinstance(wrench, (str, Path)) else wrench
        res = compute_loads(kinematics, self.body, self.loads_config, ws, self.ft_pose, rec, self.suit, cal)
        if self.mass_note:
            res.notes.insert(0, self.mass_note)
        return res

    def torque_limits(self, names: Sequence[str], limits_file: str | Path | None = None) -> dict[str, float]:
        """Joint-torque limits by torque name: a TOML file (``name = N·m``), else EN 1005-3
        (thesis Table 14) at the body's stature."""
        from ..ergonomics.en1005_3 import joint_torque_limits
        from ..io.files import read_toml_file

        if limits_file is not None:
            d = read_toml_file(limits_file, "torque limits file")
            lim = d.get("limits_Nm", d)
            bad = [k for k, v in lim.items() if isinstance(v, bool) or not isinstance(v, (int, float)) or not v]
            if bad:
                raise ConfigError(f"{limits_file}: limits must be non-zero numbers (N·m): {bad}")
            return {k: float(v) for k, v in lim.items()}
        lim = joint_torque_limits(self.body.lengths.height_m)
        return {(k[:-3] if k.endswith("_Nm") else k): abs(float(v)) for k, v in dict(lim).items()}

    def assess(self, recording: Recording | str | Path, wrench: WrenchSeries | str | Path | None = None,
               torques: Mapping[str, Any] | None = None, torque_limits: str | Path | None = None,
               trial: str | None = None, muscles: str | Path | None = None) -> Any:
        """The ergonomic assessment of a take against the pipeline's task (OCRA, checklist, RULA, REBA).

        Parameters
        ----------
        recording : Recording or path
        wrench : WrenchSeries or path, optional
            Hand F/T recording: joint torques by Newton-Euler give the force multiplier.
        torques : mapping, optional
            Precomputed torques (``{"time_s", "names", "torques_Nm"}``) instead of a wrench.
        torque_limits : path, optional
            TOML of limits by torque name (default EN 1005-3 at the body's stature).
        trial : str, optional
            Label for the report (default the take's file name).
        muscles : str or path, optional
            ``"myoarm"`` or an ``.osim``: the force multiplier from muscle activity
            (:func:`ergocap.muscles.force_multiplier_from_muscles`, the hand wrench on the model).

        Returns
        -------
        ergocap.ergonomics.Assessment
        """
        from ..ergonomics.assessment import assess

        if self.task is None:
            raise UsageError("an assessment needs a task file (--task TASK.toml)")
        if wrench is not None and torques is not None:
            raise UsageError("give a wrench or torques, not both")
        rec = recording if isinstance(recording, Recording) else self.read(recording)
        kin = self.kinematics(rec)
        tq = None
        if wrench is not None:
            res = self.loads(rec, wrench, kin)
            tq = {"time_s": res.time_s, "names": list(res.names), "torques_Nm": res.torques_Nm,
                  "external_Nm": res.external_torques_Nm, "notes": res.notes}
        elif torques is not None:
            tq = dict(torques)
        if tq is not None:
            tq["limits_Nm"] = self.torque_limits(tq["names"], torque_limits)
        mus = None
        if muscles is not None:
            from ..muscles import force_multiplier_from_muscles

            ft = self.ft_pose.source if self.ft_pose is not None and self.ft_pose.source != "default" else None
            mus = force_multiplier_from_muscles(kin, wrench if isinstance(wrench, (str, Path)) else None, ft,
                                                model=muscles, task=self.task)
        label = trial or Path(str(rec.source.get("path", "recording"))).name
        ass = assess(kin.time_s, kin.angle_names, kin.angles_rad, self.task, trial=label, torques=tq, muscles=mus)
        ass.notes += kinematics_notes(kin)
        return ass

    @staticmethod
    def write_report(ass: Any, path: str | Path) -> None:
        """The assessment's HTML report, with the section of every stage that took part (the
        muscle activity behind the force multiplier, when :meth:`assess` had ``muscles``)."""
        from ..ergonomics.report import write_html

        extra: tuple[str, ...] = ()
        if ass.muscles:
            from ..muscles.report import muscles_html

            extra = (muscles_html(ass.muscles),)
        write_html(ass, path, extra)

    # -- live ---------------------------------------------------------------------------------
    def ocra_stage_options(self) -> dict[str, Any]:
        """Table version and Table 12 interpolation of the live OCRA stage: the task's, so
        that the running index is the one ``assess`` computes (a live config that says
        otherwise is refused)."""
        oc = dict(self.live_config.ocra)
        unknown = set(oc) - {"chunk_frames", "tables_version", "interpolation"}
        if unknown:
            raise ConfigError(f"[ocra]: unknown keys {sorted(unknown)}; expected chunk_frames, tables_version, interpolation")
        if self.task is not None:
            for key, val in (("tables_version", self.task.table_version), ("interpolation", self.task.force_interpolation)):
                if key in oc and oc[key] != val:
                    raise ConfigError(f"[ocra] {key} = {oc[key]!r} but the task file says {val!r}: one OCRA per task")
                oc[key] = val
        return oc

    def live(self, *, sensor_segments: Mapping[str, str] | None = None, loads: Any = None, collect: bool = False,
             clock: Callable[[], float] | None = None) -> Any:
        """The live engine with this pipeline's stages (what ``ergocap serve`` runs).

        Parameters
        ----------
        sensor_segments : mapping, optional
            Sensor id → segment (a replayed per-sensor export).
        loads : LoadsSettings, optional
            The live loads stage (F/T stream, worker, ...); default from the live config's
            ``[loads]`` table; None there too: no loads stage. Its mass and cut-off are
            this pipeline's.
        collect : bool
            Keep every frame's RULA/REBA results (``assess --live``).
        clock : callable, optional

        Returns
        -------
        ergocap.live.LivePipeline
            With ``loads_stage`` and ``ocra_stage`` attributes (None when absent).
        """
        import time

        from ..live.engine import LivePipeline
        from ..live.loads_stage import LoadsSettings, LoadsStage
        from ..live.ocra_stage import OcraStage
        from ..live.scores import default_score_stages

        stages: list[Any] = []
        loads_stage = None
        if loads is None and self.live_config.loads is not None:
            loads = LoadsSettings.from_dict(self.live_config.loads)
        if loads is not None:
            for key, mine in (("mass_kg", self.loads_config.mass_kg), ("cutoff_hz", self.loads_config.cutoff_hz)):
                theirs = getattr(loads, key)
                if theirs is not None and abs(theirs - mine) > 1e-9:
                    raise ConfigError(f"[loads] {key} = {theirs:g} but the pipeline uses {mine:g} (the suit's [subject] "
                                      "or the command's option): give it once")
            # The loads stage takes the pipeline's configuration (mass, inertia, filter), not a second default.
            pose = self.ft_pose if (self.ft_pose is not None and not loads.ft_pose) else None
            loads_stage = LoadsStage(self.body, loads, pose, self.loads_config,
                                     force_from=self.task.force_from_torques if self.task is not None else "external")
            stages.append(loads_stage)
        stages += default_score_stages(collect=collect)
        oc = self.ocra_stage_options()
        ocra_stage = OcraStage(chunk_frames=int(oc.get("chunk_frames", 100)), tables_version=oc.get("tables_version"),
                               interpolation=str(oc.get("interpolation", "linear")), loads=loads_stage, task=self.task)
        stages.append(ocra_stage)
        engine = LivePipeline(self.suit, self.body, self.calibration, self.live_config, sensor_segments=sensor_segments,
                              score_stages=stages, clock=clock or time.monotonic)
        engine.loads_stage = loads_stage
        engine.ocra_stage = ocra_stage
        return engine

    def sensor_map(self, recording: Recording) -> dict[str, str] | None:
        """Sensor id → segment of a take whose files the suit matches by name (replays)."""
        try:
            cols = self.suit.match(recording)
        except InputError:
            return None
        return {recording.sensor_ids[c]: s for s, c in cols.items()}

