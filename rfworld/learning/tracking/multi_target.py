"""Multi-target tracking of people: one constant-velocity Kalman filter per person, global
nearest-neighbour association (the Hungarian assignment on Mahalanobis distances, gated), track
birth after M detections in N frames and death after a time without support.

Multipath ghosts: a radar sees a person also through reflections off walls and furniture, later
in range and weaker. A detection that lies along the ray of a confirmed track (within
``ghost_angle_rad`` of its azimuth angle), farther away by ``ghost_range_m`` or more and weaker,
may keep a track it already belongs to but never starts one; and a confirmed track is reported only
while its running detection power is within ``report_within_db`` of the strongest track's (it is
still tracked, so that it absorbs its detections, and reported as soon as it is strong enough). Still people: a track without support keeps its last
position (its velocity decays), so a person who stops stays tracked for ``max_coast_s``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfworld.learning.tracking.detect import Detection
from rfworld.learning.tracking.kalman import KalmanState, MotionModel


@dataclass(frozen=True)
class TrackManagerConfig:
    """Association and track management.

    Attributes:
      gate_chi2: squared Mahalanobis distance beyond which a detection cannot join a track
        (chi-square with 2 degrees of freedom: 13.8 keeps 99.9 % of true detections).
      confirm_hits, confirm_frames: a tentative track is confirmed after ``confirm_hits``
        detections within its first ``confirm_frames`` frames (M of N), else dropped.
      max_coast_s: a confirmed track without a detection for this long [s] ends.
      velocity_half_life_s: a track without detections slows down, its velocity halving over
        this long [s]: a person who stops and leaves no return (lying still) stays where the
        last detection put them, within a few centimetres, instead of drifting on by what their
        last speed carries (0.7 m from 1 m/s at half a second); one hidden behind another keeps
        going only briefly.
      ghost_angle_rad, ghost_range_m: see the module.
      duplicate_m: two confirmed tracks closer than this [m] are one person; the younger ends.
      max_tracks: confirmed tracks kept at most (the strongest by summed detection power).
      report_within_db: see the module.
    """

    gate_chi2: float = 13.8
    confirm_hits: int = 4
    confirm_frames: int = 6
    max_coast_s: float = 8.0
    velocity_half_life_s: float = 0.1
    ghost_angle_rad: float = 0.15
    ghost_range_m: float = 0.4
    duplicate_m: float = 0.4
    max_tracks: int = 3
    report_within_db: float = 15.0

    def validated(self) -> TrackManagerConfig:
        """Raises ValueError for a bad setting."""
        if not (0 < self.confirm_hits <= self.confirm_frames):
            raise ValueError(
                f"track manager: need 0 < confirm_hits <= confirm_frames (got "
                f"{self.confirm_hits}, {self.confirm_frames})"
            )
        if not (self.gate_chi2 > 0 and self.max_coast_s > 0 and self.velocity_half_life_s > 0):
            raise ValueError(f"track manager: bad gate, coast or decay (got {self})")
        if self.max_tracks < 1:
            raise ValueError(f"track manager: max_tracks must be >= 1 (got {self.max_tracks})")
        return self


@dataclass
class Track:
    """One person's track.

    Attributes:
      track_id: unique within a sequence; state: the Kalman estimate on the floor plane.
      born: frame of the first detection; last_hit: frame of the latest; hits: detections so far.
      confirmed: past its M of N test; power: summed detection power (its strength).
      detection: the latest detection joined (its elevation span and extent).
      level: a running mean of its detections' power.
    """

    track_id: int
    state: KalmanState
    born: int
    last_hit: int
    hits: int = 1
    confirmed: bool = False
    power: float = 0.0
    detection: Detection | None = None
    level: float = 0.0


def _angle(xy: np.ndarray) -> float:
    """Azimuth angle [rad] of a floor-plane point seen from the radar (0 on boresight)."""
    return float(np.arctan2(xy[0], xy[1]))


class MultiTargetTracker:
    """Frame-by-frame tracking; ``step`` takes one frame's detections and returns the confirmed
    tracks alive after it."""

    def __init__(self, model: MotionModel, config: TrackManagerConfig | None = None):
        self.model = model.validated()
        self.cfg = (config or TrackManagerConfig()).validated()
        self.tracks: list[Track] = []
        self.frame = -1
        self._next_id = 0

    def _is_ghost(self, det: Detection) -> bool:
        for tr in self.tracks:
            if not tr.confirmed or tr.detection is None:
                continue
            p = tr.state.position_m
            farther = np.hypot(*det.position_m) - np.hypot(*p) >= self.cfg.ghost_range_m
            along = abs(np.angle(np.exp(1j * (_angle(det.position_m) - _angle(p)))))
            if farther and along < self.cfg.ghost_angle_rad and det.power < tr.detection.power:
                return True
        return False

    def _assign(self, tracks: list[Track], dets: list[Detection], free: list[int]) -> list[int]:
        """Joins detections (indices ``free``) to ``tracks`` by the gated Hungarian assignment;
        returns the detection indices left free."""
        from scipy.optimize import linear_sum_assignment  # here: training needs no scipy

        if not tracks or not free:
            return free
        points = np.array([dets[j].position_m for j in free])
        cost = np.array([tr.state.mahalanobis2_many(points, self.model) for tr in tracks])
        big = 1e6
        rows, cols = linear_sum_assignment(np.where(cost <= self.cfg.gate_chi2, cost, big))
        taken = set()
        for i, k in zip(rows, cols, strict=True):
            if cost[i, k] > self.cfg.gate_chi2:
                continue
            det, tr = dets[free[k]], tracks[i]
            tr.state.update(det.position_m, self.model)
            tr.last_hit, tr.hits = self.frame, tr.hits + 1
            tr.power += det.power
            tr.level = 0.9 * tr.level + 0.1 * det.power
            tr.detection = det
            taken.add(free[k])
        return [j for j in free if j not in taken]

    def step(self, detections: list[Detection]) -> list[Track]:
        cfg = self.cfg
        self.frame += 1
        for tr in self.tracks:
            tr.state.predict(self.model)
        ghosts = {j for j, d in enumerate(detections) if self._is_ghost(d)}
        free = list(range(len(detections)))
        free = self._assign([t for t in self.tracks if t.confirmed], detections, free)
        free = self._assign([t for t in self.tracks if not t.confirmed], detections, free)
        for tr in self.tracks:
            if tr.last_hit != self.frame:  # no detection this frame: it slows down
                tr.state.mean[2:] *= 0.5 ** (self.model.dt_s / cfg.velocity_half_life_s)
        for j in free:
            if j in ghosts:
                continue
            det = detections[j]
            self.tracks.append(
                Track(self._next_id, KalmanState.start(det.position_m, self.model), self.frame,
                      self.frame, power=det.power, detection=det, level=det.power)
            )  # fmt: skip
            self._next_id += 1
        coast = max(1, round(cfg.max_coast_s / self.model.dt_s))
        kept = []
        for tr in self.tracks:
            age = self.frame - tr.born + 1
            if not tr.confirmed and tr.hits >= cfg.confirm_hits and age <= cfg.confirm_frames:
                tr.confirmed = True
            if not tr.confirmed and age >= cfg.confirm_frames:
                continue  # failed its M of N
            if tr.confirmed and self.frame - tr.last_hit > coast:
                continue
            kept.append(tr)
        confirmed = sorted((t for t in kept if t.confirmed), key=lambda t: t.born)
        for i, a in enumerate(confirmed):
            for b in confirmed[i + 1 :]:
                d = np.linalg.norm(a.state.position_m - b.state.position_m)
                if d < cfg.duplicate_m and b in kept and a in kept:
                    kept.remove(b)  # the younger of two tracks on one person
        strongest = sorted((t for t in kept if t.confirmed), key=lambda t: -t.power)
        dropped = {id(t) for t in strongest[cfg.max_tracks :]}
        self.tracks = [t for t in kept if id(t) not in dropped]
        shown = [t for t in self.tracks if t.confirmed]
        if not shown:
            return []
        floor = max(t.level for t in shown) * 10 ** (-cfg.report_within_db / 10)
        return [t for t in shown if t.level >= floor]
