"""The arm IK's collision checks see the hand's fingers where the trajectory puts them
(`solve_trajectory(fixed=...)`, issue 25's arm_ik), not held open; the posture is the call's
only; bad finger input is a one-line error."""

from __future__ import annotations

import numpy as np
import pytest
from arm_scenes import placed_palm_carry, wrist_poses
from sim_scenes import FPS

from c2dex_flow.robot.arm import ArmInputError, Table
from c2dex_flow.robot.arm.ik import solve_trajectory


@pytest.fixture(scope="module")
def carry():
    return placed_palm_carry(T=30)


def _curled(arm, T: int) -> dict[str, np.ndarray]:
    out = {}
    for j in range(arm.model.njnt):
        name = arm.model.joint(j).name
        if name.startswith("right_hand_") and arm.model.jnt_range[j, 1] > 0:
            out[name] = np.full(T, arm.model.jnt_range[j, 1])
    return out


def test_curled_fingers_come_nearer_a_board_above_the_palm(carry):
    arm = carry.arm
    targets = carry.world_to_robot @ wrist_poses(carry.traj)
    # a board 6 cm above the highest hand base, over the palm-up hand: curling fingers rise to it
    board = Table(top_z=float(targets[:, 2, 3].max() + 0.10), front_x=0.15)
    before = arm.qpos0.copy()
    open_hand = solve_trajectory(arm, targets, FPS, table=board)
    curled = _curled(arm, carry.traj.n_frames)
    closed = solve_trajectory(arm, targets, FPS, table=board, fixed=curled)
    np.testing.assert_array_equal(arm.qpos0, before)                  # the call's posture only
    assert closed.min_distance.min() < open_hand.min_distance.min() - 0.002
    np.testing.assert_allclose(closed.q, open_hand.q, atol=0.05)      # the same reach, nearer fingers
    again = solve_trajectory(arm, targets, FPS, table=board)
    np.testing.assert_array_equal(again.min_distance, open_hand.min_distance)


def test_bad_finger_input_is_one_line(carry):
    arm = carry.arm
    targets = carry.world_to_robot @ wrist_poses(carry.traj)[:3]
    with pytest.raises(ArmInputError, match="expected 3 finite values") as err:
        solve_trajectory(arm, targets, FPS, fixed={"right_hand_index_proximal_joint": np.zeros(5)})
    assert "\n" not in str(err.value)
    with pytest.raises(ArmInputError, match="not a non-arm joint"):
        solve_trajectory(arm, targets, FPS, fixed={"right_elbow_joint": np.zeros(3)})
    with pytest.raises(ArmInputError, match="not a non-arm joint"):
        solve_trajectory(arm, targets, FPS, fixed={"no_such_joint": np.zeros(3)})
