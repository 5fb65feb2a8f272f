"""Library functions behind ``sfmbench evaluate``: read the files people already have (at
this edge) and hand arrays to :mod:`sfmbench.metrics`."""
from __future__ import annotations

from .depth_files import evaluate_depth_folders
from .flow_folders import evaluate_flow_folders
from .mask_files import evaluate_mask_folder
from .pose_files import evaluate_pose_files

__all__ = ["evaluate_depth_folders", "evaluate_flow_folders", "evaluate_mask_folder", "evaluate_pose_files"]
