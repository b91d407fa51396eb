"""The MuJoCo world: one compiled scene (environment + gripper + task objects) and its state.

Drive it with :meth:`World.command` (wrist target pose and finger width) and
:meth:`World.step`; read the pads' loads, the camera pose and privileged state from it.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from touchwild.sim.world import gripper as g
from touchwild.sim.world.environments import environment_part
from touchwild.sim.world.experts import Command
from touchwild.sim.world.mjcf import Part, PhysicsConfig, compose
from touchwild.sim.world.poses import to_xyzw
from touchwild.sim.world.tactile import TactileConfig, force_map


@dataclass(frozen=True)
class PadLoad:
    """Contacts on one pad now, in the pad's own frame."""

    yz_m: np.ndarray  # (K, 2) contact points on the pad face (local y, z)
    normal_n: np.ndarray  # (K,) normal force of each contact
    bodies: np.ndarray  # (K,) id of the body touching the pad
    geoms: np.ndarray  # (K,) id of the geom touching it: one flat or line contact per geom
    slip_m_s: np.ndarray  # (K,) tangential speed of that body relative to the pad

    def taxel_forces(self, cfg: TactileConfig = TactileConfig()) -> np.ndarray:
        """(12, 32) newtons per taxel: ``force_map`` with one contact patch per touching geom."""
        return force_map(self.yz_m, self.normal_n, self.geoms, cfg)


class World:
    """A compiled scene with a soft-welded wrist; ``parts`` are the task's objects."""

    def __init__(
        self,
        parts: list[Part],
        environment: str,
        start: Command,
        start_width_m: float | None,
        env_rng: np.random.Generator,
        physics: PhysicsConfig = PhysicsConfig(),
        gripper_cfg: g.GripperConfig = g.GripperConfig(),
    ):
        env, ambient = environment_part(environment, env_rng)
        grip = g.gripper_part(start.pos_m, start.quat_wxyz, gripper_cfg)
        self.xml = compose([env, grip, *parts], physics, headlight_rgb=ambient)
        try:
            self.model = mujoco.MjModel.from_xml_string(self.xml)
        except ValueError as err:
            raise ValueError(
                f"MuJoCo rejected the composed scene ({err}); the MJCF is in "
                "World.xml — check the task's Part for the named element"
            ) from err
        self.data = mujoco.MjData(self.model)
        self.gripper_cfg = gripper_cfg
        self.pad_geoms = [self._id(mujoco.mjtObj.mjOBJ_GEOM, n) for n in g.PAD_GEOMS]
        self.finger_bodies = [self._id(mujoco.mjtObj.mjOBJ_BODY, n) for n in g.FINGER_NAMES]
        self.finger_qpos = [
            self.model.jnt_qposadr[self._id(mujoco.mjtObj.mjOBJ_JOINT, f"{n}_slide")] for n in g.FINGER_NAMES
        ]
        self.camera_id = self._id(mujoco.mjtObj.mjOBJ_CAMERA, g.CAMERA_NAME)
        self.wrist_mocap = self.mocap_index(g.TARGET_BODY)
        opening = start.width_m if start_width_m is None else start_width_m
        half = min(max(opening / 2, 0.0), g.FINGER_RANGE_M)
        for adr in self.finger_qpos:
            self.data.qpos[adr] = half
        self._start_z: dict[str, float] = {}
        self._force6 = np.zeros(6)
        self._vel6 = np.zeros(6)
        self._loads: dict[int, PadLoad] = {}  # per pad, valid until the next step
        self.command(start)
        mujoco.mj_forward(self.model, self.data)

    def _id(self, kind, name: str) -> int:
        idx = mujoco.mj_name2id(self.model, kind, name)
        if idx < 0:
            raise KeyError(f"no {kind.name} named {name!r} in the composed scene (World.xml)")
        return idx

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    def command(self, cmd: Command) -> None:
        """Set the wrist target pose and the finger width (both fingers move symmetrically)."""
        self.data.mocap_pos[self.wrist_mocap] = cmd.pos_m
        self.data.mocap_quat[self.wrist_mocap] = cmd.quat_wxyz
        self.data.ctrl[:2] = np.clip(cmd.width_m / 2, 0.0, g.FINGER_RANGE_M)
        self.width_command_m = float(cmd.width_m)

    def step(self, n: int = 1) -> None:
        mujoco.mj_step(self.model, self.data, nstep=n)
        self._loads.clear()

    def body_id(self, name: str) -> int:
        return self._id(mujoco.mjtObj.mjOBJ_BODY, name)

    def mocap_index(self, body: str) -> int:
        index = int(self.model.body_mocapid[self.body_id(body)])
        if index < 0:
            raise KeyError(f'body {body!r} is not a mocap body (add mocap="true" in its Part)')
        return index

    def contact_force(self, body: str, geom: str) -> float:
        """Total normal force between a body (with its sub-bodies) and a named geom, N."""
        root, target = self.body_id(body), self._id(mujoco.mjtObj.mjOBJ_GEOM, geom)
        total = 0.0
        for i in range(self.data.ncon):
            g1, g2 = self.data.contact.geom1[i], self.data.contact.geom2[i]
            other = g2 if g1 == target else g1 if g2 == target else -1
            if other >= 0 and self._descends(int(self.model.geom_bodyid[other]), root):
                mujoco.mj_contactForce(self.model, self.data, i, self._force6)
                total += max(self._force6[0], 0.0)
        return total

    def body_pos(self, name: str) -> np.ndarray:
        return self.data.xpos[self.body_id(name)].copy()

    def body_quat(self, name: str) -> np.ndarray:
        return self.data.xquat[self.body_id(name)].copy()

    def joint_qpos(self, name: str) -> float:
        return float(self.data.qpos[self.model.jnt_qposadr[self._id(mujoco.mjtObj.mjOBJ_JOINT, name)]])

    def lift_m(self, body: str) -> float:
        """Height gained by a body since the first call for it (made at reset)."""
        z = float(self.body_pos(body)[2])
        return z - self._start_z.setdefault(body, z)

    def gripper_width(self) -> float:
        """The measured width between the pads: the sum of both finger joints' openings, m.

        Privileged (the ground truth's ``width_m``): a real gripper has no sensor for it. While
        the pads squeeze an object it stays at the object's width, above :meth:`finger_base_width`.
        """
        return float(sum(self.data.qpos[a] for a in self.finger_qpos))

    def finger_base_width(self) -> float:
        """The width a handheld gripper's own sensor reads: the finger *bases*, m.

        A real gripper measures its width at the trigger / servo side of the fingers, not at the
        pads. The fingers are compliant (position servos, ``GripperConfig.finger_kp_n_per_m``),
        so while they squeeze an object the pads stay at the object's width, each pad force / kp
        further out than its finger's base. The base width is the servo setpoint actually
        applied: the width command clipped per finger to [0, ``FINGER_RANGE_M``] (``2 * ctrl``,
        see :meth:`command`). This is what the recorder writes as ``gripper_width`` and what the
        closed-loop env observes, so a policy that imitates recorded widths commands a squeeze.
        """
        return float(self.data.ctrl[0] + self.data.ctrl[1])

    def camera_pose(self) -> np.ndarray:
        """(7,) x, y, z, qx, qy, qz, qw of the wrist camera in the world.

        The orientation is in the OpenCV/SLAM camera convention (x right, y down, z forward),
        as UMI's camera_trajectory.csv has it, not MuJoCo's (-z forward, y up).
        """
        quat = np.zeros(4)
        rot = self.data.cam_xmat[self.camera_id].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])
        mujoco.mju_mat2Quat(quat, rot.ravel())
        return np.concatenate([self.data.cam_xpos[self.camera_id], to_xyzw(quat)])

    def pad_load(self, pad: int) -> PadLoad:
        """Every contact on pad 0 (left) or 1 (right), in that pad's frame (cached per step)."""
        if pad not in self._loads:
            self._loads[pad] = self._pad_load(pad)
        return self._loads[pad]

    def _pad_load(self, pad: int) -> PadLoad:
        geom = self.pad_geoms[pad]
        ncon = self.data.ncon
        contacts = self.data.contact
        idx = np.flatnonzero((contacts.geom1[:ncon] == geom) | (contacts.geom2[:ncon] == geom))
        rot = self.data.geom_xmat[geom].reshape(3, 3)
        origin = self.data.geom_xpos[geom]
        yz, forces, bodies, geoms, slips = [], [], [], [], []
        finger = self.finger_bodies[pad]
        for i in idx:
            mujoco.mj_contactForce(self.model, self.data, int(i), self._force6)
            other = contacts.geom2[i] if contacts.geom1[i] == geom else contacts.geom1[i]
            body = int(self.model.geom_bodyid[other])
            point = contacts.pos[i]
            yz.append((rot.T @ (point - origin))[1:])
            forces.append(max(self._force6[0], 0.0))
            bodies.append(body)
            geoms.append(int(other))
            rel = self._point_velocity(body, point) - self._point_velocity(finger, point)
            normal = contacts.frame[i, :3]
            slips.append(float(np.linalg.norm(rel - normal * np.dot(rel, normal))))
        return PadLoad(
            np.array(yz).reshape(-1, 2),
            np.array(forces, dtype=float),
            np.array(bodies, dtype=int),
            np.array(geoms, dtype=int),
            np.array(slips, dtype=float),
        )

    def _point_velocity(self, body: int, point: np.ndarray) -> np.ndarray:
        mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_BODY, body, self._vel6, 0)
        return self._vel6[3:] + np.cross(self._vel6[:3], point - self.data.xpos[body])

    def in_grasp(self, body: str) -> bool:
        """Both pads touch the body (or one of its sub-bodies)."""
        root = self.body_id(body)

        def touches(load: PadLoad) -> bool:
            return bool(np.any([self._descends(b, root) for b in load.bodies]))

        return touches(self.pad_load(0)) and touches(self.pad_load(1))

    def _descends(self, body: int, root: int) -> bool:
        while body > 0:
            if body == root:
                return True
            body = int(self.model.body_parentid[body])
        return False
