"""A person performing over time: poses frame by frame with the contact foot planted, blends each
new motion in from the pose the last one left, and records keypoints, surface and per-frame action
labels."""

from __future__ import annotations

import numpy as np

from rfworld.sim.fall import simulate_fall
from rfworld.sim.humanoid import Humanoid
from rfworld.sim.identity import Identity
from rfworld.sim.idle import STILLNESS, IdleMotion
from rfworld.sim.motions import ACTIONS, ActionParams, smooth
from rfworld.sim.run import flight_rise_m, run_frame, run_hip_amplitude
from rfworld.sim.walk import (
    WALK,
    Gait,
    PathFollower,
    gait_joints,
    hip_amplitude_for_speed,
    leg_speed_mps,
)

BLEND_S = 0.4
"""Shortest time [s] over which a new motion takes over from the pose the last one left."""

BLEND_RATE_RAD_PER_S = 2.5
"""Mean joint speed [rad/s] a blend stays under: larger gaps between poses blend for longer."""

CONTACT_SLACK_M = 0.002
"""[m] a foot named as the one on the floor that is this much higher than the other is in the air:
the lower foot holds the body instead (a running gait's first and last steps)."""

FLIGHT_CLEARANCE_M = 0.02
"""[m] least height of the lower foot over the floor at mid-flight in a running gait."""

STILLNESS_TIME_CONSTANT_S = 0.5
"""Time constant [s] with which idle motion fades in and out as actions change."""


class Performer:
    """Poses one identity frame by frame.

    The foot that touched the floor in the previous frame does not slide: each pose is translated
    so that it stays put (``lock_feet=False`` lets a scripted root move freely instead).

    Motions join without a jump: where a new one starts (another label, or a new walk or action)
    its joint angles are offset to the last recorded pose and the offset decays to zero over
    ``BLEND_S`` or more (an inertialisation blend), so the body moves on from where it was.
    Standing, sitting and lying, the body is never frozen: it sways and moves its head
    (:mod:`rfworld.sim.idle`).

    Args:
      identity: who.
      fps: frame rate [1/s].
      root_xy: (2,) start position [m].
      heading: start facing direction [rad].
      seed: seed of the idle motion (default: the identity's id).
    """

    def __init__(
        self,
        identity: Identity,
        fps: float,
        root_xy: np.ndarray,
        heading: float,
        seed: int | None = None,
    ):
        self.identity = identity
        self.fps = float(fps)
        self.body = Humanoid(identity.stature_m, shape=identity.shape)
        self._gaits: dict[str, tuple[float, float]] = {}
        self.root = np.asarray(root_xy, dtype=float).copy()
        self.heading = float(heading)
        self._planted: tuple[int, np.ndarray] | None = None
        self._takeoff_z: float | None = None  # [m] root height where a running flight began
        self._blend: tuple[dict[str, float], int, int] | None = None  # offsets, start, frames
        self._new_motion = False
        idle_seed = identity.identity_id if seed is None else seed
        self._idle = IdleMotion.draw(np.random.default_rng([int(idle_seed), 5023]))
        self._stillness: tuple[float, float] | None = None  # (legs, upper) weights
        self.qpos: list[np.ndarray] = []
        self.keypoints: list[np.ndarray] = []
        self.vertices: list[np.ndarray] = []
        self.labels: list[str] = []

    @property
    def num_frames(self) -> int:
        return len(self.labels)

    def mark(self) -> tuple:
        """The current state, for :meth:`rollback`."""
        return (
            self.num_frames,
            self.root.copy(),
            self.heading,
            self._planted,
            self._blend,
            self._stillness,
        )

    def rollback(self, mark: tuple) -> None:
        """Forgets every frame recorded since ``mark`` and returns to that state."""
        n, root, heading, self._planted, self._blend, self._stillness = mark
        for frames in (self.qpos, self.keypoints, self.vertices, self.labels):
            del frames[n:]
        self.root, self.heading = root.copy(), heading
        self._new_motion = False

    def drop_lead_in(self, frames: int) -> None:
        """Forgets the first ``frames`` frames of a finished performance (a lead-in before the
        recording starts): frame indices of the state kept for further motion refer to the
        frames before, so nothing is to be performed after this."""
        for recorded in (self.qpos, self.keypoints, self.vertices, self.labels):
            del recorded[:frames]

    def _full(self, joints: dict[str, float]) -> dict[str, float]:
        """Every joint the pose will take: ``joints`` over the neutral pose and the lean."""
        return {**self.body.neutral, "lowerbackrx": self.identity.posture_lean_rad, **joints}

    def _with_idle(self, label: str, joints: dict[str, float]) -> dict[str, float]:
        """``joints`` plus the idle motion of this frame, faded by how still ``label`` is."""
        target = STILLNESS.get(label, (0.0, 0.0))
        if self._stillness is None:
            self._stillness = target
        else:
            a = 1.0 - np.exp(-1.0 / (self.fps * STILLNESS_TIME_CONSTANT_S))
            self._stillness = tuple(
                w + a * (g - w) for w, g in zip(self._stillness, target, strict=True)
            )
        legs, upper = self._stillness
        if legs < 1e-4 and upper < 1e-4:
            return joints
        full = self._full(joints)
        idle = self._idle.joints(self.num_frames / self.fps, legs, upper)
        return {**full, **{k: full.get(k, 0.0) + v for k, v in idle.items()}}

    def begin_motion(self) -> None:
        """Marks the next frame as the first of a new motion (it is blended in)."""
        self._new_motion = True

    def _blended(self, label: str, joints: dict[str, float]) -> dict[str, float]:
        """``joints`` with what is left of the blend into the current motion added."""
        n = self.num_frames
        if n and (self._new_motion or label != self.labels[-1]):
            last = self.qpos[-1]
            target = self._full(joints)
            offsets = {
                name: float(last[adr]) - target.get(name, 0.0)
                for name, adr in self.body.joint_addresses.items()
            }
            gap = max(abs(v) for v in offsets.values())
            if gap > 1e-4:
                frames = max(BLEND_S, 1.5 * gap / BLEND_RATE_RAD_PER_S) * self.fps
                self._blend = (offsets, n, max(2, int(np.ceil(frames))))
        self._new_motion = False
        if self._blend is None:
            return joints
        offsets, start, frames = self._blend
        k = n - start + 1
        if k >= frames:
            self._blend = None
            return joints
        left = 1.0 - smooth(k / frames)
        base = self._full(joints)
        return {name: base.get(name, 0.0) + left * v for name, v in offsets.items()}

    def frame(
        self,
        label: str,
        joints: dict[str, float],
        root_dz: float = 0.0,
        root_xy: np.ndarray | None = None,
        heading: float | None = None,
        lock_feet: bool = True,
        pitch: float = 0.0,
        root_z: float | None = None,
        contact: int | None = None,
        min_root_z: float | None = None,
    ) -> None:
        """Poses and records one frame; the root goes to ``root_xy`` (default: where it is).

        ``contact``: the foot on the floor in this frame, 0 (left) or 1 (right), -1 for none (a
        running flight: nothing is locked, and the next foot down is planted where it lands);
        default the lower foot."""
        guess = self.root if root_xy is None else np.asarray(root_xy, dtype=float)
        if heading is not None:
            self.heading = float(heading)
        joints = self._blended(label, self._with_idle(label, joints))
        posed = self.body.pose(
            guess,
            self.heading,
            {"lowerbackrx": self.identity.posture_lean_rad, **joints},
            root_dz=root_dz,
            pitch=pitch,
            root_z=root_z,
            min_root_z=min_root_z,
        )
        kp, verts = posed.keypoints.copy(), posed.vertices
        low = posed.foot_low_z
        lowest = int(np.argmin(low))
        if contact is not None and contact >= 0 and low[contact] > low[lowest] + CONTACT_SLACK_M:
            contact = lowest  # the named foot is in the air (a gait ramping up): the lower holds
        delta = np.zeros(2)
        lock = lock_feet and self._planted is not None and contact != -1
        if lock and (contact is None or contact == self._planted[0]):
            delta = self._planted[1] - self.body.foot_centers_xy(verts)[self._planted[0]]
            kp[:, :2] += delta
            verts[:, :2] += delta
        self.root = guess + delta
        q = self.body.data.qpos.copy()
        q[0:2] = self.root
        self.qpos.append(q)
        if contact == -1:
            self._planted = None
        else:
            down = lowest if contact is None else contact
            self._planted = (down, self.body.foot_centers_xy(verts)[down].copy())
        self.keypoints.append(kp)
        self.vertices.append(verts)
        self.labels.append(label)

    def gait_calibration(self, gait: Gait) -> tuple[float, float]:
        """(hip amplitude [rad], speed [m/s]) at which this body's stance foot stays still."""
        if gait.name not in self._gaits:
            if gait.runs:
                self._gaits[gait.name] = run_hip_amplitude(self.body, self.identity, gait)
            else:
                hip = hip_amplitude_for_speed(self.body, self.identity, gait)
                self._gaits[gait.name] = (hip, leg_speed_mps(self.body, self.identity, hip, gait))
        return self._gaits[gait.name]

    def walk(self, path: np.ndarray, max_frames: int, gait: Gait = WALK) -> None:
        """Goes along ``path`` from the current position (label: the gait's name)."""
        hip, speed = self.gait_calibration(gait)
        cadence = self.identity.cadence_steps_per_s * gait.cadence_factor
        walker = PathFollower(path, speed, cadence / 2, self.fps)
        walker.heading = self.heading
        self._takeoff_z = None
        self.begin_motion()
        for _ in range(max_frames):
            if walker.done:
                break
            guess = walker.advance(self.root)
            if gait.runs:
                self._run_frame(gait, walker, hip, cadence, guess)
                continue
            joints = gait_joints(walker.phase, walker.envelope, self.identity, hip, gait)
            self.frame(gait.name, joints, root_xy=guess, heading=walker.heading)

    def _run_frame(self, gait: Gait, walker: PathFollower, hip: float, cadence: float, guess):
        """One frame of a running gait: the stance foot held where it landed; in a flight no foot
        is held and the root follows a ballistic arc from its height at toe-off to the height the
        coming touchdown's pose puts it at, or goes higher where that would leave a foot less
        than ``FLIGHT_CLEARANCE_M`` (eased in and out over the flight) above the floor."""
        run = run_frame(walker.phase, walker.envelope, self.identity, hip, gait)
        if run.stance is not None:
            self._takeoff_z = None  # the next flight leaves from this stance's last height
            self.frame(
                gait.name, run.joints, root_xy=guess, heading=walker.heading, contact=run.stance
            )
            return
        gap = np.pi * (1 - 2 * gait.stance_fraction)  # [rad] of phase per flight
        landing = run_frame(
            walker.phase + (1 - run.flight) * gap + 1e-6, walker.envelope, self.identity, hip, gait
        )
        self.body.pose(np.zeros(2), self.heading, landing.joints)
        land_z = float(self.body.data.qpos[2])
        if self._takeoff_z is None:
            self._takeoff_z = float(self.qpos[-1][2]) if self.qpos else land_z
        w = run.flight
        arc = np.sin(np.pi * w) * walker.envelope
        z = (1 - w) * self._takeoff_z + w * land_z + flight_rise_m(gait, cadence) * arc
        self.frame(
            gait.name, run.joints, root_dz=FLIGHT_CLEARANCE_M * arc, root_xy=guess,
            heading=walker.heading, contact=-1, min_root_z=z,
        )  # fmt: skip

    def fall(self, push_mps: np.ndarray, frames: int, room=None) -> None:
        """Falls under MuJoCo physics from the current pose, pushed at ``push_mps`` (3,) [m/s];
        records ``frames`` frames labelled ``fall``. Nothing can follow a fall."""
        qpos = (self.qpos[-1] if self.qpos else self.body.data.qpos).copy()
        qpos[0:2] = self.root
        result = simulate_fall(self.body, qpos, push_mps, frames / self.fps, self.fps, room)
        self.qpos += list(result.qpos)
        self.keypoints += list(result.keypoints)
        self.vertices += list(result.vertices)
        self.labels += ["fall"] * len(result.keypoints)
        self.root = result.keypoints[-1, [8, 11], :2].mean(0)

    def act(
        self,
        name: str,
        params: ActionParams,
        max_frames: int,
        duration_s: float | None = None,
        label: str | None = None,
    ) -> None:
        """Performs an in-place action from ``ACTIONS`` (labelled ``label``, default ``name``),
        at most ``max_frames``."""
        spec = ACTIONS[name]
        seconds = duration_s or spec.duration_s / params.speed
        n = max(2, int(round(seconds * self.fps)))
        base = self.heading
        self.begin_motion()
        for i in range(min(n, max_frames)):
            m = spec.motion(i / (n - 1), params, n / self.fps)
            self.frame(label or name, m.joints, root_dz=m.root_dz, heading=base + m.heading_offset)
