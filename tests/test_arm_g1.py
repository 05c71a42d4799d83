"""The G1 arm description: FK against MuJoCo, the source numbers, the hand mount, the scene spec."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from c2dex_flow.robot.arm import ArmInputError, G1Config, load_g1_arm
from c2dex_flow.robot.builtin import asset_path
from c2dex_flow.robot.transforms import invert, xyz_rpy


@pytest.fixture(scope="module")
def arms():
    return {(side, waist): load_g1_arm(side, waist=waist)
            for side in ("right", "left") for waist in ("locked", "free")}


def _mujoco_pose(arm, q, body: str) -> np.ndarray:
    arm.data.qpos[:] = arm.qpos(q)
    mujoco.mj_kinematics(arm.model, arm.data)
    b = arm.model.body(body).id
    out = np.eye(4)
    out[:3, :3] = arm.data.xmat[b].reshape(3, 3)
    out[:3, 3] = arm.data.xpos[b]
    return out


@pytest.mark.parametrize("side", ["right", "left"])
@pytest.mark.parametrize("waist", ["locked", "free"])
def test_fk_matches_mujoco_on_random_configurations(arms, side, waist):
    arm = arms[side, waist]
    rng = np.random.default_rng(3)
    qs = rng.uniform(arm.lower, arm.upper, size=(50, arm.n))
    ours = arm.fk(qs)
    for q, tf in zip(qs, ours, strict=True):
        ref = _mujoco_pose(arm, q, f"{side}_hand_base")
        assert np.abs(tf - ref).max() < 1e-9


def test_jacobian_matches_mujoco(arms):
    arm = arms["right", "free"]
    rng = np.random.default_rng(4)
    jacp, jacr = np.zeros((3, arm.model.nv)), np.zeros((3, arm.model.nv))
    dofs = [arm.model.jnt_dofadr[arm.model.joint(n).id] for n in arm.joint_names]
    for q in rng.uniform(arm.lower, arm.upper, size=(10, arm.n)):
        arm.data.qpos[:] = arm.qpos(q)
        mujoco.mj_kinematics(arm.model, arm.data)
        mujoco.mj_comPos(arm.model, arm.data)
        mujoco.mj_jacBody(arm.model, arm.data, jacp, jacr, arm.model.body("right_hand_base").id)
        ours = arm.chain.jacobian(arm.poses(q[None]))[0]
        assert np.abs(ours[:3] - jacp[:, dofs]).max() < 1e-9
        assert np.abs(ours[3:] - jacr[:, dofs]).max() < 1e-9


def test_limits_and_frames_are_the_source_numbers(arms):
    right, left = arms["right", "locked"], arms["left", "locked"]
    # unitree_mujoco g1_29dof.xml ranges
    assert right.joint_names[1] == "right_shoulder_roll_joint"
    assert np.allclose([right.lower[1], right.upper[1]], [-2.2515, 1.5882])
    assert np.allclose([left.lower[1], left.upper[1]], [-1.5882, 2.2515])
    assert np.allclose([right.lower[3], right.upper[3]], [-1.0472, 2.0944])
    assert np.allclose([right.lower[6], right.upper[6]], [-1.61443, 1.61443])
    # unitree_ros g1_29dof.urdf velocity limits
    assert right.velocity.tolist() == [37, 37, 37, 37, 37, 22, 22]
    free = arms["right", "free"]
    assert free.joint_names[7:] == ["waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint"]
    assert free.velocity[7:].tolist() == [32, 30, 30]
    assert np.allclose(free.upper[7:], [2.618, 0.52, 0.52])
    # shoulder pitch frame at zero: waist roll (−0.0039635, 0, 0.035) + torso (0, 0, 0.019)
    # + shoulder (0.0039563, −0.10021, 0.23778), in the pelvis frame
    sp = _mujoco_pose(right, np.zeros(7), "right_shoulder_pitch_link")
    assert np.allclose(sp[:3, 3], [0.0039563 - 0.0039635, -0.10021, 0.035 + 0.019 + 0.23778], atol=1e-9)
    assert right.base_height == pytest.approx(0.793)
    assert load_g1_arm("right", config=G1Config(waist="free")).n == 10
    half = G1Config(velocity_scale=0.5)
    assert load_g1_arm("right", config=half).velocity.tolist() == [18.5] * 5 + [11, 11]


@pytest.mark.parametrize("side,rpy,palm_y", [("right", (math.pi, 0, -math.pi / 2), 1.0),
                                             ("left", (0, 0, math.pi / 2), -1.0)])
def test_hand_mount_is_unitree_dfq(arms, side, rpy, palm_y):
    """unitree_ros DFQ_{side}_hand.urdf: wrist yaw link → hand_base_link at xyz (0.0415, 0, 0)."""
    arm = arms[side, "locked"]
    q = np.random.default_rng(5).uniform(arm.lower, arm.upper)
    wrist = _mujoco_pose(arm, q, f"{side}_wrist_yaw_link")
    hbl = _mujoco_pose(arm, q, f"{side}_hand_hand_base_link")
    assert np.abs(invert(wrist) @ hbl - xyz_rpy((0.0415, 0, 0), rpy)).max() < 1e-9
    # our hand_base_link is Unitree's CAD frame on both sides: their thumb and index origins
    # (DFQ_{side}_hand.urdf: z −0.02045 / −0.032268 on the right, + on the left)
    sign = 1.0 if side == "left" else -1.0
    for link, origin in (("thumb_proximal_base", (-0.01696, -0.0691, 0.02045 * sign)),
                         ("index_proximal", (0.00028533, -0.13653, 0.032268 * sign))):
        child = _mujoco_pose(arm, q, f"{side}_hand_{link}")
        assert np.allclose((invert(hbl) @ child)[:3, 3], origin, atol=1e-7)
    base_in_wrist = invert(wrist) @ arm.fk(q)
    assert np.allclose(base_in_wrist[:3, 2], [1, 0, 0], atol=1e-9)  # fingers along wrist +x
    assert np.allclose(base_in_wrist[:3, 0], [0, palm_y, 0], atol=1e-9)  # out of the palm: inwards


@pytest.mark.parametrize("side", ["right", "left"])
def test_rest_and_idle_postures_are_collision_free(arms, side):
    arm = arms[side, "locked"]
    contacts = [c for c in arm.contacts(arm.rest) if arm.relevant(c)]
    assert all(c.dist > 0 for c in contacts)
    # a configuration folded into the torso is caught
    inward = arm.rest.copy()
    inward[1] = arm.upper[1] if side == "right" else arm.lower[1]  # shoulder roll fully inwards
    inward[3] = arm.lower[3]
    assert any(c.dist < 0 for c in arm.contacts(inward) if arm.relevant(c))


def test_scene_spec_and_asset_size(arms):
    arm = arms["right", "locked"]
    folder = Path(asset_path("g1"))
    total = sum(p.stat().st_size for p in folder.iterdir())
    assert total < 2_000_000
    assert "BSD 3-Clause" in (folder / "LICENSE").read_text()
    model = arm.spec().compile()
    assert "table" not in [model.geom(i).name for i in range(model.ngeom)]
    assert model.geom_margin.max() == 0
    scene = mujoco.MjSpec()
    pose = np.eye(4)
    pose[:3, 3] = (0.0, 0.0, 0.793)
    arm.attach(scene, pose)
    compiled = scene.compile()
    data = mujoco.MjData(compiled)
    mujoco.mj_kinematics(compiled, data)
    assert np.allclose(data.xpos[compiled.body("g1/pelvis").id], [0, 0, 0.793])
    assert compiled.joint("g1/right_elbow_joint").id >= 0


def test_bad_input_names_the_problem(arms):
    with pytest.raises(ArmInputError, match="side 'middle'") as err:
        load_g1_arm("middle")
    assert "\n" not in str(err.value)
    with pytest.raises(ArmInputError, match="waist 'loose'"):
        load_g1_arm("right", waist="loose")
    with pytest.raises(ArmInputError, match="no hand on that arm"):
        load_g1_arm("left", config=G1Config(hands=("right",)))
    arm = arms["right", "locked"]
    with pytest.raises(ArmInputError, match=r"q: expected shape \(\.\.\., 7\)"):
        arm.fk(np.zeros(6))
    with pytest.raises(ArmInputError, match="q: contains NaN"):
        arm.fk(np.full(7, np.nan))
