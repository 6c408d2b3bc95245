"""The human model: dm-control's CMU humanoid (V2020), scaled to a stature, with 14 keypoint sites.

Facts used here (joint signs, keypoint bodies, frames) are in shared/notes/motion.md. The canonical
root orientation makes the person face +x with their left on +y and up on +z; a heading ``psi`` [rad]
rotates that about +z, so the person faces ``(cos psi, sin psi, 0)``.
"""

from __future__ import annotations

import functools
import json
import os
from dataclasses import dataclass
from importlib import resources

import mujoco
import numpy as np
import trimesh

from rfworld.errors import InputError
from rfworld.sim.mesh import Mesh

STATURE_RANGE_M = (1.40, 2.10)
"""Statures [m] the model can be scaled to."""

_CANONICAL_QUAT = np.array([0.5, 0.5, 0.5, 0.5])
"""Root quaternion (w, x, y, z) = R_z(90 deg) * R_x(90 deg): CMU frames (y up, z forward) to ours."""


@functools.lru_cache(maxsize=1)
def humanoid_table() -> dict:
    """The keypoint, neutral-pose and foot tables from ``rfworld/assets/humanoid/humanoid.json``."""
    text = resources.files("rfworld.assets.humanoid").joinpath("humanoid.json").read_text()
    return json.loads(text)


def keypoint_names() -> tuple[str, ...]:
    """The 14 keypoint names in corpus order."""
    return tuple(k["name"] for k in humanoid_table()["keypoints"])


def _model_path() -> str:
    import dm_control

    relative = humanoid_table()["model"].split("/", 1)[1]
    return os.path.join(os.path.dirname(dm_control.__file__), relative)


def _quat_yaw(psi: float) -> np.ndarray:
    return np.array([np.cos(psi / 2), 0.0, 0.0, np.sin(psi / 2)])


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of two (w, x, y, z) quaternions."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


@dataclass(frozen=True)
class BodyShape:
    """Proportions of a body relative to the CMU model (1.0 = unchanged) [1].

    Attributes:
      thigh, shank, upper_arm, forearm, torso: segment length factors.
      shoulder_width, hip_width: factors on the shoulder and hip joint offsets from the midline.
      limb_girth, torso_girth: factors on the capsule radii of the limbs and of the trunk.
    """

    thigh: float = 1.0
    shank: float = 1.0
    upper_arm: float = 1.0
    forearm: float = 1.0
    torso: float = 1.0
    shoulder_width: float = 1.0
    hip_width: float = 1.0
    limb_girth: float = 1.0
    torso_girth: float = 1.0


_SEGMENTS = {
    # factor: (bodies whose geoms run along the segment, child bodies whose offset is the segment)
    "thigh": (("lfemur", "rfemur"), ("ltibia", "rtibia")),
    "shank": (("ltibia", "rtibia"), ("lfoot", "rfoot")),
    "upper_arm": (("lhumerus", "rhumerus"), ("lradius", "rradius")),
    "forearm": (("lradius", "rradius", "lwrist", "rwrist"), ("lwrist", "rwrist", "lhand", "rhand")),
    "torso": (
        ("lowerback", "upperback", "thorax"),
        ("upperback", "thorax", "lowerneck", "lclavicle", "rclavicle"),
    ),
    "shoulder_width": (("lclavicle", "rclavicle"), ("lhumerus", "rhumerus")),
    "hip_width": (("lhipjoint", "rhipjoint"), ("lfemur", "rfemur")),
}
_LIMB_BODIES = (
    "lfemur",
    "rfemur",
    "ltibia",
    "rtibia",
    "lhumerus",
    "rhumerus",
    "lradius",
    "rradius",
)
_TRUNK_BODIES = ("root", "lowerback", "upperback", "thorax")

CHEST_GEOMS = ("thorax", "upperback")
"""Geoms whose front moves with the chest wall."""

ABDOMEN_GEOMS = ("lowerback",)
"""Geoms whose front moves with the abdominal wall."""


def _reshape(spec: mujoco.MjSpec, shape: BodyShape) -> None:
    """Applies segment lengths, widths and girths to an unscaled spec in place."""
    for name, (along, children) in _SEGMENTS.items():
        f = getattr(shape, name)
        for b in along:
            for g in spec.body(b).geoms:
                g.pos = np.asarray(g.pos) * f
                if g.type == mujoco.mjtGeom.mjGEOM_CAPSULE:
                    g.size = np.asarray(g.size) * np.array([1.0, f, 1.0])
        for b in children:
            spec.body(b).pos = np.asarray(spec.body(b).pos) * f
    for bodies, f in ((_LIMB_BODIES, shape.limb_girth), (_TRUNK_BODIES, shape.torso_girth)):
        for b in bodies:
            for g in spec.body(b).geoms:
                if g.type in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_SPHERE):
                    g.size = np.asarray(g.size) * np.array([f, 1.0, 1.0])


def _build_spec(scale: float, shape: BodyShape = BodyShape()) -> mujoco.MjSpec:
    spec = mujoco.MjSpec.from_file(_model_path())
    _reshape(spec, shape)
    for body in spec.bodies:
        body.pos = np.asarray(body.pos) * scale
    for geom in spec.geoms:
        geom.pos = np.asarray(geom.pos) * scale
        geom.size = np.asarray(geom.size) * scale
    for site in spec.sites:
        site.pos = np.asarray(site.pos) * scale
        site.size = np.asarray(site.size) * scale
    spec.body("root").add_freejoint(name="root")
    for kp in humanoid_table()["keypoints"]:
        if "geom" in kp:
            geom = spec.geom(kp["geom"])
            parent = geom.parent
            pos = np.asarray(geom.pos)
        else:
            parent = spec.body(kp["body"])
            pos = np.asarray(kp["offset"], dtype=float) * scale
        parent.add_site(name="kp_" + kp["name"], pos=pos, size=[0.01 * scale, 0, 0])
    return spec


def _local_normals(model: mujoco.MjModel, local: np.ndarray, vgeom: np.ndarray) -> np.ndarray:
    """Outward unit normals [V, 3] of the template's capsule and sphere vertices, geom frame
    (capsules lie along z, centred); zero for other geom types."""
    normals = np.zeros_like(local)
    for g in np.unique(vgeom):
        m = vgeom == g
        v = local[m].copy()
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
            half = model.geom_size[g][1]
            v[:, 2] -= np.clip(v[:, 2], -half, half)
        elif model.geom_type[g] != mujoco.mjtGeom.mjGEOM_SPHERE:
            continue
        normals[m] = v / np.linalg.norm(v, axis=1, keepdims=True)
    return normals


def _geom_template(model: mujoco.MjModel, detail: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangulates every geom once in its own frame.

    Returns:
      local_vertices [V, 3] [m] (geom frame), vertex_geom [V] int32, faces [F, 3] int32.
    """
    verts, vgeom, faces = [], [], []
    offset = 0
    for g in range(model.ngeom):
        size = model.geom_size[g]
        gtype = model.geom_type[g]
        if gtype == mujoco.mjtGeom.mjGEOM_CAPSULE:
            tm = trimesh.creation.capsule(
                height=2 * size[1], radius=size[0], count=[detail, max(detail // 2, 4)]
            )
        elif gtype == mujoco.mjtGeom.mjGEOM_SPHERE:
            tm = trimesh.creation.icosphere(subdivisions=1, radius=size[0])
        elif gtype == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
            tm = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
            tm.vertices *= size[:3]
        elif gtype == mujoco.mjtGeom.mjGEOM_BOX:
            tm = trimesh.creation.box(extents=2 * size[:3])
        else:
            raise AssertionError(f"unexpected geom type {gtype} in the humanoid")
        verts.append(np.asarray(tm.vertices))
        vgeom.append(np.full(len(tm.vertices), g, dtype=np.int32))
        faces.append(np.asarray(tm.faces) + offset)
        offset += len(tm.vertices)
    return (
        np.concatenate(verts),
        np.concatenate(vgeom),
        np.concatenate(faces).astype(np.int32),
    )


@dataclass(frozen=True)
class PosedBody:
    """One person at one instant.

    Attributes:
      keypoints: [14, 3] keypoint positions [m], world frame, corpus order.
      vertices: [num_vertices, 3] float32 body surface [m], world frame.
      foot_low_z: (2,) lowest point [m] of the (left, right) foot.
    """

    keypoints: np.ndarray
    vertices: np.ndarray
    foot_low_z: np.ndarray


class Humanoid:
    """The CMU humanoid scaled to ``stature_m``, with a surface mesh and keypoint sites.

    Args:
      stature_m: standing height [m] in the neutral pose, head top to sole.
      mesh_detail: segments around each capsule of the surface mesh.
      shape: body proportions; the whole body is then scaled to ``stature_m``.

    Raises:
      InputError: stature outside ``STATURE_RANGE_M``.
    """

    def __init__(
        self, stature_m: float = 1.75, mesh_detail: int = 10, shape: BodyShape = BodyShape()
    ):
        lo, hi = STATURE_RANGE_M
        if not lo <= stature_m <= hi:
            raise InputError(f"stature {stature_m} m is outside [{lo}, {hi}] m")
        self.stature_m = float(stature_m)
        self.shape = shape
        scale = stature_m / _unscaled_stature(mesh_detail, shape)
        self.scale = scale
        self.model = _build_spec(scale, shape).compile()
        self.data = mujoco.MjData(self.model)
        self._local, self._vgeom, self.faces = _geom_template(self.model, mesh_detail)
        names = keypoint_names()
        self._site_ids = np.array([self.model.site("kp_" + n).id for n in names])
        foot = humanoid_table()["foot_geoms"]
        foot_ids = {self.model.geom(n).id for n in foot}
        self._foot_vertex = np.isin(self._vgeom, list(foot_ids))
        side = {
            "l": [self.model.geom(n).id for n in foot if n.startswith("l")],
            "r": [self.model.geom(n).id for n in foot if n.startswith("r")],
        }
        self._foot_sides = np.stack(
            [np.isin(self._vgeom, side["l"]), np.isin(self._vgeom, side["r"])]
        )
        self._joint_adr = {
            self.model.joint(j).name: int(self.model.jnt_qposadr[j])
            for j in range(self.model.njnt)
            if self.model.joint(j).name != "root"
        }
        self.neutral = dict(humanoid_table()["neutral_pose_rad"])
        self._breathing = self._breathing_template()

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(self._joint_adr)

    @property
    def joint_addresses(self) -> dict[str, int]:
        """qpos index of each hinge joint, by name."""
        return self._joint_adr

    @property
    def num_vertices(self) -> int:
        return int(self._local.shape[0])

    def surface(self, material: str = "skin") -> Mesh:
        """The body mesh in the current pose, every triangle of ``material``."""
        return Mesh(
            vertices=self._posed_vertices(),
            faces=self.faces,
            material_index=np.zeros(len(self.faces), dtype=np.int32),
            material_names=(material,),
        )

    def _posed_vertices(
        self, data: mujoco.MjData | None = None, geom_ids: np.ndarray | None = None
    ) -> np.ndarray:
        """Surface vertices [V, 3] from ``data`` (default: this body's), whose geoms are
        ``geom_ids[g]`` for this model's geom g (default: the same ids)."""
        data = self.data if data is None else data
        ids = self._vgeom if geom_ids is None else geom_ids[self._vgeom]
        xmat = data.geom_xmat[ids].reshape(-1, 3, 3)
        return (np.einsum("vij,vj->vi", xmat, self._local) + data.geom_xpos[ids]).astype(np.float32)

    def _breathing_template(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(vertex ids [N], their geoms [N], local normals [N, 3], (chest, abdomen) weights
        [2, N]) of the trunk's front: a weight is the normal's share along the facing direction
        in the neutral pose (1 at the front, 0 from the sides back)."""
        parts = [CHEST_GEOMS, ABDOMEN_GEOMS]
        ids = [[self.model.geom(n).id for n in names] for names in parts]
        vertex = np.nonzero(np.isin(self._vgeom, ids[0] + ids[1]))[0]
        normals = _local_normals(self.model, self._local, self._vgeom)[vertex]
        data = mujoco.MjData(self.model)
        data.qpos[3:7] = _CANONICAL_QUAT
        for name, value in self.neutral.items():
            data.qpos[self._joint_adr[name]] = value
        mujoco.mj_kinematics(self.model, data)
        geoms = self._vgeom[vertex]
        world = np.einsum("vij,vj->vi", data.geom_xmat[geoms].reshape(-1, 3, 3), normals)
        front = np.clip(world[:, 0], 0.0, 1.0)  # the neutral body faces +x
        weights = np.stack([np.isin(geoms, g) * front for g in ids])
        return vertex, geoms, normals, weights

    def breathing_offsets(self, qpos: np.ndarray, chest_m: float, abdomen_m: float) -> np.ndarray:
        """Surface displacement [V, 3] float32 [m] of the body in pose ``qpos`` when the front of
        the chest wall has moved ``chest_m`` and that of the abdomen ``abdomen_m`` outward: each
        front vertex along its outward normal, scaled by its weight (the sternum moves the
        full ``chest_m``)."""
        vertex, geoms, normals, weights = self._breathing
        data = self._scratch
        data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, data)
        world = np.einsum("vij,vj->vi", data.geom_xmat[geoms].reshape(-1, 3, 3), normals)
        out = np.zeros((self.num_vertices, 3), np.float32)
        out[vertex] = world * (chest_m * weights[0] + abdomen_m * weights[1])[:, None]
        return out

    @functools.cached_property
    def _scratch(self) -> mujoco.MjData:
        return mujoco.MjData(self.model)

    def spec(self) -> mujoco.MjSpec:
        """A fresh spec of this body (same scale and shape), e.g. to add a floor for physics."""
        return _build_spec(self.scale, self.shape)

    @property
    def keypoint_site_names(self) -> list[str]:
        return ["kp_" + n for n in keypoint_names()]

    def pose(
        self,
        root_xy: np.ndarray,
        heading: float,
        joints: dict[str, float],
        root_dz: float = 0.0,
        pitch: float = 0.0,
        root_z: float | None = None,
        min_root_z: float | None = None,
    ) -> PosedBody:
        """Poses the body with its lowest foot point on the floor (z = 0), plus ``root_dz``.

        Args:
          root_xy: (2,) root (pelvis) position on the floor plane [m].
          heading: facing direction about +z [rad].
          joints: joint angles [rad] by joint name; joints not named take the neutral pose.
          root_dz: extra root height [m] over the foot-on-floor height.
          pitch: rotation [rad] of the whole body about its left axis (-pi/2: lying on the back,
            head toward -heading).
          root_z: absolute root height [m] instead of the foot-on-floor rule (e.g. lying on a bed).
          min_root_z: the root at least this high [m], the feet then off the floor (a flight).
        """
        qpos = self.data.qpos
        qpos[:] = 0.0
        qpos[0:2] = root_xy
        tilt = np.array([np.cos(pitch / 2), 0.0, np.sin(pitch / 2), 0.0])
        qpos[3:7] = quat_multiply(_quat_yaw(heading), quat_multiply(tilt, _CANONICAL_QUAT))
        for name, value in {**self.neutral, **joints}.items():
            qpos[self._joint_adr[name]] = value
        mujoco.mj_kinematics(self.model, self.data)
        vertices = self._posed_vertices()
        if root_z is not None:
            dz = float(root_z)
        else:
            dz = root_dz - float(vertices[self._foot_vertex, 2].min())
            if min_root_z is not None:
                dz = max(dz, float(min_root_z))
        vertices[:, 2] += dz
        keypoints = self.data.site_xpos[self._site_ids].copy()
        keypoints[:, 2] += dz
        qpos[2] = dz
        mujoco.mj_kinematics(self.model, self.data)
        low = np.array([vertices[m, 2].min() for m in self._foot_sides])
        return PosedBody(keypoints=keypoints.astype(np.float32), vertices=vertices, foot_low_z=low)

    def foot_centers_xy(self, vertices: np.ndarray) -> np.ndarray:
        """[..., 2, 2] horizontal centroid [m] of the (left, right) foot of ``vertices`` [..., V, 3]."""
        return np.stack([vertices[..., m, :2].mean(-2) for m in self._foot_sides], axis=-2)


@functools.lru_cache(maxsize=512)
def _unscaled_stature(mesh_detail: int, shape: BodyShape = BodyShape()) -> float:
    """Height [m] of the unscaled model of ``shape`` in the neutral pose (top of head to sole)."""
    model = _build_spec(1.0, shape).compile()
    data = mujoco.MjData(model)
    data.qpos[3:7] = _CANONICAL_QUAT
    adr = {model.joint(j).name: model.jnt_qposadr[j] for j in range(model.njnt)}
    for name, value in humanoid_table()["neutral_pose_rad"].items():
        data.qpos[adr[name]] = value
    mujoco.mj_kinematics(model, data)
    local, vgeom, _ = _geom_template(model, mesh_detail)
    xmat = data.geom_xmat[vgeom].reshape(-1, 3, 3)
    z = (np.einsum("vij,vj->vi", xmat, local) + data.geom_xpos[vgeom])[:, 2]
    return float(z.max() - z.min())
