"""Every task in both settings, from random init and from a pretraining checkpoint, writes its
evaluation JSON; report renders them."""

import hashlib
import json

import pytest

from rfworld.cli import evaluate_main, report_main, train_main

COMMON = ["--epochs", "1", "--batch-size", "3", "--clip-len", "40", "--stride", "5", "--width", "4",
          "--no-progress"]  # fmt: skip


@pytest.fixture(scope="module")
def pretrained(tiny_corpus, tmp_path_factory):
    out = tmp_path_factory.mktemp("pre") / "inpaint_tgul"
    # Another stride than the tasks': other first clips, so other fitted input statistics.
    assert train_main(["--method", "inpaint_tgul", "--data", str(tiny_corpus), "--out", str(out),
                       *COMMON, "--stride", "9"]) == 0  # fmt: skip
    return out / "last.pt"


@pytest.mark.parametrize("task", ["pose", "action", "reid"])
def test_tasks_in_both_settings_and_the_report(task, tiny_corpus, pretrained, tmp_path, capsys):
    runs = tmp_path / "runs"
    # One run per report section and per init is what the report needs; pose also fine-tunes
    # the pretrained encoder (random init on fixed features runs in test_training).
    combos = [(None, "finetune"), (pretrained, "fixed")]
    if task == "pose":
        combos.append((pretrained, "finetune"))
    for init, setting in combos:
        name = f"{task}_{setting}_{'pre' if init else 'random'}"
        args = ["--task", task, "--setting", setting, "--data", str(tiny_corpus),
                "--out", str(runs / name), *COMMON]  # fmt: skip
        if init:
            args += ["--init", str(init)]
        assert train_main(args) == 0
        if init:  # a pretrained encoder sees inputs normalised as in its pretraining
            import torch

            def stats(path):
                return torch.load(path, weights_only=True)["normalizer"]

            assert stats(runs / name / "last.pt") == stats(init)
        out = runs / name / "eval.json"
        assert evaluate_main(["--task", task, "--checkpoint", str(runs / name / "last.pt"),
                              "--data", str(tiny_corpus), "--out", str(out)]) == 0  # fmt: skip
        doc = json.loads(out.read_text())
        assert doc["task"] == task and doc["setting"] == setting
        assert doc["init_method"] == ("inpaint_tgul" if init else "random")
        # The checkpoint it started from, told apart by report where a method has several.
        assert doc["init"] == (str(init) if init else "random")
        sha = hashlib.sha256(init.read_bytes()).hexdigest() if init else None
        assert doc["init_sha256"] == sha
        assert len(doc["checkpoint_sha256"]) == len(doc["config_sha256"]) == 64
    key = {"pose": "mean_error_mm", "action": "map_at_0.5", "reid": "map"}[task]
    assert key in doc["metrics"]
    assert report_main([str(runs)]) == 0
    text = (runs / "report.md").read_text()
    assert "## Fixed feature extractor" in text and "## Fine-tune" in text
    assert "| inpaint_tgul |" in text and "| random |" in text
    assert (runs / f"report_{task}.png").is_file()
    capsys.readouterr()


@pytest.mark.parametrize("task", ["pose", "action", "reid"])
def test_tasks_train_and_evaluate_on_window_crops(task, tiny_corpus, tmp_path, capsys):
    """Also: reader processes for the evaluation change none of its figures; the action model
    with the local head (the dilated temporal head is the default)."""
    import torch

    out = tmp_path / task
    head = ["--action-head", "local"] if task == "action" else []
    assert train_main(["--task", task, "--setting", "finetune", "--data", str(tiny_corpus),
                       "--out", str(out), *COMMON, "--roi-window-m", "2.4",
                       "--encoder-input", "window", *head]) == 0  # fmt: skip
    state = torch.load(out / "last.pt", weights_only=True)
    assert state["model_config"]["encoder_input"] == "window"
    assert state["model_config"]["action_head"] == ("local" if head else "temporal")
    assert evaluate_main(["--task", task, "--checkpoint", str(out / "last.pt"), "--data",
                          str(tiny_corpus), "--out", str(out / "eval.json")]) == 0  # fmt: skip
    metrics = json.loads((out / "eval.json").read_text())["metrics"]
    key = {"pose": "root_relative_error_mm", "action": "map_at_0.1", "reid": "cmc_1"}[task]
    assert 0.0 <= metrics[key] <= (1e4 if task == "pose" else 1.0)
    assert evaluate_main(["--task", task, "--checkpoint", str(out / "last.pt"), "--data",
                          str(tiny_corpus), "--out", str(out / "eval2.json"),
                          "--num-workers", "2"]) == 0  # fmt: skip
    assert json.loads((out / "eval2.json").read_text())["metrics"] == metrics
    capsys.readouterr()


def test_labeled_fraction_trains_on_the_saved_subset(tiny_corpus, tmp_path, capsys):
    out = tmp_path / "pose10"
    assert train_main(["--task", "pose", "--labeled-fraction", "0.1", "--data", str(tiny_corpus),
                       "--out", str(out), *COMMON]) == 0  # fmt: skip
    import torch

    assert torch.load(out / "last.pt", weights_only=True)["config"]["split"] == "train_10pct"
    rc = train_main(["--task", "pose", "--labeled-fraction", "0.3", "--data", str(tiny_corpus),
                     "--out", str(tmp_path / "bad"), *COMMON])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "0.01, 0.1, 0.5, 1" in err[0]


def test_action_and_reid_models_score_every_person_with_one_encoder_pass():
    """Boxes [B, T, P, 4] give each person what a one-person call with their box gives; re-ID
    averages only over frames with a box."""
    import torch

    from rfworld.learning.model import ModelConfig
    from rfworld.learning.tasks import ActionModel, ReidModel

    torch.manual_seed(0)
    cfg = ModelConfig(width=4, encoder_blocks=3, decoder_blocks=1)
    x = {"horizontal": torch.randn(2, 6, 16, 16), "vertical": torch.randn(2, 6, 16, 8)}
    boxes = {
        "horizontal": torch.tensor([[2.0, 3, 8, 9], [6, 1, 12, 7]]).expand(2, 6, 2, 4).clone(),
        "vertical": torch.tensor([[3.0, 1, 9, 5], [5, 2, 11, 7]]).expand(2, 6, 2, 4).clone(),
    }
    for model in (ActionModel(cfg, 5).eval(), ReidModel(cfg, 3).eval()):
        with torch.no_grad():
            both = model(x, boxes)
            each = [model(x, {v: b[:, :, k] for v, b in boxes.items()}) for k in range(2)]
        axis = 2 if isinstance(model, ActionModel) else 1
        assert both.shape[axis] == 2
        for k in range(2):
            torch.testing.assert_close(both.select(axis, k), each[k])
    reid = ReidModel(cfg, 3).eval()
    one = {v: b[:, :, 0].clone() for v, b in boxes.items()}
    cut = {v: b.clone() for v, b in one.items()}
    cut["horizontal"][:, 3:] = 0.0  # frames 3-5 without a box
    with torch.no_grad():
        feats = reid.encoder(x)
        frames = reid.frames(feats, cut)[:, :3].mean(1)
        torch.testing.assert_close(reid(x, cut), reid.embed(frames))


def test_report_averages_seeds_and_states_the_mean_pose_floor(tmp_path):
    """Two random-init runs (seeds) average in one row; the gain is against that mean; the
    mean-pose floor and the pose head's starting point are stated under the table."""
    from rfworld.learning.report import build_report

    def write(name, init, error, rel):
        doc = {"kind": "evaluation", "task": "pose", "setting": "fixed", "train_split": "train",
               "init_method": init, "metrics": {"mean_error_mm": error, "root_relative_error_mm": rel,
                                                "mean_pose_root_relative_error_mm": 180.0,
                                                "box_mean_pose_error_mm": 420.0,
                                                "box_mean_pose_root_error_mm": 390.0,
                                                "on_person_error_mm": error - 100.0,
                                                "on_person_box_mean_pose_error_mm": 310.0}}  # fmt: skip
        (tmp_path / f"{name}.json").write_text(json.dumps(doc))

    write("r0", "random", 400.0, 200.0)
    write("r1", "random", 600.0, 220.0)
    write("p0", "inpaint_tgul", 450.0, 150.0)
    text = build_report(tmp_path).read_text()
    assert "| random | 2 | 500.0 ± 100.0 | 210.0 ± 10.0 |" in text  # mean ± standard error
    # (500 - 450) / 500 = +10 %, (210 - 150) / 210 = +28.6 %
    assert "| inpaint_tgul | 1 | 450.0 | 150.0 |" in text and "+10.0 % | +28.6 %" in text
    assert "root-relative: 180.0 mm" in text
    assert (
        "starting point (the mean training pose at every box, no features): 420.0 mm, root 390.0"
        " mm, on the frames whose box is on the person 310.0 mm" in text
    )
    # The root error column no run has is left out.
    assert "| inpaint_tgul | 1 | 450.0 | 150.0 | 350.0 |" in text and "pose root [mm]" not in text


def test_paired_comparison_by_hand():
    """Differences -3, -1, -2 (lower is better): ahead in all three; of the 8 sign patterns only
    the observed one and its mirror reach |mean| 2, so p = 2 / 8."""
    from rfworld.learning.report import paired_comparison

    c = paired_comparison({0: 7.0, 1: 9.0, 2: 8.0, 5: 1.0}, {0: 10.0, 1: 10.0, 2: 10.0}, False)
    assert (c["n"], c["ahead"], c["mean_diff"], c["p_value"]) == (3, 3, -2.0, 0.25)
    assert c["sem"] == pytest.approx(1 / 3**0.5)
    # Higher is better: the same differences are behind in every seed; one seed has no sem.
    assert paired_comparison({0: 7.0, 1: 9.0}, {0: 10.0, 1: 10.0}, True)["ahead"] == 0
    one = paired_comparison({0: 7.0}, {0: 10.0}, False)
    assert (one["sem"], one["p_value"]) == (None, 1.0)
    assert paired_comparison({0: 1.0}, {1: 1.0}, False) is None


def test_paired_comparison_samples_sign_patterns_beyond_16_seeds():
    """20 seeds: the sampled test's p against the exact one, computed here by counting the sign
    patterns of differences with few distinct values (binomial): every difference -1 gives
    exact p = 2 / 2^20; nineteen at -1 and one at +1 give the share of patterns with |sum| >= 18."""
    from math import comb

    from rfworld.learning.report import SAMPLED_PATTERNS, paired_comparison

    base = {k: 10.0 for k in range(20)}
    c = paired_comparison({k: 9.0 for k in range(20)}, base, False)
    assert (c["n"], c["ahead"], c["mean_diff"]) == (20, 20, -1.0)
    assert 1 / SAMPLED_PATTERNS <= c["p_value"] <= 4 / SAMPLED_PATTERNS
    ours = {k: 9.0 for k in range(19)} | {19: 11.0}
    # sum = 19 - 2 m - (+-1) over m flipped of the 19 and the sign of the 20th: |sum| >= 18.
    exact = (
        sum(comb(19, m) for m in range(20) for s in (1, -1) if abs(19 - 2 * m - s) >= 18) / 2**20
    )
    c = paired_comparison(ours, base, False)
    assert c["ahead"] == 19 and abs(c["p_value"] - exact) < 4 / SAMPLED_PATTERNS


def test_report_pairs_runs_by_seed(tmp_path):
    from rfworld.learning.report import build_report

    for init, errors in (
        ("random", (500.0, 520.0, 540.0)),
        ("inpaint_tgul", (497.0, 519.0, 538.0)),
    ):
        for seed, error in enumerate(errors):
            doc = {"kind": "evaluation", "task": "pose", "setting": "fixed", "train_split": "train",
                   "init_method": init, "config": {"seed": seed},
                   "metrics": {"mean_error_mm": error}}  # fmt: skip
            (tmp_path / f"{init}_{seed}.json").write_text(json.dumps(doc))
    text = build_report(tmp_path).read_text()
    assert "| inpaint_tgul | pose error [mm] | 3 | 3 | -2.00 | 0.58 | 0.250 |" in text


def test_report_keeps_pretraining_runs_of_one_method_apart(tmp_path):
    """Heads from two inpaint_tgul checkpoints (two pretraining seeds) get a row and a paired
    line each against the same random-init heads; one checkpoint keeps the method's plain name.
    (Evaluations name the init at the top level; older pose ones only in their metrics.)"""
    from rfworld.learning.report import build_report

    runs = {
        "random": (None, (500.0, 520.0)),
        "a": ("runs/inpaint_tgul/last.pt", (490.0, 500.0)),
        "b": ("runs/inpaint_tgul_seed1/last.pt", (510.0, 530.0)),
    }
    for name, (init, errors) in runs.items():
        for seed, error in enumerate(errors):
            doc = {"kind": "evaluation", "task": "pose", "setting": "fixed", "train_split": "train",
                   "init_method": "random" if init is None else "inpaint_tgul",
                   "config": {"seed": seed}, "metrics": {"mean_error_mm": error, "init": init}}  # fmt: skip
            if name == "b":
                doc["init"] = init  # the newer layout
            (tmp_path / f"{name}_{seed}.json").write_text(json.dumps(doc))
    text = build_report(tmp_path).read_text()
    assert "| inpaint_tgul (inpaint_tgul) | 2 | 495.0 ± 5.0 |" in text
    assert "| inpaint_tgul (inpaint_tgul_seed1) | 2 | 520.0 ± 10.0 |" in text
    assert "| inpaint_tgul (inpaint_tgul) | pose error [mm] | 2 | 2 | -15.00 |" in text
    assert "| inpaint_tgul (inpaint_tgul_seed1) | pose error [mm] | 2 | 0 | +10.00 |" in text
    # Another inpaint_tgul_seed1 elsewhere: both named by their whole path.
    doc = json.loads((tmp_path / "b_0.json").read_text())
    doc["init"] = "other/inpaint_tgul_seed1/last.pt"
    (tmp_path / "c_0.json").write_text(json.dumps(doc))
    text = build_report(tmp_path).read_text()
    assert "| inpaint_tgul (runs/inpaint_tgul_seed1) | 2 |" in text
    assert "| inpaint_tgul (other/inpaint_tgul_seed1) | 1 |" in text
    for f in [*tmp_path.glob("b_*.json"), *tmp_path.glob("c_*.json")]:
        f.unlink()
    assert "| inpaint_tgul | 2 | 495.0 ± 5.0 |" in build_report(tmp_path).read_text()


def test_report_keeps_runs_of_other_settings_in_their_own_tables(tmp_path):
    """Random-init runs of width 4 and 8 are two tables, not two seeds of one; seeds of one
    width average in their table."""
    from rfworld.learning.report import build_report

    for name, width, seed, error in (("a", 4, 0, 500.0), ("b", 4, 1, 520.0), ("c", 8, 0, 400.0)):
        doc = {"kind": "evaluation", "task": "pose", "setting": "fixed", "train_split": "train",
               "init_method": "random", "config": {"seed": seed, "width": width, "num_workers": seed},
               "metrics": {"mean_error_mm": error}}  # fmt: skip
        (tmp_path / f"{name}.json").write_text(json.dumps(doc))
    text = build_report(tmp_path).read_text()
    assert "## Fixed feature extractor, trained on `train`, width 4" in text
    assert "## Fixed feature extractor, trained on `train`, width 8" in text
    assert "| random | 2 | 510.0 ± 10.0 |" in text and "| random | 1 | 400.0 |" in text
    assert "num_workers" not in text


def test_a_head_that_ignores_its_features_scores_the_box_mean_pose_baseline(tiny_corpus, tmp_path):
    """The checkpoint keeps the mean keypoint offsets the head started from; with its last layer's
    weights zeroed and its bias set back to them, the model answers that mean pose at every box, and
    its evaluation equals the box_mean_pose baseline that evaluate reports beside it."""
    import torch

    run = tmp_path / "pose"
    assert (
        train_main(["--task", "pose", "--data", str(tiny_corpus), "--out", str(run), *COMMON]) == 0
    )
    state = torch.load(run / "last.pt", weights_only=True)
    start = torch.tensor(state["start_offset_m"])
    assert start.shape == (14, 3)
    last = [k for k in state["model"] if k.startswith("head.mlp.")][-2:]  # weight, bias
    state["model"][last[0]].zero_()
    state["model"][last[1]].copy_(start.reshape(-1))
    torch.save(state, run / "constant.pt")
    out = tmp_path / "eval.json"
    assert evaluate_main(["--task", "pose", "--checkpoint", str(run / "constant.pt"),
                          "--data", str(tiny_corpus), "--out", str(out)]) == 0  # fmt: skip
    m = json.loads(out.read_text())["metrics"]
    assert m["mean_error_mm"] == pytest.approx(m["box_mean_pose_error_mm"], rel=1e-5)
    assert m["root_error_mm"] == pytest.approx(m["box_mean_pose_root_error_mm"], rel=1e-5)
    # The same holds on the subset of person-frames whose box is on the person.
    assert 0 < m["on_person_frames"] <= m["frames_scored"] - m["person_frames_without_box"]
    assert m["on_person_error_mm"] == pytest.approx(m["on_person_box_mean_pose_error_mm"], rel=1e-5)
    # A gate wider than the room takes in every boxed person-frame.
    state["config"]["box_gate_m"] = 1000.0
    torch.save(state, run / "wide.pt")
    assert evaluate_main(["--task", "pose", "--checkpoint", str(run / "wide.pt"),
                          "--data", str(tiny_corpus), "--out", str(out) + ".wide"]) == 0  # fmt: skip
    wide = json.loads((tmp_path / "eval.json.wide").read_text())["metrics"]
    assert wide["on_person_gate_m"] == 1000.0
    assert wide["on_person_frames"] == m["frames_scored"] - m["person_frames_without_box"]


def test_the_room_discriminator_learns_the_room_and_pushes_the_embedding_away(
    tiny_corpus, tmp_path
):
    """``room_logits`` hands the discriminator the room loss's gradient unchanged and the
    embedding its negative; ``--room-adversary`` trains one (the tiny corpus has two rooms) and the
    checkpoint evaluates."""
    import torch

    from rfworld.learning.model import ModelConfig
    from rfworld.learning.tasks.reid import ReidModel

    torch.manual_seed(0)
    model = ReidModel(ModelConfig(width=4, encoder_blocks=1, decoder_blocks=1), 3, None, 2)
    emb = torch.randn(5, 128, requires_grad=True)
    rooms = torch.tensor([0, 1, 1, 0, 1])
    loss = torch.nn.functional.cross_entropy(model.room_logits(emb), rooms)
    grad_emb, grad_head = torch.autograd.grad(loss, [emb, model.room[0].weight])
    plain = torch.nn.functional.cross_entropy(model.room(emb), rooms)
    want_emb, want_head = torch.autograd.grad(plain, [emb, model.room[0].weight])
    torch.testing.assert_close(grad_emb, -want_emb)
    torch.testing.assert_close(grad_head, want_head)

    out = tmp_path / "reid_adversary"
    assert train_main(["--task", "reid", "--setting", "finetune", "--data", str(tiny_corpus),
                       "--out", str(out), "--room-adversary", "1.0", *COMMON]) == 0  # fmt: skip
    state = torch.load(out / "last.pt", weights_only=True)
    assert state["config"]["room_adversary"] == 1.0 and "room.2.weight" in state["model"]
    assert evaluate_main(["--task", "reid", "--checkpoint", str(out / "last.pt"),
                          "--data", str(tiny_corpus), "--out", str(out / "eval.json")]) == 0  # fmt: skip
    assert "map" in json.loads((out / "eval.json").read_text())["metrics"]


def test_bone_lengths_average_each_persons_present_frames_against_a_loop():
    import numpy as np
    import torch

    from rfworld.learning.tasks.reid import BONES, bone_lengths_m

    rng = np.random.default_rng(0)
    kp = rng.normal(size=(2, 5, 3, 14, 3))
    present = rng.random((2, 5, 3)) > 0.4
    present[1, :, 2] = False  # a person in no frame
    got = bone_lengths_m(torch.tensor(kp), torch.tensor(present)).numpy()
    assert got.shape == (2, 3, 13) and len(BONES) == 13
    for b in range(2):
        for p in range(3):
            frames = [t for t in range(5) if present[b, t, p]]
            for j, (i, k) in enumerate(BONES):
                lengths = [np.linalg.norm(kp[b, t, p, i] - kp[b, t, p, k]) for t in frames]
                assert got[b, p, j] == pytest.approx(np.mean(lengths) if frames else 0.0)


def test_reid_skeleton_loss_and_static_removal_train_and_evaluate(tiny_corpus, tmp_path, capsys):
    import torch

    out = tmp_path / "reid_skeleton"
    assert train_main(["--task", "reid", "--setting", "finetune", "--data", str(tiny_corpus),
                       "--out", str(out), "--reid-skeleton", "1.0", "--static-removal", "clip",
                       *COMMON]) == 0  # fmt: skip
    state = torch.load(out / "last.pt", weights_only=True)
    assert state["config"]["reid_skeleton"] == 1.0 and state["skeleton"] is True
    assert state["normalizer"]["static_removal"] == "clip"  # evaluation reads the same input
    assert state["model"]["bones.weight"].shape == (13, 128)
    logged = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    assert any("bones" in r and r["bones"] > 0 for r in logged)
    assert evaluate_main(["--task", "reid", "--checkpoint", str(out / "last.pt"),
                          "--data", str(tiny_corpus), "--out", str(out / "eval.json")]) == 0  # fmt: skip
    metrics = json.loads((out / "eval.json").read_text())["metrics"]
    assert 0.0 <= metrics["cmc_1"] <= 1.0
    assert 0.0 <= metrics["bones"]["cmc_1"] <= 1.0 and 0.0 <= metrics["true_bones"]["cmc_1"] <= 1.0
    assert metrics["bone_error_cm"] > 0.0 and metrics["bone_spread_cm"] > 0.0
    track = metrics["track"]
    assert 0 < track["queries"] <= metrics["queries"] and 0.0 <= track["bones"]["cmc_1"] <= 1.0
    assert train_main(["--task", "reid", "--data", str(tiny_corpus), "--out",
                       str(tmp_path / "bad"), "--reid-skeleton", "11", *COMMON]) == 2  # fmt: skip
    assert "--reid-skeleton: must be from 0 to 10.0" in capsys.readouterr().err
    assert train_main(["--task", "reid", "--data", str(tiny_corpus), "--out",
                       str(tmp_path / "bad"), "--static-removal", "frame", *COMMON]) == 2  # fmt: skip
    assert "--static-removal: unknown 'frame'; choose one of: none, clip" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


def test_bone_matching_on_distinct_bodies_finds_everyone_and_ignores_a_common_offset():
    import numpy as np

    from rfworld.learning.tasks.reid import BONES, _bone_matching

    rng = np.random.default_rng(0)
    people = rng.normal(40.0, 3.0, size=(6, len(BONES)))  # [id, bone] true lengths [cm]
    ids = np.repeat(np.arange(6), 2)
    true = people[ids] + rng.normal(0.0, 0.01, size=(12, len(BONES)))
    q_bones = np.stack([true, true + 2.5], axis=1)  # an estimate 2.5 cm long on every bone
    g_bones = np.stack([true[::-1], true[::-1] + 2.5], axis=1)
    q = (None, ids, np.array(["q"] * 12))
    g = (None, ids[::-1], np.array(["g"] * 12))
    got = _bone_matching(q, g, q_bones, g_bones, estimated=True)
    assert got["true_bones"]["cmc_1"] == 1.0 and got["bones"]["cmc_1"] == 1.0
    assert got["bone_error_cm"] == pytest.approx(2.5)
    assert got["bone_spread_cm"] == pytest.approx(true.std(0).mean())
    assert "bones" not in _bone_matching(q, g, q_bones, g_bones, estimated=False)


def test_tracks_average_each_persons_clips_of_a_session():
    import numpy as np

    from rfworld.learning.tasks.reid import BONES, _tracks

    emb = np.array([[3.0, 0.0], [0.0, 2.0], [5.0, 0.0], [1.0, 1.0]])
    ids, sessions = np.array([7, 7, 7, 8]), np.array(["a", "a", "b", "a"])
    bones = np.arange(4 * 2 * len(BONES), dtype=float).reshape(4, 2, len(BONES))
    (t_emb, t_ids, t_sessions), t_bones = _tracks((emb, ids, sessions), bones)
    assert list(zip(t_sessions, t_ids, strict=True)) == [("a", 7), ("a", 8), ("b", 7)]
    np.testing.assert_allclose(t_emb, [[0.5, 0.5], [0.5**0.5, 0.5**0.5], [1.0, 0.0]])
    np.testing.assert_allclose(t_bones[0], bones[:2].mean(0))
    np.testing.assert_allclose(t_bones[2], bones[2])


def test_clip_jitter_trains_and_the_flip_test_scores_pose_only(tiny_corpus, tmp_path, capsys):
    out = tmp_path / "jitter"
    assert train_main(["--task", "pose", "--setting", "finetune", "--data", str(tiny_corpus),
                       "--out", str(out), *COMMON, "--clip-jitter", "4", "--augment",
                       "mirror"]) == 0  # fmt: skip
    args = ["--task", "pose", "--checkpoint", str(out / "last.pt"), "--data", str(tiny_corpus)]
    assert evaluate_main([*args, "--out", str(out / "plain.json")]) == 0
    assert evaluate_main([*args, "--out", str(out / "flip.json"), "--flip-test"]) == 0
    plain, flip = (
        json.loads((out / f).read_text())["metrics"] for f in ("plain.json", "flip.json")
    )
    assert flip["flip_test"] and not plain["flip_test"]
    assert flip["root_relative_error_mm"] != plain["root_relative_error_mm"]
    assert flip["mean_pose_root_relative_error_mm"] == plain["mean_pose_root_relative_error_mm"]
    capsys.readouterr()
    rc = evaluate_main(["--task", "action", "--checkpoint", str(out / "last.pt"), "--data",
                        str(tiny_corpus), "--flip-test"])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "pose task only" in err[0]
    rc = train_main(["--task", "pose", "--data", str(tiny_corpus), "--out", str(tmp_path / "bad"),
                     *COMMON, "--clip-jitter", "41"])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "0 to" in err[0] and not (tmp_path / "bad").exists()
    rc = train_main(["--task", "pose", "--setting", "fixed", "--data", str(tiny_corpus),
                     "--out", str(tmp_path / "bad"), *COMMON, "--clip-jitter", "4"])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "clip" in err[0] and not (tmp_path / "bad").exists()
