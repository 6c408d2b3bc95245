"""A run's record of its steps: the log (``RUN/log.jsonl``), TensorBoard scalars, the progress bar
with rate and ETA, and the warning when a CPU run would take long."""

from __future__ import annotations

import contextlib
import json
import sys
import time
from pathlib import Path

from tqdm import tqdm


def tensorboard(out: Path):
    """A SummaryWriter under ``RUN/tb``, or None where TensorBoard is not installed."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        return None
    return SummaryWriter(str(out / "tb"))


COST_WARMUP_STEPS = 1
"""Steps a CPU run takes before its time per step is measured (the first pays for start-up)."""


COST_TIMED_STEPS = 2
"""Steps over which a CPU run's time per step is measured for its cost warning."""


CPU_WARN_S = 1800.0
"""[s] a CPU run expected to take longer than this is told so, with a small setting to try."""


CPU_TRY_FLAGS = "--epochs 2 --batch-size 8 --width 8 --clip-len 30"
"""A setting that trains in minutes on a 2-core CPU (README, "Trying it on a CPU")."""


def cpu_cost_warning(seconds_per_step: float, steps_left: int) -> str | None:
    """The warning for a CPU run whose remaining ``steps_left`` steps at ``seconds_per_step``
    [s] take longer than ``CPU_WARN_S``; None when they do not."""
    total_s = seconds_per_step * steps_left
    if total_s <= CPU_WARN_S:
        return None
    return (
        f"warning: about {total_s / 3600:.1f} h for the {steps_left} steps left at "
        f"{seconds_per_step:.2f} s a step on the CPU; to try things first: {CPU_TRY_FLAGS} "
        "(README: Trying it on a CPU)"
    )


class CostCheck:
    """Times a CPU run's steps after ``COST_WARMUP_STEPS`` and, after ``COST_TIMED_STEPS`` more,
    prints ``cpu_cost_warning`` for the steps left of ``steps``."""

    def __init__(self, steps: int):
        self.steps, self.t0, self.done = steps, 0.0, False

    def stepped(self, done: int) -> None:
        """Called after each of this run's steps with how many it has made."""
        if self.done:
            return
        if done == COST_WARMUP_STEPS:
            self.t0 = time.perf_counter()
        elif done == COST_WARMUP_STEPS + COST_TIMED_STEPS:
            per_step = (time.perf_counter() - self.t0) / COST_TIMED_STEPS
            note = cpu_cost_warning(per_step, self.steps - done)
            if note:
                tqdm.write(note, file=sys.stderr)
            self.done = True


class StepRecord:
    """What a run notes at each step: the epoch's loss sums, a line of ``log.jsonl`` (``out`` set:
    the writing process), TensorBoard scalars, the progress bar and the CPU cost check (``cost``)."""

    def __init__(self, name: str, out: Path | None, board, bar, t0: float):
        self.name, self.out, self.board, self.bar, self.t0 = name, out, board, bar, t0
        self.cost: CostCheck | None = None
        self.sums: dict[str, float] = {}
        self.batches, self.log, self.at_epoch = 0, None, 0

    @contextlib.contextmanager
    def epoch(self, epoch: int):
        """Opens the epoch: its sums start at 0 and the log is appended to, line-buffered (a
        killed run keeps every step it logged, and the log can be followed)."""
        self.sums, self.batches, self.at_epoch = {}, 0, epoch
        if self.out is not None:
            self.log = open(self.out / "log.jsonl", "a", buffering=1)  # noqa: SIM115
        try:
            yield self
        finally:
            if self.log is not None:
                self.log.close()
                self.log = None

    def step(self, step: int, done: int, vals: dict[str, float], lr: float) -> None:
        """Step ``step`` (``done`` of this process's run) with losses ``vals`` at rate ``lr``."""
        self.batches += 1
        for k, v in vals.items():
            self.sums[k] = self.sums.get(k, 0.0) + v
        if self.log is not None:
            elapsed_s = round(time.perf_counter() - self.t0, 4)
            line = {"epoch": self.at_epoch, "step": step, "elapsed_s": elapsed_s, **vals, "lr": lr}
            self.log.write(json.dumps(line) + "\n")
        if self.board is not None:
            for k, v in vals.items():
                self.board.add_scalar(f"{self.name}/{k}", v, step)
        self.bar.update(1)
        self.bar.set_postfix(loss=f"{vals['loss']:.4f}")
        if self.cost is not None:
            self.cost.stepped(done)

    def means(self) -> dict[str, float]:
        """The epoch's mean losses."""
        return {k: v / self.batches for k, v in self.sums.items()}


def run_record(name, clips, cfg, per_epoch, start_epoch, progress, place, dev, out, board):
    """The run's step record with one progress bar for the whole run (its rate and ETA the
    run's, not an epoch's), a first line saying what it will do, and the CPU cost check."""
    show = progress and place.main
    steps_left = (cfg.epochs - start_epoch) * per_epoch
    if show:
        print(f"{name}: {clips} clips of {cfg.clip_len} frames, batch {cfg.batch_size}: "
              f"{per_epoch} steps an epoch, {steps_left} for epochs {start_epoch + 1}-"
              f"{cfg.epochs}", file=sys.stderr)  # fmt: skip
    bar = tqdm(total=steps_left, desc=name, unit="step", disable=not show)
    record = StepRecord(name, out if place.main else None, board, bar, time.perf_counter())
    record.cost = CostCheck(steps_left) if show and dev.type == "cpu" else None
    return record
