"""Settings of the loads stage (:class:`LoadsConfig`), apart from the Newton-Euler solver: every
pipeline holds one, and building it does not import the solver and the F/T readers."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["GRAVITY_M_S2", "LoadsConfig"]

GRAVITY_M_S2 = 9.81


@dataclass(frozen=True)
class LoadsConfig:
    """Settings of the loads stage.

    Attributes
    ----------
    mass_kg : float
        Body mass.
    inertia_model : str
        ``"winter"`` (thesis), ``"deleva_male"`` or ``"deleva_female"``.
    cutoff_hz : float
        Smoothing of the differentiated signals: a quintic Savitzky-Golay filter whose
        window is chosen for this -3 dB frequency (:func:`savgol_window`). 6 Hz is the
        usual choice for upper-limb kinematics.
    angular_velocity : {"auto", "gyroscope", "orientation"}
        ``auto`` uses the gyroscopes when the recording has them, otherwise the
        differentiated orientations.
    gravity_m_s2 : float
    """

    mass_kg: float = 75.0
    inertia_model: str = "winter"
    cutoff_hz: float = 6.0
    angular_velocity: str = "auto"
    gravity_m_s2: float = GRAVITY_M_S2

    def __post_init__(self) -> None:
        if self.angular_velocity not in ("auto", "gyroscope", "orientation"):
            raise ValueError(f"angular_velocity = {self.angular_velocity!r}: expected auto, gyroscope or orientation")
        if not self.cutoff_hz > 0:
            raise ValueError(f"cutoff_hz = {self.cutoff_hz}: expected a positive frequency")
