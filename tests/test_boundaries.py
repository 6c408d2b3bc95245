"""Data flows one way: rf_render never imports sim; learning never imports sim or rf_render."""

import subprocess
import sys

import pytest

CASES = {
    "rfworld.rf_render": ("rfworld.sim", "mujoco", "dm_control", "torch"),
    "rfworld.learning": ("rfworld.sim", "rfworld.rf_render", "mujoco", "warp", "dm_control"),
    "rfworld.sim": ("rfworld.rf_render", "rfworld.learning", "warp", "torch"),
}


@pytest.mark.parametrize("package", sorted(CASES))
def test_package_does_not_import_upstream_or_downstream_stages(package):
    code = (
        f"import sys, {package}\n"
        f"bad = [m for m in {CASES[package]!r} if m in sys.modules]\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"{package} imports {out.stdout.strip()}"
