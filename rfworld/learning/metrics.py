"""Pose metrics: mean per-joint position error in mm, absolute (radar frame) and root-relative."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ROOT_JOINTS = (8, 11)
"""Root = midpoint of r_hip and l_hip."""


@dataclass(frozen=True)
class PoseError:
    """Mean L2 keypoint errors [mm] over valid (frame, person) pairs and the 14 keypoints."""

    mean_mm: float
    root_relative_mm: float
    per_joint_mm: tuple[float, ...]
    count: int


def pose_error(pred_m: np.ndarray, true_m: np.ndarray, valid: np.ndarray) -> PoseError:
    """Errors of predictions [N, 14, 3] [m] against truth [N, 14, 3] [m] where ``valid`` [N] holds.

    Raises:
      ValueError: shape mismatch or no valid item.
    """
    pred_m, true_m, valid = np.asarray(pred_m), np.asarray(true_m), np.asarray(valid, bool)
    if pred_m.shape != true_m.shape or pred_m.shape[-1] != 3 or valid.shape != pred_m.shape[:1]:
        raise ValueError(
            f"need pred, true [N, K, 3] and valid [N] (got {pred_m.shape}, "
            f"{true_m.shape}, {valid.shape})"
        )
    if not valid.any():
        raise ValueError("no valid (frame, person) to score")
    p, t = pred_m[valid].astype(np.float64), true_m[valid].astype(np.float64)
    err = np.linalg.norm(p - t, axis=-1) * 1000.0
    pr = p - p[:, list(ROOT_JOINTS)].mean(1, keepdims=True)
    tr = t - t[:, list(ROOT_JOINTS)].mean(1, keepdims=True)
    err_rel = np.linalg.norm(pr - tr, axis=-1) * 1000.0
    return PoseError(
        mean_mm=float(err.mean()),
        root_relative_mm=float(err_rel.mean()),
        per_joint_mm=tuple(float(v) for v in err.mean(0)),
        count=int(valid.sum()),
    )
