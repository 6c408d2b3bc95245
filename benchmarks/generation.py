"""Where corpus generation spends its time: each stage of the path alone, in one process, beside the
whole `generate_dataset` run with the same config.

    python benchmarks/generation.py --radar lowres --rooms 2 --subjects 4 --duration 20 \\
        --device cpu --render-workers 2 --out benchmarks/results/generation.json

Stages, timed one sequence after another on the planned sequences (``--profile-sequences``):
``rooms`` (procedural room build), ``timeline`` (motion, contact checks), ``bodies`` (vital signs
and breathing on the mesh), ``transfer`` (pickling an episode, what a simulation process sends
the renderer), ``renderer_setup`` (the first renderer, with Warp's kernel compile or cache load,
and the others), ``render`` (tracing, synthesis, imaging), ``labels`` (keypoints to the radar
frame, boxes, vital labels) and ``write`` (HDF5 compression and atomic write, per storage). Each
is reported in frames/s of one process (``frames_per_s``) with its share of the profiled time.
Then the whole run (``generate_corpus``, ``--workers`` simulation processes, ``--render-workers``)
gives ``end_to_end_frames_per_s``; on CUDA ``nvidia-smi`` is sampled every second while it runs
(``gpu_busy_share``: the share of samples over 0 % utilisation). ``ten_hour_corpus_s`` is 10 h of
frames at the end-to-end rate (``ten_hour_corpus_extrapolated`` says it was not run at that size).
"""

from __future__ import annotations

import argparse
import pickle
import shlex
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from rfworld.datasets.atomic import atomic_write_json
from rfworld.datasets.schema import STORAGES
from rfworld.datasets.sequence import write_sequence
from rfworld.pipeline import (
    CorpusConfig,
    generate_corpus,
    make_room,
    plan_sequences,
    render_episode,
    room_renderer,
)
from rfworld.rf_render import radar_preset
from rfworld.sim import draw_identity
from rfworld.sim.episode import episode_of
from rfworld.sim.timeline import simulate_performers

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the benchmarks' shared modules
from provenance import card, commit  # noqa: E402


class _TimedRenderer:
    """A renderer whose ``render`` calls are timed (everything else passes through)."""

    def __init__(self, renderer):
        self._renderer = renderer
        self.seconds = 0.0

    def render(self, *args, **kwargs):
        t0 = time.perf_counter()
        out = self._renderer.render(*args, **kwargs)
        self.seconds += time.perf_counter() - t0
        return out

    def __getattr__(self, name):
        return getattr(self._renderer, name)


def profile_stages(cfg: CorpusConfig, device: str, sequences: int, scratch: Path) -> dict:
    """Seconds and frames of each stage over the first ``sequences`` planned sequences."""
    plan = plan_sequences(cfg)[:sequences]
    fps = radar_preset(cfg.radar).frame_rate_hz
    seconds = dict.fromkeys(
        ("rooms", "timeline", "bodies", "transfer", "render", "labels"), 0.0
    ) | {f"write_{s}": 0.0 for s in STORAGES}
    setup = []
    rooms, renderers = {}, {}
    frames, sizes = 0, {s: 0 for s in STORAGES}
    for item in plan:
        t0 = time.perf_counter()
        if item.room not in rooms:
            rooms[item.room] = make_room(cfg, item.room)
        room = rooms[item.room]
        t1 = time.perf_counter()
        people = [draw_identity(i, cfg.seed) for i in item.subjects]
        performers = simulate_performers(room, people, cfg.duration_s, fps, seed=item.seed)
        t2 = time.perf_counter()
        episode = episode_of(room, performers, item.seed)
        t3 = time.perf_counter()
        episode = pickle.loads(pickle.dumps(episode, protocol=pickle.HIGHEST_PROTOCOL))
        t4 = time.perf_counter()
        if item.room not in renderers:
            renderers[item.room] = _TimedRenderer(room_renderer(cfg, room, device))
            setup.append(time.perf_counter() - t4)
        renderer = renderers[item.room]
        before = renderer.seconds
        t5 = time.perf_counter()
        seq = render_episode(renderer, episode, item.seed, item.sequence_id)
        t6 = time.perf_counter()
        seconds["rooms"] += t1 - t0
        seconds["timeline"] += t2 - t1
        seconds["bodies"] += t3 - t2
        seconds["transfer"] += t4 - t3
        seconds["render"] += renderer.seconds - before
        seconds["labels"] += (t6 - t5) - (renderer.seconds - before)
        for storage in STORAGES:
            path = scratch / f"{item.sequence_id}_{storage}.h5"
            t7 = time.perf_counter()
            write_sequence(path, seq, storage)
            seconds[f"write_{storage}"] += time.perf_counter() - t7
            sizes[storage] += path.stat().st_size
            path.unlink()
        frames += seq.num_frames
    profiled = sum(v for k, v in seconds.items() if k != "write_float16") + sum(setup)
    stages = {
        k: {
            "seconds": round(v, 3),
            "frames_per_s": round(frames / v, 1) if v > 0 else None,
            "share": round(v / profiled, 4),
        }
        for k, v in seconds.items()
    }
    stages["renderer_setup"] = {
        "seconds": round(sum(setup), 3),
        "first_s": round(setup[0], 3),
        "others_s_each": round(sum(setup[1:]) / max(len(setup) - 1, 1), 3),
        "share": round(sum(setup) / profiled, 4),
    }
    return {
        "sequences": len(plan),
        "frames": frames,
        "stages": stages,
        "bytes_per_frame": {s: round(sizes[s] / frames) for s in STORAGES},
        "renderer_only_frames_per_s": round(frames / seconds["render"], 1),
    }


def _gpu_sampler(stop: threading.Event, samples: list) -> None:
    while not stop.wait(1.0):
        try:
            out = subprocess.run(
                ["nvidia-smi", "--query-gpu=utilization.gpu", "--format=csv,noheader,nounits"],
                capture_output=True,
                text=True,
                timeout=5,
            )
            samples.append(max(float(v) for v in out.stdout.split()))
        except (OSError, ValueError, subprocess.SubprocessError):
            return


def end_to_end(cfg, device: str, workers: int, render_workers: int | None, out: Path) -> dict:
    """``generate_corpus`` timed, with the GPU sampled on CUDA."""
    samples: list[float] = []
    stop = threading.Event()
    sampler = threading.Thread(target=_gpu_sampler, args=(stop, samples), daemon=True)
    if device.startswith("cuda"):
        sampler.start()
    t0 = time.perf_counter()
    generate_corpus(
        out, cfg, device=device, progress=False, workers=workers, render_workers=render_workers
    )
    seconds = time.perf_counter() - t0
    stop.set()
    fps = radar_preset(cfg.radar).frame_rate_hz
    frames = len(plan_sequences(cfg)) * int(round(cfg.duration_s * fps))
    rate = frames / seconds
    return {
        "frames": frames,
        "seconds": round(seconds, 2),
        "end_to_end_frames_per_s": round(rate, 1),
        "gpu_busy_share": (
            round(sum(s > 0 for s in samples) / len(samples), 3) if samples else None
        ),
        "gpu_samples": len(samples),
        "ten_hour_corpus_s": round(10 * 3600 * fps / rate, 1),
        "ten_hour_corpus_extrapolated": True,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--radar", default="lowres")
    p.add_argument("--rooms", type=int, default=2)
    p.add_argument("--subjects", type=int, default=4)
    p.add_argument("--duration", type=float, default=20.0, help="sequence length [s]")
    p.add_argument("--storage", default="float32", choices=STORAGES, help="of the whole run")
    p.add_argument("--device", default="cpu")
    p.add_argument("--workers", type=int, default=1, help="simulation processes of the whole run")
    p.add_argument("--render-workers", type=int, default=None)
    p.add_argument("--profile-sequences", type=int, default=4)
    p.add_argument("--out", required=True)
    a = p.parse_args()
    cfg = CorpusConfig(
        rooms=a.rooms,
        subjects=a.subjects,
        duration_s=a.duration,
        radar=a.radar,
        storage=a.storage,
    ).validated()
    scratch = Path(tempfile.mkdtemp(prefix="rfworld_generation_"))
    try:
        result = {
            "radar": a.radar,
            "device": a.device,
            "card": card(a.device),
            "commit": commit(),
            "command": "python " + shlex.join(sys.argv),
            "profile": profile_stages(cfg, a.device, a.profile_sequences, scratch),
            **end_to_end(cfg, a.device, a.workers, a.render_workers, scratch / "corpus"),
        }
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    result["renderer_only_frames_per_s"] = result["profile"]["renderer_only_frames_per_s"]
    atomic_write_json(a.out, result)
    stages = result["profile"]["stages"]
    for name, s in sorted(stages.items(), key=lambda kv: -kv[1]["seconds"]):
        print(f"{name:16s} {s['seconds']:8.2f} s  {100 * s['share']:5.1f} %")
    print(
        f"end to end {result['end_to_end_frames_per_s']} frames/s, renderer alone "
        f"{result['renderer_only_frames_per_s']} frames/s"
    )


if __name__ == "__main__":
    main()
