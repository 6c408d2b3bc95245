"""A still person seen by the radar: the breathing rate comes back from the rendered maps at the
chest, and static-clutter removal leaves the person far above the noise floor."""

import dataclasses

import numpy as np
import pytest

from rfworld.pipeline import render_episode, room_geometry
from rfworld.rf_render import Renderer, radar_preset
from rfworld.rf_render.materials import MaterialTable
from rfworld.rf_render.renderer import RenderConfig
from rfworld.sim import draw_identity, shoebox_room
from rfworld.sim.episode import episode_of
from rfworld.sim.motions import ActionParams
from rfworld.sim.performer import Performer
from rfworld.sim.vitals import VitalProfile

FPS = 10.0
SECONDS = 60.0


@pytest.fixture(scope="module")
def seated():
    """60 s of a person sitting still 3 m in front of a lowres radar, breathing at 15/min, and the
    same room empty."""
    room = shoebox_room("v", (5.0, 6.0, 2.7), radar_height_m=1.2)
    profile = VitalProfile(breathing_rate_bpm=15.0, breath_depth_m=0.008, sigh_rate_per_h=0.0)
    who = dataclasses.replace(draw_identity(1, 0), vitals=profile)
    p = Performer(who, FPS, np.array([2.5, 3.0]), -np.pi / 2, seed=3)
    n = int(SECONDS * FPS)
    p.act("sit", ActionParams(), n, duration_s=SECONDS)
    episode = episode_of(room, [p], seed=5)
    materials = MaterialTable()
    mesh, pose = room_geometry(room, materials)
    radar = dataclasses.replace(radar_preset("lowres"), frame_rate_hz=FPS)
    renderer = Renderer(radar, mesh, pose, RenderConfig(), materials, device="cpu", seed=1)
    person = render_episode(renderer, episode, seed=7)
    gone = dataclasses.replace(episode.people[0], present=np.zeros(n, bool))
    empty = render_episode(renderer, dataclasses.replace(episode, people=(gone,)), seed=7)
    return radar, episode, person, empty


def _chest_pixel(radar, keypoints: np.ndarray, view: str) -> tuple[int, int]:
    # Halfway between the shoulders' midpoint and the pelvis: the sternum's height and range.
    chest = 0.75 * keypoints[:, 0, [2, 5]].mean(1) + 0.25 * keypoints[:, 0, [8, 11]].mean(1)
    col, row = getattr(radar.grids, view).project(chest).mean(0)
    return int(round(row)), int(round(col))


def test_breathing_rate_recovered_from_the_chest_pixel(seated):
    radar, episode, person, _ = seated
    truth = float(episode.people[0].vitals.breathing_rate_bpm.mean())
    for view in ("horizontal", "vertical"):
        maps = getattr(person, view).astype(np.float64)
        row, col = _chest_pixel(radar, person.keypoints, view)
        x = maps[:, row - 1 : row + 2, col - 1 : col + 2].reshape(len(maps), -1)
        x = (x - x.mean(0)) * np.hanning(len(x))[:, None]
        spectrum = (np.abs(np.fft.rfft(x, axis=0)) ** 2).sum(1)
        bpm = np.fft.rfftfreq(len(x), 1 / FPS) * 60
        k = int(np.argmax(np.where((bpm >= 8) & (bpm <= 40), spectrum, 0)))
        a, b, c = np.log(spectrum[k - 1 : k + 2])
        peak = bpm[k] + 0.5 * (a - c) / (a - 2 * b + c) * bpm[1]  # parabolic interpolation
        assert peak == pytest.approx(truth, abs=1.0), view


def test_still_person_survives_static_clutter_removal(seated):
    radar, _, person, empty = seated
    window = int(10 * FPS)
    for view in ("horizontal", "vertical"):
        row, col = _chest_pixel(radar, person.keypoints, view)
        level = {}
        for name, seq in (("person", person), ("empty", empty)):
            maps = getattr(seq, view).astype(np.float64)[:window]
            moving = maps - np.median(maps, axis=0)  # per-pixel median over 10 s
            level[name] = np.sqrt((moving[:, row - 1 : row + 2, col - 1 : col + 2] ** 2).mean())
        assert level["empty"] > 0  # thermal noise is on
        assert 10 * np.log10(level["person"] / level["empty"]) > 20.0, view
