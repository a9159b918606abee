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

Each name is imported from its module on first use (:mod:`ergocap._lazy`): ``LoadsConfig`` alone does not
import the solver and the F/T readers.
"""

from typing import TYPE_CHECKING

from .._lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    ".config": ("GRAVITY_M_S2", "LoadsConfig"),
    ".newton_euler": ("JOINT_AXES", "LoadsModel", "LoadsResult", "build_loads_model",
                      "com_positions", "compute_loads", "default_ft_pose", "loads_for_trial", "solve"),
    ".stream": ("POLYORDER", "LoadsRows", "LoadsStream", "savgol_window"),
    ".wrench": ("WRENCH_COLUMNS", "FtPose", "HandMount", "WrenchSeries", "read_ft_pose", "read_wrench_csv",
                "resample_wrench", "write_wrench_csv"),
})

if TYPE_CHECKING:  # the same names, for type checkers and tests/architecture
    from .config import GRAVITY_M_S2, LoadsConfig
    from .newton_euler import (
        JOINT_AXES,
        LoadsModel,
        LoadsResult,
        build_loads_model,
        com_positions,
        compute_loads,
        default_ft_pose,
        loads_for_trial,
        solve,
    )
    from .stream import POLYORDER, LoadsRows, LoadsStream, savgol_window
    from .wrench import (
        WRENCH_COLUMNS,
        FtPose,
        HandMount,
        WrenchSeries,
        read_ft_pose,
        read_wrench_csv,
        resample_wrench,
        write_wrench_csv,
    )
