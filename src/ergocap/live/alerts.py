"""Warnings: configurable rules over the live figures, and where warnings go.

A rule watches one figure of one worker frame by frame and raises a warning when the
figure stays beyond its threshold for longer than ``for_s`` (posture, torque share,
score), or when a running exposure passes its limit; it clears when the figure comes
back (with optional hysteresis). Rules come from TOML or JSON::

    [[rule]]
    id = "right_shoulder_flexion_high"
    kind = "posture"                 # posture | torque | exposure | score
    angle = "right_shoulder_flexion"
    above_deg = 60
    for_s = 2.0

    [[rule]]
    id = "elbow_torque"
    kind = "torque"
    joint = "right_elbow"
    share = 0.8                      # of the joint's EN 1005-3 limit
    for_s = 1.0

    [[rule]]
    id = "shoulder_exposure"
    kind = "exposure"                # share of the covered time beyond a posture threshold
    angle = "right_shoulder_flexion"
    beyond_deg = 60
    max_share = 0.1
    min_time_s = 60

    [[rule]]
    id = "rula"
    kind = "score"
    score = "rula"
    above = 5
    for_s = 5

    [[rule]]
    id = "ocra_posture"
    kind = "score"                   # running scores too: ocra_pom:right, ocra_fom:right, ...
    score = "ocra_pom:right"
    below = 0.7                      # the multipliers fall as exposure gets worse

    [[rule]]
    id = "right_ocra_index"
    kind = "band"                    # a running figure's band: raised on entering a band,
    score = "ocra_index:right"       # raised again (new severity) on changing band, cleared
    bands = [2.2, 3.5]               # below the first bound
    names = ["yellow", "red"]
    severities = ["warning", "danger"]
    min_time_s = 20                  # judged after this much time with the figure
    message = "{label}: {band} band ({value:.1f})"

Sinks deliver every raise and clear: the dashboard (the service's WebSocket hub),
MQTT (:class:`MqttSink`, paho-mqtt), an LSL marker stream (:class:`LslMarkerSink`,
pylsl) and the recorder.
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Protocol, Sequence


from ..io.files import read_json_file
from ..errors import ConfigError
from ..io.files import read_mapping_file
from .frames import FrameResult
from .labels import label
from .worker import WorkerState

__all__ = ["Rule", "Alert", "AlertEngine", "AlertSink", "MqttSink", "LslMarkerSink", "load_rules", "rules_from_dicts",
           "DEFAULT_RULES"]

log = logging.getLogger(__name__)

KINDS = ("posture", "torque", "exposure", "score", "band")


@dataclass(frozen=True)
class Rule:
    """One warning rule.

    Attributes
    ----------
    id : str
    kind : {"posture", "torque", "exposure", "score"}
    target : str
        Angle (posture, exposure), joint (torque) or score name.
    threshold : float
        Degrees above which a posture counts (posture, exposure), share of the limit
        (torque), score value (score), or largest share of time (exposure).
    for_s : float
        How long the figure must stay beyond the threshold before the warning.
    clear : float or None
        Value under which an active warning clears (hysteresis); default the threshold.
    absolute : bool
        Compare ``|angle|`` (posture, exposure).
    beyond_deg : float
        Exposure rules: the posture threshold whose time share is watched.
    min_time_s : float
        Exposure rules: covered time needed before the share is judged.
    severity : str
        ``"warning"`` or ``"danger"`` (the dashboard's colour and sound).
    message : str
        Fixed text, or a template with ``{label}`` (the figure in words), ``{value}``, ``{band}``.
    below : bool
        Score rules: the warning is for values *below* the threshold (OCRA multipliers).
    bands : tuple of float
        Band rules: increasing bounds; a value above the k-th is in band k (0: none).
    band_names, severities : tuple of str
        Band rules: name and severity of each band above the first bound.
    """

    id: str
    kind: str
    target: str
    threshold: float
    for_s: float = 0.0
    clear: float | None = None
    absolute: bool = False
    beyond_deg: float = 0.0
    min_time_s: float = 0.0
    severity: str = "warning"
    message: str = ""
    below: bool = False
    bands: tuple[float, ...] = ()
    band_names: tuple[str, ...] = ()
    severities: tuple[str, ...] = ()

    def describe(self, value: float | None = None, level: int = 0) -> str:
        """The warning's text: the rule's message (a template may use ``{label}``, ``{value}``,
        ``{band}``), else a description of the rule in words."""
        name = label(self.target)
        band = self.band_names[level - 1] if self.kind == "band" and 0 < level <= len(self.band_names) else ""
        if self.kind == "band" and not band:
            if value is None:  # the rule itself, not one of its warnings
                return f"{name}: " + ", ".join(f"{n} above {b:g}" for n, b in zip(self.band_names, self.bands))
            return f"{name}: back below {self.bands[0]:g}"  # the clear (a band template has no band to name)
        if self.message:
            try:
                return self.message.format(label=name, value=float("nan") if value is None else value, band=band)
            except (KeyError, IndexError, ValueError):
                return self.message
        if self.kind == "posture":
            a = f"{name} (either way)" if self.absolute else name
            return f"{a} above {self.threshold:g}° for more than {self.for_s:g} s"
        if self.kind == "torque":
            return f"{label('torque_share:' + self.target)} above {100 * self.threshold:g} % of its limit for more than {self.for_s:g} s"
        if self.kind == "exposure":
            return f"{name} beyond {self.beyond_deg:g}° for more than {100 * self.threshold:g} % of the time"
        if self.kind == "band":
            return f"{name}: {band}" if band else f"{name}: back below {self.bands[0]:g}"
        return (f"{name} {'below' if self.below else 'above'} {self.threshold:g} "
                f"for more than {self.for_s:g} s")


def _rule_number(r: Mapping[str, Any], key: str, w: str, default: float | None = None, lo: float | None = None,
                 hi: float | None = None, lo_open: bool = False) -> float:
    """A finite number field of a rule (no NaN: a NaN threshold would never fire)."""
    if key not in r:
        if default is None:
            raise KeyError(key)
        return default
    v = r[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(f"{w}: {key} = {v!r}: expected a finite number")
    v = float(v)
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise ConfigError(f"{w}: {key} = {v:g}: expected {'>' if lo_open else '>='} {lo:g}")
    if hi is not None and v > hi:
        raise ConfigError(f"{w}: {key} = {v:g}: expected <= {hi:g}")
    return v


def _rule_text(r: Mapping[str, Any], key: str, w: str, default: str | None = None) -> str:
    if key not in r:
        if default is None:
            raise KeyError(key)
        return default
    v = r[key]
    if not isinstance(v, str) or len(v) > 1000:
        raise ConfigError(f"{w}: {key} = {str(v)[:60]!r}: expected a string")
    return v


def rules_from_dicts(items: Iterable[Mapping[str, Any]], where: str = "rules") -> list[Rule]:
    """Parse rule tables (see the module docstring); errors name the rule and the field.

    Numbers must be finite (a ``nan`` threshold would never fire), durations and
    shares non-negative, texts strings.
    """
    out: list[Rule] = []
    seen: set[str] = set()
    if not isinstance(items, (list, tuple)):
        raise ConfigError(f"{where}: expected a list of [[rule]] tables, got {type(items).__name__}")
    for i, r in enumerate(items):
        rid = r.get("id") if isinstance(r, Mapping) else None
        w = f"{where}: rule[{i}]" + (f" ({str(rid)[:60]})" if rid else "")
        if not isinstance(r, Mapping):
            raise ConfigError(f"{w}: expected a table")
        kind = r.get("kind")
        if not isinstance(kind, str) or kind not in KINDS:
            raise ConfigError(f"{w}: kind = {str(kind)[:60]!r}: expected one of {KINDS}")
        try:
            if kind == "posture":
                target, thr = _rule_text(r, "angle", w), _rule_number(r, "above_deg", w)
            elif kind == "torque":
                target, thr = _rule_text(r, "joint", w), _rule_number(r, "share", w, lo=0.0, lo_open=True)
            elif kind == "exposure":
                target, thr = _rule_text(r, "angle", w), _rule_number(r, "max_share", w, lo=0.0, hi=1.0)
            elif kind == "band":
                target = _rule_text(r, "score", w)
                band_fields = _band_fields(r, w)
                thr = band_fields["bands"][0]
            else:
                target = _rule_text(r, "score", w)
                if "below" in r and "above" in r:
                    raise ConfigError(f"{w}: give above or below, not both")
                thr = _rule_number(r, "below", w) if "below" in r else _rule_number(r, "above", w)
            rule = Rule(
                id=_rule_text(r, "id", w, f"{kind}_{target}_{i}"),
                kind=kind,
                target=target,
                threshold=thr,
                for_s=_rule_number(r, "for_s", w, 0.0, lo=0.0),
                clear=_rule_number(r, "clear", w) if "clear" in r else None,
                absolute=bool(r.get("absolute", False)) if isinstance(r.get("absolute", False), bool) else
                _bad_bool(w, "absolute", r.get("absolute")),
                beyond_deg=_rule_number(r, "beyond_deg", w, 0.0),
                min_time_s=_rule_number(r, "min_time_s", w, 0.0, lo=0.0),
                severity=_rule_text(r, "severity", w, "warning"),
                message=_rule_text(r, "message", w, ""),
                below=kind == "score" and "below" in r,
                **(band_fields if kind == "band" else {}),
            )
        except KeyError as e:
            need = {"posture": "angle, above_deg", "torque": "joint, share", "exposure": "angle, beyond_deg, max_share",
                    "score": "score, above (or below)", "band": "score, bands"}[kind]
            raise ConfigError(f"{w}: missing {e.args[0]!r}; a {kind} rule needs {need}") from None
        except ConfigError:
            raise  # already names the rule
        except (TypeError, ValueError) as e:
            raise ConfigError(f"{w}: {e}") from None
        if kind == "exposure" and "beyond_deg" not in r:
            raise ConfigError(f"{w}: an exposure rule needs beyond_deg (the posture threshold in degrees)")
        if rule.id in seen:
            raise ConfigError(f"{w}: duplicate rule id {rule.id!r}")
        for sev in (rule.severity, *rule.severities):
            if sev not in ("info", "warning", "danger"):
                raise ConfigError(f"{w}: severity = {sev!r}: expected info, warning or danger")
        seen.add(rule.id)
        out.append(rule)
    return out


def _bad_bool(w: str, key: str, v: Any) -> bool:
    raise ConfigError(f"{w}: {key} = {str(v)[:60]!r}: expected true or false")


def _band_fields(r: Mapping[str, Any], w: str) -> dict[str, Any]:
    """The band rule's bounds, names and severities (defaults: "band 1", …; warning then danger)."""
    raw = r["bands"]
    ok = isinstance(raw, (list, tuple)) and 0 < len(raw) <= 100 and all(
        isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in raw)
    bands = tuple(float(x) for x in raw) if ok else ()
    if not bands or list(bands) != sorted(set(bands)):
        raise ConfigError(f"{w}: bands must be a list of increasing numbers (finite), got {str(raw)[:60]!r}")
    names = tuple(str(x) for x in _rule_list(r, "names", w, [f"band {i + 1}" for i in range(len(bands))]))
    sev = tuple(str(x) for x in _rule_list(r, "severities", w, ["warning"] * (len(bands) - 1) + ["danger"]))
    if len(names) != len(bands) or len(sev) != len(bands):
        raise ConfigError(f"{w}: give one name and one severity per band ({len(bands)} bands)")
    return {"bands": bands, "band_names": names, "severities": sev}


def _rule_list(r: Mapping[str, Any], key: str, w: str, default: list[str]) -> list[str]:
    v = r.get(key, default)
    if not isinstance(v, (list, tuple)) or not all(isinstance(x, str) and len(x) <= 1000 for x in v):
        raise ConfigError(f"{w}: {key} = {str(v)[:60]!r}: expected a list of strings")
    return list(v)


def load_rules(path: str | Path) -> list[Rule]:
    """Rules from a TOML (``[[rule]]`` tables) or JSON (``{"rules": [...]}`` or a list) file."""
    p = Path(path)
    if p.suffix.lower() == ".json":
        data = read_json_file(p, "rules file")
    else:
        data = read_mapping_file(p, "config file")
    items = data if isinstance(data, list) else (data.get("rule") or data.get("rules") or []
                                                  if isinstance(data, dict) else data)
    return rules_from_dicts(items, where=str(p))


def _default_rules() -> list[dict[str, Any]]:
    """Sustained arm elevation and trunk flexion; and the bands of the running OCRA index
    (ISO 11228-3: > 2.2 yellow, > 3.5 red) and of every body region's light."""
    rules: list[dict[str, Any]] = [
        {"id": "right_shoulder_flexion_sustained", "kind": "posture", "angle": "right_shoulder_flexion",
         "above_deg": 60, "for_s": 3},
        {"id": "left_shoulder_flexion_sustained", "kind": "posture", "angle": "left_shoulder_flexion",
         "above_deg": 60, "for_s": 3},
        {"id": "trunk_flexion_sustained", "kind": "posture", "angle": "trunk_flexion", "above_deg": 45, "for_s": 3},
        {"id": "right_shoulder_exposure", "kind": "exposure", "angle": "right_shoulder_flexion", "beyond_deg": 60,
         "max_share": 0.3, "min_time_s": 30},
    ]
    for side in ("right", "left"):
        rules.append({"id": f"{side}_ocra_index", "kind": "band", "score": f"ocra_index:{side}", "bands": [2.2, 3.5],
                      "names": ["yellow", "red"], "severities": ["warning", "danger"], "min_time_s": MIN_BAND_TIME_S,
                      "message": "{label}: {band} band ({value:.1f}; ISO 11228-3: above 2.2 yellow, above 3.5 red)"})
    for region in [f"{s}_{j}" for s in ("right", "left") for j in ("shoulder", "elbow", "wrist", "hand")] + ["trunk",
                                                                                                          "neck"]:
        rules.append({"id": f"{region}_posture", "kind": "band", "score": f"region:{region}", "bands": [0.5, 1.5],
                      "names": ["yellow", "red"], "severities": ["warning", "danger"], "min_time_s": MIN_BAND_TIME_S,
                      "message": "{label}: {band} (time in awkward postures)"})
    return rules


#: Time with a running figure before its band rule judges it (s): a share of a few
#: seconds says little about a shift.
MIN_BAND_TIME_S = 20.0

#: Rules used when none are configured (:func:`_default_rules`).
DEFAULT_RULES: tuple[Rule, ...] = tuple(rules_from_dicts(_default_rules(), where="default rules"))


@dataclass
class Alert:
    """A warning raised or cleared.

    Attributes
    ----------
    rule : str
    worker : str
    state : {"raised", "cleared"}
    kind, severity, message : str
    value, threshold : float
        The figure when the state changed, and the rule's threshold.
    sample_time_s : float
        Sender time of the frame that changed the state.
    since_s : float
        Sender time since which the figure has been beyond the threshold.
    wall_time : float
        ``time.time()`` at the change (for MQTT/LSL consumers).
    id : int
        Sequence number of this alert in the service (a consumer that receives one alert
        twice — in the dashboard's history and live — shows it once).
    episode : int
        ``id`` of the raise that opened this warning: every later change of the same
        warning (a new band, the clear) carries it, so a list shows one line per episode.
    label : str
        What the rule watches, in words (``"Right arm: OCRA index (running)"``).
    band : str
        Band rules: the band entered (``""`` otherwise, and when cleared).
    """

    rule: str
    worker: str
    state: str
    kind: str
    severity: str
    message: str
    value: float
    threshold: float
    sample_time_s: float
    since_s: float
    wall_time: float = 0.0
    id: int = 0
    episode: int = 0
    label: str = ""
    band: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (NaN → None)."""
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, float) and not math.isfinite(v):
                d[k] = None
        return d


class AlertSink(Protocol):
    """Where warnings go."""

    def send(self, alert: Alert) -> None:
        """Deliver one raise or clear (must not block the pipeline for long)."""
        ...


class _RuleState:
    __slots__ = ("since", "active", "beyond", "covered", "level", "cand", "episode")

    def __init__(self) -> None:
        self.since: float | None = None
        self.active = False
        self.beyond = 0
        self.covered = 0
        self.level = 0  # band rules: the band raised (0: none)
        self.cand = 0  # band rules: the band the figure is in, waiting for for_s
        self.episode = 0


class _BandRun:
    """A worker's band rules while they are quiet: their figures unchanged since the last full
    step, each either without a figure, still short of its ``min_time_s``, or in the band it
    has raised. Every frame of such a run steps each rule the same way — covered time + 1,
    nothing else — so the frames are counted (``pending``) and the rules' ``covered`` brought
    up to date in one go when the run ends (a figure changes, the ``min_time_s`` of one is
    reached, a figure appears in the frame's own scores, the rate changes)."""

    __slots__ = ("targets", "tset", "values", "rate", "counted", "horizon", "pending", "others")

    def __init__(self, targets: tuple[str, ...], values: list[Any], rate: float, counted: list[_RuleState],
                 horizon: int, others: list[Any]) -> None:
        self.targets, self.tset, self.values, self.rate = targets, frozenset(targets), values, rate
        self.counted, self.horizon, self.pending = counted, horizon, 0
        self.others = others  # the worker's plan without its band rules (the steps of a quiet frame)

    def settle(self) -> None:
        """Bring the rules' covered counts up to date."""
        if self.pending:
            for st in self.counted:
                st.covered += self.pending
            self.pending = 0


class AlertEngine:
    """Evaluates the rules on every frame of every worker.

    Parameters
    ----------
    rules : sequence of Rule
    sinks : sequence of AlertSink
    clock : callable
        ``time.time`` for :attr:`Alert.wall_time`.
    history : int
        Alerts kept in :attr:`recent` for the dashboard and ``/api/alerts``.
    """

    def __init__(self, rules: Sequence[Rule], sinks: Sequence[AlertSink] = (), clock: Callable[[], float] | None = None,
                 history: int = 500) -> None:
        import time

        self.rules = list(rules)
        self.sinks = list(sinks)
        self.clock = clock or time.time
        self.history = history
        self.recent: list[Alert] = []
        self.counts: dict[str, int] = {}
        self._state: dict[tuple[str, str], _RuleState] = {}
        self._compiled: dict[int, tuple[tuple[str, ...], list[tuple[Rule, int]]]] = {}
        self._plans: dict[str, tuple[list[tuple[Rule, int]], list[tuple[Rule, int, _RuleState]]]] = {}
        self._runs: dict[str, _BandRun] = {}  # per worker: its band rules' quiet run (_BandRun)
        self.sink_errors = 0
        self._seq = 0

    def _compile(self, angle_names: tuple[str, ...]) -> list[tuple[Rule, int]]:
        # Keyed by identity (one tuple per kinematics model), the tuple kept with the result.
        hit = self._compiled.get(id(angle_names))
        if hit is not None:
            return hit[1]
        c = []
        for r in self.rules:
            if r.kind in ("posture", "exposure"):
                if r.target in angle_names:  # a rule on an angle this suit cannot compute is idle
                    c.append((r, angle_names.index(r.target)))
            else:
                c.append((r, -1))
        self._compiled[id(angle_names)] = (angle_names, c)
        return c

    def active(self, worker: str | None = None) -> list[dict[str, Any]]:
        """Currently raised warnings (with the episode id and severity of their latest raise)."""
        out = []
        sev = {a.episode: a for a in self.recent if a.state == "raised"}
        for (w, rid), s in self._state.items():
            if s.active and (worker is None or w == worker):
                a = sev.get(s.episode)
                out.append({"worker": w, "rule": rid, "since_s": s.since, "episode": s.episode,
                            "severity": a.severity if a else "warning", "message": a.message if a else rid})
        return out

    def _plan(self, worker: WorkerState, rules: list[tuple[Rule, int]]) -> list[tuple[Rule, int, _RuleState]]:
        """``(rule, column, state)`` of every rule of a worker: its states looked up once,
        not once per frame and rule (fifty workers' ticks run hundreds of rule steps)."""
        hit = self._plans.get(worker.name)
        if hit is not None and hit[0] is rules:
            return hit[1]
        run = self._runs.pop(worker.name, None)
        if run is not None:
            run.settle()
        plan = []
        for r, col in rules:
            st = self._state.get((worker.name, r.id))
            if st is None:
                st = self._state[(worker.name, r.id)] = _RuleState()
            plan.append((r, col, st))
        self._plans[worker.name] = (rules, plan)
        return plan

    def evaluate(self, worker: WorkerState, frames: Sequence[FrameResult]) -> list[Alert]:
        """Advance every rule over a worker's new frames (arrival order; late frames skipped).

        Returns
        -------
        list of Alert
            The raises and clears, already delivered to the sinks.
        """
        if worker.model is None or not self.rules:
            return []
        rules = self._compile(worker.model.angle_names)
        rate = worker.rate_hz or float("nan")
        running = worker.scores_running
        out: list[Alert] = []
        plan = None
        degrees = math.degrees
        run = self._runs.get(worker.name)
        for f in frames:
            if f.late or f.angles_rad is None:
                continue
            if plan is None:  # states are made on the first frame a rule sees, as before
                plan = self._plan(worker, rules)
                run = self._runs.get(worker.name)
            t = f.sample_time_s
            fs = f.scores
            ang = None
            steps = plan
            if run is not None:
                if (run.horizon > 0 and rate == run.rate and run.tset.isdisjoint(fs)
                        and list(map(running.get, run.targets)) == run.values):
                    # The band rules step as on the frame before: counted, not evaluated.
                    run.pending += 1
                    run.horizon -= 1
                    steps = run.others
                else:
                    run.settle()
                    run = None
                    del self._runs[worker.name]
            for r, col, st in steps:
                kind = r.kind
                if kind == "band":
                    # The band rule's step inline while nothing changes (the common case);
                    # _band_change when the figure leaves its band.
                    tgt = r.target
                    value = fs[tgt] if tgt in fs else running.get(tgt)
                    if value is None or value != value:
                        continue  # no figure (yet): nothing to judge, the state is kept
                    st.covered += 1
                    if not (rate == rate) or st.covered / rate < r.min_time_s:
                        continue
                    level = 0
                    for b in r.bands:
                        if value > b:
                            level += 1
                    if level == st.level:
                        st.cand = level
                        continue
                    a = self._band_change(r, st, worker, value, level, t)
                    if a is not None:
                        out.append(a)
                    continue
                if kind == "exposure":
                    if ang is None:
                        ang = f.angles_rad.tolist()
                    v = ang[col]
                    if v == v:  # not NaN: a covered frame
                        st.covered += 1
                        if degrees(abs(v) if r.absolute else v) >= r.beyond_deg:
                            st.beyond += 1
                    if not (rate == rate) or st.covered / rate < r.min_time_s:
                        continue  # too little covered time yet to judge a share
                    value = st.beyond / st.covered
                    beyond = value > r.threshold
                    clear = value <= (r.clear if r.clear is not None else r.threshold)
                    dur_ok = True
                else:
                    if kind == "posture":
                        if ang is None:
                            ang = f.angles_rad.tolist()
                        v = ang[col]
                        value = degrees(abs(v) if r.absolute else v)
                    else:
                        value = self._value(r, col, f, worker)
                    if value is None or value != value:
                        # A gap: the rule cannot see the figure; the timer stops, state is kept.
                        st.since = None if not st.active else st.since
                        continue
                    if r.below:
                        beyond = value < r.threshold
                        clear = value >= (r.clear if r.clear is not None else r.threshold)
                    else:
                        beyond = value > r.threshold
                        clear = value <= (r.clear if r.clear is not None else r.threshold)
                    if beyond and st.since is None:
                        st.since = t
                    dur_ok = st.since is not None and t - st.since >= r.for_s - 1e-9
                if not st.active and beyond and dur_ok:
                    st.active = True
                    out.append(self._alert(r, worker.name, "raised", value, t,
                                           st.since if st.since is not None else t, st))
                elif st.active and clear:
                    st.active = False
                    out.append(self._alert(r, worker.name, "cleared", value, t,
                                           st.since if st.since is not None else t, st))
                    st.since = None
                elif not beyond and not st.active:
                    st.since = None
            if run is None and steps is plan:
                run = self._quiet_run(worker, plan, fs, running, rate)
        for a in out:
            self._deliver(a)
        return out

    def _quiet_run(self, worker: WorkerState, plan: list[tuple[Rule, int, _RuleState]], fs: dict[str, float],
                   running: dict[str, float], rate: float) -> _BandRun | None:
        """After a fully evaluated frame: the run its band rules start if each would step the
        next frame exactly as this one (see :class:`_BandRun`), else None. Its horizon: the
        frames before the first rule still short of its ``min_time_s`` reaches it."""
        bands = [(r, st) for r, _, st in plan if r.kind == "band"]
        if not bands or rate != rate:
            return None
        targets = tuple(r.target for r, _ in bands)
        if not frozenset(targets).isdisjoint(fs):
            return None
        values = list(map(running.get, targets))
        counted = []
        horizon = 1 << 40
        for (r, st), value in zip(bands, values):
            if value is None or value != value:
                continue  # no figure: not stepped
            counted.append(st)
            if st.covered / rate < r.min_time_s:
                # Still short of its minimum time: quiet for m - 1 more frames, m the first
                # count that reaches it (the rule's own test, in floating point).
                c0 = st.covered
                m = max(1, int(r.min_time_s * rate) - c0 - 2)
                while m > 1 and not ((c0 + m - 1) / rate < r.min_time_s):
                    m -= 1
                while (c0 + m) / rate < r.min_time_s:
                    m += 1
                horizon = min(horizon, m - 1)
                continue
            level = 0
            for b in r.bands:
                if value > b:
                    level += 1
            if level != st.level or st.cand != level:
                return None  # a change of band under way: every frame evaluated until it settles
        if horizon <= 0:
            return None
        run = _BandRun(targets, values, rate, counted, horizon, [x for x in plan if x[0].kind != "band"])
        self._runs[worker.name] = run
        return run

    def _band_change(self, r: Rule, st: _RuleState, w: WorkerState, value: float, level: int,
                     t: float) -> Alert | None:
        """A band rule whose figure is in another band than the one raised: the alert once
        it has stayed there ``for_s``."""
        if level != st.cand or st.since is None:
            st.cand, st.since = level, t
        if t - st.since < r.for_s - 1e-9:
            return None
        prev, st.level = st.level, level
        if level == 0:
            st.active = False
            return self._alert(r, w.name, "cleared", value, t, st.since, st, level=0, threshold=r.bands[prev - 1])
        st.active = True
        return self._alert(r, w.name, "raised", value, t, st.since, st, level=level, new_episode=prev == 0)

    @staticmethod
    def _value(r: Rule, col: int, f: FrameResult, w: WorkerState) -> float | None:
        if r.kind == "posture":
            v = f.angles_rad[col]
            return math.degrees(abs(v) if r.absolute else v)
        if r.kind == "torque":
            return f.scores.get(f"torque_share:{r.target}")
        return f.scores.get(r.target, w.scores_running.get(r.target))

    def _alert(self, r: Rule, worker: str, state: str, value: float, t: float, since: float, st: _RuleState,
               level: int = 0, threshold: float | None = None, new_episode: bool | None = None) -> Alert:
        """An alert; a raise from the inactive state opens an episode, every later change carries its id."""
        self._seq += 1
        if new_episode if new_episode is not None else state == "raised":
            st.episode = self._seq
        band_rule = r.kind == "band" and level > 0
        sev = r.severities[level - 1] if band_rule else r.severity
        thr = r.bands[level - 1] if band_rule else (threshold if threshold is not None else r.threshold)
        band = r.band_names[level - 1] if band_rule else ""
        return Alert(r.id, worker, state, r.kind, sev, r.describe(value, level), float(value), float(thr), float(t),
                     float(since), self.clock(), self._seq, st.episode, label(r.target), band)

    def _deliver(self, a: Alert) -> None:
        self.recent.append(a)
        if len(self.recent) > self.history:
            del self.recent[: len(self.recent) - self.history]
        self.counts[a.state] = self.counts.get(a.state, 0) + 1
        for s in self.sinks:
            try:
                s.send(a)
            except Exception:  # a broken sink (broker down) must never stop the pipeline
                self.sink_errors += 1
                log.exception("alert sink %r failed", s)


class MqttSink:
    """Publish warnings to an MQTT broker (paho-mqtt), JSON on ``<prefix>/<worker>/alerts``.

    Parameters
    ----------
    host, port : str, int
    prefix : str
    qos : int
    client_id : str
    connect_timeout_s : float
        The connection is made in the background; warnings raised before it is up are
        queued by paho and sent on connect.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 1883, prefix: str = "ergocap", qos: int = 1,
                 client_id: str = "ergocap-service") -> None:
        import paho.mqtt.client as mqtt

        self.prefix = prefix.rstrip("/")
        self.qos = qos
        self.client = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=client_id)
        self.client.reconnect_delay_set(min_delay=1, max_delay=10)
        self.client.connect_async(host, port, keepalive=30)
        self.client.loop_start()

    def topic(self, worker: str) -> str:
        """Topic of a worker's warnings."""
        return f"{self.prefix}/{worker}/alerts"

    def send(self, alert: Alert) -> None:
        """Publish (non-blocking: paho's network thread sends it)."""
        self.client.publish(self.topic(alert.worker), json.dumps(alert.to_dict()), qos=self.qos)

    def close(self) -> None:
        """Flush and disconnect."""
        self.client.loop_stop()
        self.client.disconnect()


class LslMarkerSink:
    """Warnings as an LSL marker stream (one string channel, JSON per marker).

    Parameters
    ----------
    name : str
        Stream name (type ``"Markers"``).
    source_id : str
    """

    def __init__(self, name: str = "ergocap_alerts", source_id: str = "ergocap-alerts") -> None:
        import pylsl

        info = pylsl.StreamInfo(name, "Markers", 1, pylsl.IRREGULAR_RATE, pylsl.cf_string, source_id)
        self.outlet = pylsl.StreamOutlet(info)

    def send(self, alert: Alert) -> None:
        """Push one marker."""
        self.outlet.push_sample([json.dumps(alert.to_dict())])

    def close(self) -> None:
        """Drop the outlet."""
        del self.outlet


class CallbackSink:
    """Call a function with every alert (the service's WebSocket hub, tests)."""

    def __init__(self, fn: Callable[[Alert], None]) -> None:
        self.fn = fn

    def send(self, alert: Alert) -> None:
        """Forward."""
        self.fn(alert)
