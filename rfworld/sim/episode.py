"""Episodes: people acting in a room over time, with every label the corpus needs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfworld.errors import InputError
from rfworld.sim.actions import ActionSegment, segments_from_frame_labels
from rfworld.sim.humanoid import Humanoid
from rfworld.sim.identity import Identity
from rfworld.sim.room import Room
from rfworld.sim.walk import (
    PathFollower,
    gait_joints,
    hip_amplitude_for_speed,
    leg_speed_mps,
    plan_path,
)


@dataclass(frozen=True)
class PersonTrack:
    """One person through an episode.

    Attributes:
      identity: who.
      keypoints: [num_frames, 14, 3] float32 keypoints [m], world frame.
      vertices: [num_frames, num_vertices, 3] float32 body surface [m], world frame.
      faces: [num_faces, 3] int32 triangles over ``vertices`` (the same every frame).
      material_index: [num_faces] int32 into ``material_names``.
      material_names: material of the body surface.
      present: [num_frames] bool, True where the person is in the room.
      reflectivity: factor on the body's reflection amplitude [1] (the identity's clothing).
    """

    identity: Identity
    keypoints: np.ndarray
    vertices: np.ndarray
    faces: np.ndarray
    material_index: np.ndarray
    material_names: tuple[str, ...]
    present: np.ndarray
    reflectivity: float = 1.0


@dataclass(frozen=True)
class Episode:
    """A room, the people in it and what they do, sampled at ``fps``.

    Attributes:
      room: the room (static geometry and radar mount).
      people: one track per person.
      actions: labelled action segments (person index into ``people``).
      fps: frame rate [1/s].
      num_frames: frames in the episode.
      seed: the seed that made it.
    """

    room: Room
    people: tuple[PersonTrack, ...]
    actions: tuple[ActionSegment, ...]
    fps: float
    num_frames: int
    seed: int


def simulate_walk_episode(
    room: Room,
    identity: Identity,
    duration_s: float,
    fps: float,
    seed: int,
    lead_in_s: float = 0.5,
) -> Episode:
    """One person stands, walks a random collision-free path through the room, then stands.

    Args:
      room: where.
      identity: who.
      duration_s: episode length [s] (> 0); a walk longer than this is cut off.
      fps: frame rate [1/s] (> 0).
      seed: seed of the path.
      lead_in_s: standing time [s] before the walk starts.
    """
    if duration_s <= 0 or fps <= 0:
        raise InputError(f"duration ({duration_s} s) and fps ({fps} 1/s) must be positive")
    num_frames = int(round(duration_s * fps))
    if num_frames < 2:
        raise InputError(f"duration {duration_s} s at {fps} frames/s gives fewer than 2 frames")
    rng = np.random.default_rng(seed)
    path = plan_path(room, rng)
    body = Humanoid(identity.stature_m, shape=identity.shape)
    # Walk at the speed the legs actually carry the body, so that locking the stance foot (below)
    # keeps the pelvis on the planned path instead of drifting from it.
    hip_amp = hip_amplitude_for_speed(body, identity)
    walker = PathFollower(
        path, leg_speed_mps(body, identity, hip_amp), identity.cadence_steps_per_s / 2.0, fps
    )
    lead = int(round(lead_in_s * fps))
    keypoints = np.empty((num_frames, 14, 3), dtype=np.float32)
    vertices = np.empty((num_frames, body.num_vertices, 3), dtype=np.float32)
    labels = []
    root = np.asarray(path[0], dtype=float)
    planted: tuple[int, np.ndarray] | None = None  # (foot 0 left / 1 right, its planted xy)
    for t in range(num_frames):
        guess = walker.advance(root) if t >= lead and not walker.done else root
        env = walker.envelope if t >= lead else 0.0
        joints = gait_joints(walker.phase, env, identity, hip_amp)
        posed = body.pose(guess, walker.heading, joints)
        kp, verts = posed.keypoints.copy(), posed.vertices
        delta = np.zeros(2)
        if planted is not None:
            # The foot that touched the floor at t - 1 does not slide between t - 1 and t.
            delta = planted[1] - body.foot_centers_xy(verts)[planted[0]]
            kp[:, :2] += delta
            verts[:, :2] += delta
        root = guess + delta
        contact = int(np.argmin(posed.foot_low_z))
        planted = (contact, body.foot_centers_xy(verts)[contact].copy())
        keypoints[t] = kp
        vertices[t] = verts
        labels.append("walk" if env > 0.0 else "stand")
    person = PersonTrack(
        identity=identity,
        keypoints=keypoints,
        vertices=vertices,
        faces=body.faces,
        material_index=np.zeros(len(body.faces), dtype=np.int32),
        material_names=("skin",),
        present=np.ones(num_frames, dtype=bool),
        reflectivity=identity.clothing_reflectivity,
    )
    return Episode(
        room=room,
        people=(person,),
        actions=tuple(segments_from_frame_labels(0, labels)),
        fps=float(fps),
        num_frames=num_frames,
        seed=int(seed),
    )
