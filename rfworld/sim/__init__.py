"""Simulation: rooms, humans, identities, actions and episodes (MuJoCo, dm-control)."""

from rfworld.sim.actions import ACTION_CLASSES, ActionSegment
from rfworld.sim.episode import Episode, PersonTrack, simulate_walk_episode
from rfworld.sim.humanoid import Humanoid, PosedBody, keypoint_names
from rfworld.sim.identity import Identity, draw_identity
from rfworld.sim.mesh import Mesh
from rfworld.sim.room import Furniture, RadarMount, Room, shoebox_room

__all__ = [
    "ACTION_CLASSES",
    "ActionSegment",
    "Episode",
    "Furniture",
    "Humanoid",
    "Identity",
    "Mesh",
    "PersonTrack",
    "PosedBody",
    "RadarMount",
    "Room",
    "draw_identity",
    "keypoint_names",
    "shoebox_room",
    "simulate_walk_episode",
]
