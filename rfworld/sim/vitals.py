"""Breathing and heartbeat: each person's resting vital signs, their course over an episode (faster
after exertion, slower lying down, slow drift, sighs and, lying, apnoea episodes) and the chest-wall
and abdominal displacement they put on the body surface.

Published adult ranges used (resting, awake unless noted):

- breathing rate 12-20 breaths/min (clinical reference range); the chest wall moves 4-12 mm
  peak to peak with each breath, the abdomen comparably (more when lying, when breathing is mostly
  abdominal); inspiration takes about 40 % of a breath (I:E about 1:1.5);
- heart rate 60-100 beats/min (AHA), the precordial chest wall moving 0.2-0.5 mm per beat;
- sighs (a breath of about twice the depth) some 8-15 per hour;
- apnoea: a pause of 10 s or more; rare and, here, only lying down.

Exertion (walking, jogging, jumping) raises both rates and the breath depth and decays over a
minute and a half after; lying down lowers them slightly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rfworld.errors import InputError

BREATHING_RATE_RANGE_BPM = (12.0, 20.0)
"""Resting breathing rates [1/min] identities are drawn from."""

BREATH_DEPTH_RANGE_M = (0.004, 0.012)
"""Resting chest-wall excursion [m] per breath, peak to peak."""

HEART_RATE_RANGE_BPM = (60.0, 100.0)
"""Resting heart rates [1/min] identities are drawn from."""

HEARTBEAT_DEPTH_RANGE_M = (0.0002, 0.0005)
"""Chest-wall excursion [m] per heartbeat."""

SIGH_RATE_RANGE_PER_H = (8.0, 15.0)
"""Sighs per hour."""

APNOEA_PRONE_SHARE = 0.1
"""Share of identities with apnoea episodes while lying."""

APNOEA_RATE_PER_H = 30.0
"""Apnoea episodes per hour of lying for those identities."""

APNOEA_S = (10.0, 25.0)
"""Length range [s] of an apnoea episode."""

RECOVERY_BREATHS = 3
"""Breaths at least between two apnoea episodes."""

INSPIRATION_SHARE = 0.4
"""Share of each breath spent breathing in."""

EXERTION = {"jog": 1.0, "jump": 0.8, "kick": 0.5, "punch": 0.5, "squat": 0.4, "walk": 0.3}
"""Exertion of an action [0-1] (others 0): the level the body's demand tends to while doing it."""

EXERTION_RISE_S = 30.0
"""Time constant [s] of exertion building up."""

EXERTION_DECAY_S = 90.0
"""Time constant [s] of recovery."""

LYING = ("lie", "lie_down", "get_up", "fall")
"""Actions spent (mostly) lying."""

EVENT_NONE, EVENT_SIGH, EVENT_APNOEA = 0, 1, 2
"""Values of the per-frame breathing event label."""


@dataclass(frozen=True)
class VitalProfile:
    """One person's resting vital signs.

    Attributes:
      breathing_rate_bpm: breaths per minute at rest [1/min].
      breath_depth_m: chest-wall excursion per breath at rest, peak to peak [m].
      abdomen_ratio: abdominal over chest-wall excursion [1].
      heart_rate_bpm: beats per minute at rest [1/min].
      heartbeat_depth_m: chest-wall excursion per beat [m].
      sigh_rate_per_h: sighs per hour [1/h].
      apnoea_rate_per_h: apnoea episodes per hour lying [1/h] (0 for most people).
    """

    breathing_rate_bpm: float = 15.0
    breath_depth_m: float = 0.008
    abdomen_ratio: float = 1.0
    heart_rate_bpm: float = 70.0
    heartbeat_depth_m: float = 0.0003
    sigh_rate_per_h: float = 10.0
    apnoea_rate_per_h: float = 0.0


def draw_vital_profile(rng: np.random.Generator) -> VitalProfile:
    """A resting profile from the published ranges (uniform over each)."""
    return VitalProfile(
        breathing_rate_bpm=round(float(rng.uniform(*BREATHING_RATE_RANGE_BPM)), 3),
        breath_depth_m=round(float(rng.uniform(*BREATH_DEPTH_RANGE_M)), 5),
        abdomen_ratio=round(float(rng.uniform(0.7, 1.3)), 3),
        heart_rate_bpm=round(float(rng.uniform(*HEART_RATE_RANGE_BPM)), 3),
        heartbeat_depth_m=round(float(rng.uniform(*HEARTBEAT_DEPTH_RANGE_M)), 6),
        sigh_rate_per_h=round(float(rng.uniform(*SIGH_RATE_RANGE_PER_H)), 2),
        apnoea_rate_per_h=APNOEA_RATE_PER_H if rng.random() < APNOEA_PRONE_SHARE else 0.0,
    )


@dataclass(frozen=True)
class VitalSigns:
    """One person's vital signs, frame by frame.

    Attributes:
      breathing_rate_bpm: [T] float32 breathing rate [1/min] (0 during an apnoea).
      heart_rate_bpm: [T] float32 heart rate [1/min].
      chest_m: [T] float32 outward displacement of the sternum from full exhalation [m]
        (breathing plus heartbeat).
      abdomen_m: [T] float32 outward displacement of the front of the abdomen [m].
      event: [T] int8 ``EVENT_NONE``, ``EVENT_SIGH`` or ``EVENT_APNOEA``.
    """

    breathing_rate_bpm: np.ndarray
    heart_rate_bpm: np.ndarray
    chest_m: np.ndarray
    abdomen_m: np.ndarray
    event: np.ndarray


def breath_wave(phase: np.ndarray) -> np.ndarray:
    """Lung volume over one breath [0-1] at ``phase`` [cycles] (0: end of exhalation): a
    half-cosine rise over ``INSPIRATION_SHARE`` of the cycle and a half-cosine fall over the rest,
    smooth at both joins."""
    u = np.mod(phase, 1.0)
    a = INSPIRATION_SHARE
    return np.where(
        u < a, 0.5 * (1 - np.cos(np.pi * u / a)), 0.5 * (1 + np.cos(np.pi * (u - a) / (1 - a)))
    )


def beat_wave(phase: np.ndarray) -> np.ndarray:
    """Chest-wall pulse of one heartbeat [0-1] at ``phase`` [cycles]: a smooth peak."""
    return ((1 - np.cos(2 * np.pi * np.mod(phase, 1.0))) / 2) ** 4


def _ou(rng: np.random.Generator, n: int, dt: float, sd: float, tau: float) -> np.ndarray:
    """An Ornstein-Uhlenbeck drift [T] of standard deviation ``sd`` and time constant ``tau`` [s],
    started in its stationary distribution."""
    a = np.exp(-dt / tau)
    x = np.empty(n)
    x[0] = rng.normal(0.0, sd)
    kicks = rng.normal(0.0, sd * np.sqrt(1 - a * a), n)
    for t in range(1, n):
        x[t] = a * x[t - 1] + kicks[t]
    return x


def _lag(target: np.ndarray, dt: float, rise_s: float, decay_s: float) -> np.ndarray:
    """First-order response [T] to ``target`` [T], rising with ``rise_s`` and falling with
    ``decay_s`` [s]."""
    out = np.empty(len(target))
    level = 0.0
    up, down = 1 - np.exp(-dt / rise_s), 1 - np.exp(-dt / decay_s)
    for t, goal in enumerate(target):
        level += (up if goal > level else down) * (goal - level)
        out[t] = level
    return out


def simulate_vitals(
    profile: VitalProfile, labels: Sequence[str], fps: float, seed: int
) -> VitalSigns:
    """The vital signs of a person doing ``labels`` (one action name per frame) at ``fps``.

    Raises:
      InputError: no frames or a frame rate that is not positive.
    """
    n = len(labels)
    if n == 0 or fps <= 0:
        raise InputError(f"vital signs need frames and a positive frame rate (got {n}, {fps})")
    dt = 1.0 / fps
    rng = np.random.default_rng([int(seed), 1931])
    exertion = _lag(
        np.array([EXERTION.get(a, 0.0) for a in labels]), dt, EXERTION_RISE_S, EXERTION_DECAY_S
    )
    lying = _lag(np.array([float(a in LYING) for a in labels]), dt, 10.0, 10.0)
    drive_bpm = profile.breathing_rate_bpm * (1 + 1.0 * exertion) * (1 - 0.1 * lying)
    drive_bpm = np.maximum(drive_bpm + _ou(rng, n, dt, 0.8, 20.0), 6.0)
    heart_bpm = profile.heart_rate_bpm * (1 + 0.7 * exertion) - 4.0 * lying
    heart_bpm = np.maximum(heart_bpm + _ou(rng, n, dt, 2.0, 10.0), 40.0)
    depth = profile.breath_depth_m * (1 + 1.0 * exertion)
    chest_share, belly_share = 1 - 0.2 * lying, profile.abdomen_ratio * (1 + 0.3 * lying)

    # Breath by breath: a cycle's phase advances at the drive; a sigh deepens and slows one
    # cycle, an apnoea (lying, the lungs at rest) stops the breathing for its length.
    volume = np.empty(n)
    rate = np.empty(n)
    event = np.zeros(n, np.int8)
    phase, kind, apnoea_left, new_cycle, recovery = rng.random(), EVENT_NONE, 0, False, 0
    for t in range(n):
        if apnoea_left > 0:
            apnoea_left -= 1
            volume[t], rate[t], event[t] = 0.0, 0.0, EVENT_APNOEA
            continue
        cycle_s = 60.0 / drive_bpm[t]
        if new_cycle:
            kind, new_cycle, recovery = EVENT_NONE, False, max(recovery - 1, 0)
            apnoea = rng.random() < profile.apnoea_rate_per_h * cycle_s / 3600
            if labels[t] in LYING and apnoea and recovery == 0:
                apnoea_left = int(round(rng.uniform(*APNOEA_S) * fps)) - 1
                volume[t], rate[t], event[t] = 0.0, 0.0, EVENT_APNOEA
                phase, new_cycle, recovery = 0.0, True, RECOVERY_BREATHS + 1
                continue
            if rng.random() < profile.sigh_rate_per_h * cycle_s / 3600:
                kind = EVENT_SIGH
        slow = 0.6 if kind == EVENT_SIGH else 1.0
        rate[t] = drive_bpm[t] * slow
        volume[t] = breath_wave(phase) * (2.2 if kind == EVENT_SIGH else 1.0)
        event[t] = kind
        phase += dt / cycle_s * slow
        if phase >= 1.0:
            phase, new_cycle = phase - 1.0, True
    beat_phase = np.cumsum(heart_bpm / 60.0 * dt) + rng.random()
    chest = depth * chest_share * volume + profile.heartbeat_depth_m * beat_wave(beat_phase)
    return VitalSigns(
        breathing_rate_bpm=rate.astype(np.float32),
        heart_rate_bpm=heart_bpm.astype(np.float32),
        chest_m=chest.astype(np.float32),
        abdomen_m=(depth * belly_share * volume).astype(np.float32),
        event=event,
    )
