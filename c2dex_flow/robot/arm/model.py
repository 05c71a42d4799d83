"""`ArmModel`: one arm of a robot with its hand mounted, as IK and collision checks need it.

Frames: everything is in the robot base frame (the G1's pelvis, z up, gravity −z): MuJoCo's
world frame of `model` is the base. The tip is the hand's `base` frame (docs/robots.md: x out
of the palm, z wrist → fingers), the frame in which the project gives wrist poses.

`model` is compiled for IK: every geom has a collision margin, so near misses come back as
contacts with a positive distance, and a table box (geom `table`) sits out of the way until
`set_table` places it. `spec()` gives a fresh `MjSpec` without margins or table, to build the
arm into a simulation scene (`attach`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from c2dex_flow.robot.transforms import matrix_quat_wxyz

from .chain import ChainPoses, KinematicChain
from .collision import Contact, query
from .errors import ArmInputError

TABLE_GEOM = "table"
TABLE_AWAY_Z = -10.0  # m: where the table waits while no table is set


@dataclass(frozen=True)
class Table:
    """A table box in the base frame: top height `top_z` (m), near edge `front_x` (m ahead of the
    base origin), `size` (depth along x, width along y, thickness), centred at `centre_y`."""

    top_z: float
    front_x: float
    size: tuple[float, float, float] = (0.8, 1.5, 0.04)
    centre_y: float = 0.0

    def centre(self) -> np.ndarray:
        return np.array([self.front_x + self.size[0] / 2, self.centre_y, self.top_z - self.size[2] / 2])


class ArmModel:
    """An arm: `joint_names` (n, the order of q), `lower`/`upper` (n,) position limits (rad),
    `velocity` (n,) velocity limits (rad/s), `rest` (n,) the posture the IK leans towards,
    `base_height` (m) the base origin above the floor.

    Built by a robot's loader (`load_g1_arm`); `side` is "left" or "right".
    """

    def __init__(self, *, side: str, spec_builder: Callable[[bool], mujoco.MjSpec], tip_body: str,
                 joint_names: list[str], velocity: np.ndarray, rest: np.ndarray,
                 other_qpos: dict[str, float], margin: float, base_height: float,
                 sources: dict[str, str]) -> None:
        self.side = side
        self.base_height = float(base_height)
        self._spec_builder = spec_builder
        spec = spec_builder(True)
        self.model = spec.compile()
        self.model.geom_margin[:] = margin
        self.data = mujoco.MjData(self.model)
        self.margin = margin
        self.tip_body = tip_body
        self.joint_names = list(joint_names)
        self.n = len(joint_names)
        jids = [self.model.joint(n).id for n in joint_names]
        self._arm_jids = set(jids)
        self.qpos_index = np.array([self.model.jnt_qposadr[j] for j in jids])
        self.lower = self.model.jnt_range[jids, 0].copy()
        self.upper = self.model.jnt_range[jids, 1].copy()
        self.velocity = np.asarray(velocity, dtype=np.float64)
        self.rest = np.clip(np.asarray(rest, dtype=np.float64), self.lower, self.upper)
        self.sources = dict(sources)
        self.qpos0 = self.model.qpos0.copy()
        for name, value in other_qpos.items():
            self.qpos0[self.model.jnt_qposadr[self.model.joint(name).id]] = value
        fixed = {self.model.joint(j).name: float(self.qpos0[self.model.jnt_qposadr[j]])
                 for j in range(self.model.njnt)}
        self.chain = KinematicChain(self.model, tip_body, self.joint_names, fixed)
        self.body_chain_index = self._chain_index()
        # how many of the arm's joints move each body (they act along one chain)
        self._dofs = (self.chain.joint_body[None, :] <= self.body_chain_index[:, None]).sum(axis=1)
        self._dofs[self.body_chain_index < 0] = 0
        self._table = self.model.geom(TABLE_GEOM).id
        self.table: Table | None = None
        self.set_table(None)

    # ---- kinematics ---------------------------------------------------------------------

    def fk(self, q: np.ndarray) -> np.ndarray:
        """(..., n) joint angles (rad) → (..., 4, 4) pose of the hand `base` in the base frame."""
        return self.chain.fk(self.check_q(q))

    def poses(self, q: np.ndarray) -> ChainPoses:
        """(B, n) → the chain's poses (tip, joint axes and anchors), for Jacobians."""
        return self.chain.poses(q)

    def qpos(self, q: np.ndarray) -> np.ndarray:
        """(n,) arm joints → the model's full qpos (nq,): the other joints at their fixed values."""
        full = self.qpos0.copy()
        full[self.qpos_index] = q
        return full

    def set_fixed(self, values: dict[str, float]) -> None:
        """Set joints outside the arm's variables (by model joint name, e.g. the hand's fingers
        `right_hand_index_proximal_joint`) for the collision checks that follow; the chain's FK
        (hand base) does not depend on them. Unknown names are an error."""
        for name, value in values.items():
            jid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if jid < 0 or jid in self._arm_jids:
                raise ArmInputError(f"fixed joint {name!r}: not a non-arm joint of the model")
            self.qpos0[self.model.jnt_qposadr[jid]] = float(value)

    def check_q(self, q: object) -> np.ndarray:
        arr = np.asarray(q, dtype=np.float64)
        if arr.ndim < 1 or arr.shape[-1] != self.n:
            raise ArmInputError(f"q: expected shape (..., {self.n}) for {self.joint_names[0]}…, "
                                f"got {arr.shape}")
        if not np.isfinite(arr).all():
            raise ArmInputError("q: contains NaN or inf")
        return arr

    # ---- collisions ---------------------------------------------------------------------

    def contacts(self, q: np.ndarray) -> list[Contact]:
        """Contacts within the margin at arm configuration q (n,); excluded pairs never appear."""
        return query(self.model, self.data, self.qpos(q))

    def relevant(self, contact: Contact) -> bool:
        """Whether a contact concerns the arm: its bodies move differently under the arm's joints
        (two parts rigid relative to each other, e.g. inside the still hand, cannot change), or
        one of them is the table."""
        if self._table in (contact.geom1, contact.geom2):
            return True
        return self._dofs[contact.body1] != self._dofs[contact.body2]

    def set_table(self, table: Table | None) -> None:
        """Place the table box (or send it away with None)."""
        self.table = table
        if table is None:
            self.model.geom_pos[self._table] = (0.0, 0.0, TABLE_AWAY_Z)
            return
        self.model.geom_pos[self._table] = table.centre()
        self.model.geom_size[self._table] = np.asarray(table.size) / 2
        self.model.geom_rbound[self._table] = float(np.linalg.norm(np.asarray(table.size) / 2))
        self.model.geom_aabb[self._table] = np.concatenate([np.zeros(3), np.asarray(table.size) / 2])

    # ---- scenes -------------------------------------------------------------------------

    def spec(self, **options) -> mujoco.MjSpec:
        """A fresh MjSpec of the robot (base, torso, arms, hands) without the IK's margins and
        table: the base body is the root; attach it into a scene with `attach`. `options` go to
        the robot's spec builder (the G1's: `hand_xml`, a simulation's hand per side)."""
        return self._spec_builder(False, **options)

    def attach(self, scene: mujoco.MjSpec, pose: np.ndarray | None = None, prefix: str = "g1/"):
        """Attach the robot into `scene` at `pose` (4, 4: base frame in the scene's world);
        names get `prefix`. Returns the attached base body."""
        tf = np.eye(4) if pose is None else np.asarray(pose, dtype=np.float64)
        frame = scene.worldbody.add_frame(pos=tf[:3, 3], quat=matrix_quat_wxyz(tf[:3, :3]))
        spec = self.spec()
        return frame.attach_body(spec.body(self.model.body(1).name), prefix, "")

    # ---- helpers ------------------------------------------------------------------------

    def _chain_index(self) -> np.ndarray:
        """(nbody,) chain index of each body's nearest ancestor on the chain (−1: the world)."""
        on_chain = {b: k for k, b in enumerate(self.chain.body_ids)}
        out = np.full(self.model.nbody, -1)
        for b in range(1, self.model.nbody):
            a = b
            while a != 0 and a not in on_chain:
                a = int(self.model.body_parentid[a])
            out[b] = on_chain.get(a, -1)
        return out
