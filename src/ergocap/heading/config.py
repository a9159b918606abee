"""Configuration of the heading stage, parsed from a suit file's ``[heading]`` table.

Example (``examples/upperlimb_imu_optical/suit.toml``)::

    [heading]
    method = "magnetometer"      # "none", "magnetometer", "magnetometer+constraints"
    reference = "chest"          # the sensor whose earth frame is the common one
    gate = 0.12                  # residual gate, fraction of the field strength

Every key is optional; a suit without a ``[heading]`` table keeps ``method = "none"``
(old suits stay valid, and their ``heading_alignment`` key keeps its meaning).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any, Mapping

from ..errors import ConfigError

__all__ = ["METHODS", "HeadingConfig", "config_of"]

#: ``none`` passes orientations through; ``magnetometer`` estimates one heading offset per
#: sensor from its magnetometer (constant-field model with hard-iron offsets, gated);
#: ``magnetometer+constraints`` adds the kinematic constraints of 1- and 2-DoF joints
#: (knee, elbow, wrist) where a body calibration gives their axes.
METHODS: tuple[str, ...] = ("none", "magnetometer", "magnetometer+constraints", "constraints")

_STRING_KEYS = ("method", "reference", "hard_iron", "unresolved")


@dataclass(frozen=True)
class HeadingConfig:
    """Method and parameters of the heading stage.

    Attributes
    ----------
    method : str
        Key of :data:`METHODS`.
    reference : str or None
        Segment whose sensor fusion frame is the common frame (its orientations are never
        changed). ``None``: the suit's VCS segment.
    epoch_s : float
        The estimate is updated every ``epoch_s`` of data (after a start-up of 1, 2, 4 …
        samples); each sample is corrected with the estimate of the last epoch closed at or
        before it (an epoch closes with its last sample): causal, no look-ahead.
    tau_s : float
        Memory of the estimate. ``inf`` (default): the offset is constant over the
        recording, every accepted sample counts equally. A finite value forgets older
        evidence with this time constant, to follow a fusion whose heading drifts.
    gate : float
        A magnetometer sample is used when its residual against the sensor's field model
        is below ``gate`` times the field strength.
    hard_iron : str
        ``"estimate"`` (default): the sensor-fixed magnetometer offset is estimated with
        the field, starting from the prior; ``"prior"``: kept at the prior (zero without
        one).
    hard_iron_prior_weight_s : float
        Weight of the prior hard-iron offset, in seconds of data of a fully excited sensor.
        Without a prior the offset starts at zero with this weight.
    field_tolerance : float
        Largest relative difference of a sensor's field strength from the reference's
        (or from its own value in the prior) for its magnetometer to be trusted.
    dip_tolerance_deg : float
        Same for the dip angle, degrees.
    min_evidence_s : float
        Accepted magnetometer data a sensor needs before its offset is applied (0: from
        its first reading that passes the consistency check).
    reacquire_s : float
        A sensor whose readings were all rejected for this long, and whose model holds less
        accepted data than that, restarts its field model from the current data (the
        first field it locked onto was a disturbance); an established model keeps rejecting.
    max_rate_rad_s : float
        Samples rotating faster than this are not used (orientation lag of the fusion and
        sampling skew between magnetometer and quaternion grow with the rate).
    constraint_min_rating : float
        Smallest observability rating (0-1, RMS product of the horizontal parts of the
        two joint axes) for a constraint estimate to be used.
    constraint_weight : float
        Weight of a fully rated constraint window relative to the magnetometer evidence of
        the same window.
    warn_min_s : float
        Spans without trustworthy evidence shorter than this are not reported.
    unresolved : str
        What a sensor without trustworthy evidence outputs: ``"gap"`` (default: NaN, its
        heading in the common frame is unknown, so no number is given) or ``"raw"`` (its
        own fusion orientation, flagged; for suits whose fusions already share one
        heading, e.g. Xsens MTw exported by MT Manager).
    raw_prior_sd_deg : float
        With ``unresolved = "raw"``, how far (SD, degrees) a sensor's own fusion frame is
        believed to be from the common one; a constraint estimate is fused with that
        belief instead of replacing it.
    """

    method: str = "none"
    reference: str | None = None
    epoch_s: float = 0.5
    tau_s: float = math.inf
    gate: float = 0.12
    hard_iron: str = "estimate"
    hard_iron_prior_weight_s: float = 2.0
    field_tolerance: float = 0.25
    dip_tolerance_deg: float = 15.0
    min_evidence_s: float = 0.0
    reacquire_s: float = 2.0
    max_rate_rad_s: float = 8.0
    constraint_min_rating: float = 0.3
    constraint_weight: float = 1.0
    warn_min_s: float = 0.5
    unresolved: str = "gap"
    raw_prior_sd_deg: float = 5.0

    def __post_init__(self) -> None:
        self.validate()

    @property
    def uses_magnetometer(self) -> bool:
        return self.method in ("magnetometer", "magnetometer+constraints")

    @property
    def uses_constraints(self) -> bool:
        return self.method in ("magnetometer+constraints", "constraints")

    def validate(self, where: str = "heading configuration") -> None:
        """Raise :class:`ConfigError` naming the field that is out of range."""
        if self.method not in METHODS:
            raise ConfigError(f"{where}: method = {self.method!r}: expected one of {list(METHODS)}")
        if self.unresolved not in ("gap", "raw"):
            raise ConfigError(f"{where}: unresolved = {self.unresolved!r}: expected 'gap' or 'raw'")
        if self.hard_iron not in ("estimate", "prior"):
            raise ConfigError(f"{where}: hard_iron = {self.hard_iron!r}: expected 'estimate' or 'prior'")
        positive = ("epoch_s", "tau_s", "gate", "field_tolerance", "dip_tolerance_deg", "reacquire_s", "max_rate_rad_s", "raw_prior_sd_deg")
        for name in positive:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and v > 0):
                raise ConfigError(f"{where}: {name} = {v!r}: expected a positive number")
        for name in ("hard_iron_prior_weight_s", "min_evidence_s", "constraint_min_rating", "constraint_weight", "warn_min_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and v >= 0 and math.isfinite(v)):
                raise ConfigError(f"{where}: {name} = {v!r}: expected a number >= 0")

    @classmethod
    def from_table(cls, table: Mapping[str, Any], where: str = "[heading]") -> "HeadingConfig":
        """Parse a suit file's ``[heading]`` table; unknown keys are errors (typos must not pass)."""
        if not isinstance(table, Mapping):
            raise ConfigError(f"{where}: expected a table")
        known = {f.name: f for f in fields(cls)}
        kwargs: dict[str, Any] = {}
        for k, v in table.items():
            if k not in known:
                raise ConfigError(f"{where}: unknown key {k!r}; expected one of {sorted(known)}")
            if k in _STRING_KEYS:
                if not isinstance(v, str):
                    raise ConfigError(f"{where}: {k} = {v!r}: expected a string")
            elif v == "inf":  # :meth:`to_dict`'s JSON spelling of infinity
                v = math.inf
            elif isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ConfigError(f"{where}: {k} = {v!r}: expected a number")
            kwargs[k] = float(v) if isinstance(v, int) and k not in _STRING_KEYS else v
        try:
            cfg = cls(**kwargs)
        except ConfigError as e:
            raise ConfigError(str(e).replace("heading configuration", where)) from None
        return cfg

    def with_(self, **changes: Any) -> "HeadingConfig":
        """A copy with some fields changed (validated)."""
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (``inf`` as the string ``"inf"``; an unset key, e.g. ``reference``
        = the suit's VCS segment, is left out, as a suit file leaves it out: the form reads
        back through :meth:`from_table`)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if v is None:
                continue
            out[f.name] = "inf" if isinstance(v, float) and math.isinf(v) else v
        return out


def config_of(suit: Any) -> "HeadingConfig":
    """The heading stage's configuration of a suit (``method = "none"`` when its ``[heading]``
    table names no method of this stage, e.g. ``vqf9d``, or is absent)."""
    table = dict(getattr(suit, "heading", {}) or {})
    if table.get("method", "none") not in METHODS:
        return HeadingConfig()
    return HeadingConfig.from_table(table, where=f"suit {getattr(suit, 'path', None) or getattr(suit, 'name', '')}: [heading]")
