"""Command-line entry points: thin wrappers that parse flags and call library functions.

Bad input prints one line naming the flag and what is allowed, exits with code 2 and writes nothing.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import os
import re
import signal
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from rfworld.errors import InputError

EXIT_USAGE = 2


class _DefaultsFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Appends a flag's default to its help unless the help states it or there is none to show
    (None, or False for a switch)."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "(default" in text or action.default is None or action.default is False:
            return text
        return super()._get_help_string(action)


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _DefaultsFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        sys.exit(EXIT_USAGE)


def _int_at_least(low: int) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"must be an integer >= {low} (got {text!r})"
            ) from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be an integer >= {low} (got {value})")
        return value

    return parse


def _float_above(low: float, inclusive: bool) -> Callable[[str], float]:
    bound = f">= {low:g}" if inclusive else f"> {low:g}"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number {bound} (got {text!r})") from None
        if not (value >= low if inclusive else value > low):
            raise argparse.ArgumentTypeError(f"must be a number {bound} (got {value})")
        return value

    return parse


_positive_float = _float_above(0.0, inclusive=False)
_nonneg_float = _float_above(0.0, inclusive=True)


FIELD_FLAGS = {"duration_s": "--duration"}
"""Configuration fields whose flag is not ``--`` and the name with dashes."""


def flag_of(field: str) -> str:
    """The command-line flag that sets configuration field ``field``."""
    return FIELD_FLAGS.get(field, "--" + field.replace("_", "-"))


def _one_line(exc: InputError) -> str:
    """The error's message, each configuration field it names (``exc.fields``) written as the
    flag that sets it; raised in a DataLoader worker, torch wraps it with the worker's
    traceback, whose last line is the message."""
    text = str(exc).strip()
    if "Original Traceback" in text:
        text = text.splitlines()[-1].split("InputError: ", 1)[-1]
    for field in getattr(exc, "fields", ()):
        text = re.sub(rf"(?<![\w-]){re.escape(field)}(?!\w)", flag_of(field), text, count=1)
    return text


def _run(
    prog: str,
    body: Callable[[], int | None],
    on_interrupt: str = "rerun the same command to resume",
) -> int:
    """Runs a command's body: an input error is one line and exit code 2, an interrupt one line
    and 130."""
    try:
        return int(body() or 0)
    except InputError as exc:
        sys.stderr.write(f"{prog}: error: {_one_line(exc)}\n")
        return EXIT_USAGE
    except KeyboardInterrupt:
        sys.stderr.write(f"{prog}: interrupted; {on_interrupt}\n")
        return 130


def _device_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--device", default="cpu", help="compute device: cpu, cuda or cuda:N")


def _generate_parser() -> _Parser:
    """The flags of ``generate_dataset``."""
    from rfworld.rf_render.radar import PRESETS

    p = _Parser(
        prog="generate_dataset",
        description="Simulate people in rooms, render radar heatmaps, write a corpus.",
    )
    p.add_argument("--rooms", type=_int_at_least(1), default=2, help="number of rooms [count]")
    p.add_argument(
        "--subjects", type=_int_at_least(1), default=2, help="number of identities [count]"
    )
    p.add_argument(
        "--sequences-per-subject",
        type=_int_at_least(1),
        default=2,
        help="sequences per identity, each in another room (at least 2 with 2+ rooms) [count]",
    )
    p.add_argument(
        "--minutes-per-subject",
        type=_nonneg_float,
        default=0.0,
        help="when > 0: recorded minutes per identity, replacing --sequences-per-subject [min]",
    )
    p.add_argument(
        "--duration", type=_positive_float, default=60.0, help="length of each sequence [s]"
    )
    p.add_argument(
        "--through-wall",
        type=_nonneg_float,
        default=0.0,
        help="share of rooms whose radar is in the adjacent room, behind a wall [0..1]",
    )
    p.add_argument(
        "--max-people",
        type=_int_at_least(1),
        default=3,
        help="most people in one sequence, 1 to 3 [count]",
    )
    p.add_argument(
        "--radar",
        default="lowres",
        help=f"radar preset ({', '.join(PRESETS)}) or radar file FILE.toml (every radar field, "
        "units in the key names; see --print-radar)",
    )
    p.add_argument(
        "--print-radar",
        metavar="NAME",
        default=None,
        help="write the radar file of preset NAME (or of a radar file) to stdout, a starting "
        "point for another board, and exit",
    )
    p.add_argument(
        "--storage",
        choices=("float32", "float16"),
        default="float32",
        help="heatmaps as float32 power, or as float16 log power (half the size, within "
        "0.0625 dB; readers return float32 power)",
    )
    p.add_argument(
        "--complex-field",
        action="store_true",
        help="also store each view's beamformed complex field (radar/field_*, complex64)",
    )
    p.add_argument(
        "--rays-azimuth",
        type=_int_at_least(0),
        default=0,
        help="primary rays across azimuth [count]; 0 = the preset's default",
    )
    p.add_argument(
        "--rays-elevation",
        type=_int_at_least(0),
        default=0,
        help="primary rays across elevation [count]; 0 = the preset's default",
    )
    p.add_argument(
        "--body-rays-azimuth",
        type=_int_at_least(0),
        default=0,
        help="more primary rays over the people in each frame, across azimuth [count]; 0 = none",
    )
    p.add_argument(
        "--body-rays-elevation",
        type=_int_at_least(0),
        default=0,
        help="more primary rays over the people in each frame, across elevation [count]; 0 = none",
    )
    p.add_argument("--seed", type=_int_at_least(0), default=0, help="corpus seed")
    _device_flag(p)
    p.add_argument(
        "--workers",
        type=_int_at_least(0),
        default=0,
        help="simulation processes feeding the renderer [count]; 0 = all cores but one",
    )
    p.add_argument(
        "--render-workers",
        type=_int_at_least(0),
        default=0,
        help="render processes, each rendering and writing whole sequences [count]; 0 = one per "
        "GPU with --device cuda, else none (the main process renders); on the CPU, one per core "
        "is fastest",
    )
    p.add_argument(
        "--executor",
        choices=["local", "ray"],
        default="local",
        help="local processes, or one Ray task per sequence (same bytes)",
    )
    p.add_argument("--address", default=None, help="Ray cluster address (default: start one)")
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue a killed run (re-running the same command does the same)",
    )
    p.add_argument("--out", help="corpus directory (new, empty, or to resume); required")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    return p


def _generate(a: argparse.Namespace) -> None:
    """Writes the corpus the parsed flags ``a`` ask for (or the radar file of --print-radar)."""
    if a.print_radar is not None:
        from rfworld.rf_render.radar import radar_file_text

        print(radar_file_text(a.print_radar), end="")
        return
    from rfworld.pipeline import CorpusConfig, generate_corpus

    cfg = CorpusConfig(
        rooms=a.rooms,
        subjects=a.subjects,
        sequences_per_subject=a.sequences_per_subject,
        minutes_per_subject=a.minutes_per_subject,
        duration_s=a.duration,
        radar=a.radar,
        max_people=a.max_people,
        through_wall=a.through_wall,
        storage=a.storage,
        complex_field=a.complex_field,
        rays_azimuth=a.rays_azimuth,
        rays_elevation=a.rays_elevation,
        body_rays_azimuth=a.body_rays_azimuth,
        body_rays_elevation=a.body_rays_elevation,
        seed=a.seed,
    )
    if cfg.sessions_per_subject > cfg.requested_sessions_per_subject:
        print(
            f"warning: {cfg.sessions_per_subject} sequences per subject, not the "
            f"{cfg.requested_sessions_per_subject} asked for: with 2 or more rooms every identity "
            "is recorded in 2 rooms at least (re-identification crosses rooms)",
            file=sys.stderr,
        )
    from rfworld.pipeline import default_workers

    workers = a.workers or default_workers()
    out = generate_corpus(
        a.out,
        cfg,
        device=a.device,
        progress=not a.no_progress,
        workers=workers,
        resume=a.resume,
        executor=a.executor,
        address=a.address,
        render_workers=a.render_workers or None,
    )
    print(f"corpus written to {out}")
    from rfworld.datasets.schema import read_manifest
    from rfworld.datasets.splits import too_small_splits

    m = read_manifest(out)
    empty = too_small_splits(m["sequences"], cfg.subjects, cfg.rooms, cfg.seed)
    if empty:
        print(
            f"warning: split(s) {', '.join(empty)} empty: {cfg.subjects} subject(s) in "
            f"{cfg.rooms} room(s) are too few for them (more --subjects, --rooms or "
            "--sequences-per-subject fill them); validate_dataset reports them as warnings",
            file=sys.stderr,
        )


def generate_dataset_main(argv: Sequence[str] | None = None) -> int:
    p = _generate_parser()
    a = p.parse_args(argv)
    if a.print_radar is None and not a.out:
        p.error("the following arguments are required: --out")
    return _run(p.prog, lambda: _generate(a))


# Flags of `train` that set TrainConfig fields: (flag type, help). Defaults come from TrainConfig,
# then a --config TOML file, then the flags given.
_TRAIN_FIELDS = {
    "epochs": (_int_at_least(1), "epochs [count]"),
    "batch_size": (_int_at_least(1), "clips per step (per process with torchrun)"),
    "lr": (_positive_float, "Adam learning rate"),
    "weight_decay": (_nonneg_float, "Adam weight decay"),
    "clip_len": (_int_at_least(1), "frames per clip [frames]"),
    "stride": (_int_at_least(0), "frames between clip starts [frames]; 0 = clip length"),
    "clip_jitter": (
        _int_at_least(0),
        "training clips' starts move by up to this many frames either way, anew each epoch "
        "[frames]; 0 = fixed clips",
    ),
    "width": (_int_at_least(1), "channels of the first network stage [count]"),
    "mask_strategy": (str, "random_segments, center_segment, random_frames or none"),
    "mask_segments": (_int_at_least(1), "masked segments per clip [count]"),
    "mask_size": (_int_at_least(1), "frames per masked segment [frames]"),
    "seed": (_int_at_least(0), "training seed"),
    "num_workers": (_int_at_least(0), "DataLoader worker processes [count]"),
    "heatmap_store": (
        str,
        "where training clips' heatmaps come from: files (read by the workers) or device (the "
        "split's maps read once into the device's memory, each batch cut there)",
    ),
    "boxes": (str, "ROI source: tracker (unsupervised, cached next to the corpus) or truth"),
    "box_gate_m": (
        _nonneg_float,
        "pose training: leave out person-frames whose box centre is farther than this from the "
        "pelvis [m]; 0 = keep all",
    ),
    "pose_pool": (_int_at_least(1), "pose head: ROI bins per axis kept after pooling (1 to 6)"),
    "pose_crop": (
        _int_at_least(0),
        "pose head: side of the input heatmap crop it also reads [pixels]; 0 = none",
    ),
    "pose_crop_net": (
        str,
        "pose head: how it reads the crop: conv (two convolutions pooled to 2 x 2) or flat "
        "(every crop value, standardised)",
    ),
    "pose_head": (
        str,
        "pose head: frame (each frame's pooled features), temporal (the clip and box track) or "
        "heatmap (per-view keypoint heatmaps at the input's resolution, soft-argmax)",
    ),
    "roi_window_m": (
        _nonneg_float,
        "the heads' ROIs: 0 = each person's box; or the side of a fixed square window around "
        "it [m] (the body's size stays visible)",
    ),
    "encoder_input": (
        str,
        "what the encoder reads: map (each view's whole map) or window (each person's "
        "--roi-window-m square at the input's resolution, following the box; faster)",
    ),
    "action_head": (
        str,
        "action head over each person's frames: temporal (dilated convolutions, 31 more "
        "frames on each side) or local (a 5-frame convolution)",
    ),
    "task_pool": (
        _int_at_least(1),
        "action and re-ID heads: ROI bins per axis kept (1 = the mean; up to 6)",
    ),
    "room_adversary": (
        _nonneg_float,
        "re-ID: weight of a room discriminator whose gradient reaches the embedding reversed "
        "(the embedding learns to hide the room); 0 = none",
    ),
    "reid_skeleton": (
        _nonneg_float,
        "re-ID: weight of an auxiliary loss regressing each person's 13 bone lengths from the "
        "embedding (RF-ReID's skeleton task); 0 = none",
    ),
    "static_removal": (
        str,
        "the input's static scene: none (kept) or clip (each pixel's median amplitude over the "
        "clip taken off: walls and furniture go, and so does a body holding still)",
    ),
    "augment": (
        str,
        "none, or mirror (each clip mirrored left-right with probability 1/2: maps, boxes and "
        "labels; exact for the radar's symmetric arrays; not with --setting fixed)",
    ),
    "lr_schedule": (str, "constant, or cosine (the rate falls from --lr to 0 over the run)"),
    "temperature": (_positive_float, "contrastive InfoNCE temperature"),
    "queue_size": (_int_at_least(1), "MoCo queue length [keys]"),
    "momentum": (_nonneg_float, "MoCo key EMA / BYOL starting tau"),
    "positive_window": (_int_at_least(1), "frames between a contrastive positive pair [frames]"),
    "cpc_horizon": (_int_at_least(1), "frames CPC predicts ahead [frames] (45 = 1.5 s at 30/s)"),
    "memory_format": (
        str,
        "auto (channels_last on CUDA), contiguous or channels_last (NDHWC; GPU speed)",
    ),
    "cudnn_algorithms": (str, "heuristic or search (cuDNN times each convolution once; GPU speed)"),
}


def _train_config(a: argparse.Namespace):
    """TrainConfig from its defaults, then ``--config`` (TOML, a [train] table or top-level keys),
    then the flags given."""
    import tomllib

    from rfworld.learning.train import TrainConfig

    values = dataclasses.asdict(TrainConfig())
    if a.config:
        try:
            with open(a.config, "rb") as f:
                doc = tomllib.load(f)
        except OSError as exc:
            raise InputError(f"--config {a.config}: cannot read ({exc.strerror})") from None
        except tomllib.TOMLDecodeError as exc:
            raise InputError(f"--config {a.config}: not valid TOML ({exc})") from None
        table = doc.get("train", doc)
        unknown = sorted(set(table) - set(values))
        if unknown:
            raise InputError(
                f"--config {a.config}: unknown keys {unknown}; allowed: {', '.join(sorted(values))}"
            )
        for key, value in table.items():
            if type(value) is not type(values[key]) and not (
                isinstance(values[key], float) and isinstance(value, int)
            ):
                raise InputError(
                    f"--config {a.config}: {key} must be a {type(values[key]).__name__} "
                    f"(got {value!r})"
                )
            values[key] = type(values[key])(value)
    for key in _TRAIN_FIELDS:
        given = getattr(a, key)
        if given is not None:
            values[key] = given
    return TrainConfig(**values)


def _training_split(a: argparse.Namespace, default: str) -> str:
    from rfworld.datasets.splits import LABELED_FRACTIONS, labeled_split_name

    if a.labeled_fraction is not None:
        if a.method is not None:
            raise InputError("--labeled-fraction is for --task; use --pretrain-data with --method")
        if a.labeled_fraction == 1:
            return "train"
        if a.labeled_fraction not in LABELED_FRACTIONS:
            allowed = ", ".join(f"{f:g}" for f in (*LABELED_FRACTIONS, 1))
            raise InputError(f"--labeled-fraction {a.labeled_fraction:g}: choose one of {allowed}")
        return labeled_split_name(a.labeled_fraction)
    if a.pretrain_data is not None:
        if a.method is None:
            raise InputError("--pretrain-data is for --method; use --labeled-fraction with --task")
        return a.pretrain_data
    return default


def train_main(argv: Sequence[str] | None = None) -> int:
    from rfworld.learning.methods import METHODS
    from rfworld.learning.train import TASKS, TrainConfig

    defaults = TrainConfig()
    p = _Parser(prog="train", description="Pretrain with a TGUL method, or train a task.")
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--method", help="pretraining method: " + ", ".join(METHODS))
    what.add_argument("--task", help="downstream task: " + ", ".join(TASKS))
    p.add_argument("--data", required=True, help="corpus directory")
    p.add_argument("--out", required=True, help="run directory (new or empty; or --resume)")
    p.add_argument("--config", default=None, help="TOML file of training settings (flags win)")
    p.add_argument(
        "--init",
        default=None,
        help="pretraining checkpoint for --task, or random (default: random)",
    )
    p.add_argument("--setting", default="fixed", help="for --task: fixed or finetune")
    p.add_argument(
        "--labeled-fraction",
        type=float,
        default=None,
        help="for --task: train on this saved fraction of the training split: 0.01, 0.1, 0.5 or 1",
    )
    p.add_argument(
        "--pretrain-data",
        default=None,
        help="for --method: the split to pretrain on, e.g. train_10pct (default: train)",
    )
    for key, (kind, text) in _TRAIN_FIELDS.items():
        p.add_argument(
            "--" + key.replace("_", "-"),
            type=kind,
            default=None,
            help=f"{text} (default: {getattr(defaults, key)})",
        )
    _device_flag(p)
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    a = p.parse_args(argv)

    def body():
        from rfworld.learning.tasks.pose import train_pose
        from rfworld.learning.train import pretrain

        cfg = _train_config(a)
        cfg = dataclasses.replace(cfg, split=_training_split(a, cfg.split))
        if not Path(a.data).is_dir():
            raise InputError(f"--data {a.data}: no such corpus directory")
        if a.method is not None:
            metrics = pretrain(
                a.method,
                a.data,
                a.out,
                cfg,
                device=a.device,
                resume=a.resume,
                progress=not a.no_progress,
            )
        else:
            if a.task not in TASKS:
                raise InputError(f"--task: unknown {a.task!r}; choose one of: {', '.join(TASKS)}")
            from rfworld.learning.tasks import train_task

            run = train_pose if a.task == "pose" else functools.partial(train_task, a.task)
            init = None if a.init in (None, "random") else a.init
            if init is not None and a.width is not None:
                from rfworld.learning.checkpoint import load_checkpoint

                width = load_checkpoint(init, "init").get("model_config", {}).get("width")
                if width is not None and int(width) != a.width:
                    raise InputError(
                        f"--width {a.width}: the --init checkpoint has width {width}; drop "
                        f"--width or pass --width {width}"
                    )
            metrics = run(
                a.data,
                a.out,
                cfg,
                init=init,
                setting=a.setting,
                device=a.device,
                resume=a.resume,
                progress=not a.no_progress,
            )
        if metrics is not None:  # None on the non-zero ranks of a torchrun
            print(
                f"final loss {metrics['final_loss']:.5f}; checkpoint {a.out}/last.pt, "
                f"metrics {a.out}/metrics.json"
            )

    resume = f"rerun the same command with --resume to continue from {a.out}"

    def interrupted(signum, frame):
        # At once, wherever the signal lands: a KeyboardInterrupt raised inside a finalizer (a
        # loader's worker shutdown) would be ignored. Checkpoints are written atomically, so
        # ending here loses nothing but the epoch in progress.
        sys.stderr.write(f"{p.prog}: interrupted; {resume}\n")
        sys.stderr.flush()
        os._exit(130)

    previous = signal.signal(signal.SIGINT, interrupted)
    try:
        return _run(p.prog, body, resume)
    finally:
        signal.signal(signal.SIGINT, previous)


def report_main(argv: Sequence[str] | None = None) -> int:
    p = _Parser(prog="report", description="Markdown tables (TGUL tables 1 and 2) of evaluations.")
    p.add_argument("runs", help="directory holding evaluation JSONs (evaluate --out)")
    p.add_argument("--out", default=None, help="markdown file (default: RUNS/report.md)")
    a = p.parse_args(argv)

    def body():
        from rfworld.learning.report import build_report

        if not Path(a.runs).is_dir():
            raise InputError(f"{a.runs}: no such directory")
        print(f"wrote {build_report(a.runs, a.out)}")

    return _run(p.prog, body)


def track_main(argv: Sequence[str] | None = None) -> int:
    p = _Parser(
        prog="track",
        description="Compute the unsupervised trajectory ROI of a corpus (cached next to it) and "
        "score it against the ground-truth boxes.",
    )
    p.add_argument("corpus", help="corpus directory")
    p.add_argument("--split", default=None, help="a split name (default: every sequence)")
    p.add_argument("--out", default=None, help="also write the score JSON here")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    a = p.parse_args(argv)

    def body():
        from rfworld.datasets.atomic import atomic_write_json
        from rfworld.learning.tracker import score_corpus

        if a.out is not None and not Path(a.out).resolve().parent.is_dir():
            raise InputError(f"--out {a.out}: directory does not exist")
        result = score_corpus(a.corpus, a.split, progress=not a.no_progress)
        print(json.dumps(result, indent=1))
        if a.out:
            atomic_write_json(a.out, result)

    return _run(p.prog, body)


def evaluate_main(argv: Sequence[str] | None = None) -> int:
    p = _Parser(prog="evaluate", description="Score a task checkpoint on a corpus split.")
    p.add_argument("--task", required=True, help="task: pose, action or reid")
    p.add_argument("--checkpoint", required=True, help="checkpoint from train --task")
    p.add_argument("--data", required=True, help="corpus directory")
    p.add_argument(
        "--split", default="test", help="split name (reid always uses reid_query / reid_gallery)"
    )
    p.add_argument("--out", default=None, help="also write the result JSON here")
    p.add_argument(
        "--num-workers",
        type=_int_at_least(0),
        default=0,
        help="processes reading the split [count] (0: this one)",
    )
    p.add_argument(
        "--flip-test",
        action="store_true",
        help="pose: average each clip's keypoints with those of its mirror image",
    )
    _device_flag(p)
    a = p.parse_args(argv)

    def body():
        from rfworld.datasets.atomic import atomic_write_json
        from rfworld.learning.tasks import evaluate_task
        from rfworld.learning.train import TASKS

        if a.task not in TASKS:
            raise InputError(f"--task: unknown {a.task!r}; choose one of: {', '.join(TASKS)}")
        if a.out is not None and Path(a.out).exists():
            raise InputError(f"--out {a.out}: exists; choose a new file")
        if a.out is not None and not Path(a.out).resolve().parent.is_dir():
            raise InputError(f"--out {a.out}: directory does not exist")
        result = evaluate_task(
            a.task, a.checkpoint, a.data, a.split, device=a.device, num_workers=a.num_workers,
            flip_test=a.flip_test,
        )  # fmt: skip
        if a.out is not None:
            atomic_write_json(a.out, result)
        print(json.dumps(result["metrics"], indent=1))

    return _run(p.prog, body)


def preview_main(argv: Sequence[str] | None = None) -> int:
    p = _Parser(prog="preview", description="Write an MCAP (Foxglove) preview of one sequence.")
    p.add_argument("corpus", help="corpus directory")
    p.add_argument("--sequence", required=True, help="sequence id (see manifest.json)")
    p.add_argument("--out", default=None, help="MCAP file to write")
    p.add_argument("--png", default=None, help="also write a summary PNG of one frame")
    p.add_argument(
        "--frame",
        type=_int_at_least(0),
        default=None,
        help="frame of the PNG [index]; default: the middle frame",
    )
    a = p.parse_args(argv)

    def body():
        from rfworld.datasets.preview import png_frame, write_mcap, write_png

        if a.out is None and a.png is None:
            raise InputError("give --out FILE.mcap and/or --png FILE.png")
        for flag, path in (("--out", a.out), ("--png", a.png)):
            if path is not None and not Path(path).resolve().parent.is_dir():
                raise InputError(f"{flag} {path}: directory does not exist")
        if a.png is not None:
            png_frame(a.corpus, a.sequence, a.frame)  # a bad --frame before anything is written
        if a.out is not None:
            n = write_mcap(a.corpus, a.sequence, a.out)
            print(f"wrote {a.out} ({n} messages)")
        if a.png is not None:
            t = write_png(a.corpus, a.sequence, a.png, a.frame)
            print(f"wrote {a.png} (frame {t})")

    return _run(p.prog, body)


def validate_dataset_main(argv: Sequence[str] | None = None) -> int:
    p = _Parser(prog="validate_dataset", description="Check a corpus; exit 1 on any fault.")
    p.add_argument("corpus", help="corpus directory")
    a = p.parse_args(argv)

    def body():
        from rfworld.datasets.validate import validate_corpus

        report = validate_corpus(a.corpus)
        print("\n".join(report.lines()))
        return 0 if report.ok else 1

    return _run(p.prog, body)


def export_main(argv: Sequence[str] | None = None) -> int:
    p = _Parser(prog="export", description="Write a corpus in the HIBER or MMVR dataset layout.")
    p.add_argument("corpus", help="corpus directory")
    p.add_argument("--format", required=True, choices=["hiber", "mmvr"], help="target layout")
    p.add_argument("--out", required=True, help="output directory (new or empty)")
    p.add_argument(
        "--silhouettes",
        action="store_true",
        help="hiber: also write SILHOUETTE (skeleton silhouettes, 2 MB per person and frame)",
    )
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    a = p.parse_args(argv)

    def body():
        from rfworld.datasets.export import export_corpus

        n = export_corpus(
            a.corpus, a.format, a.out, progress=not a.no_progress, silhouettes=a.silhouettes
        )
        print(f"exported {n} sequences to {a.out} ({a.format})")

    return _run(p.prog, body)


def contact_sheet_main(argv: Sequence[str] | None = None) -> int:
    import os

    p = _Parser(
        prog="contact_sheet",
        description="Render one frame of every action class with MuJoCo offscreen.",
    )
    p.add_argument("--out", required=True, help="PNG file to write")
    p.add_argument("--columns", type=_int_at_least(1), default=6, help="tiles per row [count]")
    a = p.parse_args(argv)

    def body():
        if not Path(a.out).resolve().parent.is_dir():
            raise InputError(f"--out {a.out}: directory does not exist")
        os.environ.setdefault("MUJOCO_GL", "egl")
        from rfworld.datasets.atomic import atomic_write
        from rfworld.datasets.images import encode_png
        from rfworld.sim.actions import ACTION_CLASSES
        from rfworld.sim.contact_sheet import label_tiles, render_contact_sheet

        image = label_tiles(render_contact_sheet(a.columns), ACTION_CLASSES, a.columns)
        atomic_write(a.out, lambda tmp: Path(tmp).write_bytes(encode_png(image)))
        print(f"wrote {a.out} ({image.shape[1]} x {image.shape[0]} pixels)")

    return _run(p.prog, body)
