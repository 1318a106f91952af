"""Stair geometry on an aligned depth image: pure numpy (plus OpenCV for lens distortion).

Frames: the camera frame is OpenCV optical (x right, y down, z forward), metres; the ground
frame G is gravity-aligned (see :mod:`.gravity`). Pixels are (u, v) = (column, row).
"""

from stairloc.inference.geometry.camera import Intrinsics, normalized_rays, project, unproject
from stairloc.inference.geometry.depth import (
    DepthSamplingConfig,
    sample_segment_depth,
    valid_depth_mask,
)
from stairloc.inference.geometry.fitting import (
    LineFit,
    axial_mean,
    fit_line,
    wrap_axial,
    wrap_axial_deg,
)
from stairloc.inference.geometry.gravity import (
    GroundFrame,
    ground_frame_from_extrinsics,
    ground_frame_from_gravity,
    ground_frame_from_imu,
    matrix_to_quaternion,
    quaternion_to_matrix,
)
from stairloc.inference.geometry.parallel import (
    ransac_parallel_angle,
    ransac_vanishing_point,
    segment_angles,
    select_parallel,
)
from stairloc.inference.geometry.stair import (
    GeometryResult,
    StairEstimate,
    StairGeometryConfig,
    estimate_stair,
)
from stairloc.inference.geometry.steps import StepModel, fit_step_model

__all__ = [
    "DepthSamplingConfig",
    "GeometryResult",
    "GroundFrame",
    "Intrinsics",
    "LineFit",
    "StairEstimate",
    "StairGeometryConfig",
    "StepModel",
    "axial_mean",
    "estimate_stair",
    "fit_line",
    "fit_step_model",
    "ground_frame_from_extrinsics",
    "ground_frame_from_gravity",
    "ground_frame_from_imu",
    "matrix_to_quaternion",
    "normalized_rays",
    "project",
    "quaternion_to_matrix",
    "ransac_parallel_angle",
    "ransac_vanishing_point",
    "sample_segment_depth",
    "segment_angles",
    "select_parallel",
    "unproject",
    "valid_depth_mask",
    "wrap_axial",
    "wrap_axial_deg",
]
