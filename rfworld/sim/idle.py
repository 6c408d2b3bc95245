"""Idle motion of a still body: postural sway over planted feet, slow weight shifts, head turns and
slow trunk twists, as seeded sums of slow sinusoids.

Quiet standing moves the centre of mass a few millimetres to 1-2 cm at 0.1-1 Hz (sway, mostly
front to back), with slower side-to-side weight shifts; people sitting or lying still move the
head and trunk a little and slowly (below 0.12 Hz, under the breathing band). Sway tilts both legs
about the ankles (hip and ankle angles change together, so the feet stay flat and planted);
sitting and lying keep the legs as the action put them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CHANNELS = {
    # name: (frequency band [Hz], RMS angle [rad])
    "sway_forward": ((0.1, 0.6), 0.006),
    "sway_side": ((0.1, 0.6), 0.004),
    "weight_shift": ((0.02, 0.08), 0.012),
    "head_turn": ((0.02, 0.12), 0.12),
    "head_nod": ((0.02, 0.12), 0.04),
    "trunk_twist": ((0.02, 0.1), 0.02),
}
"""Idle channels: pelvis-over-feet tilts front-back and sideways (about 5 and 4 mm RMS at the
pelvis), side-to-side weight shifts (about 1 cm), head yaw and pitch, trunk twist (about the
spine, which keeps the neck over the hips: the trunk's keypoint distances hold)."""

COMPONENTS = 4
"""Sinusoids per channel."""

STILLNESS = {"stand": (1.0, 1.0), "sit": (0.0, 1.0), "lie": (0.0, 0.5)}
"""(legs, head and trunk) weight of idle motion per action; other actions have none."""

LEG_CHANNELS = ("sway_forward", "sway_side", "weight_shift")
"""Channels that move the legs (standing only)."""


@dataclass(frozen=True)
class IdleMotion:
    """One person's idle motion.

    Attributes:
      frequency_hz: [channels, components] frequencies [Hz] (channel order of ``CHANNELS``).
      phase_rad: [channels, components] phases [rad].
      amplitude_rad: [channels, components] amplitudes [rad] (each channel's RMS as in
        ``CHANNELS``).
    """

    frequency_hz: np.ndarray
    phase_rad: np.ndarray
    amplitude_rad: np.ndarray

    @classmethod
    def draw(cls, rng: np.random.Generator) -> IdleMotion:
        freq, phase, amp = [], [], []
        for (lo, hi), rms in CHANNELS.values():
            freq.append(rng.uniform(lo, hi, COMPONENTS))
            phase.append(rng.uniform(0, 2 * np.pi, COMPONENTS))
            w = rng.uniform(0.3, 1.0, COMPONENTS)
            amp.append(w * rms * np.sqrt(2.0 / np.sum(w * w)))  # sum of a_k^2 / 2 = rms^2
        return cls(np.array(freq), np.array(phase), np.array(amp))

    def angles(self, t_s: float) -> dict[str, float]:
        """Each channel's angle [rad] at time ``t_s`` [s]."""
        values = np.sum(
            self.amplitude_rad * np.sin(2 * np.pi * self.frequency_hz * t_s + self.phase_rad), 1
        )
        return dict(zip(CHANNELS, values.tolist(), strict=True))

    def joints(self, t_s: float, legs: float, upper: float) -> dict[str, float]:
        """Joint offsets [rad] at ``t_s`` [s], the legs' channels weighted ``legs`` and the head
        and trunk ``upper`` [0-1]."""
        a = self.angles(t_s)
        forward = legs * a["sway_forward"]
        side = legs * (a["sway_side"] + a["weight_shift"])
        # Pelvis forward over the feet: hips extend (+femurrx), ankles dorsiflex (-footrx); to
        # the left (+y): the left hip adducts (-lfemurrz), the right abducts (-rfemurrz).
        return {
            "lfemurrx": forward,
            "rfemurrx": forward,
            "lfootrx": -forward,
            "rfootrx": -forward,
            "lfemurrz": -side,
            "rfemurrz": -side,
            "upperneckry": upper * a["head_turn"] / 2,
            "headry": upper * a["head_turn"] / 2,
            "headrx": upper * a["head_nod"],
            "lowerbackry": upper * a["trunk_twist"],
        }
