"""The fleet manifest: which workers, which recordings, and what each is assessed against.

A TOML file; relative paths are taken from the manifest's folder, lexically as a shell's
``cd`` takes them (``a/link/../b`` is ``a/b`` even when ``link`` is a symbolic link)::

    [defaults]                        # optional: what every worker takes unless it says otherwise
    suit = "suit.toml"
    calibration = "calibration.json"
    task = "task.toml"

    [[workers]]
    name = "anna"                     # OUT_DIR gets anna.json (as assess --json) and anna.html
    recording = "trials/11_elbowFlexion"
    # suit, calibration, task: here or in [defaults]; optional:
    wrench = "anna_wrench.csv"        # hand F/T recording: force multiplier from joint torques
    ft_pose = "ft_pose.toml"          # pose of the F/T sensor on the hand (with wrench)
    torque_limits = "limits.toml"     # joint-torque limits (default EN 1005-3)
    muscles = "myoarm"                # force multiplier from muscle activity (or a model .osim), as assess --muscles

    [[archives]]                      # a Parquet shift archive (serve/record --record-format parquet)
    path = "shift-archive"
    workers = ["w1", "w2"]            # optional: default every worker the archive holds
    date = "2026-12-17"               # optional: only this UTC date (YYYY-MM-DD)
    hours = [8, 9, 10]                # optional: only these UTC hours
    # suit, calibration, task as for a worker; without a calibration, the one the live
    # service saved for the worker (calibration_<worker>.json in the archive) is used

Every mistake is a :class:`~ergocap.errors.ConfigError` that names the manifest and the
field (``workers[2].suit``); a file that is not there is an
:class:`~ergocap.errors.InputError` naming the field too. Both are raised before any
assessment starts.
"""

from __future__ import annotations

import datetime as _dt
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import ConfigError, InputError
from ..io.files import read_toml_file
from ..io.live_archive import archive_workers

__all__ = ["FleetManifest", "WorkerSpec", "ArchiveSource", "load_manifest", "manifest_from_dict", "RESERVED_NAMES"]

#: Worker names that would collide with the fleet page's own files in OUT_DIR.
RESERVED_NAMES = frozenset({"index", "fleet"})
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$")
_FILES = ("suit", "calibration", "task", "wrench", "ft_pose", "torque_limits")
_WORKER_KEYS = ("name", "recording", "muscles") + _FILES
_ARCHIVE_KEYS = ("path", "workers", "date", "hours", "suit", "calibration", "task", "torque_limits", "muscles")
_DEFAULT_KEYS = ("suit", "calibration", "task", "torque_limits", "muscles")
#: Muscle models ``assess --muscles`` takes by name; anything else is a path to an OpenSim model.
_MUSCLE_MODELS = ("myoarm",)
_REQUIRED = ("suit", "calibration", "task")


@dataclass(frozen=True)
class ArchiveSource:
    """One worker's data in a Parquet shift archive.

    Attributes
    ----------
    path : Path
        The archive folder (``manifest.json``, ``archive/worker=…/date=…/hour=…``).
    worker : str
        The worker id the live source gave (the partition's ``worker``).
    date : str or None
        Only this UTC date, ``YYYY-MM-DD``.
    hours : tuple of int or None
        Only these UTC hours.
    """

    path: Path
    worker: str
    date: str | None = None
    hours: tuple[int, ...] | None = None


@dataclass(frozen=True)
class WorkerSpec:
    """Everything one worker's assessment needs (what ``ergocap assess`` takes as options).

    Attributes
    ----------
    name : str
        File names in OUT_DIR and the label on the fleet page.
    recording : Path or None
        A take that ``ergocap assess`` reads (file or folder); None for an archive worker.
    archive : ArchiveSource or None
    suit, calibration, task : Path
    wrench, ft_pose, torque_limits : Path or None
    muscles : str, Path or None
        ``"myoarm"`` or an OpenSim model: the force multiplier from muscle activity (``assess --muscles``).
    """

    name: str
    recording: Path | None
    suit: Path
    calibration: Path
    task: Path
    wrench: Path | None = None
    ft_pose: Path | None = None
    torque_limits: Path | None = None
    archive: ArchiveSource | None = None
    muscles: str | Path | None = None

    @property
    def trial(self) -> str:
        """The report's label: the take's file name, as ``assess`` labels it (the worker id for an archive)."""
        if self.recording is not None:
            return self.recording.name
        assert self.archive is not None
        return self.archive.worker


@dataclass
class FleetManifest:
    """A parsed manifest.

    Attributes
    ----------
    path : Path or None
    workers : list of WorkerSpec
        In manifest order, archive workers after the listed ones.
    """

    path: Path | None
    workers: list[WorkerSpec] = field(default_factory=list)


def load_manifest(path: str | Path) -> FleetManifest:
    """Read and check a fleet manifest (see the module docstring).

    Raises
    ------
    ConfigError
        An unknown key, a missing or mistyped field, a bad or repeated worker name.
    InputError
        An unreadable manifest, or a file or folder it names that is not there.
    """
    p = Path(path)
    return manifest_from_dict(read_toml_file(p, "fleet manifest"), base=p.parent, source=str(p))


def _str(v: Any, where: str) -> str:
    if not isinstance(v, str) or not v.strip():
        raise ConfigError(f"{where}: expected a non-empty string, got {v!r}")
    return v


def _keys(d: Any, allowed: tuple[str, ...], where: str) -> dict[str, Any]:
    if not isinstance(d, dict):
        raise ConfigError(f"{where}: expected a table, got {type(d).__name__}")
    unknown = sorted(set(d) - set(allowed))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; expected {', '.join(allowed)}")
    return d


def manifest_from_dict(d: dict[str, Any], base: str | Path = ".", source: str = "<manifest>") -> FleetManifest:
    """A manifest from its parsed TOML; paths relative to ``base``. Errors as :func:`load_manifest`."""
    base = Path(base)
    _keys(d, ("defaults", "workers", "archives"), source)
    defaults = _keys(d.get("defaults", {}), _DEFAULT_KEYS, f"{source}: [defaults]")

    def path_of(v: Any, where: str, must_exist: bool = True) -> Path:
        s = Path(_str(v, where))
        full = s if s.is_absolute() else Path(os.path.normpath(base / s))
        if must_exist and not full.exists():
            raise InputError(f"{where}: {full}: no such file or folder")
        return full

    def files(entry: dict[str, Any], where: str, label: str, optional_calibration: bool = False) -> dict[str, Path | None]:
        out: dict[str, Path | None] = {}
        for k in _FILES:
            v = entry.get(k, defaults.get(k))
            src = f"{where}.{k}" if k in entry else f"{source}: [defaults].{k}"
            if v is None:
                if k in _REQUIRED and not (k == "calibration" and optional_calibration):
                    raise ConfigError(f"{where} ({label}): no {k!r}; give it in the entry or in [defaults]")
                out[k] = None
                continue
            out[k] = path_of(v, src)
        if out["ft_pose"] is not None and out["wrench"] is None:
            raise ConfigError(f"{where}.ft_pose ({label}): an F/T pose needs a wrench recording (wrench = ...)")
        return out

    def muscles_of(entry: dict[str, Any], where: str) -> str | Path | None:
        v = entry.get("muscles", defaults.get("muscles"))
        if v is None:
            return None
        src = f"{where}.muscles" if "muscles" in entry else f"{source}: [defaults].muscles"
        if isinstance(v, str) and v in _MUSCLE_MODELS:
            return v
        m = path_of(v, src)
        if m.suffix.lower() != ".osim":
            raise ConfigError(f"{src}: {v!r}: expected {' or '.join(map(repr, _MUSCLE_MODELS))} or an OpenSim model (.osim)")
        return m

    workers: list[WorkerSpec] = []
    seen: dict[str, str] = {}

    def add(spec: WorkerSpec, where: str) -> None:
        if not _NAME.match(spec.name):
            raise ConfigError(f"{where}: worker name {spec.name!r}: expected letters, digits, '.', '_' or '-' "
                              "(it names the worker's files in the output folder)")
        if spec.name.lower() in RESERVED_NAMES:
            raise ConfigError(f"{where}: worker name {spec.name!r} is reserved for the fleet page's files")
        if spec.name in seen:
            raise ConfigError(f"{where}: worker name {spec.name!r} is also {seen[spec.name]}; names must be unique")
        seen[spec.name] = where
        workers.append(spec)

    entries = d.get("workers", [])
    if not isinstance(entries, list):
        raise ConfigError(f"{source}: workers: expected [[workers]] tables")
    for i, e in enumerate(entries):
        where = f"{source}: workers[{i}]"
        _keys(e, _WORKER_KEYS, where)
        if "name" not in e:
            raise ConfigError(f"{where}: no 'name'")
        name = _str(e["name"], f"{where}.name")
        if "recording" not in e:
            raise ConfigError(f"{where} ({name}): no 'recording'")
        rec = path_of(e["recording"], f"{where}.recording")
        f = files(e, where, name)
        add(WorkerSpec(name, rec, f["suit"], f["calibration"], f["task"], f["wrench"], f["ft_pose"],  # type: ignore[arg-type]
                       f["torque_limits"], muscles=muscles_of(e, where)), where)

    archives = d.get("archives", [])
    if not isinstance(archives, list):
        raise ConfigError(f"{source}: archives: expected [[archives]] tables")
    for i, a in enumerate(archives):
        where = f"{source}: archives[{i}]"
        _keys(a, _ARCHIVE_KEYS, where)
        if "path" not in a:
            raise ConfigError(f"{where}: no 'path' (the archive folder)")
        folder = path_of(a["path"], f"{where}.path")
        date = a.get("date")
        if date is not None:
            try:
                _dt.date.fromisoformat(_str(date, f"{where}.date"))
            except ValueError:
                raise ConfigError(f"{where}.date: {date!r}: expected a date YYYY-MM-DD (UTC)") from None
        hours = a.get("hours")
        if hours is not None:
            if (not isinstance(hours, list) or not hours
                    or not all(isinstance(h, int) and not isinstance(h, bool) and 0 <= h <= 23 for h in hours)):
                raise ConfigError(f"{where}.hours: {hours!r}: expected a list of UTC hours 0-23")
            hours = tuple(sorted(set(hours)))
        present = archive_workers(folder, date=date, hours=hours)
        wanted = a.get("workers")
        if wanted is None:
            wanted = present
            if not wanted:
                raise InputError(f"{where}: {folder} holds no worker's packets"
                                 + (" in the date/hours given" if date or hours else ""))
        else:
            if not isinstance(wanted, list) or not all(isinstance(w, str) and w for w in wanted):
                raise ConfigError(f"{where}.workers: expected a list of worker ids, got {wanted!r}")
            missing = [w for w in wanted if w not in present]
            if missing:
                raise InputError(f"{where}.workers: {missing} not in {folder}"
                                 + (" for the date/hours given" if date or hours else "") + f"; it holds {present}")
        for w in wanted:
            label = f"{where} worker {w!r}"
            f = files(a, where, label, optional_calibration=True)
            cal = f["calibration"]
            if "calibration" not in a:  # the live service's own calibration of this worker comes first
                live_cal = folder / f"calibration_{w}.json"
                cal = live_cal if live_cal.is_file() else cal
            if cal is None:
                raise ConfigError(f"{where} ({label}): no 'calibration' and no calibration_{w}.json in {folder}")
            add(WorkerSpec(w, None, f["suit"], cal, f["task"], None, None, f["torque_limits"],  # type: ignore[arg-type]
                           archive=ArchiveSource(folder, w, date, hours), muscles=muscles_of(a, where)), label)
    if not workers:
        raise ConfigError(f"{source}: no [[workers]] and no [[archives]]: nothing to assess")
    return FleetManifest(Path(source) if source != "<manifest>" else None, workers)
