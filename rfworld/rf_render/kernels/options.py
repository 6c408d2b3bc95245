"""The compile options every tracer kernel module is built with."""

from __future__ import annotations

import warp as wp

wp.config.log_level = wp.LOG_WARNING  # no start-up banner or per-module load lines

KERNEL_OPTIONS = {"enable_backward": False, "default_grid_stride": False}
"""Forward only: no adjoint kernels are generated, which roughly halves the compile time on a fresh
machine (the renderer never differentiates). One thread per item, without Warp's grid-stride loop
around each kernel's body: fewer registers spilled and faster traces on GPUs
(benchmarks/RESULTS.md). The CPU backend ignores the grid-stride option."""
