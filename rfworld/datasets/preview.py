"""Previews of a corpus sequence: an MCAP file for Foxglove and a summary PNG.

MCAP topics (JSON encoding, Foxglove schemas):

- ``/radar/horizontal``, ``/radar/vertical``: ``foxglove.RawImage`` rgb8, log power, radar at the
  bottom edge, with the projected skeleton drawn on.
- ``/skeleton``: ``foxglove.SceneUpdate``, one LINE_LIST per person in frame ``radar`` with id
  ``person_<identity>``.
- ``/labels``: per frame, the active action of each person and their identity.
- metadata ``rfworld``: the corpus config and the sequence entry.
"""

from __future__ import annotations

import base64
import json
from pathlib import Path

import h5py
import numpy as np
from mcap.writer import Writer

from rfworld.datasets.atomic import atomic_write
from rfworld.datasets.images import colorize_db, db_and_peak, draw_line, upscale
from rfworld.datasets.schema import (
    SKELETON_EDGES,
    VITAL_LABELS,
    GridSpec,
    manifest_grids,
    read_manifest,
)
from rfworld.datasets.sequence import read_power
from rfworld.errors import InputError

_TIME = {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}
_VEC3 = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
RAW_IMAGE_SCHEMA = {
    "title": "foxglove.RawImage",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "frame_id": {"type": "string"},
        "width": {"type": "integer"},
        "height": {"type": "integer"},
        "encoding": {"type": "string"},
        "step": {"type": "integer"},
        "data": {"type": "string", "contentEncoding": "base64"},
    },
}
SCENE_UPDATE_SCHEMA = {
    "title": "foxglove.SceneUpdate",
    "type": "object",
    "properties": {"deletions": {"type": "array"}, "entities": {"type": "array"}},
}
LABELS_SCHEMA = {
    "title": "rfworld.FrameLabels",
    "type": "object",
    "properties": {"frame": {"type": "integer"}, "people": {"type": "array"}},
}
IMAGE_SCALE = 4
"""Upscaling of heatmap images in previews."""


def project_keypoints(view: str, grid: GridSpec, keypoints_m: np.ndarray) -> np.ndarray:
    """Radar-frame points [..., 3] [m] -> (col, row) grid pixels [..., 2] (see rf_render.grid)."""
    x, y, z = keypoints_m[..., 0], keypoints_m[..., 1], keypoints_m[..., 2]
    if view == "horizontal":
        row, col = grid.to_pixel(np.hypot(y, z), x)
    else:
        row, col = grid.to_pixel(np.hypot(x, y), z)
    return np.stack([col, row], -1)


def _view_image(power, mask, grid: GridSpec, view: str, keypoints, present) -> np.ndarray:
    """An RGB image of one view: log power with the skeletons drawn on.

    The horizontal view is seen from above (depth grows upward, azimuth to the right); the vertical
    view from the side (depth grows to the right, elevation upward). The radar is at the bottom or
    left edge.
    """
    rgb = upscale(colorize_db(power, mask), IMAGE_SCALE)  # rows: depth, columns: cross axis
    for p in range(keypoints.shape[0]):
        if not present[p]:
            continue
        uv = project_keypoints(view, grid, keypoints[p]) * IMAGE_SCALE
        for a, b in SKELETON_EDGES:
            draw_line(rgb, uv[a], uv[b], (80, 255, 120))
    if view == "vertical":
        rgb = rgb.transpose(1, 0, 2)  # rows: elevation, columns: depth
    return rgb[::-1].copy()


def _time(frame: int, fps: float) -> dict:
    ns = int(round(frame / fps * 1e9))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _open_sequence(corpus_dir: str | Path, sequence: str) -> tuple[dict, dict, Path]:
    manifest = read_manifest(corpus_dir)
    entries = {e["id"]: e for e in manifest["sequences"]}
    if sequence not in entries:
        some = ", ".join(sorted(entries)[:5])
        raise InputError(f"sequence {sequence!r}: not in this corpus (e.g. {some})", ("sequence",))
    return manifest, entries[sequence], Path(corpus_dir) / entries[sequence]["file"]


def _skeleton_entity(stamp: dict, identity: int, pts: list[dict], fps: float) -> dict:
    """A Foxglove SceneEntity drawing one person's skeleton as line segments ``pts`` [m], radar
    frame, alive for two frames."""
    return {
        "timestamp": stamp,
        "frame_id": "radar",
        "id": f"person_{identity}",
        "lifetime": {"sec": 0, "nsec": int(2e9 / fps)},
        "frame_locked": False,
        "metadata": [],
        "arrows": [],
        "cubes": [],
        "spheres": [],
        "cylinders": [],
        "triangles": [],
        "texts": [],
        "models": [],
        "lines": [
            {
                "type": 2,
                "pose": {
                    "position": {"x": 0, "y": 0, "z": 0},
                    "orientation": {"x": 0, "y": 0, "z": 0, "w": 1},
                },
                "thickness": 0.03,
                "scale_invariant": False,
                "points": pts,
                "color": {"r": 0.3, "g": 1.0, "b": 0.5, "a": 1.0},
                "colors": [],
                "indices": [],
            }
        ],
    }


def write_mcap(corpus_dir: str | Path, sequence: str, out_path: str | Path) -> int:
    """Writes the MCAP preview of one sequence atomically; returns the number of messages."""
    manifest, entry, path = _open_sequence(corpus_dir, sequence)
    grids = manifest_grids(manifest)
    classes = manifest["action_classes"]
    count = 0

    def write(tmp: str) -> None:
        nonlocal count
        with h5py.File(path, "r") as f, open(tmp, "wb") as stream:
            fps = float(f.attrs["fps"])
            kp = f["labels/keypoints"][()]
            present = f["labels/present"][()]
            ids = f["labels/person_ids"][()]
            actions = f["labels/actions"][()]
            vitals = {n: f["labels"][n][()] for n in VITAL_LABELS if n in f["labels"]}
            fov = {v: f[f"radar/fov_{v}"][()] for v in grids}
            w = Writer(stream)
            w.start(profile="", library="rfworld")
            schema = {
                name: w.register_schema(
                    name=s["title"], encoding="jsonschema", data=json.dumps(s).encode()
                )
                for name, s in (
                    ("image", RAW_IMAGE_SCHEMA),
                    ("scene", SCENE_UPDATE_SCHEMA),
                    ("labels", LABELS_SCHEMA),
                )
            }
            chan = {
                "horizontal": w.register_channel("/radar/horizontal", "json", schema["image"]),
                "vertical": w.register_channel("/radar/vertical", "json", schema["image"]),
                "skeleton": w.register_channel("/skeleton", "json", schema["scene"]),
                "labels": w.register_channel("/labels", "json", schema["labels"]),
            }
            w.add_metadata(
                "rfworld", {"config": json.dumps(manifest["config"]), "sequence": json.dumps(entry)}
            )

            def emit(channel: str, frame: int, msg: dict) -> None:
                nonlocal count
                ts = int(round(frame / fps * 1e9))
                w.add_message(
                    chan[channel],
                    log_time=ts,
                    publish_time=ts,
                    data=json.dumps(msg).encode(),
                    sequence=frame,
                )
                count += 1

            for t in range(f["radar/horizontal"].shape[0]):
                stamp = _time(t, fps)
                for v in ("horizontal", "vertical"):
                    img = _view_image(
                        read_power(f[f"radar/{v}"], t), fov[v], grids[v], v, kp[t], present[t]
                    )
                    h, wd, _ = img.shape
                    emit(
                        v,
                        t,
                        {
                            "timestamp": stamp,
                            "frame_id": f"heatmap_{v}",
                            "width": wd,
                            "height": h,
                            "encoding": "rgb8",
                            "step": 3 * wd,
                            "data": base64.b64encode(img.tobytes()).decode(),
                        },
                    )
                entities = []
                for p in range(kp.shape[1]):
                    if not present[t, p]:
                        continue
                    pts = [
                        {"x": float(a), "y": float(b), "z": float(c)}
                        for e in SKELETON_EDGES
                        for a, b, c in (kp[t, p, e[0]], kp[t, p, e[1]])
                    ]
                    entities.append(_skeleton_entity(stamp, int(ids[p]), pts, fps))
                emit("skeleton", t, {"deletions": [], "entities": entities})
                people = []
                for p in range(kp.shape[1]):
                    act = [classes[c] for (q, c, a, b) in actions if q == p and a <= t < b]
                    people.append(
                        {
                            "identity": int(ids[p]),
                            "present": bool(present[t, p]),
                            "action": act[0] if act else None,
                            # breathing and heart rate [1/min], chest displacement, event
                            **{n: v[t, p].item() for n, v in vitals.items()},
                        }
                    )
                emit("labels", t, {"frame": t, "people": people})
            w.finish()

    atomic_write(out_path, write)
    return count


def png_frame(corpus_dir: str | Path, sequence: str, frame: int | None = None) -> int:
    """The frame a summary PNG of ``sequence`` shows: ``frame``, or the middle one.

    Raises:
      InputError: no such corpus or sequence, or ``frame`` outside the sequence.
    """
    return _frame_of(_open_sequence(corpus_dir, sequence)[1], frame)


def _frame_of(entry: dict, frame: int | None) -> int:
    """``frame``, or the middle frame, of the sequence of manifest entry ``entry``."""
    n = int(entry["frames"])
    t = n // 2 if frame is None else frame
    if not 0 <= t < n:
        raise InputError(f"frame {frame}: must be in [0, {n - 1}]", ("frame",))
    return t


DYNAMIC_RANGE_DB = 40.0
"""[dB] below each panel's peak that the summary PNG's colour scale spans."""


def _db_re_peak(power_w: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """[dB] power relative to its peak inside the field of view (``mask``); NaN outside it."""
    db, top = db_and_peak(power_w, mask)
    return np.where(mask, np.maximum(db - top, -DYNAMIC_RANGE_DB), np.nan)


def preview_figure(manifest: dict, f: h5py.File, t: int):
    """A matplotlib ``Figure`` of frame ``t`` of the open sequence file ``f``: rows the horizontal
    view (seen from above: azimuth x [m] across, depth up, the radar at the bottom) and the
    vertical view (seen from the side: depth [m] across, elevation z up, the radar at the left),
    columns the raw map and the map less each pixel's median over the sequence, every panel in
    dB below its peak (grey: outside the field of view), the labelled skeletons drawn on in
    metres, and one colour bar."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    grids = manifest_grids(manifest)
    kp, present = f["labels/keypoints"][t], f["labels/present"][t]
    (d0, d1), (x0, x1) = grids["horizontal"].extent_m
    _, (z0, z1) = grids["vertical"].extent_m
    height = 9.0 * ((d1 - d0) + (z1 - z0)) / (2 * (x1 - x0)) + 0.6  # [in] panels at one scale
    fig = Figure(figsize=(9.0, height), dpi=100, layout="constrained")
    axes = fig.subplots(2, 2, gridspec_kw={"height_ratios": [d1 - d0, z1 - z0]}, squeeze=False)
    cmap = matplotlib.colormaps["magma"].with_extremes(bad="0.25")
    image = None
    for row, v in enumerate(("horizontal", "vertical")):
        maps = read_power(f[f"radar/{v}"])
        fov = f[f"radar/fov_{v}"][()]
        moving = np.abs(maps[t] - np.median(maps, axis=0))
        (r0, r1), (c0, c1) = grids[v].extent_m
        for col, (title, power) in enumerate((("raw", maps[t]), ("median removed", moving))):
            ax = axes[row][col]
            db = _db_re_peak(power, fov)  # [depth, cross]
            if v == "horizontal":  # depth up, x across
                image = ax.imshow(db, origin="lower", extent=(c0, c1, r0, r1), cmap=cmap,
                                  vmin=-DYNAMIC_RANGE_DB, vmax=0.0, interpolation="nearest")  # fmt: skip
                ax.set(xlabel="azimuth x [m]", ylabel="depth [m]")
            else:  # depth across, z up
                image = ax.imshow(db.T, origin="lower", extent=(r0, r1, c0, c1), cmap=cmap,
                                  vmin=-DYNAMIC_RANGE_DB, vmax=0.0, interpolation="nearest")  # fmt: skip
                ax.set(xlabel="depth [m]", ylabel="elevation z [m]")
            for person in np.flatnonzero(present):
                x, y, z = kp[person].T
                u, w = (x, np.hypot(y, z)) if v == "horizontal" else (np.hypot(x, y), z)
                for a, b in SKELETON_EDGES:
                    ax.plot([u[a], u[b]], [w[a], w[b]], color="#50ff78", lw=1.0)
            ax.set_title(f"{v}, {title}", fontsize=9)
            ax.tick_params(labelsize=7)
            ax.xaxis.label.set_size(8)
            ax.yaxis.label.set_size(8)
    bar = fig.colorbar(image, ax=[a for r in axes for a in r], shrink=0.6, pad=0.02)
    bar.set_label(f"power [dB re the panel's peak, {DYNAMIC_RANGE_DB:g} dB shown]", fontsize=8)
    fig.suptitle(f"frame {t}", fontsize=10)
    return fig


def write_png(
    corpus_dir: str | Path, sequence: str, out_path: str | Path, frame: int | None = None
) -> int:
    """Writes a summary PNG of one frame (``preview_figure``). Returns the frame shown."""
    import io

    manifest, entry, path = _open_sequence(corpus_dir, sequence)
    t = _frame_of(entry, frame)
    with h5py.File(path, "r") as f:
        fig = preview_figure(manifest, f, t)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})

    def write(tmp: str) -> None:
        Path(tmp).write_bytes(buf.getvalue())

    atomic_write(out_path, write)
    return t
