"""The hand-made palm carry of sim_scenes.py placed in front of the G1 (issue 25 tests)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from sim_scenes import FPS, palm_carry

from c2dex_flow.robot import load_robot_hand
from c2dex_flow.robot.arm import load_g1_arm
from c2dex_flow.robot.arm.ik import solve_trajectory
from c2dex_flow.robot.arm.placement import PlacementConfig, place_demonstration
from c2dex_flow.sim.arm_scene import gravity_alignment

#: the cube rides on the palm, so the placement's table must stay clear under the hand
BELOW = 0.25


@dataclass
class PlacedCarry:
    hand: object
    traj: object            # RobotTrajectory (world = sim_scenes' frame, gravity −x)
    obj: np.ndarray         # (T, 4, 4) the carried cube's poses
    gravity: np.ndarray
    arm: object
    placement: object
    world_to_robot: np.ndarray
    result: object          # ArmTrajectory


def wrist_poses(traj) -> np.ndarray:
    out = np.tile(np.eye(4), (traj.n_frames, 1, 1))
    out[:, :3, :3], out[:, :3, 3] = traj.wrist_rot, traj.wrist_transl
    return out


def placed_palm_carry(T: int = 60, height: float = 0.10) -> PlacedCarry:
    hand = load_robot_hand("inspire", side="right")
    traj, obj, g = palm_carry(hand, T=T, height=height)
    arm = load_g1_arm("right")
    align = gravity_alignment(g)
    wrist = wrist_poses(traj)
    placement = place_demonstration(arm, align @ wrist, align @ obj[0],
                                    PlacementConfig(object_above_table=BELOW))
    world_to_robot = placement.matrix() @ align
    result = solve_trajectory(arm, world_to_robot @ wrist, FPS, table=placement.table)
    return PlacedCarry(hand, traj, obj, g, arm, placement, world_to_robot, result)


def arm_result(T: int, fps: float, reachable: bool = True):
    """A real `ArmTrajectory` of T frames: a slow reachable joint path's FK solved again, or the
    same targets 2 m away (not executable)."""
    arm = load_g1_arm("right")
    t = np.arange(T) / fps
    q = arm.rest + 0.05 * np.sin(2 * np.pi * 0.5 * t[:, None] + np.arange(arm.n))
    q = np.clip(q, arm.lower, arm.upper)
    targets = arm.fk(q)
    if not reachable:
        targets[:, 0, 3] += 2.0
    return arm, solve_trajectory(arm, targets, fps)


def stub_arm_ik(ctx):
    """An `arm_ik` artifact for the export tests: executable for even sequences, not for odd."""
    import export_data

    from c2dex_flow.io.arm_traj import ArmJointTrajectory, write_arm_traj

    seed = int(ctx.source.files["value"].read_text())
    arm, result = arm_result(9, export_data.FPS, reachable=seed % 2 == 0)
    write_arm_traj(ctx.out, ArmJointTrajectory("g1", "right", arm.joint_names, result.q, export_data.FPS,
                                               result.executable), result)
    ctx.out.info["executable"] = result.executable
