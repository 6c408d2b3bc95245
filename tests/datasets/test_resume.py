"""Generation killed with SIGKILL at several points, then resumed, gives a byte-identical corpus."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ARGS = [
    "--rooms", "2", "--subjects", "2", "--duration", "1.0",
    "--rays-azimuth", "16", "--rays-elevation", "8", "--no-progress",
]  # fmt: skip
SCRIPT = "import sys; from rfworld.cli import generate_dataset_main as m; sys.exit(m(sys.argv[1:]))"


def _generate(out: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-c", SCRIPT, *ARGS, "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )


def _files(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


def _kill_when(proc: subprocess.Popen, ready, timeout_s: float = 120.0) -> None:
    t0 = time.monotonic()
    while not ready():
        if proc.poll() is not None:
            pytest.fail(f"generation ended before the kill point: {proc.stderr.read().decode()}")
        if time.monotonic() - t0 > timeout_s:
            proc.kill()
            pytest.fail("kill point never reached")
        time.sleep(0.005)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> dict[str, bytes]:
    out = tmp_path_factory.mktemp("whole") / "corpus"
    proc = _generate(out)
    assert proc.wait() == 0, proc.stderr.read().decode()
    return _files(out)


def _h5(out: Path) -> int:
    return len(list((out / "sequences").glob("*.h5"))) if (out / "sequences").is_dir() else 0


@pytest.mark.parametrize(
    "point",
    [
        "manifest_started",  # directories and first manifest written, no sequence yet
        "one_sequence",  # right after the first sequence file lands
        "temporary_file",  # while a sequence's temporary file is being written
        "three_sequences",
    ],
)
def test_killed_generation_resumes_byte_identical(tmp_path, reference, point):
    out = tmp_path / "corpus"
    ready = {
        "manifest_started": lambda: (out / "manifest.json").is_file(),
        "one_sequence": lambda: _h5(out) >= 1,
        "temporary_file": lambda: (
            any((out / "sequences").glob(".*.tmp")) if (out / "sequences").is_dir() else False
        ),
        "three_sequences": lambda: _h5(out) >= 3,
    }[point]
    _kill_when(_generate(out), ready)
    assert _files(out) != reference  # the kill left an unfinished corpus
    proc = _generate(out)  # the same command resumes
    assert proc.wait() == 0, proc.stderr.read().decode()
    got = _files(out)
    assert sorted(got) == sorted(reference)
    assert all(got[k] == reference[k] for k in reference)


@pytest.mark.parametrize(
    "flags",
    [
        ["--workers", "2"],  # simulation processes feeding this process's renderer
        ["--workers", "1", "--render-workers", "2"],  # two render processes (one per GPU on CUDA)
    ],
)
def test_worker_processes_give_the_same_bytes(tmp_path, reference, flags):
    out = tmp_path / "corpus"
    proc = subprocess.Popen(
        [sys.executable, "-c", SCRIPT, *ARGS, *flags, "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    assert proc.wait() == 0, proc.stderr.read().decode()
    assert _files(out) == reference


def test_resume_without_a_corpus_is_refused(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, *ARGS, "--resume", "--out", str(tmp_path / "new")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2 and "no rfworld corpus to resume" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and not (tmp_path / "new").exists()


def test_ray_executor_gives_the_same_bytes(tmp_path, reference):
    """One Ray task per sequence on a small local Ray instance (started by the command)."""
    pytest.importorskip("ray")
    out = tmp_path / "corpus"
    env = dict(os.environ, RAY_ENABLE_UV_RUN_RUNTIME_ENV="0", RAY_USAGE_STATS_ENABLED="0")
    proc = subprocess.Popen(
        [sys.executable, "-c", SCRIPT, *ARGS, "--executor", "ray", "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env=env,
    )
    assert proc.wait(timeout=300) == 0, proc.stderr.read().decode()[-2000:]
    assert _files(out) == reference
