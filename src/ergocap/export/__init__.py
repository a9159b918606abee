"""Exports that drive the field's tools: OpenSim motions for a named model, virtual markers
(TRC, C3D) with OpenSim's marker set and scale/IK setups, and the BVH skeleton.

- :mod:`.osim_model` reads an OpenSim 4 model (XML, no OpenSim needed) and computes its
  forward kinematics; :mod:`.profiles` says which ergocap segment drives which body and
  where the model's N-pose is; :mod:`.model_motion` fits the model's coordinates to
  ergocap's segment orientations and documents the mapping per coordinate.
- :mod:`.markers` holds the virtual marker set (Plug-in-Gait + 8) and the TRC/C3D
  writers; :mod:`.opensim_setup` places the markers on a model and writes the scale and
  IK setups; :mod:`.skeleton` rebuilds orientations from a joint-angle table.
- :func:`export_take` runs them for ``ergocap export`` and ``ergocap kinematics --mot-model``.

See ``docs/exports.md``.
"""

from .markers import MARKERS, MarkerDef, VirtualMarkers, ergocap_skeleton, virtual_markers, write_c3d, write_trc
from .model_motion import R_G_VCS, ModelMotion, MotionMapping, write_model_mot
from .opensim_setup import OpenSimSetup, place_markers, write_opensim_setup
from .osim_model import OsimModel, read_osim
from .profiles import PROFILES, ModelProfile, profile_for
from .skeleton import orientations_from_angles, write_skeleton_bvh
from .take import Take, export_take

__all__ = [
    "OsimModel", "read_osim", "ModelProfile", "PROFILES", "profile_for",
    "MotionMapping", "ModelMotion", "write_model_mot", "R_G_VCS",
    "MarkerDef", "MARKERS", "VirtualMarkers", "ergocap_skeleton", "virtual_markers", "write_trc", "write_c3d",
    "OpenSimSetup", "place_markers", "write_opensim_setup", "orientations_from_angles", "write_skeleton_bvh",
    "Take", "export_take",
]
