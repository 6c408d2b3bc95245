"""Every benchmark also runs as a smoke test in a tiny configuration (no timing asserted)."""

import argparse
import importlib.util
import json
from pathlib import Path

import pytest


def _load(name):
    path = Path(__file__).resolve().parents[1] / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_render_convergence_compares_consecutive_budgets(tmp_path):
    """Two budgets give one row per view; a map against itself changes by 0 dB, against itself
    times two by 10 log10 2."""
    import numpy as np

    render = _load("render")
    scene = tmp_path / "scene.npz"
    render.save(str(scene), frames=2)
    (row,) = render.convergence(
        dict(np.load(scene)), "lowres", "cpu", [(16, 8), (23, 11, 8, 4)], repeats=2
    )
    assert (row["rays_low"], row["rays_high"]) == (128, 253)
    assert (row["body_rays_low"], row["body_rays_high"]) == (0, 32)
    assert len(row["horizontal_rms_db_each"]) == 2
    assert row["horizontal_rms_db"] == np.mean(row["horizontal_rms_db_each"]) > 0
    assert row["vertical_rms_db"] > 0
    m = np.random.default_rng(0).random((8, 6)) + 0.1
    assert render.rms_db_change(m, m) == 0.0
    assert abs(render.rms_db_change(2 * m, m) - 10 * np.log10(2)) < 1e-9


def test_render_benchmark_runs_and_reports(tmp_path):
    render = _load("render")
    scene = tmp_path / "scene.npz"
    render.save(str(scene), frames=4)
    args = argparse.Namespace(
        scene=str(scene),
        device="cpu",
        presets=["lowres"],
        rays=["16x8", "16x8+8x8"],
        frames=4,
        launch=2,
        repeats=2,
        curves=False,
        max_rays=0,
        rooms=2,
        room_frames=2,
        no_checks=False,
        no_reuse_static=False,
        out=str(tmp_path / "render.json"),
    )
    result = render.run(args)
    m, boxed = result["presets"]
    # Each sequence's room traced once without the person; per frame only the rays it may change.
    assert m["reuse_static"] and 0 < m["traced_rays_per_frame"] < m["rays_per_frame"]
    assert m["traced_rays_per_frame"] <= m["traced_sequences_per_frame"]
    assert m["traced_sequences_per_frame"] <= 2 ** (m["bounces"] - 1) * m["traced_rays_per_frame"]
    assert m["frames"] == 4 and m["rays_per_frame"] == 128
    assert boxed["rays_per_frame"] == 128 + 64 and boxed["floor_ms_per_frame"] > 0
    assert m["frame_pairs_per_s"] > 0 and m["floor_ms_per_frame"] > 0
    slowest, fastest = m["frame_pairs_per_s_range"]  # the median of two renders lies between
    assert m["repeats"] == 2 and slowest <= m["frame_pairs_per_s"] <= fastest
    (k,) = result["kernels"]
    assert k["two_bounce_floor_queries_per_ray"] >= 1 and k["two_bounce_floor_ms_per_frame"] > 0
    assert k["trace_ratio_to_two_bounce_floor_per_query"] > 0
    # The floors of the rays the last launch traced again: one query a ray, then up to six.
    assert 0 < k["changed_rays_floor_ms_per_frame"] < k["changed_two_bounce_floor_ms_per_frame"]
    assert 0 < k["changed_two_bounce_floor_queries_per_item"] <= 6
    shared = result["rooms"][0]
    assert shared["rooms"] == 2 and shared["frames_per_room"] == 2
    assert shared["frame_pairs_per_s_shared_launches"] > 0
    assert json.loads((tmp_path / "render.json").read_text())["presets"][0]["frames"] == 4


def test_two_bounce_floor_counts_the_queries_of_its_paths_inside_a_closed_box():
    """The two-bounce floor's queries per ray, counted by hand: inside a 2 m cube turned inside out
    around the radar, the first face, the mirror ray's second face, the visibility ray from there
    back across the empty cube, and the crossing ray out through the first face (nothing behind
    it): four; the floor makes one."""
    import numpy as np

    from rfworld.rf_render import MaterialTable
    from rfworld.sim.mesh import box_mesh

    render = _load("render")
    v, f = box_mesh(np.zeros(3), np.full(3, 2.0))
    body_v, body_f = box_mesh(np.array((0.0, -5.0, 0.0)), np.full(3, 0.1))  # behind the radar
    scene = dict(
        room_vertices=v,
        room_faces=f[:, ::-1],
        room_materials=np.full(len(f), MaterialTable().index("concrete"), np.int32),
        radar_position=np.zeros(3),
        radar_rotation=np.eye(3),
        body_vertices=np.stack([body_v] * 2),
        body_faces=body_f,
        body_materials=np.zeros(len(body_f), np.int32),
    )
    renderer = render._renderer(scene, "lowres", "cpu", (24, 16), 2)
    floors = render._floors(scene, renderer, "cpu", 2, ("floor", "paths"))
    seconds, per_ray = floors["paths"]
    assert per_ray == 4.0 and seconds > 0
    assert floors["floor"][1] == 1.0


def test_kernel_resources_reads_registers_and_stack_from_warps_cubin(tmp_path):
    """Without a GPU: the tracer compiled for sm_90 through Warp's NVRTC has the kernels of its
    module, each at most 255 registers and a stack no smaller than its PTX's local depot (the BVH
    traversal stack makes trace_paths' depot nonzero); ptxas's report is parsed as written."""
    kr = _load("kernel_resources")
    tracer = kr.measure("rfworld.rf_render.kernels.paths")
    assert {"trace_paths", "trace_first", "trace_sequences"} <= set(tracer)
    assert "bin_delays" in kr.measure("rfworld.rf_render.kernels.synthesis")
    for r in tracer.values():
        assert 0 < r["registers"] <= 255 and r["code_bytes"] > 0
        assert r["stack_bytes"] >= r["local_depot_bytes"] >= 0
        assert r["spilled_bytes"] == r["stack_bytes"] - r["local_depot_bytes"]
    assert tracer["trace_paths"]["local_depot_bytes"] > 0
    # The tracers' launch bounds hold: a block of TRACE_BLOCK threads fits one H100 SM's registers.
    from rfworld.rf_render.kernels.paths import TRACE_BLOCK

    for kernel in ("trace_paths", "trace_sequences"):
        assert tracer[kernel]["registers"] <= 65536 // TRACE_BLOCK
    ptx = (
        ".visible .entry k_0123abcd_cuda_kernel_forward(\n.param .u64 a\n)\n{\n"
        "\t.local .align 16 .b8 \t__local_depot0[304];\n\tret;\n}\n"
        ".visible .entry j_89abcdef_cuda_kernel_forward(\n)\n{\n\tret;\n}\n"
    )
    assert kr.ptx_local_depots(ptx) == {"k": 304, "j": 0}
    fake = tmp_path / "ptxas"
    fake.write_text(
        '#!/bin/sh\necho "ptxas info    : Function properties for k_0123abcd_cuda_kernel_forward\n'
        '    496 bytes stack frame, 276 bytes spill stores, 184 bytes spill loads" >&2\n'
    )
    fake.chmod(0o755)
    spills = kr.ptxas_spills(str(fake), tmp_path / "x.ptx", 90)
    assert spills == {"k": {"spill_store_bytes": 276, "spill_load_bytes": 184}}


def test_kernel_resources_reads_trace_options_and_names_the_allowed_ones():
    """The CUDA options of ``trace_paths`` that ``--trace-options`` and ``gpu/render_ab.sh``'s tails
    set: each word its own option, launch bounds also the block size to launch in."""
    kr = _load("kernel_resources")
    assert kr.trace_options("") == ({}, None)
    assert kr.trace_options("gs") == ({"grid_stride": True}, None)
    assert kr.trace_options("nogs lb128/3 smem") == (
        {"grid_stride": False, "launch_bounds": (128, 3), "enable_cuda_smem_spilling": True},
        128,
    )
    for bad, says in (
        ("lb100/2", "multiple of 32"),
        ("lb256/0", "B >= 1"),
        ("fast", "nogs, gs, smem"),
    ):
        with pytest.raises(ValueError, match=says):
            kr.trace_options(bad)


def test_launch_in_blocks_sets_the_block_size_of_the_chosen_kernels_only(monkeypatch):
    """``gpu/render_ab.sh``'s ``+bdN`` and ``+lbT/B`` tails: the chosen kernels launch in blocks of
    N also where the caller names its own size (the renderer's ``trace_paths``), the others as
    called."""
    import warp as wp

    from rfworld.rf_render.kernels import geometry, paths, reuse

    kr = _load("kernel_resources")
    seen = []
    monkeypatch.setattr(wp, "launch", lambda kernel, *a, **kw: seen.append((kernel, kw)))
    kr.launch_in_blocks(64, kernels=(paths.trace_paths,))
    wp.launch(paths.trace_paths, dim=8, block_dim=paths.TRACE_BLOCK)
    wp.launch(reuse.every_ray, dim=8, block_dim=128)
    wp.launch(geometry.face_areas, dim=8)
    assert [kw.get("block_dim") for _, kw in seen] == [64, 128, None]


def test_sim_benchmark_runs_and_reports():
    result = _load("sim").run(seconds_per_episode=2.0, episodes=2)
    assert result["frames"] == 120 and result["frames_per_s_one_core"] > 0


def test_action_mix_counts_every_labelled_frame_once():
    from rfworld.pipeline import CorpusConfig

    cfg = CorpusConfig(rooms=2, subjects=3, sequences_per_subject=1, duration_s=3.0)
    result = _load("action_mix").run(cfg, sequences=2, rare=0.25)
    classes = result["per_class"]
    assert result["sequences"] == 2 and result["person_frames"] >= 2 * 90
    assert sum(c["frame_share"] for c in classes.values()) == pytest.approx(1.0)
    assert sum(c["instances"] for c in classes.values()) == result["instances"]
    even = result["instances"] / len(classes)
    assert result["rare_classes"] == [a for a, c in classes.items() if c["instances"] < even / 4]


def test_plausibility_benchmark_runs_and_reports():
    bench = _load("plausibility")
    result = bench.run(bench.episode_jobs(2, 3.0, 2), max_people=2)
    assert result["body_furniture"]["all"]["frames"] == 3 * 90  # one person, then two
    assert "all" in result["body_body"]
    # The corpus mode simulates what generate_dataset plans: rooms 2, subjects 2, 2 sessions each.
    jobs = bench.corpus_jobs(2, 2)
    assert len(jobs) == 4 and {j[2] for j in jobs} == {60.0}


def test_reader_benchmark_runs_and_reports(tiny_corpus):
    result = _load("reader").run(str(tiny_corpus), "train", clip_len=20, workers=0, batch_size=2)
    assert result["frames"] == result["clips"] * 20 > 0 and result["frames_per_s"] > 0


def test_train_benchmark_runs_and_reports():
    args = argparse.Namespace(
        device="cpu", methods=["inpaint_tgul", "simclr_tgul"], sequences=2, frames=24,
        clip_len=8, batch_size=2, width=4, epochs=1, steps=1, workers=0, out=None,
    )  # fmt: skip
    result = _load("train").run(args)
    assert [m["method"] for m in result["methods"]] == ["inpaint_tgul", "simclr_tgul"]
    assert all(
        m["model_only_clips_per_s"] > 0 and m["train_clips_per_s"] > 0 for m in result["methods"]
    )


def test_train_benchmark_times_the_model_alone_in_channels_last_with_its_top_kernels():
    """The profile lists operators with their share of the time."""
    from rfworld.learning.train import TrainConfig

    cfg = TrainConfig(batch_size=2, clip_len=8, width=4, boxes="truth", cpc_horizon=3)
    shapes = {"horizontal": (16, 16), "vertical": (16, 8)}
    rate, kernels = _load("train").model_only("inpaint_tgul", cfg, shapes, "cpu", 1, True, 3)
    assert rate > 0 and len(kernels) == 3
    assert all(0 < k["share"] <= 1 and k["ms_per_step"] > 0 for k in kernels)


def test_loader_epochs_benchmark_runs_and_reports(monkeypatch):
    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[1] / "benchmarks"))
    argv = ["--workers", "1", "--batch-size", "2", "--sequences", "2", "--frames", "40",
            "--clip-len", "20", "--epochs", "2", "--step-s", "0"]  # fmt: skip
    result = _load("loader_epochs").main(argv)
    assert result["clips"] == 4 and len(result["waits"]) == 2  # epoch 1's two batches
    assert result["mean_wait_at_epoch_start_s"] >= 0 and result["mean_wait_within_epoch_s"] >= 0


def test_pose_sensitivity_benchmark_runs_and_reports():
    result = _load("pose_sensitivity").main(["--presets", "lowres", "--rays", "32x24"])
    (r,) = result["results"]
    for view in ("horizontal", "vertical"):
        assert set(r[view]) == {"shift_5cm", "heading_90deg", "heading_180deg", "right_arm_out"}
        # Every variant moves the body, so every one changes the map.
        assert all(v > 0 for v in r[view].values())


def test_same_heatmaps_tells_identical_maps_from_a_one_ulp_change():
    import numpy as np
    import pytest

    same_heatmaps = _load("same_heatmaps")
    h = np.linspace(1.0, 2.0, 12, dtype=np.float32).reshape(3, 4)
    v = np.full((3, 2), 0.5, np.float32)
    q = np.array([7, 9])
    moved = h.copy()
    moved[1, 2] = np.nextafter(moved[1, 2], np.float32(3.0))
    ref = {("lowres", 2, "binned"): (h, v, q), ("rfpose", 1, "exact"): (h, v, q)}
    new = {
        ("lowres", 2, "binned"): (h.copy(), v.copy(), q.copy()),
        ("rfpose", 1, "exact"): (moved, v, q + 1),
    }
    same, differ = same_heatmaps.compare(ref, new)
    assert same["identical"] and same["queries_identical"]
    assert same["max_difference_over_peak"] == 0.0
    assert not differ["identical"] and not differ["queries_identical"]
    ulp = float(moved[1, 2] - h[1, 2])
    assert differ["max_difference_over_peak"] == pytest.approx(ulp / 2.0)
    assert ("rfpose", 1, "exact") == (differ["preset"], differ["bounces"], differ["synthesis"])
    assert len(same_heatmaps.cases()) == 12


def test_render_timeline_sums_the_cards_busy_and_idle_time_from_a_trace():
    """Overlapping ops count once, the idle gaps between them are listed longest first with the
    ops either side, and host-side events are left out (times in us, results in ms)."""
    timeline = _load("render_timeline")
    events = [
        {"ph": "X", "cat": "kernel", "name": "a", "ts": 0.0, "dur": 1000.0},
        {"ph": "X", "cat": "gpu_memcpy", "name": "copy", "ts": 500.0, "dur": 1000.0},
        {"ph": "X", "cat": "cpu_op", "name": "host", "ts": 1500.0, "dur": 9000.0},
        {"ph": "X", "cat": "kernel", "name": "b", "ts": 4500.0, "dur": 500.0},
        {"ph": "X", "cat": "gpu_memset", "name": "zero", "ts": 5500.0, "dur": 500.0},
    ]
    ops = timeline.device_ops(events)
    assert [o[2] for o in ops] == ["a", "copy", "b", "zero"]
    out = timeline.timeline_summary(ops)
    assert out["span_ms"] == 6.0 and out["busy_ms"] == 2.5 and out["idle_ms"] == 3.5
    assert out["idle_gaps"] == 2
    assert out["longest_gaps"] == [
        {"ms": 3.0, "after": "copy", "before": "b"},
        {"ms": 0.5, "after": "b", "before": "zero"},
    ]
    assert out["op_ms"] == {"a": 1.0, "copy": 1.0, "b": 0.5, "zero": 0.5}


def test_ncu_stalls_sums_the_line_rows_of_a_source_page(tmp_path):
    """A two-file ``cuda,sass`` source page written by hand: the line rows' samples are summed per
    reason, file and line (instruction rows, which repeat them, are not), as fractions."""
    stalls = _load("ncu_stalls")
    cols = ["Line No", "Source", "Address", "Source", stalls.SAMPLES, "stall_wait", "stall_no_inst"]
    cols += ["stall_wait (Not Issued)"]

    def row(*cells):
        return ",".join(f'"{c}"' for c in cells)

    page = "\n".join(
        [
            row("File Path", "/x/mesh.h"),
            row("Function Name", "k"),
            row(*cols),
            row("10", "a = b;", "-", "-", "6", "4", "2", "9"),
            row("", "", "0x10", "FADD R1, R2, R3", "6", "4", "2", "9"),
            row("11", "c = d;", "-", "-", "0", "0", "0", "0"),
            row("File Path", "/x/tracer.py"),
            row("Function Name", "k"),
            row(*cols),
            row("7", "h = q()", "-", "-", "2", "0", "2", "0"),
        ]
    )
    path = tmp_path / "page.csv"
    path.write_text(page + "\n")
    out = stalls.stalls(str(path), top=2)
    assert out["samples"] == 8
    assert out["by_reason"] == {"stall_wait": 0.5, "stall_no_inst": 0.5}
    assert out["by_file"] == {"mesh.h": 0.75, "tracer.py": 0.25}
    first, second = out["top_lines"]
    assert (first["file"], first["line"], first["text"], first["share"]) == (
        "mesh.h",
        10,
        "a = b;",
        0.75,
    )
    assert first["reasons"] == {"stall_wait": 4 / 6, "stall_no_inst": 2 / 6}
    assert (second["file"], second["line"], second["reasons"]) == (
        "tracer.py",
        7,
        {"stall_no_inst": 1.0},
    )
    path.write_text(row("Kernel Name", "k") + "\n" + row("Address", "Source") + "\n")
    with pytest.raises(ValueError, match="cuda,sass"):
        stalls.stalls(str(path))


def test_multi_gpu_summary_scales_against_the_fewest_gpus(tmp_path, capsys):
    """The multi-GPU figures from runs laid out as ``gpu/multi_gpu.sh`` leaves them, by hand: 2 GPUs
    at 1.8x one GPU's frames/s are 90 % efficient, and the loss curve's largest relative step
    away from one GPU's is read off."""
    mg = _load("multi_gpu")
    runs = tmp_path / "runs"
    for n, seconds, clips, loss in ((1, 10.0, 4.0, [1.0, 0.5]), (2, 10.0 / 1.8, 6.0, [1.1, 0.5])):
        gen, train = runs / f"gen_{n}", runs / f"train_{n}"
        gen.mkdir(parents=True)
        train.mkdir()
        frames = [{"frames": 300}, {"frames": 600}]
        (gen / "manifest.json").write_text(json.dumps({"sequences": frames}))
        (gen / "seconds").write_text(f"{seconds}\n")
        epochs = [{"epoch": k + 1, "loss": v} for k, v in enumerate(loss)]
        metrics = {"world_size": n, "clips_per_s": clips, "epochs": epochs}
        (train / "metrics.json").write_text(json.dumps(metrics))
    one, two = mg.summarize(runs)
    assert (
        one["generation"]["frames_per_s"] == 90.0 and one["generation"]["scaling_efficiency"] == 1
    )
    assert abs(two["generation"]["frames_per_s_per_gpu"] - 81.0) < 1e-9
    assert abs(two["generation"]["scaling_efficiency"] - 0.9) < 1e-9
    assert two["training"]["scaling_efficiency"] == 0.75
    assert abs(two["training"]["max_relative_loss_difference"] - 0.1) < 1e-9
    out = tmp_path / "mg.json"
    assert mg.main(["--runs", str(runs), "--card", "H100", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["card"] == "H100"
    assert mg.main(["--runs", str(tmp_path / "none")]) == 2
    assert "no gen_N/ or train_N/ runs" in capsys.readouterr().err


def test_learnability_runs_resumes_and_reports_floors(tiny_corpus, tmp_path, capsys):
    """One pose run on the tiny corpus writes rows with their floors; the same command again
    keeps them and trains nothing; merge keeps a row once; floors and align read labels only."""
    import shutil

    learn = _load("learnability")
    corpus = tmp_path / "tiny"
    shutil.copytree(tiny_corpus, corpus)
    args = ["run", "--corpus", str(corpus), "--hours", "1", "--contexts", "8", "--tasks", "pose",
            "--epochs", "1", "--width", "4", "--batch-frames", "24", "--num-workers", "0",
            "--pose-head", "temporal", "--runs", str(tmp_path / "runs"),
            "--out", str(tmp_path / "rows.json")]  # fmt: skip
    assert learn.main(args) == 0
    rows = json.loads((tmp_path / "rows.json").read_text())
    assert [r["metric"] for r in rows] == ["root_relative_error_mm", "error_mm"]
    first = rows[0]
    assert first["radar"] == "lowres" and first["context_frames"] == 8 and first["task"] == "pose"
    assert first["floor"] > 0 and first["value"] > 0 and first["floor_heading_known"] > 0
    assert first["identities"] >= 1 and first["card"].startswith("cpu")
    assert 0 <= first["heading_reversed_share"] <= 1 and first["floor_axis_known"] > 0
    assert (corpus / "splits" / "learn_1h.json").is_file()
    assert learn.main(args) == 0
    assert "kept:" in capsys.readouterr().out
    assert json.loads((tmp_path / "rows.json").read_text()) == rows
    # Another learning rate is another run; the flip test scores that same run again.
    assert learn.main([*args, "--lr", "5e-4", "--flip-test"]) == 0
    more = json.loads((tmp_path / "rows.json").read_text())[2:]
    assert [(r.get("lr"), r.get("flip_test", False)) for r in more] == [
        (5e-4, False), (5e-4, False), (5e-4, True), (5e-4, True)
    ]  # fmt: skip
    (run,) = [d for d in (tmp_path / "runs").iterdir() if "lr0.0005" in d.name]
    assert (run / "eval.json").is_file() and (run / "eval_flip.json").is_file()
    merged = learn.merge([str(tmp_path / "rows.json")] * 2, str(tmp_path / "all.json"))
    assert len(merged) == 6
    floors = learn.pose_floors(corpus)
    assert (
        floors["heading_known_root_relative_error_mm"] < floors["mean_pose_root_relative_error_mm"]
    )
    assert floors["action_and_heading_known_root_relative_error_mm"] > 0
    align = learn.label_alignment(corpus, "train", every=5)
    assert set(align) == {"horizontal", "vertical"}
    assert align["horizontal"]["peak_to_nearest_keypoint_median_px"] >= 0
    learn.plot(argparse.Namespace(json=str(tmp_path / "all.json"), out=str(tmp_path / "c.png")))
    assert (tmp_path / "c.png").stat().st_size > 0


def test_learnability_oracle_maps_put_every_spot_on_a_keypoint(tiny_corpus, tmp_path):
    from rfworld.datasets.validate import validate_corpus

    learn = _load("learnability")
    oracle = learn.oracle_corpus(tiny_corpus, tmp_path / "oracle")
    assert validate_corpus(oracle).ok
    align = learn.label_alignment(oracle, "train", every=1)
    for view in ("horizontal", "vertical"):
        assert align[view]["peak_to_nearest_keypoint_median_px"] < 0.75
        # A person holding nearly still (a point, all of a 1.5 s sequence) leaves the map little
        # after each pixel's median is off: its strongest pixel may miss by more, now and then.
        assert align[view]["peak_within_2px_of_a_keypoint_share"] >= 0.9
    # Identity without learning: every query is an item of the query split, scored or skipped.
    probe = learn.identity_probe(tiny_corpus, clip=10)
    assert probe["queries"] > 0 and probe["gallery_items"] > 0
    for name in ("bones", "height", "raw", "static_removed"):
        assert 0.0 <= probe[name]["cmc_1"] <= probe[name]["cmc_5"] <= 1.0


def test_generation_profile_accounts_for_every_stage(tmp_path):
    generation = _load("generation")
    from rfworld.pipeline import CorpusConfig

    cfg = CorpusConfig(rooms=2, subjects=2, duration_s=1.0, rays_azimuth=16, rays_elevation=8)
    prof = generation.profile_stages(cfg, "cpu", 2, tmp_path)
    assert prof["frames"] == 60 and prof["sequences"] == 2
    stages = prof["stages"]
    assert {"timeline", "bodies", "render", "write_float32", "write_float16"} <= set(stages)
    assert sum(s["share"] for k, s in stages.items() if k != "write_float16") == pytest.approx(
        1.0, abs=1e-3
    )
    assert prof["bytes_per_frame"]["float16"] < prof["bytes_per_frame"]["float32"]
    run = generation.end_to_end(cfg, "cpu", 1, None, tmp_path / "corpus")
    assert run["frames"] == 4 * 30 and run["gpu_busy_share"] is None
    rate = run["end_to_end_frames_per_s"]  # rounded to 0.1 frames/s: within that of the rate
    assert run["ten_hour_corpus_s"] == pytest.approx(
        36000 * 30 / rate, abs=36000 * 30 * 0.05 / rate**2 + 0.1
    )


def test_outside_reference_matches_an_image_theory_path_as_its_reference(tmp_path):
    """Given the back wall's specular path by image theory (rfworld's own normal-incidence
    reflection, so the two reflection models agree) in place of Sionna's, ``compare`` finds the
    rendered peak at its range and level; ``rcs`` turns a person's render into square metres."""
    import numpy as np

    ref = _load("outside_reference")
    folder = tmp_path / "room"
    ref.scene(str(folder), "rfpose")
    info = json.loads((folder / "scene.json").read_text())
    from rfworld.rf_render import MaterialTable

    table = MaterialTable()
    tx, rx = np.asarray(info["tx_m"]), np.asarray(info["rx_m"])
    wall_y = ref.ROOM_M[1]
    image = tx * [1, -1, 1] + [0, 2 * wall_y, 0]
    length = np.linalg.norm(image - rx)
    point = rx + (image - rx) * (wall_y - rx[1]) / (image[1] - rx[1])
    f = info["frequency_hz"]
    n = np.sqrt(table.materials[table.index("drywall")].permittivity(f))
    tau = length / ref.LIGHT_MPS
    a = (1 - n) / (1 + n) * ref.LIGHT_MPS / f / (4 * np.pi * length) * np.exp(-2j * np.pi * f * tau)
    vertices = np.zeros((2, 1, 3))
    vertices[0, 0] = point
    np.savez(folder / "sionna_paths.npz", a=[a], tau_s=[tau], vertices_m=vertices,
             labels=np.array(["drywall_3"]), bounces=[1], seconds=0.0, version="image theory")  # fmt: skip
    out = tmp_path / "compare.json"
    ref.compare(str(folder), str(out), seeds=1)
    (row,) = json.loads(out.read_text())["peaks"]
    assert row["path"] == "drywall_3"
    assert abs(row["rfworld_range_m"][0] - length / 2) < 0.01
    assert abs(row["level_difference_db"][0]) < 1.0, row
    rcs_out = tmp_path / "rcs.json"
    ref.rcs(str(rcs_out), ["lowres"], identities=1, frames=1, aspects=2, body_rays=[128])
    rows = json.loads(rcs_out.read_text())["rows"]
    assert [r["clothing"] for r in rows] == [True, False]
    assert all(0.001 < r["rcs_m2_median"] < 10.0 for r in rows)
    assert rows[1]["rcs_m2_mean"] > rows[0]["rcs_m2_mean"]  # clothing only lowers the return
    assert all(abs(r["sphere_db"]) < 2.0 for r in rows)  # the metal sphere: pi a^2


def test_pose_step_benchmark_times_both_encoder_inputs(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[1] / "benchmarks"))
    out = tmp_path / "pose_step.json"
    args = ["--radars", "rfpose", "--clips", "1", "--frames", "4", "--width", "2", "--steps", "1"]
    assert _load("pose_step").main([*args, "--out", str(out)]) == 0
    (row,) = json.loads(out.read_text())["rows"]
    assert row["map_step_s"] > 0 and row["window_step_s"] > 0
    assert row["speedup"] == row["map_step_s"] / row["window_step_s"]


def test_learnability_reid_rows_carry_the_bone_and_track_figures():
    learn = _load("learnability")
    scores = {"cmc_1": 0.3, "map": 0.2, "chance_cmc_1": 0.1, "chance_map": 0.1, "queries": 9}
    bones = {"true_bones": {"cmc_1": 0.9, "map": 0.8}, "bones": {"cmc_1": 0.4, "map": 0.3}}
    values = scores | bones | {"bone_error_cm": 1.5, "track": scores | bones}
    (metric, value, floor, extra), cmap = learn._rows_of("reid", values)
    assert (metric, value, floor, cmap[:3]) == ("cmc_1", 0.3, 0.1, ("map", 0.2, 0.1))
    assert extra["bones_cmc_1"] == 0.4 and extra["true_bones_map"] == 0.8
    assert extra["bone_error_cm"] == 1.5 and extra["track_queries"] == 9
    assert extra["track_bones_cmc_1"] == 0.4 and extra["track_true_bones_cmc_1"] == 0.9
    assert "bones_cmc_1" not in learn._rows_of("reid", scores)[0][3]


def test_reid_bones_exact_lengths_identify_everyone_and_noise_does_not():
    bench = _load("reid_bones")
    result = bench.run([4], corpus_seed=0, queries=3, sigmas=(0.0, 50.0))
    (exact, noisy) = result["curves"]["4"]["points"]
    assert exact["cmc_1"] == 1.0 and exact["mean_abs_error_cm"] == 0.0
    assert noisy["cmc_1"] < 0.7  # 50 cm a bone: next to chance (0.25) among four people
    assert noisy["mean_abs_error_cm"] == pytest.approx(
        50.0 * (2 / 3.141592653589793) ** 0.5, rel=0.2
    )
    assert 1.0 < result["bone_spread_cm"] < 6.0  # adults differ by a few cm a bone
    curve = [{"sigma_cm": 0.0, "cmc_1": 1.0}, {"sigma_cm": 1.0, "cmc_1": 0.5}]
    assert bench.sigma_for(curve, 0.75) == pytest.approx(0.5)
    assert bench.sigma_for(curve, 1.5) is None  # not even exact lengths
    assert bench.sigma_for(curve, 0.4) == 1.0  # reached at every level: the largest one
