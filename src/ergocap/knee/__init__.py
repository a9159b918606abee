"""Subject-specific knee models (thesis ch. 5).

Automatic frames on partial bones (5.1), standard frames on full bones and their
misalignment (5.2-5.3), marker frames with a skin model (5.4), and a PCA shape model
that predicts the femur and tibia meshes from skin markers, with leave-one-out
validation (5.5). Meshes are read in millimetres and handled in metres. Needs the
``knee`` extra (trimesh).
"""

from .fitting import Line, Plane, Sphere, fit_line, fit_plane, fit_sphere
from .frame import Frame, frame_y_first, frame_z_first, lateral_direction, platonic_distance
from .loocv import Condition, KneeErrors, holdout, loocv, vertex_rms
from .markers import MARKER_SETS, Marker, SkinModel, place_markers, read_markers_csv, write_markers_csv
from .mesh_io import KneeSet, load_knee_dir, read_mesh, write_mesh
from .model import KneeModel, KneeModelConfig, KneePrediction, train_knee_model
from .partial_frames import PartialFrameConfig, femur_partial_frame, tibia_partial_frame
from .pca import PCA, fit_pca, predict_scores

__all__ = [
    "Line", "Plane", "Sphere", "fit_line", "fit_plane", "fit_sphere",
    "Frame", "frame_y_first", "frame_z_first", "lateral_direction", "platonic_distance",
    "Condition", "KneeErrors", "holdout", "loocv", "vertex_rms",
    "MARKER_SETS", "Marker", "SkinModel", "place_markers", "read_markers_csv", "write_markers_csv",
    "KneeSet", "load_knee_dir", "read_mesh", "write_mesh",
    "KneeModel", "KneeModelConfig", "KneePrediction", "train_knee_model",
    "PartialFrameConfig", "femur_partial_frame", "tibia_partial_frame",
    "PCA", "fit_pca", "predict_scores",
]
