"""Episodes of everyday activity: a seeded timeline of actions linked by collision-free walks,
using the room's seats where an action needs one."""

from __future__ import annotations

import dataclasses

import numpy as np

from rfworld.errors import InputError
from rfworld.sim.episode import Episode, episode_of
from rfworld.sim.furniture import KINDS, SEAT_HEIGHT_M
from rfworld.sim.identity import Identity
from rfworld.sim.motions import ACTIONS, ActionParams, sit_flexion_for
from rfworld.sim.navigation import FloorGrid
from rfworld.sim.performer import Performer
from rfworld.sim.room import Furniture, Room
from rfworld.sim.walk import JOG, WALK, plan_path, walkable_grid

IN_PLACE = tuple(a for a, spec in ACTIONS.items() if spec.needs is None)
"""Actions done wherever the person stands."""

WALK_PROBABILITY = 0.4
"""Chance that the next step of a timeline is a walk to a new spot."""

SEAT_PROBABILITY = 0.15
"""Chance that the next step is to go and sit on a seat (when the room has one)."""

FALL_PROBABILITY = 0.5
"""Chance that a timeline ends with a fall, when at most ``FALL_WINDOW_S`` remain."""

FALL_WINDOW_S = (2.0, 4.0)
"""A fall ends the timeline: it starts when this much time [s] is left (a drawn value in range)."""

STEP_TO_SEAT_S = 0.6
"""Time [s] of the last short step that lines a person up in front of a seat."""


def seat_pose(seat: Furniture) -> tuple[np.ndarray, float]:
    """Where the pelvis goes on ``seat`` (xy [m]) and the sitting heading [rad] (facing its front)."""
    forward = 0.1 if seat.kind == "sofa" else 0.0
    target = np.asarray(seat.center_xy) + seat.front * forward
    return target, float(np.arctan2(seat.front[1], seat.front[0]))


def _sit_offset_m(performer: Performer, params: ActionParams) -> float:
    """How far [m] the pelvis moves back while sitting down with the feet planted (rehearsed)."""
    probe = Performer(performer.identity, performer.fps, np.zeros(2), 0.0)
    probe.act("sit_down", params, 10_000)
    return float(-probe.root[0])


def _sit_flexion(p: Performer, seat: Furniture) -> float:
    kp = p.body.pose(np.zeros(2), 0.0, {}).keypoints
    thigh = float(np.linalg.norm(kp[11] - kp[12]))
    shank = float(np.linalg.norm(kp[12] - kp[13]))
    return sit_flexion_for(SEAT_HEIGHT_M[seat.kind], thigh, shank, float(kp[13, 2]))


JOG_PROBABILITY = 0.2
"""Chance that a walk of at least ``JOG_MIN_M`` is jogged."""

JOG_MIN_M = 3.0
"""Shortest path [m] worth jogging."""


def _walk_to(
    p: Performer,
    grid: FloorGrid,
    goal: np.ndarray,
    budget: int,
    rng: np.random.Generator | None = None,
) -> None:
    """Goes from the current position to the free cell nearest ``goal`` (if it is not here),
    sometimes jogging when ``rng`` is given and the way is long."""
    path = grid.shortest_path(_nearest_free(grid, p.root), _nearest_free(grid, goal))
    if path is None or len(path) < 2 or np.linalg.norm(path[-1] - path[0]) <= 0.2:
        return
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    jog = rng is not None and length >= JOG_MIN_M and rng.random() < JOG_PROBABILITY
    p.walk(path, budget - p.num_frames, JOG if jog else WALK)


def _sit_on(
    p: Performer, grid: FloorGrid, seat: Furniture, rng: np.random.Generator, budget: int
) -> None:
    target, heading = seat_pose(seat)
    params = dataclasses.replace(ActionParams.draw(rng), sit_flexion=_sit_flexion(p, seat))
    stand_at = target + seat.front * _sit_offset_m(p, params)
    _walk_to(p, grid, stand_at, budget)
    # A short step (feet shuffle) lines the pelvis up and turns the back to the seat.
    n = int(round(STEP_TO_SEAT_S * p.fps))
    start, h0 = p.root.copy(), p.heading
    turn = float(np.angle(np.exp(1j * (heading - h0))))
    for i in range(1, n + 1):
        if p.num_frames >= budget:
            return
        w = i / n
        p.frame(
            "sit_down",
            {},
            root_xy=start + w * (stand_at - start),
            heading=h0 + w * turn,
            lock_feet=False,
        )
    p.act("sit_down", params, budget - p.num_frames)
    p.act("sit", params, budget - p.num_frames, duration_s=float(rng.uniform(2.0, 5.0)))
    p.act("stand_up", params, budget - p.num_frames)


def _nearest_free(grid, xy: np.ndarray) -> np.ndarray:
    ii, jj = np.nonzero(grid.components() == 1)
    centers = (np.stack([ii, jj], 1) + 0.5) * grid.cell_m
    return centers[int(np.argmin(np.linalg.norm(centers - xy, axis=1)))]


def simulate_episode(
    room: Room,
    identity: Identity,
    duration_s: float,
    fps: float,
    seed: int,
    actions: tuple[str, ...] | None = None,
    allow_fall: bool = True,
) -> Episode:
    """One person goes about the room for ``duration_s``: walks, in-place actions, sitting down.

    Args:
      room: where.
      identity: who.
      duration_s: length [s].
      fps: frame rate [1/s].
      seed: seed of the timeline (order, durations, sides, amplitudes, goals).
      actions: in-place actions to draw from (default: all of ``IN_PLACE``).
      allow_fall: let the timeline end with a fall (physics) with ``FALL_PROBABILITY``, in
        episodes of at least twice the longest fall window.

    Raises:
      InputError: bad duration or frame rate, or an unknown action.
    """
    if duration_s <= 0 or fps <= 0:
        raise InputError(f"duration ({duration_s} s) and fps ({fps} 1/s) must be positive")
    pool = tuple(actions) if actions is not None else IN_PLACE
    unknown = [a for a in pool if a not in ACTIONS]
    if unknown:
        raise InputError(f"unknown actions {unknown}; known: {', '.join(ACTIONS)}")
    total = int(round(duration_s * fps))
    rng = np.random.default_rng([int(seed), 2718])
    grid = walkable_grid(room)
    start = plan_path(room, rng, num_waypoints=1 + 1)[0]
    p = Performer(identity, fps, start, float(rng.uniform(-np.pi, np.pi)))
    seats = [f for f in room.furniture if KINDS[f.kind].surface == "seat"]
    p.act("stand", ActionParams(), total, duration_s=float(rng.uniform(0.5, 1.0)))
    fall_at = total
    long_enough = total >= 2 * FALL_WINDOW_S[1] * fps
    if allow_fall and long_enough and rng.random() < FALL_PROBABILITY:
        fall_at = total - int(round(rng.uniform(*FALL_WINDOW_S) * fps))
    while p.num_frames < total:
        if p.num_frames >= fall_at:
            angle = p.heading + float(rng.choice([0.0, np.pi, np.pi / 2, -np.pi / 2]))
            speed = float(rng.uniform(0.8, 1.5))
            push = np.array([np.cos(angle) * speed, np.sin(angle) * speed, 0.0])
            p.fall(push, total - p.num_frames, room)
            break
        r = rng.random()
        if seats and r < SEAT_PROBABILITY:
            _sit_on(p, grid, seats[int(rng.integers(len(seats)))], rng, fall_at)
        elif r < SEAT_PROBABILITY + WALK_PROBABILITY:
            ii, jj = np.nonzero(grid.components() == 1)
            k = int(rng.integers(len(ii)))
            _walk_to(p, grid, grid.center(ii[k], jj[k]), fall_at, rng)
        else:
            p.act(str(rng.choice(pool)), ActionParams.draw(rng), fall_at - p.num_frames)
    return episode_of(room, [p], seed)
