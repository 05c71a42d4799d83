"""The robot as deployed in MuJoCo (issue 25): the G1's arm carries the Inspire, no mocap wrist.

The scene is built in the pipeline's world frame, like `scene.py`'s: the same object (the true
convex parts at the true initial pose, the same mass, friction, priority and solver options:
they are taken from `scene.scene_xml` itself, not re-typed), gravity along the sequence's
gravity direction, and the same hand (`scene.hand_mjcf`'s servos and joint equalities,
`scene._proxy_geoms`' collision spheres), now fixed to the G1's wrist yaw link at Unitree's
mount (`robot/arm/g1.py`) instead of welded to a mocap body. The robot's base (the pelvis,
fixed: the legs stand) sits where the placement puts it: `world_to_robot` maps the world to
the robot base frame (gravity-aligned, then the placement's yaw and shift). The table is the
placement's box, its top at the object's lowest point at frame 0 (where `scene.table_plane`
puts replay's plane), so the object rests on it; a floor plane at the robot's feet
(`base_height` below the pelvis) catches what leaves the table (replay's table is an
unbounded plane).

Joints: every robot joint outside the hand is position-controlled by Unitree's motor law,
τ = kp (q_des − q) + kd (q̇_des − q̇) + τ_ff, clamped to the joint's `actuatorfrcrange` (the
source MJCF's motor torque limits). One MuJoCo actuator per joint does it exactly:
gain kp on ctrl, bias −kp q − kd q̇, with ctrl = q_des + (kd q̇_des + τ_ff) / kp. Gains
(`ArmSimConfig`): unitreerobotics/xr_teleoperate `teleop/robot_control/robot_arm.py`
(`G1_29_ArmController`): shoulders and elbows kp 80, kd 3; wrists kp 40, kd 1.5; the waist
(not an arm joint there) kp 300, kd 3. τ_ff: xr_teleoperate sends pinocchio's RNEA at the IK
solution with zero velocity and acceleration, i.e. the gravity torque of the target posture;
here MuJoCo's bias force of the robot at its target posture at rest (the same quantity),
object excluded. q̇_des: xr_teleoperate sends 0; `velocity_feedforward` (default on) sends the
trajectory's finite-difference velocity instead, which removes the kd/kp = 37.5 ms lag that
q̇_des = 0 leaves (the floating replay likewise leads its weld's lag; docs/arm.md).

Stepping: a trajectory frame is `substeps` physics steps (the timestep adjusted so that
substeps · timestep = 1/fps, as `BatchSim`); the arm's target moves linearly from the previous
frame's angles to this frame's over the substeps (a 500 Hz command stream; the robot takes 250
Hz), the hand's servo targets are held for the frame. After each frame a forward pass gives
the hand–object contacts. A non-finite state or a body faster than `SceneConfig.max_speed`
ends the run (`status` "unstable", later frames NaN), as in replay.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from c2dex_flow.robot.arm.model import ArmModel, Table
from c2dex_flow.robot.transforms import matrix_quat_wxyz

from .replay import Executed
from .scene import FINGERS, SceneConfig, _proxy_geoms, scene_xml

PREFIX = "g1/"


@dataclass(frozen=True)
class ArmSimConfig:
    """Joint position control of the robot (see module): gains per joint kind, N·m/rad and
    N·m·s/rad; `velocity_feedforward` sends the trajectory's velocity as q̇_des (else 0, as
    xr_teleoperate); `gravity_feedforward` sends the target posture's gravity torque as τ_ff,
    `inertia_feedforward` the whole inverse dynamics of the target motion (M q̈ + Coriolis +
    gravity: the computed-torque feed-forward the motor law's τ_ff admits; not xr_teleoperate's)."""

    kp_arm: float = 80.0
    kd_arm: float = 3.0
    kp_wrist: float = 40.0
    kd_wrist: float = 1.5
    kp_waist: float = 300.0
    kd_waist: float = 3.0
    velocity_feedforward: bool = True
    gravity_feedforward: bool = True
    inertia_feedforward: bool = True

    def __post_init__(self) -> None:
        for name in ("kp_arm", "kd_arm", "kp_wrist", "kd_wrist", "kp_waist", "kd_waist"):
            if not getattr(self, name) > 0:
                raise ValueError(f"arm.sim.{name} {getattr(self, name)!r}: expected a positive gain")

    def gains(self, joint: str) -> tuple[float, float]:
        if "waist" in joint:
            return self.kp_waist, self.kd_waist
        if "wrist" in joint:
            return self.kp_wrist, self.kd_wrist
        return self.kp_arm, self.kd_arm


def gravity_alignment(gravity: np.ndarray) -> np.ndarray:
    """4×4 rotation taking the world's `gravity` direction to −z (the smallest such rotation)."""
    g = np.asarray(gravity, np.float64)
    if g.shape != (3,) or not np.isfinite(g).all() or np.linalg.norm(g) < 1e-9:
        raise ValueError(f"arm scene: gravity direction {g.tolist()} is not a finite non-zero 3-vector")
    g = g / np.linalg.norm(g)
    down = np.array([0.0, 0.0, -1.0])
    axis = np.cross(g, down)
    s, c = np.linalg.norm(axis), float(g @ down)
    out = np.eye(4)
    if s < 1e-12:
        out[:3, :3] = np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        out[:3, :3] = Rotation.from_rotvec(axis / s * np.arctan2(s, c)).as_matrix()
    return out


def lowest_height(parts, pose: np.ndarray) -> float:
    """The lowest z of the parts at `pose` (4, 4, in a frame whose gravity is −z)."""
    verts = np.concatenate([p.vertices for p in parts]) @ pose[:3, :3].T + pose[:3, 3]
    return float(verts[:, 2].min())


def _hand_xml(hand, cfg: SceneConfig) -> str:
    """The replay scene's hand (servos, equalities, collision spheres) with a fixed root."""
    if hand.spec.mjcf_xml is None:
        xml = hand.mjcf(root="fixed", kp=cfg.kp, damping=cfg.damping, timestep=cfg.timestep)
    else:
        xml = hand.mjcf()
    root = ET.fromstring(xml)
    if cfg.collision == "proxies":
        _proxy_geoms(root, hand)
    return ET.tostring(root, encoding="unicode")


def _world_xml(hand, parts, pose0, gravity, cfg: SceneConfig, object_name) -> str:
    """Options and the object exactly as the replay scene builds them, and nothing else."""
    full = ET.fromstring(
        scene_xml(
            hand, parts, pose0, gravity, replace(cfg, table=False), sensors=False, object_name=object_name
        )
    )
    root = ET.Element("mujoco", model="c2dex_arm_scene")
    for tag in ("compiler", "option"):
        el = full.find(tag)
        if el is not None:
            root.append(el)
    asset = ET.SubElement(root, "asset")
    for mesh in full.find("asset").findall("mesh"):
        if mesh.get("name", "").startswith("object_part"):
            asset.append(mesh)
    world = ET.SubElement(root, "worldbody")
    world.append(next(b for b in full.find("worldbody").findall("body") if b.get("name") == "object"))
    return ET.tostring(root, encoding="unicode")


@dataclass
class ArmScene:
    """A compiled arm scene and its addresses (see module)."""

    model: mujoco.MjModel
    world_to_robot: np.ndarray  # (4, 4)
    joints: list[str]  # robot joints under position control, model names without prefix
    joint_qpos: np.ndarray  # their qpos addresses
    joint_dof: np.ndarray
    joint_act: np.ndarray  # their actuators
    kp: np.ndarray
    kd: np.ndarray
    hand_act: np.ndarray  # the hand's actuators in `ctrl_joints` order
    ctrl_joints: list[str]
    hand_qpos: dict[str, int]  # hand joint name (unprefixed) → qpos address
    object_qpos: int
    object_dof: int
    object_geoms: np.ndarray
    hand_geoms: np.ndarray  # geoms of the carried hand's bodies
    tip_of_body: np.ndarray  # (nbody,) finger index of a fingertip body, −1 elsewhere
    hand_base: int  # body id of the hand's `base`
    table_top: float  # m, in the robot base frame
    cfg: SceneConfig
    arm_cfg: ArmSimConfig


def build_arm_scene(
    arm: ArmModel,
    hand,
    parts,
    pose0: np.ndarray,
    gravity: np.ndarray,
    world_to_robot: np.ndarray,
    table: Table | None,
    ctrl_joints: list[str],
    cfg: SceneConfig | None = None,
    arm_cfg: ArmSimConfig | None = None,
    object_name: str | None = None,
) -> ArmScene:
    """The scene (see module): `arm` (its side carries `hand`), the true object's `parts` at
    `pose0` (world), `gravity` (world), `world_to_robot` (4, 4: the robot base frame's pose is its
    inverse), the placement's `table` (robot frame; its top moved to the object's lowest point; None or
    `cfg.table` false: no table),
    `ctrl_joints` the replay's actuator order of the hand."""
    cfg = cfg or SceneConfig()
    arm_cfg = arm_cfg or ArmSimConfig()
    world_to_robot = np.asarray(world_to_robot, np.float64)
    robot_to_world = np.linalg.inv(world_to_robot)
    side = arm.side
    if hand.side != side:
        raise ValueError(f"arm scene: a {hand.side} hand on the {side} arm")
    spec = mujoco.MjSpec.from_string(_world_xml(hand, parts, pose0, gravity, cfg, object_name))
    robot = arm.spec(hand_xml={side: _hand_xml(hand, cfg)})
    frame = spec.worldbody.add_frame(pos=robot_to_world[:3, 3], quat=matrix_quat_wxyz(robot_to_world[:3, :3]))
    frame.attach_body(robot.body(arm.model.body(1).name), PREFIX, "")
    # the table box, its top at the object's lowest point (robot frame, then world)
    top = lowest_height(parts, world_to_robot @ pose0)
    if table is not None and cfg.table:
        size = np.asarray(table.size, np.float64)
        centre = np.array([table.front_x + size[0] / 2, table.centre_y, top - size[2] / 2, 1.0])
        spec.worldbody.add_geom(
            name="table",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=size / 2,
            pos=(robot_to_world @ centre)[:3],
            quat=matrix_quat_wxyz(robot_to_world[:3, :3]),
            friction=[cfg.table_friction, 0.005, 0.0001],
            condim=3,
            priority=1,
            rgba=[0.5, 0.5, 0.5, 1.0],
        )
    # the floor the robot stands on (an object carried off the table's edge lands there)
    floor = robot_to_world @ np.array([0.0, 0.0, -arm.base_height, 1.0])
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.0, 0.0, 0.01],
                            pos=floor[:3], quat=matrix_quat_wxyz(robot_to_world[:3, :3]),
                            friction=[cfg.table_friction, 0.005, 0.0001], condim=3, priority=1,
                            rgba=[0.3, 0.3, 0.3, 1.0])
    hand_prefix = f"{PREFIX}{side}_hand_"
    model0 = spec.compile()
    joints = [
        model0.joint(j).name[len(PREFIX) :]
        for j in range(model0.njnt)
        if model0.joint(j).name.startswith(PREFIX)
        and "_hand_" not in model0.joint(j).name
        and model0.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
    ]  # the hands have their servos
    kp, kd = np.array([arm_cfg.gains(j) for j in joints]).T.reshape(2, -1)
    for j, p, d in zip(joints, kp, kd, strict=True):
        spec.add_actuator(
            name=f"{PREFIX}act_{j}",
            target=f"{PREFIX}{j}",
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gaintype=mujoco.mjtGain.mjGAIN_FIXED,
            gainprm=[p] + [0.0] * 9,
            biastype=mujoco.mjtBias.mjBIAS_AFFINE,
            biasprm=[0.0, -p, -d] + [0.0] * 7,
        )
    model = spec.compile()
    model.opt.timestep = cfg.timestep

    def act_of(joint_name: str) -> int:
        jid = model.joint(joint_name).id
        ids = np.flatnonzero(
            (model.actuator_trntype == mujoco.mjtTrn.mjTRN_JOINT) & (model.actuator_trnid[:, 0] == jid)
        )
        if len(ids) != 1:
            raise ValueError(f"arm scene: joint {joint_name} has {len(ids)} actuators, expected one")
        return int(ids[0])

    hand_act = np.array([act_of(hand_prefix + j) for j in ctrl_joints], int)
    joint_ids = [model.joint(PREFIX + j).id for j in joints]
    hand_qpos = {
        model.joint(j).name[len(hand_prefix) :]: int(model.jnt_qposadr[j])
        for j in range(model.njnt)
        if model.joint(j).name.startswith(hand_prefix)
    }
    obj_body = model.body("object").id
    base = model.body(f"{hand_prefix}base").id
    in_hand = np.zeros(model.nbody, bool)
    for b in range(1, model.nbody):
        a = b
        while a not in (0, base):
            a = int(model.body_parentid[a])
        in_hand[b] = a == base
    hand_geoms = np.flatnonzero(in_hand[model.geom_bodyid])
    tip_of_body = np.full(model.nbody, -1)
    colliding = {
        int(model.geom_bodyid[g]) for g in hand_geoms if model.geom_contype[g] or model.geom_conaffinity[g]
    }
    for f, finger in enumerate(FINGERS):
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{hand_prefix}kp_{finger}_tip")
        if sid < 0:
            continue
        b = int(model.site_bodyid[sid])
        while b > 0 and b not in colliding:  # as SceneIndex: the link that carries a fixed tip frame
            b = int(model.body_parentid[b])
        if b > 0:
            tip_of_body[b] = f
    obj_j = model.joint("object_free")
    return ArmScene(
        model,
        world_to_robot,
        joints,
        model.jnt_qposadr[joint_ids].astype(int),
        model.jnt_dofadr[joint_ids].astype(int),
        np.array([act_of(PREFIX + j) for j in joints], int),
        kp,
        kd,
        hand_act,
        list(ctrl_joints),
        hand_qpos,
        int(obj_j.qposadr[0]),
        int(obj_j.dofadr[0]),
        np.flatnonzero(model.geom_bodyid == obj_body),
        hand_geoms,
        tip_of_body,
        base,
        top,
        cfg,
        arm_cfg,
    )


@dataclass
class ArmExecuted:
    """The arm's side of an execution, per frame: measured and commanded joints (T, n) in
    `ArmScene.joints` order, the hand base's measured pose (world) and its distance from the
    commanded one (m, deg), and `robot_contacts`: contacts of the robot outside the carried
    hand (arm, torso, idle arm and hand) with the object or the table (a diagnosis: the floating
    replay has no such bodies)."""

    joints: list[str]
    q: np.ndarray
    q_des: np.ndarray
    base_pos_err: np.ndarray
    base_rot_err_deg: np.ndarray
    robot_contacts: np.ndarray


def _targets(scene: ArmScene, arm: ArmModel, q_arm: np.ndarray) -> np.ndarray:
    """(T, len(scene.joints)) joint targets: the arm's from the IK, every other robot joint at
    the arm model's fixed posture (the idle arm)."""
    T = len(q_arm)
    out = np.empty((T, len(scene.joints)))
    for i, j in enumerate(scene.joints):
        if j in arm.joint_names:
            out[:, i] = q_arm[:, arm.joint_names.index(j)]
        else:
            out[:, i] = arm.qpos0[arm.model.jnt_qposadr[arm.model.joint(j).id]]
    return out


def run_arm(
    scene: ArmScene,
    arm: ArmModel,
    q_arm: np.ndarray,
    hand_q_full: np.ndarray,
    hand_names: list[str],
    ctrl: np.ndarray,
    true_poses: np.ndarray,
    fps: float,
) -> tuple[Executed, ArmExecuted]:
    """Open-loop execution: the arm's joint targets `q_arm` (T, arm.n), the hand's servo targets
    `ctrl` (T, nu, `scene.ctrl_joints` order) and, for frame 0, its joints `hand_q_full` (T, J) by
    `hand_names`; the object starts at `true_poses[0]` with the truth's first finite-difference
    velocity (as `BatchSim.reset`). Returns the replay's `Executed` (hand joints measured, hand
    base pose, object, contacts) and the arm's record."""
    m = scene.model
    T = len(q_arm)
    if not (len(ctrl) == len(hand_q_full) == len(true_poses) == T):
        raise ValueError(
            f"arm replay: {T} arm frames, {len(ctrl)} servo frames, {len(hand_q_full)} hand frames, "
            f"{len(true_poses)} object poses"
        )
    substeps = max(1, round(1.0 / (fps * scene.cfg.timestep)))
    m.opt.timestep = 1.0 / (fps * substeps)
    d = mujoco.MjData(m)
    probe = mujoco.MjData(m)
    q_des = _targets(scene, arm, np.asarray(q_arm, np.float64))
    velocity = np.gradient(q_des, 1.0 / fps, axis=0) if T > 1 else np.zeros_like(q_des)
    qd_des = velocity if scene.arm_cfg.velocity_feedforward else np.zeros_like(q_des)
    # frame 0: the robot at its targets, the hand at the trajectory's joints, the object at rest
    # at its true pose (with the truth's first velocity)
    d.qpos[scene.joint_qpos] = q_des[0]
    for name, value in zip(hand_names, hand_q_full[0], strict=True):
        if name in scene.hand_qpos:
            d.qpos[scene.hand_qpos[name]] = value
    o, v = scene.object_qpos, scene.object_dof
    d.qpos[o : o + 3] = true_poses[0, :3, 3]
    d.qpos[o + 3 : o + 7] = matrix_quat_wxyz(true_poses[0, :3, :3])
    if T > 1:
        d.qvel[v : v + 3] = (true_poses[1, :3, 3] - true_poses[0, :3, 3]) * fps
        rel = true_poses[0, :3, :3].T @ true_poses[1, :3, :3]
        d.qvel[v + 3 : v + 6] = Rotation.from_matrix(rel).as_rotvec() * fps
    hand_ctrl = np.asarray(ctrl, np.float64)
    d.ctrl[scene.hand_act] = hand_ctrl[0]
    mujoco.mj_forward(m, d)
    robot_to_world = np.linalg.inv(scene.world_to_robot)
    target_base = robot_to_world @ arm.fk(np.asarray(q_arm, np.float64))
    nu = len(scene.ctrl_joints)
    ex = Executed(
        np.full((T, 3, 3), np.nan),
        np.full((T, 3), np.nan),
        np.full((T, nu), np.nan),
        np.full((T, 3, 3), np.nan),
        np.full((T, 3), np.nan),
        np.zeros(T),
        np.zeros(T, int),
        np.zeros((T, 5)),
        joint_names=list(scene.ctrl_joints),
    )
    rec = ArmExecuted(
        list(scene.joints), np.full_like(q_des, np.nan), q_des, np.full(T, np.nan), np.full(T, np.nan),
        np.zeros(T, int),
    )
    robot_geom = np.array([m.geom(g).name.startswith(PREFIX) for g in range(m.ngeom)])
    robot_geom[scene.hand_geoms] = False
    other_geom = np.zeros(m.ngeom, bool)
    other_geom[scene.object_geoms] = True
    table = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "table")
    if table >= 0:
        other_geom[table] = True
    hand_adr = np.array([scene.hand_qpos[j] for j in scene.ctrl_joints], int)

    qdd_des = np.gradient(velocity, 1.0 / fps, axis=0) if T > 1 else np.zeros_like(q_des)
    acc = np.zeros(m.nv)
    inertial = np.zeros(m.nv)

    def feedforward(k: int) -> np.ndarray:
        """τ_ff of frame k: the bias force (gravity; with `inertia_feedforward` also Coriolis)
        and with `inertia_feedforward` M q̈, at the target state; object and contacts apart."""
        arm_cfg = scene.arm_cfg
        if not (arm_cfg.gravity_feedforward or arm_cfg.inertia_feedforward):
            return np.zeros(len(scene.joints))
        probe.qpos[:] = d.qpos
        probe.qpos[scene.joint_qpos] = q_des[k]
        probe.qpos[hand_adr] = hand_ctrl[k]
        probe.qvel[:] = 0.0
        if arm_cfg.inertia_feedforward:
            probe.qvel[scene.joint_dof] = velocity[k]
        mujoco.mj_forward(m, probe)  # the object is its own tree: no coupling to the robot's dofs
        tau = probe.qfrc_bias[scene.joint_dof].copy()
        if arm_cfg.inertia_feedforward:
            acc[:] = 0.0
            acc[scene.joint_dof] = qdd_des[k]
            mujoco.mj_mulM(m, probe, inertial, acc)
            tau += inertial[scene.joint_dof]
        return tau

    def keep(k: int) -> None:
        ex.obj_transl[k] = d.qpos[o : o + 3]
        quat = d.qpos[o + 3 : o + 7]
        ex.obj_rot[k] = Rotation.from_quat(quat[[1, 2, 3, 0]]).as_matrix()
        ex.q[k] = d.qpos[hand_adr]
        ex.wrist_rot[k] = d.xmat[scene.hand_base].reshape(3, 3)
        ex.wrist_transl[k] = d.xpos[scene.hand_base]
        ex.force[k], ex.n_contacts[k], ex.tip_force[k] = _contacts(scene, d)
        rec.q[k] = d.qpos[scene.joint_qpos]
        rec.base_pos_err[k] = np.linalg.norm(d.xpos[scene.hand_base] - target_base[k, :3, 3])
        rel = target_base[k, :3, :3].T @ ex.wrist_rot[k]
        rec.base_rot_err_deg[k] = np.degrees(np.arccos(np.clip((np.trace(rel) - 1) / 2, -1.0, 1.0)))
        if d.ncon:
            g = d.contact.geom[: d.ncon]
            rec.robot_contacts[k] = int(((robot_geom[g[:, 0]] & other_geom[g[:, 1]])
                                         | (robot_geom[g[:, 1]] & other_geom[g[:, 0]])).sum())

    keep(0)
    tau0 = feedforward(0)
    for k in range(1, T):
        tau1 = feedforward(k)
        d.ctrl[scene.hand_act] = hand_ctrl[k]
        for s in range(1, substeps + 1):
            a = s / substeps
            q = q_des[k - 1] + a * (q_des[k] - q_des[k - 1])
            qd = qd_des[k - 1] + a * (qd_des[k] - qd_des[k - 1])
            tau = tau0 + a * (tau1 - tau0)
            d.ctrl[scene.joint_act] = q + (scene.kd * qd + tau) / scene.kp
            mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        tau0 = tau1
        if (
            not np.isfinite(d.qpos).all()
            or not np.isfinite(d.qvel).all()
            or np.abs(d.qvel).max() > scene.cfg.max_speed
        ):
            ex.status = "unstable"
            break
        keep(k)
    return ex, rec


def _contacts(scene: ArmScene, d: mujoco.MjData) -> tuple[float, int, np.ndarray]:
    """(total normal force N, contact count, per-fingertip force (5,)) of the carried hand on the
    object (with elliptic cones a contact's first row is its normal force; as `BatchSim`)."""
    tips = np.zeros(5)
    if d.ncon == 0:
        return 0.0, 0, tips
    m = scene.model
    geom = d.contact.geom
    is_obj = np.isin(geom, scene.object_geoms)
    is_hand = np.isin(geom, scene.hand_geoms)
    sel = (is_obj[:, 0] & is_hand[:, 1]) | (is_obj[:, 1] & is_hand[:, 0])
    adr = d.contact.efc_address[sel]
    fn = np.where(adr >= 0, np.abs(d.efc_force[np.maximum(adr, 0)]), 0.0)
    hand_geom = np.where(is_obj[sel, 0], geom[sel, 1], geom[sel, 0])
    tip_of = scene.tip_of_body[m.geom_bodyid[hand_geom]]
    np.add.at(tips, tip_of[tip_of >= 0], fn[tip_of >= 0])
    return float(fn.sum()), int(sel.sum()), tips


__all__ = [
    "ArmExecuted",
    "ArmScene",
    "ArmSimConfig",
    "build_arm_scene",
    "gravity_alignment",
    "lowest_height",
    "run_arm",
]
