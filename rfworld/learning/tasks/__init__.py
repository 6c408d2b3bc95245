"""The downstream tasks (TGUL sections 5-7), side by side: ``pose`` (3D keypoints), ``action``
(temporal action detection) and ``reid`` (re-identification), each a sub-network on the encoder's
per-frame ROI features, trained in the fixed-feature or fine-tune setting from random init or any
pretraining checkpoint, and evaluated with the metrics of ``rfworld.learning.metrics``. Boxes are
the ground truth or the tracker's, matched to the people (``rfworld.datasets.reader``)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from rfworld.datasets.schema import MANIFEST_NAME, read_manifest
from rfworld.datasets.sequence import file_sha256
from rfworld.errors import InputError
from rfworld.learning.checkpoint import load_checkpoint
from rfworld.learning.encoder_init import init_record, load_init
from rfworld.learning.features import FeatureCache
from rfworld.learning.inputs import TASK_PEOPLE
from rfworld.learning.tasks.action import (
    ACTION_THRESHOLDS,
    ActionModel,
    action_hooks,
    evaluate_action,
)
from rfworld.learning.tasks.pose import PoseModel, evaluate_pose, train_pose
from rfworld.learning.tasks.reid import REID_DIM, ReidModel, evaluate_reid, reid_hooks
from rfworld.learning.train import SETTINGS, RunHooks, _fit

__all__ = [
    "ACTION_THRESHOLDS", "REID_DIM", "ActionModel", "PoseModel", "ReidModel", "evaluate_action",
    "evaluate_pose", "evaluate_reid", "evaluate_task", "train_pose", "train_task",
]  # fmt: skip


def train_task(
    task: str,
    data_dir: str | Path,
    out_dir: str | Path,
    cfg,
    init: str | None = None,
    setting: str = "fixed",
    device: str = "cpu",
    resume: bool = False,
    progress: bool = True,
) -> dict | None:
    """Trains ``action`` or ``reid`` (``pose``: ``rfworld.learning.tasks.pose.train_pose``).

    Raises:
      InputError: unknown task or setting, bad init checkpoint, config, corpus or run directory.
    """
    if setting not in SETTINGS:
        raise InputError(
            f"setting: unknown {setting!r}; choose one of: {', '.join(SETTINGS)}", ("setting",)
        )
    init_state, cfg = load_init(init, cfg)
    manifest = read_manifest(data_dir)
    within = None
    cache = FeatureCache() if setting == "fixed" else None
    if task == "action":
        build, step_loss, extra = action_hooks(manifest, cfg, init_state, setting, cache)
    elif task == "reid":
        build, step_loss, extra, within = reid_hooks(
            data_dir, manifest, cfg, init_state, setting, cache
        )
    else:
        raise InputError(f"task: unknown {task!r}; choose one of: pose, action, reid", ("task",))
    extra = {
        **extra,
        "task": task,
        "setting": setting,
        **init_record(init, init_state),
    }
    return _fit(
        task, task, data_dir, out_dir, cfg, device, resume, progress,
        RunHooks(
            build=build, step_loss=step_loss, extra_state=extra, feature_cache=cache,
            run_stats=lambda: {"feature_cache": cache.stats() if cache is not None else None},
        ),
        within=within,
        normalizer=init_state["normalizer"] if init_state is not None else None,
        max_people=TASK_PEOPLE,
    )  # fmt: skip


def evaluate_task(
    task, checkpoint, data_dir, split="test", device="cpu", num_workers=0, flip_test=False
) -> dict:
    """Evaluates a task checkpoint (the split read by ``num_workers`` processes; ``flip_test``:
    pose only, each clip's keypoints averaged with its mirror image's); the result names the
    metric values, the training config and its hash, the checkpoint's hash and the corpus
    manifest's hash.

    Raises:
      InputError: unknown task, a checkpoint of another task, or the flip test for a task other
        than pose.
    """
    if flip_test and task != "pose":
        raise InputError(f"flip_test: for the pose task only (got task {task!r})", ("flip_test",))
    if task == "pose":
        values = evaluate_pose(
            checkpoint, data_dir, split, device, num_workers=num_workers, flip_test=flip_test
        )
    elif task == "action":
        values = evaluate_action(checkpoint, data_dir, split, device, num_workers=num_workers)
    elif task == "reid":
        values = evaluate_reid(checkpoint, data_dir, device, num_workers=num_workers)
    else:
        raise InputError(f"task: unknown {task!r}; choose one of: pose, action, reid", ("task",))
    state = load_checkpoint(checkpoint)
    config = state["config"]
    return {
        "kind": "evaluation",
        "task": task,
        "metrics": values,
        "config": config,
        "config_sha256": hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest(),
        "checkpoint": str(checkpoint),
        "checkpoint_sha256": file_sha256(checkpoint),
        "manifest_sha256": file_sha256(Path(data_dir) / MANIFEST_NAME),
        "init_method": state.get(
            "init_method", "random" if state.get("init") in (None, "random") else "unknown"
        ),
        "init": state.get("init"),
        "init_sha256": state.get("init_sha256"),
        "setting": state.get("setting"),
        "train_split": config.get("split", "train"),
    }
