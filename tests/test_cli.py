"""Commands end to end: bad input gives one line, exit 2 and writes nothing; good input works."""

import json
import subprocess
import sys

import pytest

from rfworld.cli import train_main

BIN = {
    name: [
        sys.executable,
        "-c",
        f"import sys; from rfworld.cli import {name}_main as m; sys.exit(m())",
    ]
    for name in ("generate_dataset", "train", "evaluate", "preview", "validate_dataset")
}


def run(cmd, *args, cwd=None):
    return subprocess.run([*BIN[cmd], *map(str, args)], capture_output=True, text=True, cwd=cwd)


def _snapshot(root):
    return sorted((str(p.relative_to(root)), p.stat().st_size) for p in root.rglob("*"))


BAD = [
    ("generate_dataset", ["--rooms", "-1", "--out", "{tmp}/c"], "--rooms"),
    ("generate_dataset", ["--subjects", "abc", "--out", "{tmp}/c"], "--subjects"),
    ("generate_dataset", ["--radar", "nope", "--out", "{tmp}/c"], "--radar"),
    ("generate_dataset", ["--out", "{tmp}/foreign"], "not an rfworld corpus"),
    ("generate_dataset", ["--duration", "0", "--out", "{tmp}/c"], "--duration"),
    ("generate_dataset", ["--device", "gpu7", "--out", "{tmp}/c"], "--device"),
    ("generate_dataset", ["--body-rays-azimuth", "64", "--out", "{tmp}/c"], "--body-rays"),
    ("train", ["--method", "nope", "--data", "{corpus}", "--out", "{tmp}/r"], "--method"),
    (
        "train",
        ["--task", "pose", "--data", "{corpus}", "--out", "{tmp}/r", "--pose-crop", "99"],
        "--pose-crop: must be an integer from 0 to 64 (got 99)",
    ),
    (
        "train",
        ["--task", "action", "--data", "{corpus}", "--out", "{tmp}/r", "--action-head", "lstm"],
        "--action-head: unknown 'lstm'; choose one of: local, temporal",
    ),
    (
        "train",
        ["--task", "pose", "--data", "{corpus}", "--out", "{tmp}/r", "--heatmap-store", "ram"],
        "--heatmap-store: unknown 'ram'; choose one of: files, device",
    ),
    (
        "train",
        ["--method", "inpaint_tgul", "--data", "{tmp}/missing", "--out", "{tmp}/r"],
        "--data",
    ),
    (
        "train",
        ["--task", "pose", "--setting", "half", "--data", "{corpus}", "--out", "{tmp}/r"],
        "--setting",
    ),
    (
        "train",
        [
            "--method",
            "inpaint_tgul",
            "--data",
            "{corpus}",
            "--out",
            "{tmp}/r",
            "--clip-len",
            "1000",
        ],
        "no sequence has 1000 frames (the longest has 45); lower --clip-len",
    ),
    (
        "evaluate",
        ["--task", "pose", "--checkpoint", "{tmp}/none.pt", "--data", "{corpus}"],
        "--checkpoint {tmp}/none.pt: no such file",
    ),
    (
        "evaluate",
        ["--task", "pose", "--checkpoint", "{tmp}/none.pt", "--data", "{corpus}"]
        + ["--num-workers", "-1"],
        "--num-workers: must be an integer >= 0 (got -1)",
    ),
    ("preview", ["{corpus}", "--sequence", "nope", "--out", "{tmp}/x.mcap"], "--sequence"),
    (
        "preview",
        ["{corpus}", "--sequence", "s000_r00_00", "--out", "{tmp}/x.mcap", "--png", "{tmp}/x.png"]
        + ["--frame", "999"],
        "--frame 999",
    ),
    ("validate_dataset", ["{tmp}/missing"], "not an rfworld corpus"),
]


@pytest.mark.parametrize(("cmd", "args", "needle"), BAD, ids=[f"{c}:{n}" for c, _, n in BAD])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(cmd, args, needle, tiny_corpus, tmp_path):
    (tmp_path / "foreign").mkdir()
    (tmp_path / "foreign" / "notes.txt").write_text("mine")
    before, corpus_before = _snapshot(tmp_path), _snapshot(tiny_corpus)
    argv = [a.format(tmp=tmp_path, corpus=tiny_corpus) for a in args]
    needle = needle.format(tmp=tmp_path)
    out = run(cmd, *argv)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], out.stderr
    assert "Traceback" not in out.stderr
    assert _snapshot(tmp_path) == before and _snapshot(tiny_corpus) == corpus_before


def test_a_configuration_error_names_the_flags_of_its_fields():
    """The library names configuration fields; the command line says which flags set them."""
    from rfworld.cli import _one_line
    from rfworld.errors import InputError

    many = InputError("stride, num_workers and box_gate_m must be >= 0",
                      ("stride", "num_workers", "box_gate_m"))  # fmt: skip
    assert _one_line(many) == "--stride, --num-workers and --box-gate-m must be >= 0"
    assert _one_line(InputError("duration_s: must be in [0.5, 3600] s", ("duration_s",))) == (
        "--duration: must be in [0.5, 3600] s"
    )
    nested = InputError("radar: radar lowres: grids outside the field of view", ("radar",))
    assert _one_line(nested) == "--radar: radar lowres: grids outside the field of view"
    assert _one_line(InputError("no such corpus directory")) == "no such corpus directory"
    # A field named twice is written as its flag both times; prose around it is left alone.
    from rfworld.learning.train import TrainConfig, _refuse_augmented_cache

    with pytest.raises(InputError) as caught:
        _refuse_augmented_cache(TrainConfig(augment="mirror"), feature_cache=object())
    assert _one_line(caught.value) == (
        "--augment mirror: changes the encoder's inputs, whose features a frozen encoder's cache "
        "holds; use --setting finetune or --augment none"
    )


def test_help_gives_units_and_defaults():
    out = run("generate_dataset", "--help")
    assert out.returncode == 0
    text = " ".join(out.stdout.split())
    assert "[s] (default: 60.0)" in text and "[count] (default: 2)" in text
    train = " ".join(run("train", "--help").stdout.split())
    assert "(default: 50)" in train and "(default: train)" in train
    assert "(default: None)" not in train and "(default: False)" not in train
    assert train.count("(default:") == train.count("default")


def test_train_pose_evaluate_and_preview(tiny_corpus, tmp_path):
    pre = tmp_path / "pre"
    common = [
        "--data",
        tiny_corpus,
        "--clip-len",
        "20",
        "--stride",
        "10",
        "--batch-size",
        "4",
        "--width",
        "4",
        "--no-progress",
    ]
    out = run(
        "train",
        "--method",
        "inpaint_tgul",
        "--out",
        pre,
        "--epochs",
        "1",
        "--mask-segments",
        "2",
        "--mask-size",
        "3",
        *common,
    )
    assert out.returncode == 0, out.stderr
    assert (pre / "last.pt").is_file()
    metrics = json.loads((pre / "metrics.json").read_text())
    assert metrics["epochs"][0]["loss"] > 0
    again = run("train", "--method", "inpaint_tgul", "--out", pre, "--epochs", "1", *common)
    assert again.returncode == 2 and "--resume" in again.stderr
    pose = tmp_path / "pose"
    out = run(
        "train",
        "--task",
        "pose",
        "--init",
        pre / "last.pt",
        "--out",
        pose,
        "--epochs",
        "1",
        *common,
    )
    assert out.returncode == 0, out.stderr
    result = tmp_path / "eval.json"
    out = run(
        "evaluate",
        "--task",
        "pose",
        "--checkpoint",
        pose / "last.pt",
        "--data",
        tiny_corpus,
        "--split",
        "test",
        "--out",
        result,
    )
    assert out.returncode == 0, out.stderr
    scored = json.loads(result.read_text())
    assert scored["kind"] == "evaluation" and len(scored["manifest_sha256"]) == 64
    scored = scored["metrics"]
    assert scored["mean_error_mm"] > 0 and len(scored["per_joint_error_mm"]) == 14
    out = run("validate_dataset", tiny_corpus)
    assert out.returncode == 0 and "OK" in out.stdout


def test_train_reads_a_toml_config_and_flags_win(tiny_corpus, tmp_path):
    import torch

    cfg = tmp_path / "run.toml"
    cfg.write_text("[train]\nwidth = 4\nlr = 0.002\nclip_len = 20\nepochs = 5\nboxes = 'truth'\n")
    out = tmp_path / "run"
    rc = train_main(
        ["--method", "autoencoder_tgul", "--data", str(tiny_corpus), "--out", str(out),
         "--config", str(cfg), "--epochs", "1", "--batch-size", "4", "--no-progress"]
    )  # fmt: skip
    assert rc == 0
    state = torch.load(out / "last.pt", weights_only=True)
    c = state["config"]
    assert (c["width"], c["lr"], c["clip_len"], c["boxes"]) == (4, 0.002, 20, "truth")
    assert c["epochs"] == 1 and c["batch_size"] == 4  # flags over the file


@pytest.mark.parametrize(
    "text, needle",
    [("[train]\nwidht = 4\n", "unknown keys ['widht']"), ("width = 'four'\n", "width must be a int"),
     ("width = [\n", "not valid TOML")],
)  # fmt: skip
def test_bad_toml_config_is_one_line_exit_2(tiny_corpus, tmp_path, capsys, text, needle):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    out = tmp_path / "run"
    rc = train_main(
        [
            "--method",
            "inpaint_tgul",
            "--data",
            str(tiny_corpus),
            "--out",
            str(out),
            "--config",
            str(cfg),
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and needle in err[0] and not out.exists()


def test_a_tiny_corpus_warns_of_its_empty_splits_and_validates(tmp_path, capsys):
    from rfworld.cli import generate_dataset_main, validate_dataset_main

    out = tmp_path / "one"
    args = ["--rooms", "1", "--subjects", "1", "--duration", "1", "--rays-azimuth", "16"]
    args += ["--rays-elevation", "8", "--no-progress", "--out", str(out)]
    assert generate_dataset_main(args) == 0
    assert "warning: split(s) reid_gallery empty" in capsys.readouterr().err
    assert validate_dataset_main([str(out / "manifest.json")]) == 0  # the manifest's path works
    text = capsys.readouterr().out
    assert "OK" in text and "WARN splits/reid_gallery.json is empty" in text


def test_a_manifest_path_where_a_corpus_is_wanted_says_so(tiny_corpus, capsys):
    from rfworld.cli import track_main

    assert track_main([str(tiny_corpus / "manifest.json")]) == 2
    err = capsys.readouterr().err
    assert "this is the manifest; give the corpus directory" in err and len(err.splitlines()) == 1


TINY_POSE = ["--task", "pose", "--clip-len", "20", "--stride", "1000", "--batch-size", "4"]
TINY_POSE += ["--width", "4", "--no-progress", "--num-workers", "1"]


def test_a_damaged_sequence_names_its_file_and_its_failed_run_does_not_block(tiny_corpus, tmp_path):
    import shutil

    corpus = tmp_path / "corpus"
    shutil.copytree(tiny_corpus, corpus)
    files = sorted((corpus / "sequences").iterdir())
    originals = {p: p.read_bytes() for p in files}
    for p, data in originals.items():  # flip the bytes of the middle third: the heatmap chunks
        n = len(data)
        p.write_bytes(
            data[: n // 3] + bytes(b ^ 0xFF for b in data[n // 3 : 2 * n // 3]) + data[2 * n // 3 :]
        )
    out = tmp_path / "run"
    bad = run("train", *TINY_POSE, "--data", corpus, "--out", out, "--epochs", "1")
    assert bad.returncode == 2, bad.stderr
    (line,) = bad.stderr.strip().splitlines()
    assert "unreadable sequence" in line and "sequences/" in line and "validate_dataset" in line
    for p, data in originals.items():
        p.write_bytes(data)
    good = run("train", *TINY_POSE, "--data", corpus, "--out", out, "--epochs", "1")
    assert good.returncode == 0, good.stderr  # the same command, once the corpus is whole


def test_interrupted_training_says_resume_and_resumes(tiny_corpus, tmp_path):
    import signal
    import time

    out = tmp_path / "run"
    # One clip per sequence: an epoch is a step or two. No loader workers: an orphaned worker
    # would hold the stderr pipe open after the interrupted process has exited.
    quick = [*TINY_POSE, "--num-workers", "0"]
    args = [*BIN["train"], *quick, "--data", str(tiny_corpus), "--out", str(out)]
    # Far more epochs than the test waits for.
    proc = subprocess.Popen([*args, "--epochs", "3000"], stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    while not (out / "last.pt").is_file() and time.monotonic() - t0 < 400:
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "rerun the same command with --resume" in err.splitlines()[0]
    again = run("train", *quick, "--data", tiny_corpus, "--out", out, "--epochs", "2", "--resume")
    assert again.returncode == 0, again.stderr


def test_init_random_is_the_random_baseline_and_a_width_clash_is_refused(tiny_corpus, tmp_path):
    ok = run(
        "train",
        *TINY_POSE,
        "--data",
        tiny_corpus,
        "--out",
        tmp_path / "r",
        "--epochs",
        "1",
        "--init",
        "random",
    )
    assert ok.returncode == 0, ok.stderr
    pre = tmp_path / "pre"
    args = ["--method", "inpaint_tgul", "--clip-len", "20", "--stride", "1000", "--batch-size", "4"]
    args += ["--width", "4"]
    assert (
        run(
            "train", *args, "--data", tiny_corpus, "--out", pre, "--epochs", "1", "--no-progress"
        ).returncode
        == 0
    )
    clash = [a if a != "4" else "8" for a in TINY_POSE]  # --width 8 (batch size stays 4)
    clash[clash.index("--batch-size") + 1] = "4"
    bad = run(
        "train",
        *clash,
        "--data",
        tiny_corpus,
        "--out",
        tmp_path / "w",
        "--epochs",
        "1",
        "--init",
        pre / "last.pt",
    )
    assert bad.returncode == 2 and "--width 8: the --init checkpoint has width 4" in bad.stderr
    assert not (tmp_path / "w").exists()


def test_a_radar_file_makes_a_corpus_and_an_edit_or_other_motion_is_refused_on_resume(tmp_path):
    """`--print-radar NAME` writes a preset's file; edited, it is `--radar FILE.toml`'s radar (the
    manifest records it); editing it again, or a corpus begun with other motion, refuses to resume
    the corpus, which stays as it was."""
    printed = run("generate_dataset", "--print-radar", "lowres")
    assert printed.returncode == 0 and printed.stdout.startswith("# ")
    board = tmp_path / "board.toml"
    board.write_text(printed.stdout.replace('name = "lowres"', 'name = "board"'))
    out = tmp_path / "c"
    args = ["--rooms", "1", "--subjects", "1", "--sequences-per-subject", "1", "--duration", "1"]
    made = run("generate_dataset", *args, "--radar", board, "--out", out, "--no-progress")
    assert made.returncode == 0, made.stderr
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["radar"]["name"] == "board" and manifest["render"]["rays_azimuth"] == 96
    before = _snapshot(out)
    board.write_text(board.read_text().replace("noise_figure_db = 10.0", "noise_figure_db = 13.0"))
    again = run("generate_dataset", *args, "--radar", board, "--out", out, "--no-progress")
    assert again.returncode == 2 and "differs from the radar" in again.stderr
    assert len(again.stderr.strip().splitlines()) == 1 and _snapshot(out) == before
    # A corpus begun with other motion (an older timeline) is not resumed either.
    board.write_text(board.read_text().replace("noise_figure_db = 13.0", "noise_figure_db = 10.0"))
    (out / "manifest.json").write_text(json.dumps({**manifest, "timeline_version": 1}))
    before = _snapshot(out)
    older = run("generate_dataset", *args, "--radar", board, "--out", out, "--no-progress")
    assert older.returncode == 2 and "begun with timeline version 1" in older.stderr
    assert len(older.stderr.strip().splitlines()) == 1 and _snapshot(out) == before


def test_train_tells_the_run_s_steps_and_shows_one_bar_for_the_whole_run(tiny_corpus, tmp_path):
    out = run(
        "train", "--method", "inpaint_tgul", "--data", tiny_corpus, "--out", tmp_path / "r",
        "--epochs", "2", "--clip-len", "20", "--stride", "10", "--batch-size", "4", "--width", "4",
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    plan = [line for line in out.stderr.splitlines() if "steps an epoch" in line]
    assert len(plan) == 1
    import re

    per_epoch, steps = map(int, re.search(r"(\d+) steps an epoch, (\d+) for", plan[0]).groups())
    assert steps == 2 * per_epoch and "for epochs 1-2" in plan[0]
    bars = out.stderr.replace("\r", "\n")
    assert f"{2 * per_epoch}/{2 * per_epoch}" in bars and "epoch 2/2" in bars
