"""Episodes: people acting in a room over time, with every label the corpus needs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfworld.errors import InputError
from rfworld.sim.actions import ActionSegment, segments_from_frame_labels
from rfworld.sim.identity import Identity
from rfworld.sim.motions import ActionParams
from rfworld.sim.performer import Performer
from rfworld.sim.room import Room
from rfworld.sim.vitals import VitalSigns, simulate_vitals
from rfworld.sim.walk import plan_path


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
      vitals: breathing and heartbeat frame by frame (already moving ``vertices``).
    """

    identity: Identity
    keypoints: np.ndarray
    vertices: np.ndarray
    faces: np.ndarray
    material_index: np.ndarray
    material_names: tuple[str, ...]
    present: np.ndarray
    reflectivity: float = 1.0
    vitals: VitalSigns | None = None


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
    start_heading = float(np.arctan2(*(path[1] - path[0])[::-1]))
    p = Performer(identity, fps, path[0], start_heading, seed=hash_seed(seed, 0))
    p.act("stand", ActionParams(), num_frames, duration_s=lead_in_s)
    p.walk(path, num_frames - p.num_frames)
    while p.num_frames < num_frames:
        p.act("stand", ActionParams(), num_frames - p.num_frames, duration_s=duration_s)
    return episode_of(room, [p], seed)


def hash_seed(seed: int, index: int) -> int:
    """A seed [0, 2**63) for person ``index`` of the episode seeded ``seed``."""
    return int(np.random.default_rng([int(seed), 4177, int(index)]).integers(2**63))


def episode_of(room: Room, performers: list[Performer], seed: int) -> Episode:
    """Packs what performers recorded (all the same length) into an :class:`Episode`, each body
    breathing and its heart beating (seeded by ``seed`` and the person's index)."""
    people, actions = [], []
    for index, p in enumerate(performers):
        vitals = simulate_vitals(p.identity.vitals, p.labels, p.fps, seed=hash_seed(seed, index))
        vertices = np.stack(p.vertices).astype(np.float32)
        for t, q in enumerate(p.qpos):
            vertices[t] += p.body.breathing_offsets(q, vitals.chest_m[t], vitals.abdomen_m[t])
        people.append(
            PersonTrack(
                identity=p.identity,
                keypoints=np.stack(p.keypoints).astype(np.float32),
                vertices=vertices,
                faces=p.body.faces,
                material_index=np.zeros(len(p.body.faces), dtype=np.int32),
                material_names=("skin",),
                present=np.ones(p.num_frames, dtype=bool),
                reflectivity=p.identity.clothing_reflectivity,
                vitals=vitals,
            )
        )
        actions += segments_from_frame_labels(index, p.labels)
    return Episode(
        room=room,
        people=tuple(people),
        actions=tuple(actions),
        fps=float(performers[0].fps),
        num_frames=performers[0].num_frames,
        seed=int(seed),
    )
