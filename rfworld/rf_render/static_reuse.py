"""Static-room reuse (``RenderConfig.reuse_static``): each room's trace without bodies once per
sequence, and per frame only the choice sequences a frame's bodies may change traced again, as a
wavefront on CUDA, their paths swapped into the room's delay bins."""

from __future__ import annotations

import numpy as np
import warp as wp

from rfworld.rf_render.kernels.geometry import MAX_BODY_BOXES, Scene
from rfworld.rf_render.kernels.paths import (
    TRACE_BLOCK,
    PathHead,
    list_pairs,
    trace_first,
    trace_paths,
    trace_sequences,
)
from rfworld.rf_render.kernels.reuse import (
    FLAG_BLOCK,
    every_ray,
    flag_body_rays,
    flag_rays,
    gather_items,
    item_kinds,
    list_flagged,
)
from rfworld.rf_render.kernels.synthesis import bin_delays


class StaticReuse:
    """The renderer's reuse of each room's trace without bodies; mixed into ``Renderer``, whose
    device arrays and configuration it reads."""

    def _static_begin(self, scene: Scene, capacity: int) -> None:
        """Makes room for the traces without bodies of ``capacity`` (room, diffuse salt) keys
        over ``scene``'s rooms, and forgets the keys traced before (each :meth:`render_jobs` call
        traces its own)."""
        cfg, dev = self.config, self.device
        st = self._static
        if st is None or st["capacity"] < capacity:
            grid = cfg.num_grid_rays
            n = grid * cfg.slots_per_ray
            legs = 1 + 2 ** (cfg.bounces - 1) * (cfg.bounces - 1)
            st = self._static = {
                "capacity": capacity,
                "point": wp.zeros((capacity, n), dtype=wp.vec3, device=dev),
                "length": wp.zeros((capacity, n), dtype=float, device=dev),
                "amp": wp.zeros((capacity, n), dtype=wp.vec2, device=dev),
                "queries": wp.zeros((capacity, grid), dtype=wp.int32, device=dev),
                "legs": wp.zeros((capacity, grid * legs), dtype=wp.vec3, device=dev),
                "mask": wp.zeros((capacity, grid), dtype=wp.vec2i, device=dev),
                "bins": wp.zeros((capacity, *self._bins.shape[1:]), dtype=wp.vec2, device=dev),
                "box": wp.zeros((capacity, MAX_BODY_BOXES), dtype=wp.vec4, device=dev),
                "grid": wp.zeros((capacity, MAX_BODY_BOXES), dtype=wp.vec3i, device=dev),
                "salt": wp.zeros(capacity, dtype=wp.int32, device=dev),
                "parts": (
                    wp.zeros(capacity, dtype=wp.int32, device=dev),
                    wp.zeros((capacity, 1), dtype=wp.vec3, device=dev),
                    wp.zeros((capacity, 1), dtype=wp.vec3, device=dev),
                ),
            }
            empty = Scene()
            empty.row_room = wp.zeros(capacity, dtype=wp.int32, device=dev)
            empty.bodies = wp.zeros(capacity, dtype=wp.uint64, device=dev)
            empty.row_meshes = wp.ones(capacity, dtype=wp.int32, device=dev)
            empty.body_face_offset = wp.zeros(capacity, dtype=wp.int32, device=dev)
            empty.body_material = wp.zeros(1, dtype=wp.int32, device=dev)
            empty.body_reflectivity = wp.ones(1, dtype=float, device=dev)
            empty.body_area = wp.zeros((capacity, 1), dtype=float, device=dev)
            st["scene"] = empty
        empty = st["scene"]
        empty.rooms = scene.rooms
        empty.room_face_offset = scene.room_face_offset
        empty.room_material = scene.room_material
        empty.room_area = scene.room_area
        empty.field_corners = scene.field_corners
        st["keys"] = [None] * st["capacity"]
        st["used"] = [-1] * st["capacity"]
        st["launch"] = 0
        st["queries_made"] = []  # per room trace, its queries summed on the device

    def _static_rows(self, keys: list[tuple[int, int]]) -> list[int]:
        """The slot of the trace without bodies of each (room, diffuse salt) in ``keys`` (those of
        one launch), tracing those not held (in the least recently used slots of keys the launch
        does not need)."""
        st, cfg, dev = self._static, self.config, self.device
        st["launch"] += 1
        needed = list(dict.fromkeys(keys))
        new = []
        for key in needed:
            if key not in st["keys"]:
                free = [k for k in range(st["capacity"]) if st["keys"][k] not in needed]
                slot = min(free, key=lambda k: st["used"][k])
                st["keys"][slot] = key
                new.append(slot)
            st["used"][st["keys"].index(key)] = st["launch"]
        if new:
            rooms = np.array([k[0] if k else 0 for k in st["keys"]], np.int32)
            salts = np.array([k[1] if k else 0 for k in st["keys"]], np.int32)
            st["scene"].row_room.assign(rooms)
            st["salt"].assign(salts)
            grid = cfg.num_grid_rays
            every = 2 ** (2 ** (cfg.bounces - 1)) - 1  # every choice sequence
            # Every ray of the new slots, listed on the device (listing 786k on the host took 10
            # to 20 ms on a 2-core CPU, the card idle). The launch's own list is written after this
            # trace in the stream's order, so its array can hold them.
            items = self._items[: len(new) * grid]
            slots = wp.array(np.array(new, np.int32), dtype=wp.int32, device=dev)
            wp.launch(
                every_ray, dim=len(items), inputs=[slots, grid, every], outputs=[items], device=dev
            )
            wp.launch(
                trace_paths,
                block_dim=TRACE_BLOCK,
                dim=len(items),
                inputs=[
                    *self._trace_inputs(
                        st["scene"], st["box"], st["grid"], st["parts"], st["salt"]
                    ),
                    items,
                    0,
                ],
                outputs=[
                    self._slots(
                        *(st[k] for k in ("point", "length", "amp", "queries", "legs", "mask"))
                    )
                ],
                device=dev,
            )
            binning = self._binning
            for slot in new:
                # Its queries summed on the device (a prefix sum's last entry): no wait here.
                scan = self._offsets[:grid]
                wp.utils.array_scan(st["queries"][slot], scan, inclusive=True)
                total = wp.zeros(1, dtype=wp.int32, device=dev)
                wp.copy(total, scan, src_offset=grid - 1, count=1)
                st["queries_made"].append(total)
                one = slice(slot, slot + 1)
                st["bins"][one].zero_()
                wp.launch(
                    bin_delays,
                    dim=(1, st["amp"].shape[1]),
                    inputs=[st["point"][one], st["length"][one], st["amp"][one], binning],
                    outputs=[st["bins"][one]],
                    device=dev,
                )
        return [st["keys"].index(key) for key in keys]

    def _trace_changed(
        self, inputs: list, count: int, row_room, part_count, part_lo, part_hi, body_rays
    ):
        """Traces, in the launch's first ``count`` rows, the rays their bodies may change
        (``kernels.reuse.flag_rays`` and ``kernels.reuse.flag_body_rays``; ``body_rays`` its rows' boxes of
        bodies, ray grids and the rays' jitter), into ray after ray of the compact slots."""
        cfg, dev, st = self.config, self.device, self._static
        rays = cfg.num_rays
        n = count * rays
        parts = [row_room, self._origins, part_count, part_lo, part_hi]
        wp.launch(
            flag_rays,
            dim=(-(-cfg.num_grid_rays // FLAG_BLOCK), count, FLAG_BLOCK),
            inputs=[
                self._row_cache,
                *parts,
                cfg.bounces,
                st["legs"],
                st["mask"],
                cfg.num_grid_rays,
            ],
            outputs=[self._flags, self._sequences],
            device=dev,
        )
        if rays > cfg.num_grid_rays:
            wp.launch(
                flag_body_rays,
                dim=(count, rays - cfg.num_grid_rays),
                inputs=[
                    *parts,
                    cfg.num_grid_rays,
                    *body_rays,
                    self._radar_rotations,
                    self.radar.max_range_m * 2,
                    cfg.bounces,
                ],
                outputs=[self._flags, self._sequences],
                device=dev,
            )
        wp.utils.array_scan(self._flags[:n], self._offsets[:n], inclusive=True)
        total = int(self._offsets[n - 1 : n].numpy()[0])
        wp.launch(
            list_flagged,
            dim=n,
            inputs=[self._flags, self._sequences, self._offsets, rays],
            outputs=[self._items],
            device=dev,
        )
        self._queries.zero_()
        self._traced_rays = total
        self._listed = self._items
        if total:  # sorted by kind, so a warp's threads take the same branches
            self._listed = self._sort_items(total)
        steps = self.config.trace_steps
        if steps == "auto":
            steps = "wavefront" if dev.is_cuda else "ray"
        if total and steps == "wavefront":
            self._trace_wavefront(inputs, total)
        elif total:
            wp.launch(
                trace_paths,
                block_dim=TRACE_BLOCK,
                dim=total,
                inputs=[*inputs, self._listed[:total], 1],
                outputs=[self._compact_slots],
                device=dev,
            )

    def _trace_wavefront(self, inputs: list, total: int) -> None:
        """Traces the ``total`` listed rays in two steps (``RenderConfig.trace_steps`` "wavefront"): each ray to
        its first vertex (``kernels.paths.trace_first``), then each of its choice sequences to follow in
        a thread of its own (``kernels.paths.list_pairs``, ``kernels.paths.trace_sequences``), in arrays that
        grow as launches need (with a quarter to spare)."""
        dev = self.device
        codes = 2 ** (self.config.bounces - 1)
        if self._steps is None or len(self._steps["heads"]) < total:
            size = max(total + total // 4, 1024)
            self._steps = {
                "heads": wp.zeros(size, dtype=PathHead, device=dev),
                "flags": wp.zeros(size * codes, dtype=wp.int32, device=dev),
                "offsets": wp.zeros(size * codes, dtype=wp.int32, device=dev),
                "pairs": wp.zeros(size * codes, dtype=wp.vec2i, device=dev),
            }
        st, pairs = self._steps, total * codes
        items = [*inputs, self._listed[:total], 1]
        outputs = [self._compact_slots]
        wp.launch(
            trace_first,
            dim=total,
            inputs=items,
            outputs=[*outputs, st["heads"], st["flags"]],
            device=dev,
        )
        offsets = st["offsets"][:pairs]
        wp.utils.array_scan(st["flags"][:pairs], offsets, inclusive=True)
        wp.launch(
            list_pairs,
            dim=pairs,
            inputs=[st["flags"], offsets, total],
            outputs=[st["pairs"]],
            device=dev,
        )
        wp.launch(
            trace_sequences,
            block_dim=TRACE_BLOCK,
            dim=pairs,
            inputs=items,
            outputs=[*outputs, st["heads"], st["pairs"], offsets],
            device=dev,
        )

    def _sort_items(self, total: int) -> wp.array:
        """The first ``total`` items of the launch (``kernels.reuse.list_flagged``'s) sorted stably by
        their kind (``kernels.reuse.item_kinds``), in arrays that grow as launches need (with a quarter
        to spare, since the count varies from launch to launch)."""
        dev = self.device
        if self._sort is None or len(self._sort[2]) < total:
            size = max(total + total // 4, 1024)
            self._sort = (
                wp.zeros(2 * size, dtype=wp.int32, device=dev),  # radix_sort_pairs' scratch
                wp.zeros(2 * size, dtype=wp.int32, device=dev),
                wp.zeros(size, dtype=wp.vec3i, device=dev),
            )
        kinds, order, out = self._sort
        wp.launch(
            item_kinds,
            dim=total,
            inputs=[self._items, self.config.num_grid_rays],
            outputs=[kinds, order],
            device=dev,
        )
        wp.utils.radix_sort_pairs(kinds, order, total)
        wp.launch(gather_items, dim=total, inputs=[self._items, order], outputs=[out], device=dev)
        return out

    def static_queries(self) -> int:
        """Closest-hit queries of the traces without bodies in the last :meth:`render_jobs` call
        (0 without ``RenderConfig.reuse_static``)."""
        if self._static is None:
            return 0
        return sum(int(total.numpy()[0]) for total in self._static["queries_made"])

    def last_launch_traced_rays(self) -> np.ndarray:
        """[rows] rays traced per row of the last launch: all of them, or with
        ``RenderConfig.reuse_static`` those its bodies may change (the traces without bodies,
        once per room and sequence, not counted)."""
        rows, rays = self._traced_rows, self.config.num_rays
        if not self._reuse:
            return np.full(rows, rays, np.int64)
        return self._flags.numpy()[: rows * rays].reshape(rows, rays).sum(axis=1, dtype=np.int64)

    def last_launch_traced_sequences(self) -> np.ndarray:
        """[rows] choice sequences (2^(K-1) per ray) traced per row of the last launch: all of
        them, or with ``RenderConfig.reuse_static`` those of the traced rays their bodies may
        change."""
        rows, rays = self._traced_rows, self.config.num_rays
        if not self._reuse:
            return np.full(rows, rays * 2 ** (self.config.bounces - 1), np.int64)
        bits = self._sequences.numpy()[: rows * rays].reshape(rows, rays)
        return np.bitwise_count(bits).sum(axis=1, dtype=np.int64)
