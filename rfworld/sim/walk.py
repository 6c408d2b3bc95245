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

HEADING_TIME_CONSTANT_S = 0.12
"""Time constant [s] of the heading's first-order blend towards the walking direction."""

TURN_RATE_RAD_PER_S = 3.0
"""Fastest turn [rad/s] while walking (people turn at up to about 3 rad/s, 170 deg/s)."""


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


LOOKAHEAD_M = 0.35
"""Distance [m] ahead on the path that the walker steers toward (pure pursuit)."""


@dataclass
class PathFollower:
    """Walks a path: steers toward a point ``LOOKAHEAD_M`` ahead, ramps the gait up at the start
    and down near the end. Position is not integrated here: the caller reports where the body really
    is after planting its feet (:meth:`advance`), so the walk never drifts off the path.

    Args:
      path: [K, 2] polyline [m].
      speed_mps: walking speed [m/s] at full gait amplitude.
      stride_hz: strides (two steps) per second [1/s].
      fps: frame rate [1/s].
    """

    path: np.ndarray
    speed_mps: float
    stride_hz: float
    fps: float

    def __post_init__(self):
        seg = np.diff(self.path, axis=0)
        n = np.maximum(2, np.ceil(np.linalg.norm(seg, axis=1) / 0.02).astype(int))
        dense = [self.path[:1]] + [
            a + np.linspace(0, 1, k + 1)[1:, None] * (b - a)
            for a, b, k in zip(self.path[:-1], self.path[1:], n, strict=True)
        ]
        self._points = np.concatenate(dense)
        steps = np.linalg.norm(np.diff(self._points, axis=0), axis=1)
        self._arc = np.concatenate([[0.0], np.cumsum(steps)])
        self.progress_m = 0.0
        self.heading = float(np.arctan2(seg[0, 1], seg[0, 0]))
        self.phase = 0.0
        self.envelope = 0.0
        self.done = False

    @property
    def length_m(self) -> float:
        return float(self._arc[-1])

    def _point_at(self, s: float) -> np.ndarray:
        return self._points[int(np.searchsorted(self._arc, min(s, self._arc[-1])))]

    def advance(self, root_xy: np.ndarray) -> np.ndarray:
        """Updates gait phase, amplitude and heading for one frame from the body's actual root
        position; returns the guessed root position [m] for the next pose."""
        dt = 1.0 / self.fps
        # Progress along the path never outruns the walker (it would cut corners).
        reach = self.progress_m + 2.0 * self.speed_mps * dt
        window = (self._arc >= self.progress_m) & (self._arc <= reach)
        idx = np.nonzero(window)[0]
        near = idx[np.argmin(np.linalg.norm(self._points[idx] - root_xy, axis=1))]
        self.progress_m = max(self.progress_m, float(self._arc[near]))
        remaining = self.length_m - self.progress_m
        target = self._point_at(self.progress_m + LOOKAHEAD_M)
        error = 0.0
        if np.linalg.norm(target - root_xy) > 0.05:
            desired = float(np.arctan2(*(target - root_xy)[::-1]))
            error = float(np.angle(np.exp(1j * (desired - self.heading))))
            blend = 1.0 - np.exp(-dt / HEADING_TIME_CONSTANT_S)
            limit = TURN_RATE_RAD_PER_S * dt
            self.heading += float(np.clip(blend * error, -limit, limit))
        # Slow down into sharp turns (to 30% of full gait when facing 90 deg or more away).
        goal = float(np.clip(np.cos(error), 0.3, 1.0))
        if remaining <= self.speed_mps * RAMP_S / 2 + 0.05:
            self.envelope = max(0.0, self.envelope - dt / RAMP_S)
            self.done = self.envelope == 0.0
        elif self.envelope > goal:
            self.envelope = max(goal, self.envelope - dt / RAMP_S)
        else:
            self.envelope = min(goal, self.envelope + dt / RAMP_S)
        self.phase += 2 * np.pi * self.stride_hz * dt * self.envelope
        step = self.speed_mps * self.envelope * dt
        return root_xy + step * np.array([np.cos(self.heading), np.sin(self.heading)])


@dataclass(frozen=True)
class Gait:
    """A way of going: factors on the identity's cadence and speed, and the swing shape.

    Attributes:
      name: the action label.
      cadence_factor: steps per second over the identity's walking cadence [1].
      speed_factor: speed over the identity's walking speed [1].
      knee_swing_rad: peak knee flexion of the swinging leg [rad].
      elbow_rad: elbow flexion [rad].
      lean_rad: extra forward trunk lean [rad].
      stance_fraction: share of each leg's cycle with its foot on the floor: 0.5 walks (one foot
        always down), less runs, with flights between steps (``rfworld.sim.run``).
    """

    name: str = "walk"
    cadence_factor: float = 1.0
    speed_factor: float = 1.0
    knee_swing_rad: float = 1.0
    elbow_rad: float = 0.25
    lean_rad: float = 0.0
    stance_fraction: float = 0.5

    @property
    def runs(self) -> bool:
        """Whether the gait has flights (stance under half a stride)."""
        return self.stance_fraction < 0.5


WALK = Gait()
JOG = Gait(
    "jog",
    cadence_factor=1.35,
    speed_factor=1.9,
    knee_swing_rad=1.7,
    elbow_rad=1.5,
    lean_rad=0.12,
    stance_fraction=0.33,
)
"""A jog: 1.9 times the walking speed, stance 33 % of each leg's cycle (Novacheck 1998: about
39 % in running, 27 % in sprinting)."""


def leg_speed_mps(
    body, identity: Identity, hip_amplitude_rad: float | None = None, gait: Gait = WALK
) -> float:
    """Walking speed [m/s] at which the gait's stance foot stays still: the distance the left foot
    travels backward relative to the pelvis over half a stride (phase pi/2 to 3 pi/2), times the
    cadence (steps per second)."""

    def left_foot_x(phase: float) -> float:
        return left_foot_x_m(body, gait_joints(phase, 1.0, identity, hip_amplitude_rad, gait))

    cadence = identity.cadence_steps_per_s * gait.cadence_factor
    return abs(left_foot_x(np.pi / 2) - left_foot_x(3 * np.pi / 2)) * cadence


def left_foot_x_m(body, joints: dict[str, float]) -> float:
    """[m] the left foot's centre ahead of the pelvis, ``body`` (``sim.humanoid.Humanoid``) posed
    with ``joints`` at the origin facing +x."""
    return float(body.foot_centers_xy(body.pose(np.zeros(2), 0.0, joints).vertices)[0, 0])


def secant_amplitude(err, low_rad: float, steps: int) -> float:
    """[rad] the hip amplitude where ``err(amplitude)`` is zero: ``steps`` secant steps from
    0.2 and 0.45 rad, each kept in [``low_rad``, 0.7] rad."""
    a0, a1 = 0.2, 0.45
    v0, v1 = err(a0), err(a1)
    for _ in range(steps):
        if abs(v1 - v0) < 1e-9:
            break
        a0, a1 = a1, float(np.clip(a1 - v1 * (a1 - a0) / (v1 - v0), low_rad, 0.7))
        v0, v1 = v1, err(a1)
    return a1


def hip_amplitude_for_speed(body, identity: Identity, gait: Gait = WALK) -> float:
    """Hip flexion amplitude [rad] whose leg speed matches the gait's speed (secant method)."""
    target = identity.walk_speed_mps * gait.speed_factor

    def err(a: float) -> float:
        return leg_speed_mps(body, identity, a, gait) - target

    return secant_amplitude(err, 0.1, 4)


def gait_joints(
    phase: float,
    envelope: float,
    identity: Identity,
    hip_amplitude_rad: float | None = None,
    gait: Gait = WALK,
) -> dict[str, float]:
    """Joint angles [rad] of the procedural gait at ``phase`` with amplitude ``envelope``.

    Signs (shared/notes/motion.md): hip flexion = -femurrx, knee flexion = +tibiarx, ankle
    plantarflexion = +footrx, shoulder flexion = +humerusrx, elbow flexion = +radiusrx, forward
    trunk lean = +lowerbackrx.
    """
    stride_m = identity.walk_speed_mps / (identity.cadence_steps_per_s / 2.0)
    leg_m = 0.53 * identity.stature_m
    if hip_amplitude_rad is None:
        hip_amplitude_rad = float(np.clip(0.33 * stride_m / leg_m, 0.15, 0.5))  # ~ +-20 deg
    hip_amp = envelope * hip_amplitude_rad
    knee_amp = envelope * gait.knee_swing_rad
    arm_amp = envelope * identity.arm_swing_rad
    sin, cos = np.sin(phase), np.cos(phase)
    hip_l, hip_r = hip_amp * sin, -hip_amp * sin
    # The knee flexes while its leg swings forward (hip flexion increasing).
    knee_l = 0.05 + knee_amp * max(0.0, cos) ** 2
    knee_r = 0.05 + knee_amp * max(0.0, -cos) ** 2
    # Push-off: the stance ankle plantarflexes through late stance (it carries the body while the
    # other foot swings through) and into toe-off.
    ankle_l = 0.35 * envelope * max(0.0, -sin)
    ankle_r = 0.35 * envelope * max(0.0, sin)
    return {
        "lfemurrx": -hip_l,
        "rfemurrx": -hip_r,
        "ltibiarx": knee_l,
        "rtibiarx": knee_r,
        "lfootrx": ankle_l,
        "rfootrx": ankle_r,
        "lhumerusrx": -0.55 - arm_amp * sin,
        "rhumerusrx": -0.55 + arm_amp * sin,
        "lradiusrx": 0.25 + (gait.elbow_rad - 0.25) * envelope + 0.3 * envelope * max(0.0, -sin),
        "rradiusrx": 0.25 + (gait.elbow_rad - 0.25) * envelope + 0.3 * envelope * max(0.0, sin),
        "lowerbackrx": identity.posture_lean_rad + gait.lean_rad * envelope,
    }
