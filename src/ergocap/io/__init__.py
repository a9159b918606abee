"""Recordings in and out: the take types, suit files, readers and writers of the field's formats."""

from .recording import Gap, InputError, MarkerRecording, Recording, check_quaternions
from .suit import Suit, load_suit, parse_axis

__all__ = ["Gap", "InputError", "MarkerRecording", "Recording", "check_quaternions", "Suit", "load_suit", "parse_axis"]
