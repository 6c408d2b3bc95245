"""Every benchmark also runs as a smoke test in a tiny configuration (no timing asserted)."""

import importlib.util
from pathlib import Path


def _load(name):
    path = Path(__file__).resolve().parents[1] / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_render_benchmark_runs_and_reports():
    result = _load("render").run("lowres", "cpu", frames=4, rays_azimuth=16, rays_elevation=8)
    assert result["frames"] == 4 and result["rays_per_frame"] == 128
    assert result["frame_pairs_per_s"] > 0


def test_sim_benchmark_runs_and_reports():
    result = _load("sim").run(seconds_per_episode=2.0, episodes=2)
    assert result["frames"] == 120 and result["frames_per_s_one_core"] > 0


def test_plausibility_benchmark_runs_and_reports():
    result = _load("plausibility").run(episodes=2, seconds=3.0, max_people=2)
    assert result["body_furniture"]["all"]["frames"] == 3 * 90  # one person, then two
    assert "all" in result["body_body"]
