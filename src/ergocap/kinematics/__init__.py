"""Motion algorithm (thesis 2.2.3): segment orientations, joint angles, positions; batch and live."""

from .angles import JOINTS, JointDef, dof_names, joint_angles, joint_for_child
from .motion import KinematicsModel, KinematicsResult, LiveKinematics, build_model, compute_kinematics, solve

__all__ = [
    "JOINTS", "JointDef", "dof_names", "joint_angles", "joint_for_child",
    "KinematicsModel", "KinematicsResult", "LiveKinematics", "build_model", "compute_kinematics", "solve",
]
