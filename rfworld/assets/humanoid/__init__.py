"""The human model: keypoint sites and the neutral pose for dm-control's CMU humanoid (V2020)."""
