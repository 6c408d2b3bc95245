"""A contact sheet: one frame of every action class, rendered with MuJoCo's offscreen renderer.

Needs an OpenGL context: set ``MUJOCO_GL=egl`` (works on CPUs through Mesa) or ``osmesa``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import mujoco
import numpy as np

from rfworld.sim.actions import ACTION_CLASSES
from rfworld.sim.identity import draw_identity
from rfworld.sim.motions import PARTNER_DISTANCE_M, ActionParams
from rfworld.sim.performer import Performer
from rfworld.sim.room import Furniture
from rfworld.sim.walk import JOG, WALK

TILE_PX = 240
"""Side [pixel] of one tile."""


@dataclass(frozen=True)
class Shot:
    """What one tile shows: performers (their last frame), a seat if any."""

    action: str
    performers: tuple[Performer, ...]
    seat: Furniture | None = None
    frame: int = -1


def _perform(action: str) -> Shot:
    ident = draw_identity(7, 0)
    p = Performer(ident, 30, np.zeros(2), -np.pi / 2)
    if action in ("walk", "jog"):
        p.walk(np.array([[0.0, 0.0], [0.0, -4.0]]), 40, WALK if action == "walk" else JOG)
    elif action in ("sit_down", "sit", "stand_up"):
        seat = Furniture("chair", (0.0, 0.0), (0.46, 0.46, 0.9), np.pi / 2)
        from rfworld.sim.timeline import sitting_spot

        spot = sitting_spot(p, seat)
        params = ActionParams(sit_flexion=spot.sit_flexion)
        p = Performer(ident, 30, spot.stand_xy, spot.heading)
        p.act("sit_down", params, 10_000)
        if action == "sit_down":
            p.keypoints, p.qpos = p.keypoints[: len(p.qpos) // 2], p.qpos[: len(p.qpos) // 2]
        if action == "stand_up":
            p.act("stand_up", params, 18)
        return Shot(action, (p,), seat)
    elif action in ("lie_down", "lie", "get_up"):
        from rfworld.sim.room_generator import generate_room
        from rfworld.sim.timeline import _lie_on
        from rfworld.sim.walk import walkable_grid

        room = generate_room("sheet", "bedroom", 0)
        bed = next(f for f in room.furniture if f.kind == "bed")
        side = np.array([np.cos(bed.yaw), np.sin(bed.yaw)])
        p = Performer(ident, 30, np.asarray(bed.center_xy) + side * 1.2, 0.0)
        _lie_on(p, walkable_grid(room), room, bed, np.random.default_rng(0), 10_000)
        frames = [i for i, label in enumerate(p.labels) if label == action]
        pick = frames[-8] if action == "lie_down" else frames[len(frames) // 2]
        return Shot(action, (p,), bed, frame=pick)
    elif action == "fall":
        p.act("stand", ActionParams(), 5)
        p.fall(np.array([0.0, -1.2, 0.0]), 24)
    elif action in ("shake_hands", "hand_over"):
        q = Performer(draw_identity(8, 0), 30, np.array([0.0, -PARTNER_DISTANCE_M]), np.pi / 2)
        for who in (p, q):
            who.act(action, ActionParams(), 38)
        return Shot(action, (p, q))
    else:
        from rfworld.sim.motions import ACTIONS

        n = max(2, int(round(ACTIONS[action].duration_s * 30)))
        p.act(
            action,
            ActionParams(side=1),
            {"jump": int(0.55 * n), "punch": int(0.45 * n), "kick": int(0.55 * n)}.get(
                action, n // 2
            ),
        )
    return Shot(action, (p,))


def _scene(shot: Shot) -> tuple[mujoco.MjModel, mujoco.MjData]:
    world = mujoco.MjSpec()
    world.visual.headlight.ambient = [0.45, 0.45, 0.45]
    world.visual.headlight.diffuse = [0.6, 0.6, 0.6]
    world.worldbody.add_light(pos=[2, -2, 4], dir=[-0.4, 0.4, -1], diffuse=[0.8, 0.8, 0.8])
    world.worldbody.add_geom(
        type=mujoco.mjtGeom.mjGEOM_PLANE, size=[5, 5, 0.1], rgba=[0.85, 0.85, 0.8, 1]
    )
    if shot.seat is not None:
        from rfworld.sim.furniture import furniture_parts

        f = shot.seat
        c, s = np.cos(f.yaw), np.sin(f.yaw)
        for (x, y, z), size, _ in furniture_parts(f.kind, f.size):
            world.worldbody.add_geom(
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=np.asarray(size) / 2,
                pos=[f.center_xy[0] + c * x - s * y, f.center_xy[1] + s * x + c * y, z],
                quat=[np.cos(f.yaw / 2), 0, 0, np.sin(f.yaw / 2)],
                rgba=[0.55, 0.4, 0.25, 1],
            )
    for k, p in enumerate(shot.performers):
        frame = world.worldbody.add_frame()
        frame.attach_body(p.body.spec().body("root"), f"p{k}_", "")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # attaching several copies of the same model warns
        model = world.compile()
    data = mujoco.MjData(model)
    for k, p in enumerate(shot.performers):
        q = p.qpos[shot.frame]
        for j in range(p.body.model.njnt):
            name = p.body.model.joint(j).name
            src = p.body.model.jnt_qposadr[j]
            dst = model.jnt_qposadr[model.joint(f"p{k}_{name}").id]
            width = 7 if p.body.model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE else 1
            data.qpos[dst : dst + width] = q[src : src + width]
    mujoco.mj_kinematics(model, data)
    return model, data


def render_contact_sheet(columns: int = 6, actions: tuple[str, ...] = ACTION_CLASSES) -> np.ndarray:
    """[rows * TILE_PX, columns * TILE_PX, 3] uint8: one tile per action (default every class, in
    ``ACTION_CLASSES`` order), left to right and top to bottom."""
    tiles = []
    for action in actions:
        shot = _perform(action)
        model, data = _scene(shot)
        cam = mujoco.MjvCamera()
        centre = np.mean([p.qpos[shot.frame][:3] for p in shot.performers], axis=0)
        cam.lookat[:] = [centre[0], centre[1], 0.8]
        cam.distance, cam.azimuth, cam.elevation = 3.6, 150.0, -12.0
        with mujoco.Renderer(model, TILE_PX, TILE_PX) as renderer:
            renderer.update_scene(data, camera=cam)
            tiles.append(renderer.render().copy())
    rows = -(-len(tiles) // columns)
    sheet = np.full((rows * TILE_PX, columns * TILE_PX, 3), 255, np.uint8)
    for i, tile in enumerate(tiles):
        r, c = divmod(i, columns)
        sheet[r * TILE_PX : (r + 1) * TILE_PX, c * TILE_PX : (c + 1) * TILE_PX] = tile
    return sheet


def label_tiles(sheet: np.ndarray, actions: tuple[str, ...], columns: int) -> np.ndarray:
    """``sheet`` [H, W, 3] uint8 (``render_contact_sheet``) with each tile's action name written
    in its top-left corner (matplotlib's text, on a white box); same shape."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    h, w = sheet.shape[:2]
    fig = Figure(figsize=(w / 100, h / 100), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.imshow(sheet, interpolation="nearest")
    ax.set_axis_off()
    for i, action in enumerate(actions):
        r, c = divmod(i, columns)
        ax.text(c * TILE_PX + 6, r * TILE_PX + 6, action.replace("_", " "), fontsize=10,
                va="top", ha="left", bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})  # fmt: skip
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()
