"""Heatmap images without extra dependencies: a colour map, line drawing and a PNG encoder."""

from __future__ import annotations

import struct
import zlib

import numpy as np

_STOPS = np.array(
    [
        [0.0, 0, 0, 4],
        [0.25, 87, 16, 110],
        [0.5, 188, 55, 84],
        [0.75, 249, 142, 9],
        [1.0, 252, 255, 164],
    ]
)
"""An inferno-like ramp: (position, r, g, b)."""


def db_and_peak(power_w: np.ndarray, mask: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """(power [dB re 1 W], its peak [dB] inside ``mask``, or over all pixels without one)."""
    db = 10 * np.log10(np.maximum(power_w, 1e-30))
    return db, db[mask].max() if mask is not None and mask.any() else db.max()


def colorize_db(
    power_w: np.ndarray, mask: np.ndarray | None = None, dynamic_range_db: float = 40.0
) -> np.ndarray:
    """[H, W] power [W] -> [H, W, 3] uint8, log scale over ``dynamic_range_db`` below the peak."""
    db, top = db_and_peak(power_w, mask)
    x = np.clip((db - (top - dynamic_range_db)) / dynamic_range_db, 0.0, 1.0)
    rgb = np.stack([np.interp(x, _STOPS[:, 0], _STOPS[:, c]) for c in (1, 2, 3)], -1)
    if mask is not None:
        rgb[~mask] = (40, 40, 40)
    return rgb.astype(np.uint8)


def upscale(image: np.ndarray, factor: int) -> np.ndarray:
    """Nearest-neighbour upscaling of [H, W, 3]."""
    return np.repeat(np.repeat(image, factor, axis=0), factor, axis=1)


def draw_line(image: np.ndarray, p0, p1, color, width: int = 1) -> None:
    """Draws a segment between (x, y) pixel points in place."""
    n = int(max(abs(p1[0] - p0[0]), abs(p1[1] - p0[1]))) + 1
    xs = np.linspace(p0[0], p1[0], n)
    ys = np.linspace(p0[1], p1[1], n)
    h, w = image.shape[:2]
    r = width // 2
    for dx in range(-r, r + 1):
        for dy in range(-r, r + 1):
            xi = np.round(xs + dx).astype(int)
            yi = np.round(ys + dy).astype(int)
            ok = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
            image[yi[ok], xi[ok]] = color


def encode_png(image: np.ndarray) -> bytes:
    """[H, W, 3] uint8 -> PNG bytes (8-bit RGB, no filtering)."""
    h, w, _ = image.shape
    raw = b"".join(b"\x00" + image[y].tobytes() for y in range(h))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))

    header = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", header)
        + chunk(b"IDAT", zlib.compress(raw, 6))
        + chunk(b"IEND", b"")
    )
