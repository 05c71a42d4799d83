"""The MuJoCo Warp stepper (`BatchSim(stepper="warp")`, sim/warp_stepper.py) on Warp's CPU
device against the CPU `rollout` stepper, on the same scene: a palm carry (the cube riding on
the Inspire's palm, contact all the way) and copies reset to different frames. Warp computes in
float32, so the comparison is by value with stated tolerances. Skipped where `mujoco-warp` is
not installed (it is an optional dependency; `make setup` installs it). The first run compiles
Warp's kernels (about a minute on two cores) into its kernel cache."""

from __future__ import annotations

import numpy as np
import pytest
from sim_scenes import FPS, cube, palm_carry

from c2dex_flow.robot import load_robot_hand
from c2dex_flow.sim.batch import BatchSim, make_reference
from c2dex_flow.sim.replay import replay
from c2dex_flow.sim.scene import SceneConfig, build_scene

pytest.importorskip("mujoco_warp")

T = 24                       # frames: 24 × 17 substeps = 408 physics steps
POS_TOL = 1e-4               # m: object and wrist positions after ~400 float32 steps (measured 2e-6)
JOINT_TOL = 1e-3             # rad (measured 2e-7)


@pytest.fixture(scope="module")
def scene():
    hand = load_robot_hand("inspire")
    traj, obj, g = palm_carry(hand, T=T, height=0.04)
    model, index = build_scene(hand, cube(), obj[0], g, SceneConfig(table=False))
    return model, index, make_reference(traj, index, obj, start=obj[0])


def test_warp_replay_equals_the_cpu_replay(scene):
    model, index, ref = scene
    cpu = replay(BatchSim(model, index, FPS, n=1), ref)
    gpu = replay(BatchSim(model, index, FPS, n=1, stepper="warp"), ref)
    assert cpu.valid and gpu.valid
    rise = cpu.obj_transl[-1, 0] - cpu.obj_transl[0, 0]
    assert rise > 0.03                                   # the cube was carried up: contact acted
    assert np.abs(gpu.obj_transl - cpu.obj_transl).max() < POS_TOL
    assert np.abs(gpu.wrist_transl - cpu.wrist_transl).max() < POS_TOL
    assert np.abs(gpu.q - cpu.q).max() < JOINT_TOL
    # the contact read-out (host forward pass of the Warp state) sees the same load
    held = cpu.force > 0
    assert held.sum() > T // 2
    assert np.allclose(gpu.force[held], cpu.force[held], rtol=0.03, atol=0.01)


def test_warp_steps_many_copies_from_their_own_states(scene):
    model, index, ref = scene
    frames = [0, 6, 12]
    sims = [BatchSim(model, index, FPS, n=3, stepper=s) for s in ("rollout", "warp")]
    poses = []
    for sim in sims:
        sim.reset(range(3), ref, frames)
        for j in range(8):
            k = np.minimum(np.array(frames) + j + 1, T - 1)
            sim.step(ref.ctrl[k], ref.wrist_rot[k], ref.wrist_transl[k])
        poses.append(sim.object_pose()[1].copy())
        sim.close()
    assert not sims[1].diverged.any()
    assert np.abs(poses[1] - poses[0]).max() < POS_TOL
    # the copies really are in different places (not one world copied three times)
    assert np.ptp(poses[0][:, 0]) > 0.005


def test_warp_reads_out_the_last_substep_as_the_cpu_does(scene):
    """Warp's contact read-out and fingertip sites are those of the frame's last substep, as the
    CPU stepper's: equal to float32 tolerance, and far closer to them than the frame end's own
    sites are (the hand is lifting)."""
    import mujoco

    model, index, ref = scene
    sims = {s: BatchSim(model, index, FPS, n=1, stepper=s) for s in ("rollout", "warp")}
    k = 14
    for sim in sims.values():
        sim.reset([0], ref, [k])
        sim.step(ref.ctrl[k + 1][None], ref.wrist_rot[k + 1][None], ref.wrist_transl[k + 1][None])
    cpu, gpu = sims["rollout"], sims["warp"]
    has = np.asarray(index.tip_sites) >= 0
    d = mujoco.MjData(model)
    mujoco.mj_setState(model, d, cpu.state[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    mujoco.mj_kinematics(model, d)
    end = d.site_xpos[np.asarray(index.tip_sites)[has]]
    moved = np.abs(end - cpu.tips()[0, has]).max()
    assert moved > 5e-5
    assert np.abs(gpu.tips()[0, has] - cpu.tips()[0, has]).max() < 0.2 * moved
    assert cpu.force[0] > 0 and np.isclose(gpu.force[0], cpu.force[0], rtol=0.03, atol=0.01)
    for sim in sims.values():
        sim.close()


def test_unknown_stepper_is_named():
    hand = load_robot_hand("inspire")
    traj, obj, g = palm_carry(hand, T=4)
    model, index = build_scene(hand, cube(), obj[0], g, SceneConfig(table=False))
    with pytest.raises(ValueError, match="rollout, threads, warp, got 'cuda'"):
        BatchSim(model, index, FPS, stepper="cuda")
