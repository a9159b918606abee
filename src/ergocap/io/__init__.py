"""Recordings in and out: the take types, suit files, readers and writers of the field's formats.

Each name is imported from its module on first use (:mod:`ergocap._lazy`): a command that
reads one format does not import every reader.
"""

from typing import TYPE_CHECKING

from .._lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    ".recording": ("Gap", "InputError", "MarkerRecording", "Recording", "check_quaternions"),
    ".suit": ("Suit", "load_suit", "parse_axis"),
    ".trial": ("read_trial", "detect_format", "FORMATS"),
    ".movella_dot": ("read_movella_dot",),
    ".xsens_mt": ("read_xsens_mt",),
    ".opensim_sto": ("read_quaternion_sto", "OpenSimTable", "read_sto", "read_mot", "write_sto", "write_mot",
                     "write_quaternion_sto"),
    ".mvnx": ("read_mvnx", "read_mvnx_segments", "MvnxSegments"),
    ".c3d": ("read_c3d",),
    ".bvh": ("BvhMotion", "write_bvh", "read_bvh"),
    ".parquet": ("write_recording_parquet", "read_recording_parquet", "write_table_parquet", "read_table_parquet"),
})

if TYPE_CHECKING:  # the same names, for type checkers and tests/architecture
    from .bvh import BvhMotion, read_bvh, write_bvh
    from .c3d import read_c3d
    from .movella_dot import read_movella_dot
    from .mvnx import MvnxSegments, read_mvnx, read_mvnx_segments
    from .opensim_sto import (
        OpenSimTable,
        read_mot,
        read_quaternion_sto,
        read_sto,
        write_mot,
        write_quaternion_sto,
        write_sto,
    )
    from .parquet import read_recording_parquet, read_table_parquet, write_recording_parquet, write_table_parquet
    from .recording import Gap, InputError, MarkerRecording, Recording, check_quaternions
    from .suit import Suit, load_suit, parse_axis
    from .trial import FORMATS, detect_format, read_trial
    from .xsens_mt import read_xsens_mt
