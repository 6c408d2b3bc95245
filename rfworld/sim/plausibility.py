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


class FurnitureContacts:
    """Penetration of one body into a room's furniture, from MuJoCo's collision detection.

    Args:
      body: the person's ``Humanoid``.
      room: the room whose furniture is checked (the floor is not furniture).
    """

    def __init__(self, body, room):
        import mujoco

        from rfworld.sim.fall import physics_model

        self._mujoco = mujoco
        self.model = physics_model(body, room)
        self.data = mujoco.MjData(self.model)
        names = [self.model.geom(g).name for g in range(self.model.ngeom)]
        self._furniture = np.array([n.startswith("furniture") for n in names])

    def depth_m(self, qpos: np.ndarray) -> float:
        """Deepest penetration [m] (0 if none) of the body posed at ``qpos`` (nq,) [world root]."""
        if not self._furniture.any():
            return 0.0
        self.data.qpos[:] = qpos
        g1, g2, dist = _contacts(self._mujoco, self.model, self.data)
        return _deepest(dist, self._furniture[g1] != self._furniture[g2])


def _contacts(mujoco, model, data) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The contacts of the posed model: (geom1, geom2, dist [m]), each [ncon], from MuJoCo's
    kinematics and collision detection alone (the contacts ``mj_forward`` finds, without its
    dynamics)."""
    mujoco.mj_kinematics(model, data)
    mujoco.mj_collision(model, data)
    n = data.ncon
    c = data.contact
    return c.geom1[:n], c.geom2[:n], c.dist[:n]


def _deepest(dist_m: np.ndarray, counted: np.ndarray) -> float:
    """The deepest penetration [m] (0 if none) among the contacts ``counted`` [ncon] bool."""
    return float(max(0.0, -dist_m[counted].min())) if counted.any() else 0.0


def furniture_penetration_m(body, qpos: np.ndarray, room) -> np.ndarray:
    """Deepest penetration [m] of the body's geoms into the furniture per frame (0 if none), from
    MuJoCo's collision detection on the body's configurations ``qpos`` [T, nq].

    Args:
      body: the person's ``Humanoid``.
      qpos: [T, nq] configurations (world root).
      room: the room whose furniture is checked.
    """
    contacts = FurnitureContacts(body, room)
    return np.array([contacts.depth_m(q) for q in qpos])


class BodyContacts:
    """Penetration between different people's bodies, from MuJoCo's collision detection on one
    model holding every body.

    Args:
      bodies: each person's ``Humanoid``.
    """

    def __init__(self, bodies: list):
        import mujoco

        self._mujoco = mujoco
        parent = mujoco.MjSpec()
        for k, body in enumerate(bodies):
            child = body.spec()
            child.njmax = child.nconmax = -1  # as the parent's: no attach conflict logged
            parent.attach(child, prefix=f"p{k}_", frame=parent.worldbody.add_frame())
        self.model = parent.compile()
        self.data = mujoco.MjData(self.model)
        self.owner = np.array(
            [
                int(self.model.body(self.model.geom_bodyid[g]).name[1:].split("_")[0])
                for g in range(self.model.ngeom)
            ]
        )

    def depth_m(self, qpos: list[np.ndarray], person: int | None = None) -> float:
        """Deepest penetration [m] (0 if none) between two people posed at ``qpos`` (one (nq_k,)
        per person, world root); only pairs involving ``person`` when given."""
        self.data.qpos[:] = np.concatenate(qpos)
        g1, g2, dist = _contacts(self._mujoco, self.model, self.data)
        a, b = self.owner[g1], self.owner[g2]
        pair = a != b
        if person is not None:
            pair &= (a == person) | (b == person)
        return _deepest(dist, pair)


def body_body_penetration_m(bodies: list, qpos: list[np.ndarray]) -> np.ndarray:
    """Deepest penetration [m] between the bodies of different people per frame (0 if none).

    Args:
      bodies: each person's ``Humanoid``.
      qpos: per person, [T, nq_k] configurations (world root), the same T for all.
    """
    contacts = BodyContacts(bodies)
    return np.array([contacts.depth_m(list(q)) for q in zip(*qpos, strict=True)])
