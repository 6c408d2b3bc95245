"""The contact sheet renders (MuJoCo offscreen through EGL, in a subprocess so MUJOCO_GL applies)."""

import os
import subprocess
import sys

import pytest

CODE = """
import numpy as np
from rfworld.sim.contact_sheet import TILE_PX, render_contact_sheet
sheet = render_contact_sheet(columns=2, actions=("wave", "shake_hands", "fall"))
assert sheet.shape == (2 * TILE_PX, 2 * TILE_PX, 3), sheet.shape
tiles = [sheet[:TILE_PX, :TILE_PX], sheet[:TILE_PX, TILE_PX:], sheet[TILE_PX:, :TILE_PX]]
assert all(t.std() > 5 for t in tiles), "a tile is empty"
assert (sheet[TILE_PX:, TILE_PX:] == 255).all(), "the unused tile is not blank"
assert not np.array_equal(tiles[0], tiles[1])
from rfworld.sim.contact_sheet import label_tiles
named = label_tiles(sheet, ("wave", "shake_hands", "fall"), 2)
assert named.shape == sheet.shape and named.dtype == np.uint8
corner = (slice(4, 24), slice(4, 60))  # where a tile's name is written
for r, c in ((0, 0), (0, 1), (1, 0)):
    y, x = r * TILE_PX, c * TILE_PX
    got = named[y:y + TILE_PX, x:x + TILE_PX]
    assert (got[corner] != sheet[y:y + TILE_PX, x:x + TILE_PX][corner]).any(), "no name"
    assert np.abs(got[TILE_PX // 2:].astype(int) - sheet[y + TILE_PX // 2:y + TILE_PX, x:x + TILE_PX]).mean() < 1
print("ok")
"""


def test_contact_sheet_renders_one_tile_per_action():
    env = {**os.environ, "MUJOCO_GL": "egl"}
    out = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, env=env)
    if out.returncode and "OpenGL" in out.stderr and "context" in out.stderr:
        pytest.skip("no EGL OpenGL context on this machine")
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr[-2000:]
