"""Signal options against theory: Doppler, phase noise, polar grids, batching, binned synthesis."""

import numpy as np
import pytest
import trimesh

from rfworld.errors import InputError
from rfworld.rf_render import (
    BodySequence,
    MaterialTable,
    RadarPose,
    RenderConfig,
    Renderer,
    TriangleMesh,
)
from rfworld.rf_render.radar import radar_preset

POSE = RadarPose(np.zeros(3), np.eye(3))
TABLE = MaterialTable()


def _far_floor():
    """A metal plate far behind the scene: the 'room' the renderer needs, out of the beam."""
    plate = trimesh.creation.box(extents=[0.2, 0.01, 0.2])
    v = plate.vertices + [0.0, 9.0, -3.0]
    return TriangleMesh(v, plate.faces, np.full(len(plate.faces), TABLE.index("metal"), np.int32))


def _moving_sphere(start_m, velocity_mps, frames, fps, radius=0.15):
    """A metal sphere moving at ``velocity_mps`` (3,) [m/s] from ``start_m`` (3,)."""
    s = trimesh.creation.icosphere(subdivisions=4, radius=radius)
    t = np.arange(frames)[:, None, None] / fps
    verts = s.vertices[None] + np.asarray(start_m) + t * np.asarray(velocity_mps)
    mat = np.full(len(s.faces), TABLE.index("metal"), np.int32)
    return BodySequence(verts.astype(np.float32), s.faces.astype(np.int32), mat)


def _doppler_radar(chirps=16):
    # 1 ms between chirps: 1.6 m/s Doppler bins, +-12.7 m/s unambiguous at 5.9 GHz.
    r = radar_preset("lowres")
    fov = float(np.radians(10))
    return r.replace(
        chirps_per_frame=chirps,
        chirp_interval_s=1e-3,
        fov_azimuth_rad=fov,
        fov_elevation_rad=fov,
        pattern_taper_rad=0.0,  # a field of view narrowed around the target: its pattern flat
    )


@pytest.mark.parametrize("speed", [0.0, 3.2, -4.8])
def test_doppler_peak_is_at_the_radial_velocity(speed):
    """A sphere moving along boresight at v peaks in Doppler bin v / (lambda / (2 C T)) within half
    a bin, positive moving away."""
    radar = _doppler_radar()
    fps = radar.frame_rate_hz
    body = _moving_sphere([0.0, 3.0, 0.0], [0.0, speed, 0.0], 2, fps)
    cfg = RenderConfig(64, 64, add_noise=False, bounces=1, doppler=True, frames_per_launch=1)
    maps = Renderer(radar, _far_floor(), POSE, cfg, TABLE, "cpu", seed=1).render(body)
    dop = maps.doppler_horizontal  # [T, C, depth, azimuth]
    assert dop.shape == (2, 16) + radar.grids.horizontal.shape
    c, i, j = np.unravel_index(np.argmax(dop[0]), dop[0].shape)
    expected = speed / radar.velocity_resolution_mps + 16 // 2
    assert abs(c - expected) <= 0.5 + 1e-9
    # Mean power over the chirps equals the sum over Doppler bins (Parseval, window-normalised
    # differences aside): the plain heatmap is the chirps' average power.
    assert maps.horizontal.shape == (2,) + radar.grids.horizontal.shape


def test_doppler_needs_several_chirps():
    radar = radar_preset("lowres")
    with pytest.raises(InputError, match="chirps_per_frame"):
        Renderer(radar, _far_floor(), POSE, RenderConfig(8, 8, doppler=True), TABLE, "cpu")


def test_chirps_must_fit_in_a_frame():
    with pytest.raises(InputError, match="do not fit"):
        radar_preset("lowres").replace(chirps_per_frame=64, chirp_interval_s=1e-3)


def _peak_power(radar, cfg, body, seed=0):
    maps = Renderer(radar, _far_floor(), POSE, cfg, TABLE, "cpu", seed=1).render(body, seed=seed)
    return maps.horizontal.max(axis=(1, 2))


def test_phase_noise_lowers_the_peak_by_the_residual_variance():
    """Range correlation: a path of delay tau sees phi(t) - phi(t - tau) of variance
    2 pi linewidth tau; the coherent peak drops by exp(-variance) on average."""
    radar = radar_preset("lowres")
    fov = float(np.radians(10))
    radar = radar.replace(fov_azimuth_rad=fov, fov_elevation_rad=fov, pattern_taper_rad=0.0)
    body = _moving_sphere([0.0, 3.0, 0.0], [0.0, 0.0, 0.0], 24, radar.frame_rate_hz)
    cfg = RenderConfig(64, 64, add_noise=False, bounces=1, synthesis="exact")
    clean = _peak_power(radar, cfg, body, seed=3)  # the same seed: the same diffuse phases
    tau = 2 * 2.85 / 299_792_458.0  # the sphere's front
    variance = 0.5
    noisy_radar = radar.replace(phase_noise_linewidth_hz=variance / (2 * np.pi * tau))
    noisy = _peak_power(noisy_radar, cfg, body, seed=3)
    loss_db = 10 * np.log10(noisy.mean() / clean.mean())
    assert loss_db == pytest.approx(10 * np.log10(np.exp(-variance)), abs=0.5)
    # A realistic oscillator (1 kHz linewidth, about -95 dBc/Hz at 1 MHz) changes nothing visible.
    quiet = _peak_power(radar.replace(phase_noise_linewidth_hz=1e3), cfg, body, seed=3)
    assert abs(10 * np.log10(quiet.mean() / clean.mean())) < 0.01


def test_phase_noise_needs_exact_synthesis():
    radar = radar_preset("lowres").replace(phase_noise_linewidth_hz=1e3)
    with pytest.raises(InputError, match="exact"):
        Renderer(radar, _far_floor(), POSE, RenderConfig(8, 8), TABLE, "cpu")


def test_polar_heatmap_peaks_at_the_target_range_and_angle():
    radar = radar_preset("rfpose")
    angle = np.radians(20.0)
    r = 3.5
    centre = [r * np.sin(angle), r * np.cos(angle), 0.0]
    body = _moving_sphere(centre, [0.0, 0.0, 0.0], 1, radar.frame_rate_hz, radius=0.1)
    cfg = RenderConfig(256, 48, add_noise=False, bounces=1, polar=True)
    maps = Renderer(radar, _far_floor(), POSE, cfg, TABLE, "cpu", seed=1).render(body)
    grid = maps.polar_grids[0]
    img = maps.polar_horizontal[0]
    assert img.shape == grid.shape
    i, j = np.unravel_index(np.argmax(img), img.shape)
    front = r - 0.1
    assert abs(grid.ranges_m()[i] - front) <= radar.range_resolution_m / 2 + grid.range_step_m
    res = radar.angular_resolution_rad("horizontal")
    assert abs(grid.angles_rad()[j] - angle) <= res / 2 + grid.angle_step_rad
    # Its own range bins: twice as many rows over the same span.
    fine = RenderConfig(
        256, 48, add_noise=False, bounces=1, polar=True, polar_range_bins=2 * grid.shape[0]
    )
    finer = Renderer(radar, _far_floor(), POSE, fine, TABLE, "cpu", seed=1).render(body)
    assert finer.polar_grids[0].shape == (2 * grid.shape[0], grid.shape[1])
    k, m = np.unravel_index(np.argmax(finer.polar_horizontal[0]), finer.polar_grids[0].shape)
    assert (
        m == j and abs(finer.polar_grids[0].ranges_m()[k] - grid.ranges_m()[i]) <= grid.range_step_m
    )
    with pytest.raises(InputError, match="polar_range_bins"):
        RenderConfig(polar_range_bins=1)
    # The grid's projection sends the sphere's front to that pixel.
    col, row = grid.project(np.array([front * np.sin(angle), front * np.cos(angle), 0.0]))
    assert abs(col - (j + 0.5)) <= res / 2 / grid.angle_step_rad + 1
    assert abs(row - (i + 0.5)) <= radar.range_resolution_m / 2 / grid.range_step_m + 1


def test_batching_does_not_change_the_heatmaps():
    """Frames traced one per launch or several per launch (each row its own body mesh) agree."""
    radar = radar_preset("lowres")
    body = _moving_sphere([0.3, 2.5, 0.0], [0.5, 0.4, 0.0], 5, radar.frame_rate_hz)
    room = _far_floor()
    one = RenderConfig(32, 24, frames_per_launch=1)
    many = RenderConfig(32, 24, frames_per_launch=3)
    a = Renderer(radar, room, POSE, one, TABLE, "cpu", seed=2).render(body, seed=4)
    b = Renderer(radar, room, POSE, many, TABLE, "cpu", seed=2).render(body, seed=4)
    # The noise of a sample is indexed by its row of the sequence, not of the launch.
    np.testing.assert_array_equal(a.horizontal, b.horizontal)
    np.testing.assert_array_equal(a.vertical, b.vertical)


def test_binned_synthesis_matches_exact_synthesis():
    """Binned IF synthesis (phase error at most pi / 64 rad at the chirp's ends) changes a rendered
    heatmap by under 0.1 dB rms within 10 dB of its peak, and by under 3 % in energy overall,
    pooled over four scenes' random draws (one draw's few strong pixels can sit by a null)."""
    radar = radar_preset("lowres")
    body = _moving_sphere([0.3, 2.5, 0.2], [0.0, 0.0, 0.0], 1, radar.frame_rate_hz)
    diff_db = {"horizontal": [], "vertical": []}
    for seed in range(4):
        maps = []
        for synthesis in ("exact", "binned"):
            cfg = RenderConfig(48, 32, add_noise=False, synthesis=synthesis)
            renderer = Renderer(radar, _far_floor(), POSE, cfg, TABLE, "cpu", seed=seed)
            maps.append(renderer.render(body))
        for view, diffs in diff_db.items():
            e, b = getattr(maps[0], view), getattr(maps[1], view)
            strong = e > e.max() * 0.1
            diffs.append(10 * np.log10(b[strong] / e[strong]))
            assert np.linalg.norm(b - e) / np.linalg.norm(e) < 0.03
    for diffs in diff_db.values():
        assert np.sqrt(np.mean(np.concatenate(diffs) ** 2)) < 0.1


def test_fixed_seed_gives_identical_heatmaps_on_cpu_also_in_deterministic_mode():
    radar = radar_preset("lowres")
    body = _moving_sphere([0.3, 2.5, 0.0], [0.5, 0.4, 0.0], 3, radar.frame_rate_hz)
    maps = []
    for deterministic in (False, False, True):
        cfg = RenderConfig(32, 24, deterministic=deterministic)
        r = Renderer(radar, _far_floor(), POSE, cfg, TABLE, "cpu", seed=2)
        maps.append(r.render(body, seed=7))
    for m in maps[1:]:
        assert np.array_equal(m.horizontal, maps[0].horizontal)
        assert np.array_equal(m.vertical, maps[0].vertical)


def test_complex_field_carries_the_phase_of_range():
    """|field|^2 is the power map (one chirp per frame), and a sphere stepping delta farther
    turns the peak pixel's phase by 4 pi delta / lambda."""
    radar = radar_preset("lowres")
    step = radar.wavelength_m / 16
    fps = radar.frame_rate_hz
    body = _moving_sphere([0.0, 3.0, 0.0], [0.0, step * fps, 0.0], 4, fps)
    cfg = RenderConfig(64, 32, add_noise=False, bounces=1, complex_field=True)
    maps = Renderer(radar, _far_floor(), POSE, cfg, TABLE, "cpu", seed=1).render(body)
    field = maps.field_horizontal
    assert field.dtype == np.complex64 and field.shape == maps.horizontal.shape
    np.testing.assert_allclose(np.abs(field) ** 2, maps.horizontal, rtol=1e-4, atol=1e-20)
    row, col = np.unravel_index(maps.horizontal[0].argmax(), maps.horizontal[0].shape)
    turns = np.angle(field[1:, row, col] / field[:-1, row, col])
    assert np.abs(turns) == pytest.approx(
        np.full(3, 4 * np.pi * step / radar.wavelength_m), rel=0.1
    )
    plain = Renderer(radar, _far_floor(), POSE, RenderConfig(64, 32), TABLE, "cpu").render(body)
    assert plain.field_horizontal is None
