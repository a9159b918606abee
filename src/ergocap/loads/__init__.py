"""Joint loads (thesis 3.4.2): upper-limb Newton-Euler with a hand F/T sensor.

Public API
----------
- :class:`LoadsConfig`, :func:`compute_loads` → :class:`LoadsResult` (``time_s``, ``names``
  ``<side>_<joint>_<axis>_Nm``, ``torques_Nm (N, J)``), the batch path;
- :func:`solve`, the one kernel (``(N, …)`` arrays), and :class:`LoadsStream`, the
  derivative filter and the kernel over blocks of frames (the batch path is the stream
  over the whole take; the live pipeline calls it frame by frame);
- :data:`JOINT_AXES`: what each named axis means;
- F/T input: :func:`read_wrench_csv`, :func:`read_ft_pose`, :func:`resample_wrench`.
"""

from .newton_euler import (
    GRAVITY_M_S2, JOINT_AXES, LoadsConfig, LoadsModel, LoadsResult, build_loads_model, com_positions, compute_loads,
    default_ft_pose, loads_for_trial, solve,
)
from .stream import POLYORDER, LoadsRows, LoadsStream, savgol_window
from .wrench import (
    WRENCH_COLUMNS, FtPose, HandMount, WrenchSeries, read_ft_pose, read_wrench_csv, resample_wrench, write_wrench_csv,
)

__all__ = [
    "GRAVITY_M_S2", "JOINT_AXES", "LoadsConfig", "LoadsModel", "LoadsResult", "build_loads_model", "com_positions",
    "compute_loads", "default_ft_pose", "loads_for_trial", "solve", "POLYORDER", "LoadsRows", "LoadsStream",
    "savgol_window",
    "WRENCH_COLUMNS", "FtPose", "HandMount", "WrenchSeries", "read_ft_pose", "read_wrench_csv", "resample_wrench",
    "write_wrench_csv",
]
