"""The G1 arm carrying the Inspire in MuJoCo (issue 25, sim/arm_scene.py): the scene puts the
robot, object, table and floor where the placement says; a palm carry executed by the arm's
joints lifts the cube as the floating-wrist replay does (by the object's path and by
tasks/sim.py's `judge`: lifted, relaxed success, carried); the published gains without the
feed-forward terms track worse (so the tracking numbers can fail)."""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest
from arm_scenes import placed_palm_carry
from sim_scenes import FPS, cube

from c2dex_flow.sim.arm_scene import ArmSimConfig, build_arm_scene, gravity_alignment, run_arm
from c2dex_flow.sim.batch import BatchSim, make_reference
from c2dex_flow.sim.replay import replay
from c2dex_flow.sim.scene import SceneConfig, build_scene

NO_TABLE = SceneConfig(table=False)    # sim_scenes' palm carry: the cube rides on the palm


@pytest.fixture(scope="module")
def carry():
    return placed_palm_carry()


@pytest.fixture(scope="module")
def floating(carry):
    model, index = build_scene(carry.hand, cube(), carry.obj[0], carry.gravity, NO_TABLE)
    ref = make_reference(carry.traj, index, carry.obj)
    return replay(BatchSim(model, index, FPS, n=1, cfg=NO_TABLE), ref), index, ref


def _rise(ex, g) -> np.ndarray:
    return (ex.obj_transl - ex.obj_transl[0]) @ (-g / np.linalg.norm(g))


def _arm_run(carry, index, ref, arm_cfg=None, table=None, cfg=NO_TABLE):
    scene = build_arm_scene(carry.arm, carry.hand, cube(), carry.obj[0], carry.gravity, carry.world_to_robot,
                            table, index.ctrl_joints, cfg, arm_cfg)
    return scene, *run_arm(scene, carry.arm, carry.result.q, carry.traj.q_full, carry.traj.full_joint_names,
                           ref.ctrl, carry.obj, FPS)


def test_the_scene_puts_robot_object_and_table_where_the_placement_says(carry, floating):
    assert carry.result.executable
    _, index, _ = floating
    cfg = SceneConfig()   # with the table
    scene = build_arm_scene(carry.arm, carry.hand, cube(), carry.obj[0], carry.gravity, carry.world_to_robot,
                            carry.placement.table, index.ctrl_joints, cfg)
    m = scene.model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    robot_to_world = np.linalg.inv(carry.world_to_robot)
    pelvis = m.body("g1/pelvis").id
    np.testing.assert_allclose(d.xpos[pelvis], robot_to_world[:3, 3], atol=1e-9)
    np.testing.assert_allclose(d.xmat[pelvis].reshape(3, 3), robot_to_world[:3, :3], atol=1e-9)
    # the robot's −z is the sequence's gravity, and the scene's gravity is the sequence's
    np.testing.assert_allclose(robot_to_world[:3, :3] @ [0, 0, -1.0], carry.gravity, atol=1e-12)
    np.testing.assert_allclose(m.opt.gravity, 9.81 * carry.gravity, atol=1e-9)
    # the object at its true initial pose: in the robot frame where the placement put it
    obj = m.body("object").id
    np.testing.assert_allclose(d.xpos[obj], carry.obj[0, :3, 3], atol=1e-9)
    np.testing.assert_allclose((carry.world_to_robot @ carry.obj[0])[:3, 3], carry.placement.object_position,
                               atol=1e-9)
    # the table box: top at the cube's lowest point, its near edge where the placement says
    g = m.geom("table").id
    top_world = d.geom_xpos[g] + d.geom_xmat[g].reshape(3, 3) @ [0, 0, m.geom_size[g, 2]]
    top = carry.world_to_robot[:3, :3] @ top_world + carry.world_to_robot[:3, 3]
    assert top[2] == pytest.approx(scene.table_top, abs=1e-9)
    assert scene.table_top == pytest.approx(carry.placement.object_position[2] - 0.015, abs=1e-9)  # cube half
    near = d.geom_xpos[g] - d.geom_xmat[g].reshape(3, 3) @ [m.geom_size[g, 0], 0, 0]
    edge = carry.world_to_robot @ np.append(near, 1.0)
    assert edge[0] == pytest.approx(carry.placement.table.front_x, abs=1e-9)
    # the floor at the robot's feet
    floor = carry.world_to_robot @ np.append(d.geom_xpos[m.geom("floor").id], 1.0)
    assert floor[2] == pytest.approx(-carry.arm.base_height, abs=1e-9)
    # the hand on the wrist is the replay's hand: its servos in the replay's order, its gains
    names = [m.actuator(a).name for a in scene.hand_act]
    assert names == [f"g1/right_hand_act_{j}" for j in index.ctrl_joints]
    assert m.actuator_gainprm[scene.hand_act, 0] == pytest.approx(cfg.kp)
    # the arm's servos carry the sourced gains
    gains = {j: (p, dd) for j, p, dd in zip(scene.joints, scene.kp, scene.kd, strict=True)}
    assert gains["right_elbow_joint"] == (80.0, 3.0) and gains["right_wrist_pitch_joint"] == (40.0, 1.5)


def test_the_arm_lifts_the_palm_cube_like_the_floating_wrist(carry, floating):
    ex_float, index, ref = floating
    _, ex_arm, rec = _arm_run(carry, index, ref)
    assert ex_float.status == ex_arm.status == "complete"
    rise_float, rise_arm = _rise(ex_float, carry.gravity), _rise(ex_arm, carry.gravity)
    assert rise_float[-1] > 0.09 and rise_arm[-1] > 0.09          # both carry it 10 cm up
    assert abs(rise_arm[-1] - rise_float[-1]) < 0.005
    np.testing.assert_allclose(ex_arm.obj_transl, ex_float.obj_transl, atol=0.01)
    assert (ex_arm.n_contacts[10:] > 0).all()                     # held throughout
    assert (rec.robot_contacts == 0).all()                        # by the hand alone, no arm on it
    # the hand base follows its target to a few millimetres (measured: 3.7 mm worst)
    assert np.nanmax(rec.base_pos_err) < 0.006 and np.nanmax(rec.base_rot_err_deg) < 2.0
    # the hand's joints are driven as the floating replay drives them
    np.testing.assert_allclose(ex_arm.q, ex_float.q, atol=0.02)


def _truth(carry):
    """The carried cube as the truth tasks/sim.py's `judge` scores against (held from frame 10)."""
    from c2dex_flow.io.hoi import CameraTrack, HandTrajectory, HOITrack, ObjectTrajectory

    T = carry.traj.n_frames
    hand = HandTrajectory("right", np.zeros((T, 15, 3)), np.tile(np.eye(3), (T, 1, 1)), np.zeros((T, 3)),
                          np.zeros(10), np.ones(T, bool))
    obj = ObjectTrajectory("cube", cube()[0], carry.obj, np.ones(T, bool))
    camera = CameraTrack(np.eye(3), np.tile(np.eye(4), (T, 1, 1)), 64, 48)
    track = HOITrack(FPS, carry.gravity, hand, obj, camera)
    return track, np.arange(T) >= 10


def test_judged_like_replay_both_lift(carry, floating):
    """tasks/sim.py's `judge` (what `replay` and `arm_replay` write as `metrics`): the same
    verdicts for the arm and the floating wrist."""
    from conftest import ROOT

    from c2dex_flow.flow import plugins

    judge = plugins.load_function("c2dex_tasks", ROOT / "tasks", ROOT / "tasks" / "sim.py", "judge")
    ex_float, index, ref = floating
    _, ex_arm, _ = _arm_run(carry, index, ref)
    truth = _truth(carry)
    verdicts = [judge(ex.obj_rot, ex.obj_transl, truth, ex.valid, ex.force, ex.n_contacts)
                for ex in (ex_float, ex_arm)]
    for v in verdicts:
        assert v["lifted"] == 1.0 and v["success_relaxed"] == 1.0 and v["carried_pct"] > 90.0
    assert abs(verdicts[0]["ate_pos_m"] - verdicts[1]["ate_pos_m"]) < 0.005


def test_without_feed_forward_the_published_gains_lag(carry, floating):
    """xr_teleoperate's command (q̇_des = 0, no inertia term) with its own gains: the hand base
    trails its target by several times more than with the feed-forward terms."""
    _, index, ref = floating
    _, _, full = _arm_run(carry, index, ref)
    plain = replace(ArmSimConfig(), velocity_feedforward=False, inertia_feedforward=False)
    _, _, lag = _arm_run(carry, index, ref, plain)
    assert np.nanmax(lag.base_pos_err) > 2 * np.nanmax(full.base_pos_err)


def test_gravity_alignment_and_bad_gains():
    for g in ([0, 0, -1.0], [0, 0, 1.0], [-1.0, 0, 0], [0.3, -0.5, 0.8]):
        A = gravity_alignment(np.array(g))
        np.testing.assert_allclose(A[:3, :3] @ (np.array(g) / np.linalg.norm(g)), [0, 0, -1.0], atol=1e-12)
        np.testing.assert_allclose(A[:3, :3] @ A[:3, :3].T, np.eye(3), atol=1e-12)
    with pytest.raises(ValueError, match="not a finite non-zero"):
        gravity_alignment(np.zeros(3))
    with pytest.raises(ValueError, match="arm.sim.kp_arm"):
        ArmSimConfig(kp_arm=0.0)
