"""Furniture geometry: each kind as boxes with radio materials, in a local frame.

Local frame: centred on the footprint, on the floor (z = 0), width along x, depth along y; the back
(the side placed against a wall) is -y and the front, where a person sits or gets in, is +y.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfworld.errors import InputError
from rfworld.sim.mesh import box_mesh

Part = tuple[tuple[float, float, float], tuple[float, float, float], str]
"""(centre [m], size [m], material) of one box in the furniture's local frame."""


@dataclass(frozen=True)
class FurnitureKind:
    """A kind of furniture.

    Attributes:
      name: kind name.
      size_range: ((w_min, w_max), (d_min, d_max), (h_min, h_max)) [m].
      against_wall: placed with its back to a wall.
      surface: "seat" or "bed" when people use its top surface, else None.
    """

    name: str
    size_range: tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
    against_wall: bool
    surface: str | None = None


KINDS: dict[str, FurnitureKind] = {
    k.name: k
    for k in (
        FurnitureKind("table", ((1.0, 1.6), (0.7, 0.9), (0.72, 0.76)), False),
        FurnitureKind("coffee_table", ((0.8, 1.2), (0.5, 0.7), (0.4, 0.48)), False),
        FurnitureKind("chair", ((0.42, 0.5), (0.42, 0.5), (0.85, 0.95)), False, "seat"),
        FurnitureKind("sofa", ((1.6, 2.2), (0.85, 0.95), (0.8, 0.9)), True, "seat"),
        FurnitureKind("bed", ((1.4, 1.8), (1.95, 2.1), (0.5, 0.55)), True, "bed"),
        FurnitureKind("desk", ((1.2, 1.6), (0.6, 0.75), (0.72, 0.76)), True),
        FurnitureKind("shelf", ((0.8, 1.2), (0.3, 0.4), (1.6, 2.0)), True),
        FurnitureKind("cabinet", ((0.8, 1.2), (0.45, 0.6), (0.8, 1.1)), True),
        FurnitureKind("wardrobe", ((1.0, 1.6), (0.55, 0.65), (1.9, 2.1)), True),
        FurnitureKind("tv", ((1.2, 1.6), (0.4, 0.5), (1.1, 1.25)), True),
        FurnitureKind("fridge", ((0.6, 0.7), (0.6, 0.7), (1.7, 1.9)), True),
        FurnitureKind("counter", ((1.6, 2.4), (0.6, 0.65), (0.88, 0.92)), True),
        FurnitureKind("oven", ((0.6, 0.6), (0.6, 0.6), (0.85, 0.9)), True),
        FurnitureKind("nightstand", ((0.4, 0.5), (0.35, 0.45), (0.5, 0.6)), True),
    )
}
"""Every furniture kind by name."""

SEAT_HEIGHT_M = {"chair": 0.46, "sofa": 0.43}
"""Seat surface height [m] above the floor."""


def _legs(w: float, d: float, h: float, leg: float, material: str) -> list[Part]:
    out = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            out.append(
                ((sx * (w / 2 - leg / 2), sy * (d / 2 - leg / 2), h / 2), (leg, leg, h), material)
            )
    return out


def furniture_parts(kind: str, size: tuple[float, float, float]) -> list[Part]:
    """The boxes of one piece of furniture of ``kind`` and ``size`` (w, d, h) [m], local frame.

    Raises:
      InputError: unknown kind.
    """
    if kind not in KINDS:
        raise InputError(f"unknown furniture kind {kind!r}; known: {', '.join(KINDS)}")
    w, d, h = size
    if kind in ("table", "coffee_table", "desk"):
        top = 0.04
        return [((0, 0, h - top / 2), (w, d, top), "wood"), *_legs(w, d, h - top, 0.05, "wood")]
    if kind == "chair":
        seat = SEAT_HEIGHT_M["chair"]
        return [
            ((0, 0, seat - 0.025), (w, d, 0.05), "wood"),
            ((0, -d / 2 + 0.025, (seat + h) / 2), (w, 0.05, h - seat), "wood"),
            *_legs(w, d, seat - 0.05, 0.035, "metal"),
        ]
    if kind == "sofa":
        seat = SEAT_HEIGHT_M["sofa"]
        return [
            ((0, 0.1, seat / 2), (w - 0.36, d - 0.2, seat), "fabric"),
            ((0, -d / 2 + 0.1, h / 2), (w, 0.2, h), "fabric"),
            ((-w / 2 + 0.09, 0.1, 0.3), (0.18, d - 0.2, 0.6), "fabric"),
            ((w / 2 - 0.09, 0.1, 0.3), (0.18, d - 0.2, 0.6), "fabric"),
        ]
    if kind == "bed":
        frame = 0.3
        return [
            ((0, 0, frame / 2), (w, d, frame), "wood"),
            ((0, 0.02, (frame + h) / 2), (w - 0.04, d - 0.08, h - frame), "fabric"),
            ((0, -d / 2 + 0.03, 0.5), (w, 0.06, 1.0), "wood"),
        ]
    if kind == "tv":
        stand = 0.5
        return [
            ((0, 0, stand / 2), (w, d, stand), "wood"),
            (
                (0, -d / 2 + 0.12, (stand + h) / 2 + 0.02),
                (w * 0.9, 0.06, h - stand - 0.04),
                "glass",
            ),
        ]
    if kind in ("fridge", "oven"):
        return [((0, 0, h / 2), (w, d, h), "metal")]
    if kind == "counter":
        return [
            ((0, 0, (h - 0.04) / 2), (w, d, h - 0.04), "wood"),
            ((0, 0, h - 0.02), (w, d, 0.04), "concrete"),
        ]
    return [((0, 0, h / 2), (w, d, h), "wood")]  # shelf, cabinet, wardrobe, nightstand


def place_parts(
    kind: str, size: tuple[float, float, float], center_xy: tuple[float, float], yaw: float
) -> list[tuple[np.ndarray, np.ndarray, str]]:
    """World-frame (vertices, faces, material) boxes of a placed piece of furniture."""
    c, s = np.cos(yaw), np.sin(yaw)
    out = []
    for (x, y, z), part_size, material in furniture_parts(kind, size):
        center = np.array([center_xy[0] + c * x - s * y, center_xy[1] + s * x + c * y, z])
        out.append((*box_mesh(center, np.array(part_size), yaw), material))
    return out
