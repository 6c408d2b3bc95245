"""The action classes the simulator can play, and labelled segments of them."""

from __future__ import annotations

from dataclasses import dataclass

ACTION_CLASSES: tuple[str, ...] = (
    "stand",
    "walk",
    "jog",
    "turn_around",
    "sit_down",
    "sit",
    "stand_up",
    "lie_down",
    "lie",
    "get_up",
    "wave",
    "drink",
    "phone_call",
    "pick_up",
    "bend",
    "squat",
    "jump",
    "clap",
    "kick",
    "punch",
    "point",
    "stretch",
    "fall",
    "shake_hands",
    "hand_over",
)
"""Action class names; a class id is its index here."""


@dataclass(frozen=True)
class ActionSegment:
    """One person doing one action over frames [start_frame, end_frame)."""

    person: int
    action: str
    start_frame: int
    end_frame: int

    @property
    def class_id(self) -> int:
        return ACTION_CLASSES.index(self.action)


def segments_from_frame_labels(person: int, labels: list[str]) -> list[ActionSegment]:
    """Run-length encodes per-frame action names into segments."""
    segments: list[ActionSegment] = []
    start = 0
    for i in range(1, len(labels) + 1):
        if i == len(labels) or labels[i] != labels[start]:
            segments.append(ActionSegment(person, labels[start], start, i))
            start = i
    return segments
