"""Which earth frame a set of orientations is in: frames as data, not as a naming habit.

Every orientation ergocap handles is ``q_ECS_X``: frame X (an IMU case TRF, or a body
segment BCS for segment-level streams) in an earth frame ECS. Joint angles compare
orientations of *different* sensors (thesis Eq. 14), which is only right when they are
in **one** ECS. Which one is a property of the data, carried with it:

- :data:`SENSOR_FUSION` — each sensor's own fusion frame, as recorded. Gravity is
  common to all sensors, the heading is not: sensors that fused on their own may be
  yawed against each other (the bundled Movella DOT data: 20-80°).
- ``EarthFrame(heading=<method>)`` — one frame shared by every sensor of the take,
  made so by a heading method (:mod:`ergocap.pipeline.heading`): ``"vqf9d"`` re-fuses
  the raw data into magnetic-north ENU, etc.

A body calibration records the frame of the data it was made from
(:class:`ergocap.calibration.CalibrationDomain`); kinematics applies the same treatment
to new data, or refuses with a one-line reason. A mix-up is therefore an error, not a
61° surprise (issue 8).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from .errors import InputError

__all__ = ["EarthFrame", "SENSOR_FUSION", "BODY_FRAMES"]

#: What a quaternion stream's second frame is: an IMU case (TRF) or a body segment (BCS,
#: segment-level streams such as Xsens MVN's, calibrated by the sender).
BODY_FRAMES = ("TRF", "BCS")


@dataclass(frozen=True)
class EarthFrame:
    """The earth frame ECS of a set of orientations.

    Attributes
    ----------
    heading : str
        ``"sensor"``: every sensor's own fusion frame (headings may differ between
        sensors). ``"common:<segment>"``: that segment's sensor's fusion frame, into which
        the heading stage brought every sensor. Any other value names the re-fusion that
        made one frame shared by every sensor (``"vqf9d"``, ``"vqf9d_offline"``).
    up : str
        Axis convention of the frame's vertical (the suit's ``ecs``: ``ENU``, ``NWU``,
        ``NED``, ``YUP``). Re-fused frames are ENU.
    """

    heading: str = "sensor"
    up: str = "ENU"

    @property
    def shared(self) -> bool:
        """True when every sensor of the take reports in this one frame (headings agree)."""
        return self.heading != "sensor"

    def describe(self) -> str:
        """One line for messages: ``"each sensor's own fusion frame (ENU)"``."""
        if not self.shared:
            return f"each sensor's own fusion frame ({self.up})"
        if self.heading.startswith("common:"):
            return f"the {self.heading[7:]} sensor's fusion frame, shared by all sensors ({self.up})"
        return f"one frame shared by all sensors, made by heading method {self.heading!r} ({self.up})"

    def to_dict(self) -> dict[str, str]:
        """JSON form."""
        return {"heading": self.heading, "up": self.up}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "earth frame") -> "EarthFrame":
        """Parse :meth:`to_dict`'s form."""
        if not isinstance(d, Mapping):
            raise InputError(f"{where}: expected a table with 'heading' and 'up', got {type(d).__name__}")
        h, u = d.get("heading", "sensor"), d.get("up", "ENU")
        if not isinstance(h, str) or not isinstance(u, str):
            raise InputError(f"{where}: 'heading' and 'up' must be strings")
        return cls(h, u)


#: Orientations as each sensor's own fusion reported them (the readers' default).
SENSOR_FUSION = EarthFrame("sensor", "ENU")
