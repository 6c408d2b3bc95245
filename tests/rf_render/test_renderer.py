"""The renderer against geometry: a person shows up where they are."""

import numpy as np
import pytest

from rfworld.rf_render import MaterialTable, RadarPose, RenderConfig, Renderer, TriangleMesh
from rfworld.rf_render.radar import radar_preset
from rfworld.rf_render.scene import BodySequence
from rfworld.sim import Humanoid, shoebox_room

RANGE_TOLERANCE_M = 0.30


def _scene():
    room = shoebox_room("test", (5.0, 6.0, 2.7), radar_height_m=1.2)
    table = MaterialTable()
    ids = np.array([table.index(n) for n in room.mesh.material_names], np.int32)
    mesh = TriangleMesh(room.mesh.vertices, room.mesh.faces, ids[room.mesh.material_index])
    return room, mesh, RadarPose(room.radar.position, room.radar.rotation), table


@pytest.mark.parametrize("xy", [(1.6, 3.5), (3.4, 2.5), (2.2, 4.6)])
def test_strongest_difference_is_at_the_person(xy):
    room, mesh, pose, table = _scene()
    radar = radar_preset("lowres")
    renderer = Renderer(radar, mesh, pose, RenderConfig(add_noise=False), table, "cpu", seed=1)
    body = Humanoid(1.75)
    posed = body.pose(np.array(xy), np.pi / 2, {})
    skin = np.full(len(body.faces), table.index("skin"), np.int32)
    with_person = renderer.render(BodySequence(posed.vertices[None], body.faces, skin))
    empty = renderer.render(None, num_frames=1)
    torso = pose.to_radar(posed.keypoints[[2, 5, 8, 11]].mean(0))
    true_range = float(np.linalg.norm(torso))
    true_az = float(np.arctan2(torso[0], np.hypot(torso[1], torso[2])))
    true_el = float(np.arctan2(torso[2], np.hypot(torso[0], torso[1])))
    for view, true_angle in (("horizontal", true_az), ("vertical", true_el)):
        diff = np.abs(getattr(with_person, view)[0] - getattr(empty, view)[0])
        grid = getattr(radar.grids, view)
        i, j = np.unravel_index(np.argmax(diff), diff.shape)
        depth, cross = grid.depth.centers_m()[i], grid.cross.centers_m()[j]
        # Peak pixel back to range and angle: depth is the range in the view's plane.
        peak_range = float(np.hypot(depth, cross))
        peak_angle = float(np.arctan2(cross, depth))
        assert abs(peak_range - true_range) <= RANGE_TOLERANCE_M, view
        assert abs(peak_angle - true_angle) <= radar.angular_resolution_rad(view), view


def test_rendering_is_deterministic_and_static_scene_is_static():
    _, mesh, pose, table = _scene()
    radar = radar_preset("lowres")
    cfg = RenderConfig(rays_azimuth=32, rays_elevation=24)
    a = Renderer(radar, mesh, pose, cfg, table, "cpu", seed=3).render(None, num_frames=2, seed=5)
    b = Renderer(radar, mesh, pose, cfg, table, "cpu", seed=3).render(None, num_frames=2, seed=5)
    np.testing.assert_array_equal(a.horizontal, b.horizontal)
    quiet = RenderConfig(rays_azimuth=32, rays_elevation=24, add_noise=False)
    c = Renderer(radar, mesh, pose, quiet, table, "cpu", seed=3).render(None, num_frames=2)
    np.testing.assert_array_equal(c.vertical[0], c.vertical[1])
    assert (a.horizontal[:, ~a.fov_horizontal] == 0).all()
    assert np.isfinite(a.horizontal).all() and (a.horizontal >= 0).all()


def test_cpu_and_gpu_style_if_kernels_agree():
    """The per-antenna (CPU) and per-sample (CUDA) IF kernels compute the same sum."""
    import warp as wp

    from rfworld.rf_render.tracer import synthesize_if, synthesize_if_by_antenna

    rng = np.random.default_rng(4)
    frames, rays, antennas, samples = 2, 300, 5, 64
    pts = rng.uniform([-3, 1, -1], [3, 7, 1.5], (frames, rays, 3)).astype(np.float32)
    amp = rng.normal(size=(frames, rays, 2)).astype(np.float32)
    amp[:, ::7] = 0.0  # misses
    rx = rng.uniform(-0.1, 0.1, (antennas, 3)).astype(np.float32)
    radar = radar_preset("lowres")
    args = dict(
        rx=wp.array(rx, dtype=wp.vec3),
        start_frequency=radar.start_frequency_hz,
        slope=radar.slope_hz_per_s,
        sample_period=1.0 / radar.sample_rate_hz,
    )
    # Paths from a transmitter at the origin: the length to the last vertex is its distance.
    length = np.linalg.norm(pts, axis=-1).astype(np.float32)
    hp, hl = wp.array(pts, dtype=wp.vec3), wp.array(length, dtype=float)
    ha = wp.array(amp, dtype=wp.vec2)
    a = wp.zeros((frames, antennas, samples), dtype=wp.vec2)
    b = wp.zeros((frames, antennas, samples), dtype=wp.vec2)
    wp.launch(
        synthesize_if,
        dim=(frames, antennas, samples),
        inputs=[hp, hl, ha, rays, *args.values()],
        outputs=[a],
        device="cpu",
    )
    wp.launch(
        synthesize_if_by_antenna,
        dim=(frames, antennas),
        inputs=[hp, hl, ha, rays, samples, *args.values()],
        outputs=[b],
        device="cpu",
    )
    a, b = a.numpy(), b.numpy()
    assert np.linalg.norm(a - b) / np.linalg.norm(a) < 1e-4
    # And both against float64 numpy.
    tau = (
        np.linalg.norm(pts, axis=-1)[:, :, None]
        + np.linalg.norm(pts[:, :, None, :] - rx[None, None], axis=-1)
    ) / 299_792_458.0  # [f, r, a]
    t = np.arange(samples) / radar.sample_rate_hz
    phase = (
        2
        * np.pi
        * (
            radar.start_frequency_hz * tau[..., None]
            + radar.slope_hz_per_s * tau[..., None] * (t - tau[..., None] / 2)
        )
    )
    c = amp[..., 0] + 1j * amp[..., 1]
    ref = np.einsum("fr,fran->fan", c, np.exp(1j * phase))
    got = a[..., 0] + 1j * a[..., 1]
    assert np.linalg.norm(got - ref) / np.linalg.norm(ref) < 1e-3
