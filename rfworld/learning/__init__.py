"""Learning: ROI Align, the TGUL network and pretraining methods, the pose task and its metrics.

Reads the corpus through ``rfworld.datasets``; never imports ``rfworld.sim`` or ``rfworld.rf_render``.
"""

from rfworld.learning.masking import MASKING_STRATEGIES, frame_mask
from rfworld.learning.methods import METHODS, MaskConfig, PredictiveTGUL, roi_reconstruction_loss
from rfworld.learning.metrics import PoseError, pose_error
from rfworld.learning.model import ModelConfig, PoseHead, RadarEncoder, RoiDecoder
from rfworld.learning.roi_align import roi_align
from rfworld.learning.tasks.pose import PoseModel, evaluate_pose, train_pose
from rfworld.learning.train import SETTINGS, TASKS, TrainConfig, pretrain

__all__ = [
    "MASKING_STRATEGIES",
    "METHODS",
    "SETTINGS",
    "TASKS",
    "MaskConfig",
    "ModelConfig",
    "PoseError",
    "PoseHead",
    "PoseModel",
    "PredictiveTGUL",
    "RadarEncoder",
    "RoiDecoder",
    "TrainConfig",
    "evaluate_pose",
    "frame_mask",
    "pose_error",
    "pretrain",
    "roi_align",
    "roi_reconstruction_loss",
    "train_pose",
]
