"""The Unitree G1 (29 DoF) upper body with the project's Inspire hands: `load_g1_arm`.

Sources (facts and the data file; no code copied):

- Body frames, joint axes and position limits (MJCF `range`), inertials: unitreerobotics/
  unitree_mujoco `unitree_robots/g1/g1_29dof.xml` @c598f103 (BSD-3-Clause, Copyright (c)
  2016-2024 Unitree Robotics), trimmed to `assets/g1/g1_upper_body.xml` (see its README and
  LICENSE: pelvis fixed at the origin, legs/meshes/rubber hands removed, our own primitive
  collision geoms).
- Velocity limits (the MJCF has none): unitreerobotics/unitree_ros
  `robots/g1_description/g1_29dof.urdf` @d6f13aad, `<limit velocity=…>`: shoulder pitch/roll/
  yaw, elbow and wrist roll 37 rad/s, wrist pitch and yaw 22 rad/s, waist yaw 32 rad/s, waist
  roll and pitch 30 rad/s (motor ratings; `G1Config.velocity_scale` derates them).
- Hand mounts, wrist yaw link → Inspire CAD frame `hand_base_link`: unitree_ros
  `robots/g1_description/inspire_hand/DFQ_right_hand.urdf` (joint `R_base_link_joint`) xyz
  (0.0415, 0, 0), rpy (π, 0, −π/2); `DFQ_left_hand.urdf` @751aa014 (joint `L_base_link_joint`)
  xyz (0.0415, 0, 0), rpy (0, 0, π/2). The same numbers are in
  `g1_29dof_rev_1_0_with_inspire_hand_DFQ.urdf`. In both the fingers point along the wrist
  link's +x; the palm faces +y (right) and −y (left), towards the body in the zero pose. Our
  Inspire's `hand_base_link` is that CAD frame on both sides (the left hand is mirrored so that
  its index sits at +z, as in Unitree's left URDF), so the hand's `base` sits at
  mount · (base → hand_base_link)⁻¹.

Kinematics note: unitree_ros' `g1_29dof_rev_1_0.urdf` splits the waist-roll → shoulder offset
differently (0.044 + 0 + 0.24778 m instead of 0.035 + 0.019 + 0.23778 m): the same shoulder
position with the waist at zero, a different torso pitch pivot height (9 mm).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from functools import partial

import mujoco
import numpy as np

from c2dex_flow.robot.builtin import asset_path
from c2dex_flow.robot.loader import load_robot_hand
from c2dex_flow.robot.transforms import invert, matrix_quat_wxyz, xyz_rpy

from .collision import close_pairs
from .errors import ArmInputError, check_choice
from .model import TABLE_AWAY_Z, TABLE_GEOM, ArmModel

SIDES = ("left", "right")
WAIST_MODES = ("locked", "free")
ARM_JOINTS = ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow",
              "wrist_roll", "wrist_pitch", "wrist_yaw")
WAIST_JOINTS = ("waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint")
ASSET = "g1/g1_upper_body.xml"

#: rad/s, unitree_ros g1_29dof.urdf (module docstring).
VELOCITY_LIMITS = {"shoulder_pitch": 37.0, "shoulder_roll": 37.0, "shoulder_yaw": 37.0,
                   "elbow": 37.0, "wrist_roll": 37.0, "wrist_pitch": 22.0, "wrist_yaw": 22.0,
                   "waist_yaw_joint": 32.0, "waist_roll_joint": 30.0, "waist_pitch_joint": 30.0}

#: wrist yaw link → Inspire `hand_base_link` (unitree_ros DFQ_{right,left}_hand.urdf).
HAND_BASE_LINK_MOUNT = {
    "right": xyz_rpy((0.0415, 0.0, 0.0), (math.pi, 0.0, -math.pi / 2)),
    "left": xyz_rpy((0.0415, 0.0, 0.0), (0.0, 0.0, math.pi / 2)),
}

#: The IK's posture and first seed (right arm; the left is its mirror): upper arm 0.3 rad
#: forward and 0.15 rad out, forearm 0.5 rad below horizontal — a hand ready above a table.
READY_RIGHT = (-0.3, -0.15, 0.0, 0.5, 0.0, 0.0, 0.0)
#: The idle arm, out of the way: hanging slightly out and back, elbow bent.
IDLE_RIGHT = (0.3, -0.3, 0.0, 1.0, 0.0, 0.0, 0.0)
# Mirroring left ↔ right flips the joints about x and z (roll, yaw), not those about y.
_MIRROR = np.array([1.0, -1.0, -1.0, 1.0, -1.0, 1.0, -1.0])


@dataclass(frozen=True)
class G1Config:
    """How the G1 is built. `waist`: "locked" (waist joints removed, torso rigid) or "free"
    (the three waist joints join the arm's variables, after the arm's seven). `hands`: the
    wrists that carry an Inspire. `idle_arm_q`: the other arm's seven joints (rad; default:
    `IDLE_RIGHT` mirrored to its side). `velocity_scale`: fraction of the rated velocity
    limits to allow. `collision_margin` (m): contacts nearer than this are reported (and
    pushed away by the IK). `pelvis_height` (m): pelvis above the floor, the MJCF's initial
    height (0.793 m, straight legs)."""

    waist: str = "locked"
    hands: tuple[str, ...] = SIDES
    idle_arm_q: tuple[float, ...] | None = None
    velocity_scale: float = 1.0
    collision_margin: float = 0.03
    pelvis_height: float = 0.793


def arm_joint_names(side: str) -> list[str]:
    return [f"{side}_{j}_joint" for j in ARM_JOINTS]


def mirror_q(q: tuple[float, ...] | np.ndarray) -> np.ndarray:
    """Seven right-arm joint angles ↔ the left arm's mirror posture."""
    return np.asarray(q, dtype=np.float64) * _MIRROR


def hand_mount(side: str) -> np.ndarray:
    """4×4 wrist yaw link → the Inspire hand's `base` frame."""
    hand = load_robot_hand("inspire", side=side)
    joint = next(j for j in hand.description.joints if j.child == "hand_base_link")
    return HAND_BASE_LINK_MOUNT[side] @ invert(joint.origin)


def build_g1_spec(config: G1Config, for_ik: bool, hand_xml: Mapping[str, str] | None = None) -> mujoco.MjSpec:
    """The G1 upper body MjSpec with Inspire hands (bodies `<side>_hand_base`, names prefixed
    `<side>_hand_`), neighbour exclusions, and with `for_ik` a parked table box. `hand_xml`:
    side → the MJCF text of that side's hand (a fixed-root Inspire whose root body is `base`,
    e.g. a simulation scene's, with its servos and collision geometry) instead of the plain
    `RobotHand.mjcf()`."""
    spec = mujoco.MjSpec.from_file(str(asset_path(ASSET)))
    if config.waist == "locked":
        for name in WAIST_JOINTS:
            spec.delete(spec.joint(name))
    hand_xml = dict(hand_xml or {})
    for side in config.hands:
        xml = hand_xml.get(side) or load_robot_hand("inspire", side=side).mjcf()
        hand = mujoco.MjSpec.from_string(xml)
        mount = hand_mount(side)
        frame = spec.body(f"{side}_wrist_yaw_link").add_frame(
            pos=mount[:3, 3], quat=matrix_quat_wxyz(mount[:3, :3]))
        frame.attach_body(hand.body("base"), f"{side}_hand_", "")
    if for_ik:
        spec.worldbody.add_geom(name=TABLE_GEOM, type=mujoco.mjtGeom.mjGEOM_BOX,
                                size=[0.4, 0.75, 0.02], pos=[0.0, 0.0, TABLE_AWAY_Z],
                                rgba=[0.6, 0.45, 0.3, 1.0])
    model = spec.compile()
    # Primitives of tree neighbours overlap by construction (a capsule across a joint):
    # exclude bodies two apart, and three apart from the elbow on (the compact wrist).
    distal = [b for b in range(model.nbody)
              if any(model.body(a).name.endswith(("elbow_link", "wrist_roll_link"))
                     for a in _ancestors(model, b))]
    pairs = set(close_pairs(model, hops=2, distal=distal, distal_hops=3))
    if for_ik:
        # The IK holds the fingers still: contacts inside a hand never change, skip them.
        for side in config.hands:
            hand = [model.body(b).name for b in range(model.nbody)
                    if model.body(b).name.startswith(f"{side}_hand_") and model.body_geomnum[b]]
            pairs |= {(a, b) for i, a in enumerate(hand) for b in hand[i + 1:]}
    for a, b in sorted(pairs):
        spec.add_exclude(bodyname1=a, bodyname2=b)
    return spec


def _ancestors(model: mujoco.MjModel, body: int) -> list[int]:
    out = [body]
    while body != 0:
        body = int(model.body_parentid[body])
        out.append(body)
    return out


def load_g1_arm(side: str, waist: str | None = None, config: G1Config | None = None) -> ArmModel:
    """The G1's `side` arm ("left"/"right") with its Inspire, `waist` "locked" or "free"
    (default: `config.waist`, "locked"). Joint order: the seven arm joints shoulder → wrist,
    then (free waist) waist yaw, roll, pitch."""
    check_choice("side", side, SIDES)
    config = G1Config() if config is None else config
    if waist is not None:
        config = replace(config, waist=waist)
    check_choice("waist", config.waist, WAIST_MODES)
    for hand_side in config.hands:
        check_choice("G1Config.hands entry", hand_side, SIDES)
    if side not in config.hands:
        raise ArmInputError(f"side {side!r}: G1Config.hands {config.hands} has no hand on that arm")
    if not (0 < config.velocity_scale <= 1):
        raise ArmInputError(f"G1Config.velocity_scale {config.velocity_scale!r}: expected 0 < scale <= 1")
    other = "left" if side == "right" else "right"
    idle = mirror_q(IDLE_RIGHT) if other == "left" else np.asarray(IDLE_RIGHT)
    if config.idle_arm_q is not None:
        idle = np.asarray(config.idle_arm_q, dtype=np.float64)
        if idle.shape != (7,) or not np.isfinite(idle).all():
            raise ArmInputError(f"G1Config.idle_arm_q: expected 7 finite numbers, got {config.idle_arm_q!r}")
    names = arm_joint_names(side)
    rest = np.asarray(READY_RIGHT) if side == "right" else mirror_q(READY_RIGHT)
    velocity = [VELOCITY_LIMITS[j] for j in ARM_JOINTS]
    if config.waist == "free":
        names += list(WAIST_JOINTS)
        rest = np.concatenate([rest, np.zeros(3)])
        velocity += [VELOCITY_LIMITS[j] for j in WAIST_JOINTS]
    sources = {
        "model": "unitreerobotics/unitree_mujoco unitree_robots/g1/g1_29dof.xml @c598f103 (BSD-3-Clause)",
        "velocity": "unitreerobotics/unitree_ros robots/g1_description/g1_29dof.urdf @d6f13aad",
        "mount": f"unitreerobotics/unitree_ros robots/g1_description/inspire_hand/DFQ_{side}_hand.urdf",
    }
    return ArmModel(side=side, spec_builder=partial(build_g1_spec, config), tip_body=f"{side}_hand_base",
                    joint_names=names, velocity=np.asarray(velocity) * config.velocity_scale, rest=rest,
                    other_qpos=dict(zip(arm_joint_names(other), idle.tolist(), strict=True)),
                    margin=config.collision_margin, base_height=config.pelvis_height, sources=sources)
