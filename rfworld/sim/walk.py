"""Walking: a collision-free path through the room and a procedural gait along it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfworld.errors import InputError
from rfworld.sim.identity import Identity
from rfworld.sim.navigation import BODY_RADIUS_M, FloorGrid, floor_grid
from rfworld.sim.room import Room

RAMP_S = 0.5
"""Time [s] to start or stop walking (gait amplitude and speed ramp linearly)."""

HEADING_TIME_CONSTANT_S = 0.2
"""Time constant [s] of the heading's first-order blend towards the walking direction."""


MAX_PATH_TRIES = 200
"""Random goals tried before a path plan gives up."""


def _smooth(path: np.ndarray, grid: FloorGrid, iterations: int = 3) -> np.ndarray:
    """Chaikin corner cutting, kept only where the smoothed polyline stays on free cells."""
    for _ in range(iterations):
        q = 0.75 * path[:-1] + 0.25 * path[1:]
        r = 0.25 * path[:-1] + 0.75 * path[1:]
        cut = np.concatenate([path[:1], np.stack([q, r], 1).reshape(-1, 2), path[-1:]])
        if not all(grid.segment_free(a, b) for a, b in zip(cut[:-1], cut[1:], strict=True)):
            break
        path = cut
    return path


def walkable_grid(room: Room) -> FloorGrid:
    """The room's walkable floor for a person's centre."""
    return floor_grid(room.size[:2], [f.footprint_corners(BODY_RADIUS_M) for f in room.furniture])


def plan_path(
    room: Room, rng: np.random.Generator, num_waypoints: int = 4, start_xy: np.ndarray | None = None
) -> np.ndarray:
    """A smooth collision-free polyline [K, 2] [m] through ``num_waypoints`` random goals in the
    walkable region in front of the radar (1 m or more from the radar wall), from ``start_xy`` (or a
    random goal). Consecutive goals are at least 1 m apart; legs follow shortest grid paths.

    Raises:
      InputError: the room has no walkable region in front of the radar.
    """
    grid = walkable_grid(room)
    main = grid.components() == 1
    ii, jj = np.nonzero(main)
    ahead = (jj + 0.5) * grid.cell_m >= 1.0
    ii, jj = ii[ahead], jj[ahead]
    if len(ii) == 0:
        raise InputError(f"room {room.name}: no walkable floor in front of the radar")

    def goal() -> np.ndarray:
        k = int(rng.integers(len(ii)))
        return grid.center(ii[k], jj[k])

    points = [np.asarray(start_xy, float) if start_xy is not None else goal()]
    legs = []
    tries = 0
    while len(points) < num_waypoints and tries < MAX_PATH_TRIES:
        tries += 1
        g = goal()
        if np.linalg.norm(g - points[-1]) < 1.0:
            continue
        leg = grid.shortest_path(points[-1], g)
        if leg is None:
            continue
        legs.append(leg if not legs else leg[1:])
        points.append(g)
    if not legs:
        raise InputError(f"room {room.name}: found no walking path")
    return _smooth(np.concatenate(legs), grid)


@dataclass(frozen=True)
class WalkTrack:
    """A walk sampled at the frame rate.

    Attributes:
      root_xy: [num_frames, 2] pelvis position on the floor [m].
      heading: [num_frames] facing direction about +z [rad].
      phase: [num_frames] gait phase [rad] (one stride = 2 pi).
      envelope: [num_frames] gait amplitude in [0, 1] (0 = standing).
    """

    root_xy: np.ndarray
    heading: np.ndarray
    phase: np.ndarray
    envelope: np.ndarray


def walk_along(path: np.ndarray, identity: Identity, fps: float) -> WalkTrack:
    """Walks ``path`` at the identity's speed and cadence, ramping up at the start and down at the end."""
    seg = np.diff(path, axis=0)
    seg_len = np.linalg.norm(seg, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    total = cum[-1]
    dt = 1.0 / fps
    v_max = identity.walk_speed_mps
    stride_hz = identity.cadence_steps_per_s / 2.0
    s, env, phase = 0.0, 0.0, 0.0
    heading = float(np.arctan2(seg[0, 1], seg[0, 0]))
    out_xy, out_h, out_p, out_e = [], [], [], []
    blend = 1.0 - np.exp(-dt / HEADING_TIME_CONSTANT_S)
    while True:
        k = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1))
        xy = path[k] + seg[k] * ((s - cum[k]) / max(seg_len[k], 1e-9))
        target = np.arctan2(seg[k, 1], seg[k, 0])
        heading += blend * float(np.angle(np.exp(1j * (target - heading))))
        out_xy.append(xy)
        out_h.append(heading)
        out_p.append(phase)
        out_e.append(env)
        remaining = total - s
        stopping = v_max * RAMP_S / 2.0
        if remaining <= stopping:
            env = max(0.0, env - dt / RAMP_S)
        else:
            env = min(1.0, env + dt / RAMP_S)
        if env <= 0.0 and remaining <= stopping:
            break
        s = min(total, s + v_max * env * dt)
        phase += 2 * np.pi * stride_hz * dt * env
    return WalkTrack(
        root_xy=np.array(out_xy),
        heading=np.array(out_h),
        phase=np.array(out_p),
        envelope=np.array(out_e),
    )


def gait_joints(phase: float, envelope: float, identity: Identity) -> dict[str, float]:
    """Joint angles [rad] of the procedural gait at ``phase`` with amplitude ``envelope``.

    Signs (shared/notes/motion.md): hip flexion = -femurrx, knee flexion = +tibiarx, ankle
    plantarflexion = +footrx, shoulder flexion = +humerusrx, elbow flexion = +radiusrx, forward
    trunk lean = +lowerbackrx.
    """
    stride_m = identity.walk_speed_mps / (identity.cadence_steps_per_s / 2.0)
    leg_m = 0.53 * identity.stature_m
    hip_amp = envelope * float(np.clip(0.33 * stride_m / leg_m, 0.15, 0.5))  # ~ +-20 deg
    knee_amp = envelope * 1.0
    arm_amp = envelope * identity.arm_swing_rad
    sin, cos = np.sin(phase), np.cos(phase)
    hip_l, hip_r = hip_amp * sin, -hip_amp * sin
    # The knee flexes while its leg swings forward (hip flexion increasing).
    knee_l = 0.05 + knee_amp * max(0.0, cos) ** 2
    knee_r = 0.05 + knee_amp * max(0.0, -cos) ** 2
    ankle_l = 0.15 * envelope * np.sin(phase - 0.6)
    ankle_r = -0.15 * envelope * np.sin(phase - 0.6)
    return {
        "lfemurrx": -hip_l,
        "rfemurrx": -hip_r,
        "ltibiarx": knee_l,
        "rtibiarx": knee_r,
        "lfootrx": ankle_l,
        "rfootrx": ankle_r,
        "lhumerusrx": -0.55 - arm_amp * sin,
        "rhumerusrx": -0.55 + arm_amp * sin,
        "lradiusrx": 0.25 + 0.3 * envelope * max(0.0, -sin),
        "rradiusrx": 0.25 + 0.3 * envelope * max(0.0, sin),
        "lowerbackrx": identity.posture_lean_rad,
    }
