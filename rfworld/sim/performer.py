"""A person performing over time: poses frame by frame with the contact foot planted, and records
keypoints, surface and per-frame action labels."""

from __future__ import annotations

import numpy as np

from rfworld.sim.fall import simulate_fall
from rfworld.sim.humanoid import Humanoid
from rfworld.sim.identity import Identity
from rfworld.sim.motions import ACTIONS, ActionParams
from rfworld.sim.walk import (
    WALK,
    Gait,
    PathFollower,
    gait_joints,
    hip_amplitude_for_speed,
    leg_speed_mps,
)


class Performer:
    """Poses one identity frame by frame.

    The foot that touched the floor in the previous frame does not slide: each pose is translated
    so that it stays put (``lock_feet=False`` lets a scripted root move freely instead).

    Args:
      identity: who.
      fps: frame rate [1/s].
      root_xy: (2,) start position [m].
      heading: start facing direction [rad].
    """

    def __init__(self, identity: Identity, fps: float, root_xy: np.ndarray, heading: float):
        self.identity = identity
        self.fps = float(fps)
        self.body = Humanoid(identity.stature_m, shape=identity.shape)
        self._gaits: dict[str, tuple[float, float]] = {}
        self.root = np.asarray(root_xy, dtype=float).copy()
        self.heading = float(heading)
        self._planted: tuple[int, np.ndarray] | None = None
        self.qpos: list[np.ndarray] = []
        self.keypoints: list[np.ndarray] = []
        self.vertices: list[np.ndarray] = []
        self.labels: list[str] = []

    @property
    def num_frames(self) -> int:
        return len(self.labels)

    def mark(self) -> tuple:
        """The current state, for :meth:`rollback`."""
        return (self.num_frames, self.root.copy(), self.heading, self._planted)

    def rollback(self, mark: tuple) -> None:
        """Forgets every frame recorded since ``mark`` and returns to that state."""
        n, root, heading, planted = mark
        for frames in (self.qpos, self.keypoints, self.vertices, self.labels):
            del frames[n:]
        self.root, self.heading, self._planted = root.copy(), heading, planted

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
    ) -> None:
        """Poses and records one frame; the root goes to ``root_xy`` (default: where it is)."""
        guess = self.root if root_xy is None else np.asarray(root_xy, dtype=float)
        if heading is not None:
            self.heading = float(heading)
        posed = self.body.pose(
            guess,
            self.heading,
            {"lowerbackrx": self.identity.posture_lean_rad, **joints},
            root_dz=root_dz,
            pitch=pitch,
            root_z=root_z,
        )
        kp, verts = posed.keypoints.copy(), posed.vertices
        delta = np.zeros(2)
        if lock_feet and self._planted is not None:
            delta = self._planted[1] - self.body.foot_centers_xy(verts)[self._planted[0]]
            kp[:, :2] += delta
            verts[:, :2] += delta
        self.root = guess + delta
        q = self.body.data.qpos.copy()
        q[0:2] = self.root
        self.qpos.append(q)
        contact = int(np.argmin(posed.foot_low_z))
        self._planted = (contact, self.body.foot_centers_xy(verts)[contact].copy())
        self.keypoints.append(kp)
        self.vertices.append(verts)
        self.labels.append(label)

    def gait_calibration(self, gait: Gait) -> tuple[float, float]:
        """(hip amplitude [rad], speed [m/s]) at which this body's stance foot stays still."""
        if gait.name not in self._gaits:
            hip = hip_amplitude_for_speed(self.body, self.identity, gait)
            self._gaits[gait.name] = (hip, leg_speed_mps(self.body, self.identity, hip, gait))
        return self._gaits[gait.name]

    def walk(self, path: np.ndarray, max_frames: int, gait: Gait = WALK) -> None:
        """Goes along ``path`` from the current position (label: the gait's name)."""
        hip, speed = self.gait_calibration(gait)
        cadence = self.identity.cadence_steps_per_s * gait.cadence_factor
        walker = PathFollower(path, speed, cadence / 2, self.fps)
        walker.heading = self.heading
        for _ in range(max_frames):
            if walker.done:
                break
            guess = walker.advance(self.root)
            joints = gait_joints(walker.phase, walker.envelope, self.identity, hip, gait)
            self.frame(gait.name, joints, root_xy=guess, heading=walker.heading)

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
        for i in range(min(n, max_frames)):
            m = spec.motion(i / (n - 1), params, n / self.fps)
            self.frame(label or name, m.joints, root_dz=m.root_dz, heading=base + m.heading_offset)
