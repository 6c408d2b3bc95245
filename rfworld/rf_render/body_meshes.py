"""The bodies' meshes of a launch: their vertices per row, the boxes of bodies the rays over the
bodies cover, and the trees kept per topology, refitted (or rebuilt) per launch row."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import warp as wp

from rfworld.rf_render.body_parts import mesh_parts, topology
from rfworld.rf_render.kernels.geometry import MAX_BODY_BOXES, Scene, build_mesh, face_areas
from rfworld.rf_render.scene import BodySequence

if TYPE_CHECKING:
    from rfworld.rf_render.launches import _JobBodies, _Segment

BODY_BOX_MARGIN_RAD = 0.01
"""[rad] widening of the bodies' angular box on each side: a triangle's edges bow outward of its
corners' azimuth and elevation by less than this for the bodies' few-centimetre triangles."""

BODY_BOX_GAP_RAD = 0.05
"""[rad] a gap in azimuth between body vertices at least this wide splits the bodies' box in two
(more than twice the margin, so boxes never overlap; a body's own triangles span far less)."""

BODY_TOPOLOGIES = 4
"""Body topologies (faces and vertex count) whose launch rows' meshes a renderer keeps between
calls; the least recently rendered is dropped beyond this."""


class BodyMeshes:
    """The renderer's body meshes; mixed into ``Renderer``."""

    def _row_vertices(self, bodies: BodySequence, first_row: int, count: int) -> np.ndarray:
        """[rows, vertices, 3] float32 body vertices [m] at each row's chirp start: frame f's
        vertices moved linearly toward frame f + 1's (or away from f - 1's at the end)."""
        rows = first_row + np.arange(count)
        frame, chirp = rows // self._chirps, rows % self._chirps
        v = bodies.vertices
        if self._chirps == 1 or len(v) == 1:
            return np.ascontiguousarray(v[frame], dtype=np.float32)
        nxt = np.minimum(frame + 1, len(v) - 1)
        prev = np.where(nxt == frame, frame - 1, frame)
        per_frame = v[nxt].astype(np.float64) - v[prev]
        t = (chirp * self.radar.chirp_period_s * self.radar.frame_rate_hz)[:, None, None]
        return (v[frame] + per_frame * t).astype(np.float32)

    def _body_boxes(self, vertices: np.ndarray, room: int) -> tuple[np.ndarray, np.ndarray]:
        """The boxes of bodies of each row and their ray grids, from the rows' body vertices
        [rows, vertices, 3] [m] (world frame).

        Returns:
          boxes [rows, MAX_BODY_BOXES, 4] float32 (azimuth from, elevation from, azimuth to,
          elevation to) [rad], seen from the room's transmitter in the radar frame: the extent of
          each group of vertices apart from the others by BODY_BOX_GAP_RAD or more in azimuth
          (the widest gaps where there are more groups than boxes), widened by
          BODY_BOX_MARGIN_RAD and clipped to the field of view; zeros for no box. And grids
          [rows, MAX_BODY_BOXES, 3] int32 (rays across azimuth, across elevation, first ray):
          the config's body rays shared in proportion to the boxes' solid angles, each grid's
          cells about square.
        """
        pose = self.poses[room]
        origin = pose.to_world(np.asarray(self.radar.tx_position_m, np.float64))
        local = (vertices.astype(np.float64) - origin) @ np.asarray(pose.rotation, np.float64)
        azimuth = np.arctan2(local[..., 0], local[..., 1])
        elevation = np.arctan2(local[..., 2], np.hypot(local[..., 0], local[..., 1]))
        a_max, e_max = self.radar.fov_azimuth_rad, self.radar.fov_elevation_rad
        cfg, m = self.config, BODY_BOX_MARGIN_RAD
        total = cfg.num_rays - cfg.num_grid_rays
        rows = len(vertices)
        boxes = np.zeros((rows, MAX_BODY_BOXES, 4), np.float64)
        grids = np.zeros((rows, MAX_BODY_BOXES, 3), np.int32)
        for row in range(rows):
            order = np.argsort(azimuth[row])
            az, el = azimuth[row][order], elevation[row][order]
            gaps = np.diff(az)
            cuts = np.flatnonzero(gaps >= BODY_BOX_GAP_RAD)
            cuts = np.sort(cuts[np.argsort(-gaps[cuts])][: MAX_BODY_BOXES - 1])
            found = []
            for part_az, part_el in zip(
                np.split(az, cuts + 1), np.split(el, cuts + 1), strict=True
            ):
                lo_a, hi_a = max(part_az[0] - m, -a_max), min(part_az[-1] + m, a_max)
                lo_e, hi_e = max(part_el.min() - m, -e_max), min(part_el.max() + m, e_max)
                if hi_a > lo_a and hi_e > lo_e:
                    found.append((lo_a, lo_e, hi_a, hi_e))
            if not found:
                continue
            box = np.array(found)
            solid = (box[:, 2] - box[:, 0]) * (np.sin(box[:, 3]) - np.sin(box[:, 1]))
            first = 0
            for k, (b, omega) in enumerate(zip(box, solid, strict=True)):
                share = int(total * omega / solid.sum())
                across = (b[2] - b[0]) * np.cos(0.5 * (b[1] + b[3]))
                n_az = int(np.clip(round(np.sqrt(share * across / (b[3] - b[1]))), 1, share or 1))
                n_el = share // n_az
                boxes[row, k] = b
                grids[row, k] = (n_az, n_el, first)
                first += n_az * n_el
        return boxes.astype(np.float32), grids

    def _body_trees(self, body: BodySequence) -> dict:
        """The points [rows, vertices] (vec3), face indices, meshes {launch row: mesh} and parts
        (:func:`mesh_parts`) of ``body``'s topology (its faces and vertex count), kept across
        calls for the last BODY_TOPOLOGIES topologies: a corpus's sequences with the same people
        share one body mesh, so its launch rows' trees are built once per renderer, then only
        refitted."""
        key = topology(body.faces, body.vertices.shape[1])
        entry = self._trees.pop(key, None)
        if entry is None:
            while len(self._trees) >= BODY_TOPOLOGIES:
                self._trees.pop(next(iter(self._trees)))  # the least recently used
            dev, b = self.device, self._rows
            points = wp.zeros((b, body.vertices.shape[1]), dtype=wp.vec3, device=dev)
            points.assign(self._row_vertices(body, 0, 1).repeat(b, axis=0))
            indices = wp.array(body.faces.astype(np.int32).reshape(-1), dtype=wp.int32, device=dev)
            parts = mesh_parts(body.faces, body.vertices.shape[1])
            entry = {"points": points, "indices": indices, "meshes": {}, "parts": parts}
        self._trees[key] = entry
        return entry

    def _place_bodies(
        self, segments: list[_Segment], jobs, jb: _JobBodies, vertices: dict, scene: Scene
    ) -> np.ndarray:
        """Each launch row's body mesh refitted to its ``vertices`` (by segment) and
        its faces' areas in ``scene.body_area``; returns the rows' mesh ids [rows] (0: none)."""
        dev = self.device
        mesh_ids = np.zeros(self._rows, np.uint64)
        for g in segments:
            job = jobs[g.job]
            d = jb.trees[g.job]
            if d is None:
                continue
            # A slot's mesh is built once over a body of the topology (the points it starts
            # with), then refitted to each row it holds (no return depends on the tree).
            meshes = d["meshes"]
            for slot in range(g.lo, g.hi):
                if slot not in meshes:
                    meshes[slot] = build_mesh(
                        d["points"][slot], d["indices"], self.config.bvh_constructor
                    )
                mesh_ids[slot] = meshes[slot].id
            d["points"][g.lo : g.hi].assign(vertices[g])
            for slot in range(g.lo, g.hi):
                meshes[slot].refit()
            wp.launch(
                face_areas,
                dim=(g.hi - g.lo, len(job.bodies.faces)),
                inputs=[d["points"][g.lo : g.hi], d["indices"]],
                outputs=[scene.body_area[g.lo : g.hi]],
                device=dev,
            )
        return mesh_ids
