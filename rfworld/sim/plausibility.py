"""Plausibility measures of simulated motion, computed from keypoints alone."""

from __future__ import annotations

import numpy as np

ANKLES = (10, 13)
"""r_ankle, l_ankle keypoint indices."""


def stance_foot_skate_mps(
    keypoints: np.ndarray, fps: float, frames: np.ndarray | None = None
) -> np.ndarray:
    """Horizontal speed [m/s] of the stance foot between consecutive frames.

    The stance foot at frame t is the ankle that is lower at t. Returns [T - 1] speeds, or only those
    of the transitions t -> t + 1 with ``frames[t]`` True.

    Args:
      keypoints: [T, 14, 3] keypoints [m], z up.
      fps: frame rate [1/s].
      frames: [T] bool selection (e.g. walking frames).
    """
    ankles = keypoints[:, list(ANKLES)]
    lower = np.argmin(ankles[:, :, 2], axis=1)  # [T]
    idx = np.arange(len(keypoints) - 1)
    step = ankles[idx + 1, lower[:-1], :2] - ankles[idx, lower[:-1], :2]
    speed = np.linalg.norm(step, axis=-1) * fps
    if frames is not None:
        speed = speed[np.asarray(frames)[:-1]]
    return speed


def contact_foot_skate_mps(
    foot_centers_xy: np.ndarray,
    foot_low_z: np.ndarray,
    fps: float,
    frames: np.ndarray | None = None,
) -> np.ndarray:
    """Horizontal speed [m/s] of the foot touching the floor, between consecutive frames.

    The contact foot at frame t is the one whose lowest point is lower at t. Returns [T - 1] speeds
    (only transitions t -> t + 1 with ``frames[t]`` True when given).

    Args:
      foot_centers_xy: [T, 2, 2] horizontal centroid [m] of the (left, right) foot.
      foot_low_z: [T, 2] lowest point [m] of each foot.
      fps: frame rate [1/s].
    """
    contact = np.argmin(foot_low_z, axis=1)
    idx = np.arange(len(contact) - 1)
    step = foot_centers_xy[idx + 1, contact[:-1]] - foot_centers_xy[idx, contact[:-1]]
    speed = np.linalg.norm(step, axis=-1) * fps
    return speed if frames is None else speed[np.asarray(frames)[:-1]]


def furniture_penetration_m(body, qpos: np.ndarray, room) -> np.ndarray:
    """Deepest penetration [m] of the body's geoms into the furniture per frame (0 if none), from
    MuJoCo's collision detection on the body's configurations ``qpos`` [T, nq].

    Args:
      body: the person's ``Humanoid``.
      qpos: [T, nq] configurations (world root).
      room: the room whose furniture is checked.
    """
    import mujoco

    from rfworld.sim.fall import physics_model

    model = physics_model(body, room)
    data = mujoco.MjData(model)
    furniture = np.array([model.geom(g).name.startswith("furniture") for g in range(model.ngeom)])
    depth = np.zeros(len(qpos))
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        for c in data.contact[: data.ncon]:
            if furniture[c.geom1] != furniture[c.geom2] and c.dist < 0:
                depth[t] = max(depth[t], -c.dist)
    return depth
