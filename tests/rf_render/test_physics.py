"""The renderer against radar theory: resolution, the radar equation, RCS, wall loss, convergence."""

from dataclasses import replace

import numpy as np
import pytest
import trimesh

from rfworld.rf_render import (
    BodySequence,
    MaterialTable,
    RadarPose,
    RenderConfig,
    Renderer,
    TriangleMesh,
)
from rfworld.rf_render.heatmap import Beamformer
from rfworld.rf_render.if_synthesis import if_from_paths
from rfworld.rf_render.materials import DEFAULT_MATERIALS
from rfworld.rf_render.radar import SPEED_OF_LIGHT_MPS, radar_preset

POSE = RadarPose(np.zeros(3), np.eye(3))  # radar frame = world frame
TABLE = MaterialTable()


def _point_targets(radar, points, amplitudes, range_window="hann", array_window="hann"):
    """Beamformer and range spectrum of ideal point scatterers at ``points`` [P, 3]."""
    points = np.asarray(points, float)[None]
    lengths = np.linalg.norm(points, axis=-1)
    iq = if_from_paths(radar, POSE, points, lengths, np.asarray(amplitudes)[None])
    bf = Beamformer(radar, range_window, array_window)
    return bf, bf.range_spectrum(iq)


def _image(bf, spectrum, view, points):
    return bf.view(spectrum, view, bf.tables_for(np.asarray(points, float), view))[0]


@pytest.mark.parametrize("view", ["horizontal", "vertical"])
@pytest.mark.parametrize("preset", ["rfpose", "ti77"])
def test_point_target_peaks_within_half_a_bin_of_its_range_and_angle(preset, view):
    """Also for ti77's MIMO virtual arrays (3 TX x 4 RX per view)."""
    radar = radar_preset(preset)
    grid = getattr(radar.grids, view)
    axis = 0 if view == "horizontal" else 2
    res_r, res_a = radar.range_resolution_m, radar.angular_resolution_rad(view)
    rng = np.random.default_rng(7)
    for _ in range(3):
        r, angle = rng.uniform(2.0, 6.0), rng.uniform(-0.4, 0.4)
        p = np.zeros(3)
        p[1], p[axis] = r * np.cos(angle), r * np.sin(angle)
        bf, spec = _point_targets(radar, [p], [1e-6])
        # The peak on a fine polar grid around the target.
        rr, aa = np.meshgrid(
            np.linspace(r - res_r, r + res_r, 81), np.linspace(angle - res_a, angle + res_a, 81)
        )
        pts = np.zeros(rr.shape + (3,))
        pts[..., 1], pts[..., axis] = rr * np.cos(aa), rr * np.sin(aa)
        img = _image(bf, spec, view, pts)
        k = np.unravel_index(np.argmax(img), img.shape)
        assert abs(rr[k] - r) <= res_r / 2 and abs(aa[k] - angle) <= res_a / 2
        # So does the Cartesian heatmap's brightest pixel (half a bin plus half a pixel).
        img = bf.view(spec, view)[0]
        i, j = np.unravel_index(np.argmax(img), img.shape)
        depth, cross = grid.depth.centers_m()[i], grid.cross.centers_m()[j]
        half_pixel = np.hypot(grid.depth.step_m, grid.cross.step_m) / 2
        assert abs(np.hypot(depth, cross) - r) <= res_r / 2 + half_pixel
        assert abs(np.arctan2(cross, depth) - angle) <= res_a / 2 + half_pixel / r
        # The beamformer is normalised: a point scatterer's pixel power is its received power.
        assert _image(bf, spec, view, [p])[0] == pytest.approx(1e-12, rel=0.02)


def _resolved(profile) -> bool:
    """Two targets at the first and last quarter of ``profile`` (a cut through both, half a
    separation beyond each) are resolved when the power between the brightest points of the two
    halves dips 0.5 dB or more below the weaker one (a Rayleigh-style criterion)."""
    half = len(profile) // 2
    i = int(np.argmax(profile[:half]))
    j = half + int(np.argmax(profile[half:]))
    valley = profile[i : j + 1].min()
    return bool(valley < min(profile[i], profile[j]) * 10 ** (-0.05))


@pytest.mark.parametrize("factor, resolved", [(1.0, True), (0.5, False)])
def test_range_resolution_is_c_over_2b(factor, resolved):
    """Two equal targets in quadrature, rectangular window: a dip between them at c/2B (Rayleigh),
    one peak at c/4B."""
    radar = radar_preset("rfpose")
    sep = factor * SPEED_OF_LIGHT_MPS / (2 * radar.sampled_bandwidth_hz)
    r0 = 3.0
    bf, spec = _point_targets(
        radar, [[0, r0, 0], [0, r0 + sep, 0]], [1e-6, 1j * 1e-6], "rectangular", "rectangular"
    )
    span = np.linspace(r0 - sep / 2, r0 + 1.5 * sep, 400)  # the two targets and the gap between
    line = np.stack([np.zeros(400), span, np.zeros(400)], 1)
    profile = _image(bf, spec, "horizontal", line)
    assert _resolved(profile) == resolved


@pytest.mark.parametrize("view", ["horizontal", "vertical"])
@pytest.mark.parametrize("factor, resolved", [(1.0, True), (0.5, False)])
def test_angular_resolution_is_wavelength_over_aperture(view, factor, resolved):
    radar = radar_preset("rfpose")
    sep = factor * radar.angular_resolution_rad(view)
    r = 4.0
    axis = 0 if view == "horizontal" else 2

    def at(angle):
        p = np.zeros(np.shape(angle) + (3,))
        p[..., 1] = r * np.cos(angle)
        p[..., axis] = r * np.sin(angle)
        return p

    bf, spec = _point_targets(
        radar, at(np.array([-sep / 2, sep / 2])), [1e-6, 1j * 1e-6], "rectangular", "rectangular"
    )
    profile = _image(bf, spec, view, at(np.linspace(-sep, sep, 400)))
    assert _resolved(profile) == resolved


def _narrow_radar(half_width_deg=6.0, preset="rfpose"):
    """The preset with its rays concentrated on a target near boresight: a narrow field of view
    whose pattern is flat across it (no taper to its edge)."""
    r = radar_preset(preset)
    fov = float(np.radians(half_width_deg))
    return r.replace(fov_azimuth_rad=fov, fov_elevation_rad=fov, pattern_taper_rad=0.0)


def _traced_power(radar, mesh, target_point, rays=160, bounces=1):
    """Received power [W] imaged exactly at ``target_point`` (horizontal view), free space."""
    config = RenderConfig(rays, rays, add_noise=False, bounces=bounces)
    renderer = Renderer(radar, mesh, POSE, config, TABLE, "cpu", seed=2)
    iq = renderer.if_samples(None, num_frames=1)[:, 0]
    bf = renderer.beamformer
    return _image(bf, bf.range_spectrum(iq), "horizontal", [target_point])[0]


def _metal(vertices, faces):
    return TriangleMesh(vertices, faces, np.full(len(faces), TABLE.index("metal"), np.int32))


def _expected_power(radar, sigma, r):
    g = 10 ** (radar.antenna_gain_dbi / 10)
    lam = radar.wavelength_m
    return radar.tx_power_w * g**2 * lam**2 * sigma / ((4 * np.pi) ** 3 * r**4)


def test_sphere_rcs_and_the_r4_law():
    """A metal sphere (a = 0.1 m, ka = 13) returns sigma = pi a^2 within 2 dB, and its power falls
    as R^-4 within 0.5 dB from 1 to 8 m."""
    radar = _narrow_radar()
    a = 0.1
    ratios = []
    for r in (1.0, 2.0, 4.0, 8.0):
        sphere = trimesh.creation.icosphere(subdivisions=5, radius=a)
        mesh = _metal(sphere.vertices + [0.0, r, 0.0], sphere.faces)
        power = _traced_power(radar, mesh, [0.0, r - a, 0.0])
        ratios.append(power / _expected_power(radar, np.pi * a**2, r - a))
    db = 10 * np.log10(ratios)
    assert np.abs(db).max() <= 2.0, db
    assert np.ptp(db) <= 1.0, db  # +-0.5 dB around the R^-4 line


def _body_spheres_power(radar, a, centres, rays, body_rays):
    """Received power [W] at each metal sphere's near point, the spheres one body (free space),
    and the renderer."""
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=a)
    metal = TABLE.index("metal")
    vertices = np.concatenate([sphere.vertices + c for c in centres])
    faces = np.concatenate([sphere.faces + k * len(sphere.vertices) for k in range(len(centres))])
    body = BodySequence(
        vertices[None].astype(np.float32),
        faces.astype(np.int32),
        np.full(len(faces), metal, np.int32),
    )
    behind = _metal(
        np.array([[0.0, -1.0, 0.0], [0.1, -1.0, 0.0], [0.0, -1.0, 0.1]]), np.array([[0, 1, 2]])
    )
    config = RenderConfig(
        rays,
        rays,
        add_noise=False,
        bounces=1,
        body_rays_azimuth=body_rays,
        body_rays_elevation=body_rays,
    )
    renderer = Renderer(radar, behind, POSE, config, TABLE, "cpu", seed=2)
    iq = renderer.if_samples(body, seed=1)[:, 0]
    bf = renderer.beamformer
    near = [np.asarray(c) * (1 - a / np.linalg.norm(c)) for c in centres]
    return _image(bf, bf.range_spectrum(iq), "horizontal", near), renderer, body


def test_body_rays_give_a_body_its_rcs_from_a_coarse_field_of_view_grid():
    """The sphere of the RCS test as a body at 4 m under a 16 x 16 grid over the field of view (14
    rays on the sphere, 20 dB low): with 96 x 96 more rays over the bodies' box it returns pi a^2
    within 1 dB, the paths on the body counted once (twice would be 6 dB high). Two spheres apart
    in azimuth (at 3 and 5 m, so their images do not overlap) get a box each, the rays shared by
    solid angle, and each returns pi a^2 within 1 dB."""
    radar = _narrow_radar()
    a, r = 0.1, 4.0
    expected = _expected_power(radar, np.pi * a**2, r - a)
    coarse = 10 * np.log10(_body_spheres_power(radar, a, [[0.0, r, 0.0]], 16, 0)[0][0] / expected)
    boxed = 10 * np.log10(_body_spheres_power(radar, a, [[0.0, r, 0.0]], 16, 96)[0][0] / expected)
    assert abs(boxed) <= 1.0, (boxed, coarse)
    assert abs(boxed) < abs(coarse), (boxed, coarse)
    turn = np.radians(4.0)
    centres = [
        [-3.0 * np.sin(turn), 3.0 * np.cos(turn), 0.0],
        [5.0 * np.sin(turn), 5.0 * np.cos(turn), 0.0],
    ]
    power, renderer, body = _body_spheres_power(radar, a, centres, 16, 96)
    boxes, grids = renderer._body_boxes(body.vertices, 0)
    assert (grids[0, :, 0] * grids[0, :, 1] > 0).sum() == 2
    assert grids[0, :, 0] @ grids[0, :, 1] <= 96 * 96
    ranges = [np.linalg.norm(c) - a for c in centres]
    db = 10 * np.log10(power / [_expected_power(radar, np.pi * a**2, q) for q in ranges])
    assert np.abs(db).max() <= 1.0, db


def test_flat_plate_rcs():
    """A 0.2 m square metal plate facing the radar at 5 m: sigma = 4 pi A^2 / lambda^2 within 2 dB."""
    radar = _narrow_radar()
    side, r = 0.2, 5.0
    plate = trimesh.creation.box(extents=[side, 0.005, side])
    mesh = _metal(plate.vertices + [0.0, r, 0.0], plate.faces)
    power = _traced_power(radar, mesh, [0.0, r - 0.0025, 0.0])
    sigma = 4 * np.pi * side**4 / radar.wavelength_m**2
    db = 10 * np.log10(power / _expected_power(radar, sigma, r))
    assert abs(db) <= 2.0, db


@pytest.mark.parametrize("preset, thickness", [("rfpose", 0.12), ("ti77", 0.02)])
def test_a_wall_lowers_a_target_by_twice_its_slab_loss(preset, thickness):
    """A drywall slab between the radar and a metal plate lowers the plate's return by the
    material's two-way loss (two faces and the absorption between), within 1 dB (12.5 dB at
    rfpose's band for 12 cm; 21.2 dB at 77 GHz for 2 cm), also through ti77's MIMO arrays."""
    radar = _narrow_radar(preset=preset)
    r = 5.0
    plate = trimesh.creation.box(extents=[0.3, 0.005, 0.3])
    wall = trimesh.creation.box(extents=[3.0, thickness, 3.0])
    plate_v = plate.vertices + [0.0, r, 0.0]
    wall_v = wall.vertices + [0.0, 2.5, 0.0]
    ids = np.concatenate(
        [
            np.full(len(plate.faces), TABLE.index("metal")),
            np.full(len(wall.faces), TABLE.index("drywall")),
        ]
    ).astype(np.int32)
    both = TriangleMesh(
        np.concatenate([plate_v, wall_v]),
        np.concatenate([plate.faces, wall.faces + len(plate_v)]),
        ids,
    )
    alone = _metal(plate_v, plate.faces)
    target = [0.0, r - 0.0025, 0.0]
    # Paths through the wall need the transmission choice: two vertices.
    with_wall = _traced_power(radar, both, target, bounces=2)
    without = _traced_power(radar, alone, target, bounces=2)
    measured = 10 * np.log10(without / with_wall)
    expected = 2 * TABLE.materials[TABLE.index("drywall")].at(
        radar.center_frequency_hz
    ).slab_loss_db(thickness)
    assert abs(measured - expected) <= 1.0, (measured, expected)


def test_a_person_behind_a_drywall_wall_is_detected():
    """Through-wall: the radar 0.5 m behind a 10 cm drywall wall, a person-sized skin capsule 3 m
    away in the room beyond (concrete back wall). The background-subtracted heatmap (with minus
    without the person) peaks within 30 cm of the person's front, 10 dB or more above the thermal
    noise floor of a heatmap (the radar's noise through the same range FFT and beamformer)."""
    radar = radar_preset("rfpose")
    wall = trimesh.creation.box(extents=[6.0, 0.10, 3.0])
    back = trimesh.creation.box(extents=[6.0, 0.20, 3.0])
    parts = [
        (wall.vertices + [0.0, 0.55, 0.3], wall.faces, "drywall"),
        (back.vertices + [0.0, 6.5, 0.3], back.faces, "concrete"),
    ]
    verts, faces, ids, offset = [], [], [], 0
    for v, f, name in parts:
        verts.append(v)
        faces.append(f + offset)
        ids.append(np.full(len(f), TABLE.index(name)))
        offset += len(v)
    room = TriangleMesh(
        np.concatenate(verts), np.concatenate(faces), np.concatenate(ids).astype(np.int32)
    )
    person = trimesh.creation.capsule(height=1.3, radius=0.2, count=[24, 24])
    centre = np.array([0.4, 3.0, -0.35])
    body = BodySequence(
        (person.vertices + centre)[None].astype(np.float32),
        person.faces.astype(np.int32),
        np.full(len(person.faces), TABLE.index("skin"), np.int32),
    )
    config = RenderConfig(192, 128, add_noise=False, bounces=2)
    renderer = Renderer(radar, room, POSE, config, TABLE, "cpu", seed=2)
    with_person = renderer.render(body, seed=5).horizontal[0]
    empty = renderer.render(None, num_frames=1, seed=5).horizontal[0]
    grid = radar.grids.horizontal
    diff = np.abs(with_person - empty)
    i, j = np.unravel_index(np.argmax(diff), diff.shape)
    depth, cross = grid.depth.centers_m()[i], grid.cross.centers_m()[j]
    front = np.array([centre[0], centre[1] - 0.2])
    assert np.hypot(cross - front[0], depth - np.hypot(front[1], centre[2])) < 0.3
    rng = np.random.default_rng(0)
    sigma = np.sqrt(radar.noise_power_w / 2)
    shape = (8, len(radar.horizontal_rx_m) + len(radar.vertical_rx_m), radar.num_samples)
    noise = sigma * (rng.standard_normal(shape) + 1j * rng.standard_normal(shape))
    bf = renderer.beamformer
    noise_map = bf.view(bf.range_spectrum(noise.astype(np.complex64)), "horizontal")
    floor = noise_map[:, bf.tables["horizontal"].fov].mean()
    assert 10 * np.log10(diff[i, j] / floor) > 10


def test_doubling_the_rays_changes_the_heatmap_by_less_than_half_a_db():
    """A person-sized skin capsule, a wooden box turned 30 deg, a metal sphere and a concrete wall
    in a +-6 deg ray window, K = 2: 128 x 128 rays (374k rays/sr, the density of 1.4M rays over
    rfpose's full field of view) against twice as many with another jitter. The rms change over
    the pixels within 20 dB of either view's peak stays below 0.5 dB. (A furnished room at the
    full field of view needs more: RESULTS.md, "Ray convergence".)"""
    radar = _narrow_radar()
    parts = [
        (trimesh.creation.box(extents=[4.0, 0.2, 3.0]), [0.0, 6.0, 0.0], 0.0, "concrete"),
        (trimesh.creation.box(extents=[0.5, 0.4, 0.5]), [-0.35, 4.0, -0.1], 30.0, "wood"),
        (trimesh.creation.icosphere(subdivisions=4, radius=0.12), [0.3, 4.5, 0.2], 0.0, "metal"),
    ]
    verts, faces, ids, offset = [], [], [], 0
    for mesh, at, turn_deg, name in parts:
        turn = trimesh.transformations.rotation_matrix(np.radians(turn_deg), [0, 0, 1])[:3, :3]
        verts.append(mesh.vertices @ turn.T + at)
        faces.append(mesh.faces + offset)
        ids.append(np.full(len(mesh.faces), TABLE.index(name)))
        offset += len(mesh.vertices)
    room = TriangleMesh(
        np.concatenate(verts), np.concatenate(faces), np.concatenate(ids).astype(np.int32)
    )
    person = trimesh.creation.capsule(height=1.3, radius=0.2, count=[24, 24])
    body = BodySequence(
        (person.vertices + [0.1, 3.0, -0.2])[None].astype(np.float32),
        person.faces.astype(np.int32),
        np.full(len(person.faces), TABLE.index("skin"), np.int32),
    )

    def render(side):
        config = RenderConfig(side, side, add_noise=False, bounces=2)
        maps = Renderer(radar, room, POSE, config, TABLE, "cpu", seed=side).render(body, seed=1)
        return [10 * np.log10(m[0] + 1e-30) for m in (maps.horizontal, maps.vertical)]

    for a, b in zip(render(128), render(181), strict=True):  # 181^2 / 128^2 = 2.0
        keep = (a > a.max() - 20) | (b > b.max() - 20)
        assert keep.sum() > 20
        assert np.sqrt(np.mean((a - b)[keep] ** 2)) < 0.5


def _empty_room(table: MaterialTable, size=(5.0, 4.0, 2.8)) -> TriangleMesh:
    """A closed shoebox of smooth drywall slabs (floor and ceiling too), inner corner at 0."""
    from rfworld.sim.mesh import box_mesh

    w, d, h = size
    t = 0.1
    slabs = [([w / 2, d / 2, -t / 2], [w + 2 * t, d + 2 * t, t]),
             ([w / 2, d / 2, h + t / 2], [w + 2 * t, d + 2 * t, t]),
             ([w / 2, -t / 2, h / 2], [w + 2 * t, t, h]), ([w / 2, d + t / 2, h / 2], [w + 2 * t, t, h]),
             ([-t / 2, d / 2, h / 2], [t, d, h]), ([w + t / 2, d / 2, h / 2], [t, d, h])]  # fmt: skip
    vertices, faces = [], []
    for centre, extent in slabs:
        v, f = box_mesh(centre, extent)
        faces.append(f + sum(len(x) for x in vertices))
        vertices.append(v)
    faces = np.concatenate(faces)
    drywall = np.full(len(faces), table.index("drywall"), np.int32)
    return TriangleMesh(np.concatenate(vertices), faces, drywall)


def _range_profile_db(radar, mesh, table, position) -> tuple[np.ndarray, np.ndarray]:
    """(range [m] per FFT bin, power summed over the channels [dB] relative to its peak) of one
    single-bounce frame of ``mesh`` from a radar at ``position`` looking along +y."""
    config = RenderConfig(512, 384, add_noise=False, bounces=1)
    renderer = Renderer(radar, mesh, RadarPose(position, np.eye(3)), config, table, "cpu", seed=0)
    bf = renderer.beamformer
    spectrum = bf.range_spectrum(renderer.if_samples(None, num_frames=1)[:, 0])[0]
    power = (np.abs(spectrum) ** 2).sum(0)
    bins = np.arange(bf.n_fft) * radar.sample_rate_hz / (radar.slope_hz_per_s * bf.n_fft)
    return bins * SPEED_OF_LIGHT_MPS / 2, 10 * np.log10(power / power.max())


def test_no_floor_or_ceiling_return_at_the_field_of_views_edge():
    """Rays leave only inside the +-60 deg field of view. With the pattern cut off there, the floor
    and ceiling of an empty room of smooth walls return where the cut meets them, at their
    distance over sin 60 deg (no image-source path lies there): -12 / -15 dB of the back wall.
    With the pattern's raised-cosine taper to the edge (``pattern_taper_rad``, every preset's
    15 deg) both lie more than 30 dB below it (-46 / -39 dB on a 2-core CPU), and the back wall's
    return (the image source on boresight, 3.98 m) stays the strongest."""
    smooth = MaterialTable(tuple(replace(m, roughness_m=0.0) for m in DEFAULT_MATERIALS))
    mesh = _empty_room(smooth)
    radar_height, ceiling = 1.2, 2.8
    tapered = radar_preset("rfpose")
    assert tapered.pattern_taper_rad == pytest.approx(np.radians(15.0))
    half_width = tapered.fov_elevation_rad
    edges = (radar_height / np.sin(half_width), (ceiling - radar_height) / np.sin(half_width))
    position = np.array([2.5, 0.02, radar_height])
    level = {}
    for taper in (0.0, tapered.pattern_taper_rad):
        radar = replace(tapered, pattern_taper_rad=taper)
        ranges, profile = _range_profile_db(radar, mesh, smooth, position)
        near = [profile[np.abs(ranges - r) <= radar.range_resolution_m].max() for r in edges]
        level[taper] = near
        assert abs(ranges[np.argmax(profile)] - 3.98) <= radar.range_resolution_m / 2
    assert min(level[0.0]) > -20.0, level  # the cut's returns, as the check is to catch
    assert max(level[tapered.pattern_taper_rad]) < -30.0, level


@pytest.mark.parametrize("preset", ["lowres", "rfpose", "ti77", "hires"])
def test_a_large_wall_is_within_1_db_of_image_theory_at_the_default_rays_for_every_seed(preset):
    """The back wall of the empty room 3.98 m ahead, one bounce, imaged at its foot: image theory
    gives Pt G^2 lambda^2 |Gamma|^2 (1 - diffuse share) / ((4 pi)^2 (2 d)^2) (Friis to the mirror
    image); the renderer at the preset's default rays matches it within 1 dB for each of four ray
    seeds (lowres +0.4 / +0.4 / +0.5 / -0.6 dB, rfpose 0.0 dB, ti77 -0.6 to +0.3 dB, hires -0.2
    dB on a 2-core CPU). lowres's cells
    are 9 x 13 cm on the wall, over a wavelength: a sample falling back to its jittered point
    there would miss the wall's level by up to 5 dB, seed by seed."""
    from rfworld.rf_render.radar import load_radar

    table = MaterialTable()
    mesh = _empty_room(table)
    spec = load_radar(preset)
    radar = spec.radar
    wall = table.at(radar.center_frequency_hz)[table.index("drywall")]
    d = 4.0 - 0.02
    gain = 10 ** (radar.antenna_gain_dbi / 10)
    theory = (radar.tx_power_w * gain**2 * radar.wavelength_m**2 * wall.reflection_amplitude**2
              * (1 - wall.diffuse_fraction) / ((4 * np.pi) ** 2 * (2 * d) ** 2))  # fmt: skip
    pose = RadarPose(np.array([2.5, 0.02, 1.2]), np.eye(3))
    levels = []
    for seed in range(4):
        config = RenderConfig(*spec.rays, add_noise=False, bounces=1)
        renderer = Renderer(radar, mesh, pose, config, table, "cpu", seed=seed)
        bf = renderer.beamformer
        iq = renderer.if_samples(None, num_frames=1)[:, 0]
        levels.append(
            10 * np.log10(_image(bf, bf.range_spectrum(iq), "horizontal", [[0, d, 0]])[0] / theory)
        )
    assert np.max(np.abs(levels)) <= 1.0, levels
