"""Recordings in and out: the take types, suit files, readers and writers of the field's formats."""

from .recording import Gap, InputError, MarkerRecording, Recording, check_quaternions
from .suit import Suit, load_suit, parse_axis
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
from .trial import FORMATS, detect_format, read_trial
from .xsens_mt import read_xsens_mt

__all__ = ["Gap", "InputError", "MarkerRecording", "Recording", "check_quaternions", "Suit", "load_suit", "parse_axis"]
__all__ += [
    "read_trial", "detect_format", "FORMATS",
    "read_movella_dot", "read_xsens_mt", "read_quaternion_sto", "read_mvnx", "read_mvnx_segments", "MvnxSegments",
    "read_c3d",
    "OpenSimTable", "read_sto", "read_mot", "write_sto", "write_mot", "write_quaternion_sto",
    "BvhMotion", "write_bvh", "read_bvh",
    "write_recording_parquet", "read_recording_parquet", "write_table_parquet", "read_table_parquet",
]
