"""Falls simulated with MuJoCo physics: the body, pushed from its current pose, collapses under
gravity onto the floor and the furniture, with soft joint springs holding it near the neutral pose
(shared/notes/motion.md: springs at the neutral pose, stiffness x 0.3, a push through qvel)."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from rfworld.sim.humanoid import Humanoid
from rfworld.sim.room import Room

STIFFNESS_SCALE = 0.3
"""Factor on the model's joint stiffness while falling (a limp but not boneless body)."""

TIMESTEP_S = 0.002
"""Physics time step [s]."""

FLOOR_TIME_CONSTANT_S = 0.005
"""Contact stiffness of floor and furniture (MuJoCo solref time constant [s]); stiff enough that
the body sinks about a centimetre."""

SOLIMP = [0.99, 0.999, 0.001]
"""Contact impedance of floor and furniture (MuJoCo solimp): hard contacts."""


@dataclass(frozen=True)
class FallResult:
    """keypoints [T, 14, 3] and vertices [T, V, 3] [m], world frame, and qpos [T, nq], one per
    output frame."""

    keypoints: np.ndarray
    vertices: np.ndarray
    qpos: np.ndarray


def physics_model(body: Humanoid, room: Room | None) -> mujoco.MjModel:
    """The body with a floor plane and (optionally) the room's furniture as static boxes named
    ``furniture<k>_<part>``."""
    spec = body.spec()
    spec.option.timestep = TIMESTEP_S
    world = spec.worldbody
    world.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[50, 50, 0.1],
        condim=3,
        friction=[1.0, 0.005, 0.0001],
        solref=[FLOOR_TIME_CONSTANT_S, 1.0],
        solimp=SOLIMP + [0.5, 2.0],
        priority=1,  # its contact parameters, not a mix with the body's
    )
    if room is not None:
        from rfworld.sim.furniture import furniture_parts

        for k, f in enumerate(room.furniture):
            c, s = np.cos(f.yaw), np.sin(f.yaw)
            for i, ((x, y, z), size, _) in enumerate(furniture_parts(f.kind, f.size)):
                pos = [f.center_xy[0] + c * x - s * y, f.center_xy[1] + s * x + c * y, z]
                world.add_geom(
                    name=f"furniture{k}_{i}",
                    type=mujoco.mjtGeom.mjGEOM_BOX,
                    size=np.asarray(size) / 2,
                    pos=pos,
                    quat=[np.cos(f.yaw / 2), 0, 0, np.sin(f.yaw / 2)],
                    condim=3,
                    solref=[FLOOR_TIME_CONSTANT_S, 1.0],
                    solimp=SOLIMP + [0.5, 2.0],
                    priority=1,
                )
    return spec.compile()


def simulate_fall(
    body: Humanoid,
    qpos: np.ndarray,
    push_mps: np.ndarray,
    seconds: float,
    fps: float,
    room: Room | None = None,
) -> FallResult:
    """Simulates ``seconds`` of a fall starting at ``qpos`` with the trunk pushed at ``push_mps``.

    Args:
      body: the person's model (kinematic); a physics copy with a floor (and the room's furniture as
        static boxes) is built from it.
      qpos: start configuration (body.model.nq,) with the world root position and orientation.
      push_mps: (3,) initial linear velocity of the root [m/s].
      seconds: simulated time [s].
      fps: output frame rate [1/s].
      room: furniture to fall against (optional).
    """
    model = physics_model(body, room)
    model.jnt_stiffness[:] *= STIFFNESS_SCALE
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    model.qpos_spring[:] = qpos
    model.qpos_spring[0:7] = 0.0  # no spring on the free joint
    data.qvel[0:3] = push_mps
    mujoco.mj_forward(model, data)
    geom_ids = np.array([model.geom(body.model.geom(g).name).id for g in range(body.model.ngeom)])
    sites = np.array([model.site(n).id for n in body.keypoint_site_names])
    substeps = max(1, int(round(1.0 / (fps * TIMESTEP_S))))
    keypoints, vertices, qposes = [], [], []
    for _ in range(int(round(seconds * fps))):
        for _ in range(substeps):
            mujoco.mj_step(model, data)
        keypoints.append(data.site_xpos[sites].astype(np.float32).copy())
        vertices.append(body._posed_vertices(data, geom_ids))
        qposes.append(data.qpos.copy())
    return FallResult(np.stack(keypoints), np.stack(vertices), np.stack(qposes))
