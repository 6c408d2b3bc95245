"""The renderer's Warp kernels, by concern (the seams of the tracer):

- ``geometry``: constants, the hit record, the scene's device tables (``Scene``), mesh BVHs;
- ``queries``: nearest hits, visibility through solids, the next vertex, segment-box tests;
- ``scattering``: the antenna pattern, the diffuse field's phasors, the specular cell integral;
- ``paths``: the tracing kernels (rays to their vertices; what they record, ``PathSlots``);
- ``synthesis``: IF samples or delay bins from the recorded paths;
- ``reuse``: which rays and choice sequences a frame's bodies can change.

Each module with kernels is a Warp module of its own, compiled with ``KERNEL_OPTIONS``;
:func:`set_kernel_options` sets more options on all of them.
"""

from __future__ import annotations

import warp as wp

from rfworld.rf_render.kernels import geometry, paths, queries, reuse, scattering, synthesis

KERNEL_MODULES = (geometry, queries, scattering, paths, synthesis, reuse)
"""Every kernel module, in the order they build on each other."""


def set_kernel_options(options: dict) -> None:
    """Sets Warp module ``options`` on every kernel module (a changed option recompiles it)."""
    for module in KERNEL_MODULES:
        if any(wp.get_module(module.__name__).options.get(k) != v for k, v in options.items()):
            wp.set_module_options(options, module=module)
