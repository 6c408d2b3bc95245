"""torchrun with 2 CPU processes (gloo): one shared run, negatives gathered across ranks."""

import json
import subprocess
import sys

import torch

SCRIPT = """
import sys
from rfworld.cli import train_main
sys.exit(train_main(sys.argv[1:]))
"""


def test_two_process_training_gathers_negatives_and_writes_once(tiny_corpus, tmp_path):
    script = tmp_path / "train.py"
    script.write_text(SCRIPT)
    out = tmp_path / "run"
    cmd = [
        sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
        str(script), "--method", "simclr_tgul", "--data", str(tiny_corpus), "--out", str(out),
        "--epochs", "2", "--batch-size", "2", "--clip-len", "20", "--stride", "10", "--width", "4",
        "--no-progress",
    ]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    steps = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    # A full step sees 2 clips on each of 2 ranks: 2 * 4 - 2 negatives per query.
    assert max(s["negatives"] for s in steps) == 6.0
    state = torch.load(out / "last.pt", weights_only=True)
    assert state["world_size"] == 2 and state["epoch"] == 2
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["world_size"] == 2 and len(metrics["epochs"]) == 2


def _mean_on_rank(rank: int, init: str, out: str) -> None:
    import torch.distributed as dist

    from rfworld.learning.train import _global_mean

    dist.init_process_group("gloo", init_method=init, rank=rank, world_size=2)
    try:
        values = {"loss": torch.tensor(1.0 + rank), "loss_masked": torch.tensor(10.0 * rank)}
        torch.save(_global_mean(values, 2), f"{out}.{rank}")
    finally:
        dist.destroy_process_group()


def test_logged_losses_are_the_global_batch_means(tmp_path):
    """Each rank logs the mean of every rank's loss (equal shards), not its own half's."""
    import torch.multiprocessing as mp

    out = str(tmp_path / "mean")
    init = (tmp_path / "store").as_uri()
    mp.start_processes(_mean_on_rank, args=(init, out), nprocs=2, start_method="spawn")
    for rank in (0, 1):
        assert torch.load(f"{out}.{rank}") == {"loss": 1.5, "loss_masked": 5.0}
