"""Execution in physics (issue 10): scenes, open-loop replay, the residual VecEnv under
rsl-rl's PPO runner, the end-to-end metrics, determinism, divergence as a failure."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch
from sim_scenes import FPS, cube, palm_carry

from c2dex_flow.metrics.execution import execution_metrics, manipulation_metrics, static_trajectory
from c2dex_flow.robot import load_robot_hand
from c2dex_flow.sim.batch import BatchSim, make_reference
from c2dex_flow.sim.ppo import PPOConfig, rollout, train_residual
from c2dex_flow.sim.replay import replay
from c2dex_flow.sim.rl_env import EnvConfig, ResidualEnv
from c2dex_flow.sim.scene import SceneConfig, build_scene


@pytest.fixture(scope="module")
def hand():
    return load_robot_hand("inspire")


def _sim(hand, obj, g, n=1, threads=1, table=False):
    model, index = build_scene(hand, cube(), obj[0], g, SceneConfig(table=table))
    return BatchSim(model, index, FPS, n=n, threads=threads), index


def _metrics(ex, obj):
    return execution_metrics(ex.obj_rot, ex.obj_transl, obj[:, :3, :3], obj[:, :3, 3], ex.valid)


def _manipulation(ex, obj, g):
    held = np.arange(len(obj)) >= 10   # palm_carry's lift starts at frame 10
    return manipulation_metrics(ex.obj_rot, ex.obj_transl, obj[:, :3, :3], obj[:, :3, 3], g, held, ex.force,
                                ex.n_contacts)


def test_scene_has_the_parts(hand):
    traj, obj, g = palm_carry(hand)
    model, index = build_scene(hand, cube(), obj[0], g, SceneConfig(density=500.0, table=False))
    assert model.nmocap == 1 and model.nu == len(hand.joint_names)
    assert index.mass == pytest.approx(500.0 * 0.03 ** 3, rel=1e-6)
    assert np.allclose(model.opt.gravity, [-9.81, 0, 0])
    assert model.neq >= 1 + sum(j.mimic is not None for j in hand.description.movable_joints)
    with_table, _ = build_scene(hand, cube(), obj[0], g, SceneConfig(table=True))
    assert with_table.ngeom == model.ngeom + 1


def test_replay_carries_the_object_along(hand):
    traj, obj, g = palm_carry(hand, height=0.10)
    sim, index = _sim(hand, obj, g)
    ex = replay(sim, make_reference(traj, index, obj))
    assert ex.status == "complete" and (ex.n_contacts[1:] > 0).mean() > 0.9
    rise = ex.obj_transl[-1, 0] - ex.obj_transl[0, 0]
    assert rise == pytest.approx(0.10, abs=0.01)
    m = _metrics(ex, obj)
    assert m.ate_pos_m < 0.02 and m.success_relaxed
    manip = _manipulation(ex, obj, g)
    assert manip.lifted == 1.0 and manip.carried_pct > 99.0
    assert manip.peak_rise_m == pytest.approx(0.10, abs=0.01)
    assert manip.true_peak_rise_m == pytest.approx(0.10)
    assert manip.contact_frames >= 0.9 * len(obj) and manip.peak_force_n > 0.5 * 9.81 * 500.0 * 0.03 ** 3
    assert manip.pre_grasp_shift_cm < 1.0   # the cube settles on the palm by millimetres


def test_a_hand_that_never_closes_leaves_it_on_the_table(hand):
    traj, obj, g = palm_carry(hand, height=0.30, above=0.09)   # the cube below the back of the hand
    sim, index = _sim(hand, obj, g, table=True)
    ex = replay(sim, make_reference(traj, index, obj))
    assert ex.status == "complete" and ex.n_contacts.sum() == 0
    assert np.linalg.norm(ex.obj_transl[-1] - ex.obj_transl[0]) < 0.003
    m = _metrics(ex, obj)
    assert m.valid and m.ate_pos_m > 0.10 and not m.success_relaxed and not m.success_strict
    manip = _manipulation(ex, obj, g)
    assert manip.contact_frames == 0 and manip.peak_force_n == 0.0
    # it scores what doing nothing does: the static row (carried only while the truth is < 3 cm up)
    R, t = obj[:, :3, :3], obj[:, :3, 3]
    static = execution_metrics(*static_trajectory(R, t), R, t)
    static_manip = manipulation_metrics(*static_trajectory(R, t), R, t, g, np.arange(len(obj)) >= 10)
    assert m.ate_pos_m == pytest.approx(static.ate_pos_m, abs=0.003)
    assert manip.lifted == 0.0 and manip.carried_pct == pytest.approx(static_manip.carried_pct, abs=2.0)
    assert static_manip.carried_pct < 20.0


def test_metrics_on_hand_made_trajectories():
    T = 10
    rot = np.tile(np.eye(3), (T, 1, 1))
    t = np.zeros((T, 3))
    shifted = t + [0.05, 0, 0]
    m = execution_metrics(rot, shifted, rot, t)
    assert m.ate_pos_m == pytest.approx(0.05) and m.ate_rot_rad == pytest.approx(0.0)
    assert m.success_relaxed and m.success_strict
    a = 0.7
    tilted = np.tile(np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]]), (T, 1, 1))
    m = execution_metrics(tilted, t, rot, t)
    assert m.ate_rot_rad == pytest.approx(a) and m.success_relaxed and not m.success_strict
    half = t.copy()
    half[5:] = [0.3, 0, 0]                      # 5 of 10 frames 0.3 m off: mean 0.15 m
    m = execution_metrics(rot, half, rot, t)
    assert m.ate_pos_m == pytest.approx(0.15) and not m.success_relaxed
    nan = shifted.copy()
    nan[3] = np.nan
    m = execution_metrics(rot, nan, rot, t)
    assert not m.valid and not m.success_relaxed and np.isnan(m.ate_pos_m)
    assert not execution_metrics(rot, t, rot, t, complete=False).success_relaxed
    with pytest.raises(ValueError, match="shapes"):
        execution_metrics(rot[:5], t[:5], rot, t)


def test_a_diverging_simulation_is_a_failure_not_a_crash(hand):
    traj, obj, g = palm_carry(hand)
    traj.wrist_transl[30:] += 1e4                 # the wrist target jumps 10 km
    sim, index = _sim(hand, obj, g)
    ex = replay(sim, make_reference(traj, index, obj))
    assert ex.status == "unstable" and not ex.valid and np.isnan(ex.obj_transl[-1]).all()
    m = _metrics(ex, obj)
    assert not m.valid and not m.success_relaxed and not m.success_strict
    # the env: a diverged copy ends its episode with reward 0 and is reset, nothing raises
    sim4, _ = _sim(hand, obj, g, n=4, threads=2)
    env = ResidualEnv(sim4, make_reference(traj, index, obj),
                      EnvConfig(num_envs=4, threads=2, rsi_fraction=0.01))

    dones = []
    for _ in range(35):
        obs, rew, done, extras = env.step(torch.zeros(4, env.num_actions))
        assert torch.isfinite(obs["policy"]).all() and torch.isfinite(rew).all()
        dones.append(done)
    assert torch.stack(dones).any()


def _train(hand, seed):
    traj, obj, g = palm_carry(hand, T=40)
    sim, index = _sim(hand, obj, g, n=4, threads=2)
    ref = make_reference(traj, index, obj)
    cfg = EnvConfig(num_envs=4, threads=2)
    res = train_residual(sim, ref, cfg, PPOConfig(iterations=3, steps_per_env=8, mini_batches=2, seed=seed))
    sim.close()
    one, _ = _sim(hand, obj, g)
    return res, rollout(one, ref, res.policy, cfg), obj


def test_vecenv_runs_real_ppo_iterations_and_a_fixed_seed_repeats(hand):
    res, ex, obj = _train(hand, seed=3)
    assert len(res.curve) == 3 and np.isfinite(res.curve).all() and res.env_steps == 3 * 8 * 4
    assert ex.status == "complete" and _metrics(ex, obj).valid
    res2, ex2, _ = _train(hand, seed=3)
    assert res2.curve == res.curve
    assert np.array_equal(ex2.obj_transl, ex.obj_transl) and np.array_equal(ex2.q, ex.q)


@pytest.mark.parametrize("slots", [None, 1])
def test_sensor_readout_is_the_mj_step_readout(hand, monkeypatch, slots):
    """Contact forces and sites from the rollout's sensor output (scene read-out sensors) equal
    those `mj_step` leaves in each copy's `MjData` (a model without the sensors: every frame is
    re-stepped) bit for bit, and so do the trajectories, observations and rewards; with too few
    sensor slots (slots=1) the copies that overflow are re-stepped, again bit for bit."""
    if slots is not None:
        monkeypatch.setattr("c2dex_flow.sim.scene.CONTACT_SLOTS", slots)
        monkeypatch.setattr("c2dex_flow.sim.scene.TIP_SLOTS", slots)
    traj, obj, g = palm_carry(hand, T=30)
    runs = {}
    for sensors in (True, False):
        model, index = build_scene(hand, cube(), obj[0], g, SceneConfig(table=False), sensors=sensors)
        assert (model.nsensordata > 0) == sensors
        ref = make_reference(traj, index, obj)
        ex = replay(BatchSim(model, index, FPS), ref)
        sim = BatchSim(model, index, FPS, n=4, threads=2)
        env = ResidualEnv(sim, ref, EnvConfig(num_envs=4, threads=2))
        gen = torch.Generator().manual_seed(0)
        steps = [env.step(0.5 * torch.randn(4, env.num_actions, generator=gen)) for _ in range(12)]
        sim.close()
        runs[sensors] = ex, steps
    (ex, steps), (ex0, steps0) = runs[True], runs[False]
    assert (ex.n_contacts[1:] > 0).mean() > 0.8   # the readout has contacts to compare
    for name in ("obj_transl", "obj_rot", "q", "force", "n_contacts", "tip_force"):
        assert np.array_equal(getattr(ex, name), getattr(ex0, name)), name
    for (obs, rew, done, _), (obs0, rew0, done0, _) in zip(steps, steps0, strict=True):
        assert torch.equal(obs["policy"], obs0["policy"])
        assert torch.equal(rew, rew0) and torch.equal(done, done0)


def test_rollout_and_threads_steppers_read_out_the_last_substep_alike(hand):
    """Both CPU steppers report what the frame's last `mj_step` leaves in `MjData`: from a
    reset (both solvers start cold) the rollout stepper's sensor read-out of a frame equals the
    `threads` stepper's `MjData` read-out, and its state the `mj_step` state, bit for bit; the
    read-out is that substep's and not the frame end's (the hand is moving)."""
    traj, obj, g = palm_carry(hand, T=30)
    model, index = build_scene(hand, cube(), obj[0], g, SceneConfig(table=False))
    ref = make_reference(traj, index, obj)
    sims = {s: BatchSim(model, index, FPS, stepper=s) for s in ("rollout", "threads")}
    for k in (5, 14, 20):
        for sim in sims.values():
            sim.reset([0], ref, [k])
            sim.step(ref.ctrl[k + 1][None], ref.wrist_rot[k + 1][None], ref.wrist_transl[k + 1][None])
        a, b = sims["rollout"], sims["threads"]
        assert a.n_contacts[0] > 0
        assert np.array_equal(a.state, b.state)
        for name in ("force", "n_contacts", "tip_force", "_tips"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), (k, name)
    assert sims["rollout"].physics_s > 0          # the bench's count of time inside mujoco.rollout
    assert sims["rollout"].restepped == 0         # the sensors answered every frame
    d = sims["threads"].datas[0]
    mujoco.mj_forward(model, d)                  # the frame end's own sites differ
    tip = index.tip_sites[1]
    assert np.linalg.norm(d.site_xpos[tip] - sims["rollout"]._tips[0, 1]) > 1e-5
    for sim in sims.values():
        sim.close()


def test_step_takes_wrist_quaternions_as_rotations(hand):
    """`BatchSim.step` given the wrist targets as wxyz quaternions (the env's `targets`) runs
    the same frame, bit for bit, as given the rotation matrices they come from."""
    from c2dex_flow.sim.batch import quats_of

    traj, obj, g = palm_carry(hand, T=30)
    model, index = build_scene(hand, cube(), obj[0], g, SceneConfig(table=False))
    ref = make_reference(traj, index, obj)
    out = []
    for as_quat in (False, True):
        sim = BatchSim(model, index, FPS, n=2)
        sim.reset([0, 1], ref, [8, 16])
        for j in range(1, 6):
            k = np.array([8 + j, 16 + j])
            rot = quats_of(ref.wrist_rot[k]) if as_quat else ref.wrist_rot[k]
            sim.step(ref.ctrl[k], rot, ref.wrist_transl[k])
        out.append((sim.state.copy(), sim.tip_force.copy()))
        sim.close()
    assert np.array_equal(out[0][0], out[1][0]) and np.array_equal(out[0][1], out[1][1])


@pytest.mark.parametrize("stepper", ["rollout", "threads"])
def test_tip_force_is_read_from_the_link_that_carries_the_tip(hand, stepper):
    """The Inspire's tip sites sit on fixed frames without geometry; the index tip's force is
    that of the link carrying it (a cube resting on the index tip: about its weight there, 0 on
    the other tips), by the sensor read-out and by mj_forward alike."""
    traj, obj, g = palm_carry(hand, T=30)   # the wrist rests until frame 10
    model, index = build_scene(hand, cube(), obj[0], g, SceneConfig(table=False), sensors=True)
    assert [model.body(b).name for b in index.tip_bodies] == [
        "thumb_distal", "index_intermediate", "middle_intermediate", "ring_intermediate",
        "pinky_intermediate"]
    q = torch.as_tensor(traj.q_full[:1, [traj.full_joint_names.index(n) for n in hand.joint_names]])
    spheres = hand.collision_spheres(q)
    link = hand.link_names.index("index_intermediate")
    on = np.flatnonzero(hand._sph_link.numpy() == link)
    s = on[np.argmax(spheres.centres[0, on, 2].numpy())]             # the link's outermost sphere
    centre, r = spheres.centres[0, s].numpy(), float(spheres.radii[s])
    box = np.tile(np.eye(4), (30, 1, 1))
    box[:, :3, 3] = centre + [0.0, 0.0, r + 0.015 - 0.002]           # 2 mm into the sphere
    model, index = build_scene(hand, cube(), box[0], np.array([0.0, 0.0, -1.0]), SceneConfig(table=False))
    sim = BatchSim(model, index, FPS, stepper=stepper)
    ref = make_reference(traj, index, box)
    sim.reset([0], ref, [0])
    sim.step(ref.ctrl[1][None], ref.wrist_rot[1][None], ref.wrist_transl[1][None])
    assert sim.tip_force[0, 1] > 0.5 * index.mass * 9.81 and sim.force[0] >= sim.tip_force[0, 1] - 1e-9
    assert (sim.tip_force[0, [0, 2, 3, 4]] == 0).all()


def test_rollout_stepper_carries_the_solver_warm_start(hand):
    """The per-frame rollouts start each frame's constraint solver where mj_step would (the
    last substep's acceleration), not cold: the warm start follows the `threads` stepper's own
    `qacc_warmstart` (to the implicit integrator's damping term, a few %), and a snapshot puts
    it back. (On the v3 dev bench sequence, cold starts moved the object by up to 1.4 mm from
    mj_step's within 80 frames, warm ones by 0.015 mm: docs/sim.md.)"""
    traj, obj, g = palm_carry(hand, T=30)
    model, index = build_scene(hand, cube(), obj[0], g, SceneConfig(table=False))
    ref = make_reference(traj, index, obj)
    sims = {s: BatchSim(model, index, FPS, stepper=s) for s in ("rollout", "threads")}
    for sim in sims.values():
        sim.reset([0], ref, [0])
        assert not sim.warmstart.any()
    for k in range(1, 13):
        for sim in sims.values():
            sim.step(ref.ctrl[k][None], ref.wrist_rot[k][None], ref.wrist_transl[k][None])
    warm, true = sims["rollout"].warmstart[0], sims["threads"].warmstart[0]
    assert np.linalg.norm(true) > 0.05
    assert np.linalg.norm(warm - true) < 0.1 * np.linalg.norm(true)
    sim = sims["rollout"]
    snap = sim.snapshot(0)
    sim.step(ref.ctrl[13][None], ref.wrist_rot[13][None], ref.wrist_transl[13][None])
    after = sim.state[0].copy()
    sim.restore(snap)
    assert np.array_equal(sim.warmstart[0], warm)
    sim.step(ref.ctrl[13][None], ref.wrist_rot[13][None], ref.wrist_transl[13][None])
    assert np.array_equal(sim.state[0], after)    # the same step again, bit for bit


def test_quat_log_is_scipys_rotation_vector_of_the_relative_rotation():
    """The observation's pose errors, log(q_ref⁻¹ ⊗ q), equal scipy's rotation vector of
    R_refᵀ R, near the identity, in general and near half a turn."""
    from scipy.spatial.transform import Rotation

    from c2dex_flow.sim.batch import quat_conj, quat_log, quat_mul, quats_of

    rng = np.random.default_rng(0)
    ref = Rotation.random(300, random_state=1)
    axes = rng.normal(size=(300, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([rng.uniform(0, 1e-7, 100), rng.uniform(0, np.pi, 100),
                             np.pi - rng.uniform(0, 1e-6, 100)])
    other = Rotation.from_rotvec(axes * angles[:, None]) * ref     # applied in the world frame
    want = Rotation.from_matrix(np.einsum("nji,njk->nik", ref.as_matrix(), other.as_matrix())).as_rotvec()
    got = quat_log(quat_mul(quat_conj(quats_of(ref.as_matrix())), quats_of(other.as_matrix())))
    flip = np.linalg.norm(want, axis=1) > np.pi - 1e-5              # ±π about the same axis: both right
    assert np.allclose(got[~flip], want[~flip], atol=1e-9)
    assert np.allclose(np.abs(got[flip]), np.abs(want[flip]), atol=1e-5)
    assert np.allclose(np.linalg.norm(got, axis=1), angles, atol=1e-8)


def test_observation_pose_errors_follow_the_simulated_poses(hand):
    """The VecEnv's wrist and object rotation errors are the rotation vectors of R_refᵀ R of
    the simulated poses (`BatchSim.wrist_pose`, `object_pose`), for generic reference and
    simulated orientations; a diverged object reads 0."""
    import dataclasses

    from scipy.spatial.transform import Rotation

    from c2dex_flow.sim.batch import quat_conj

    traj, obj, g = palm_carry(hand, T=30)
    sim, index = _sim(hand, obj, g, n=3)
    ref = make_reference(traj, index, obj)
    T = ref.n_frames
    ref = dataclasses.replace(ref, wrist_rot=Rotation.random(T, random_state=2).as_matrix(),
                              obj_rot=Rotation.random(T, random_state=3).as_matrix())
    env = ResidualEnv(sim, ref, EnvConfig(num_envs=3, threads=1))
    env.frame[:] = [4, 11, 20]
    for adr, seed in ((index.base_qpos, 4), (index.object_qpos, 5)):   # generic simulated poses
        quat = Rotation.random(3, random_state=seed).as_quat()[:, [3, 0, 1, 2]]
        sim.state[:, 1 + adr + 3:1 + adr + 7] = quat
    sim._cache.clear()
    obs = env._observe().numpy()
    nu = sim.model.nu
    w_at, o_at = 1 + 2 * nu + 3, 1 + 2 * nu + 3 + 3 + 9
    pairs = ((w_at, sim.wrist_pose(), ref.wrist_rot), (o_at, sim.object_pose(), ref.obj_rot))
    for at, (rot, _), ref_rot in pairs:
        want = Rotation.from_matrix(np.einsum("nji,njk->nik", ref_rot[env.frame], rot)).as_rotvec()
        assert np.allclose(obs[:, at:at + 3], want, atol=1e-6)
    # the reward's object rotation error (and the termination's) is that rotation's angle
    want = Rotation.from_matrix(np.einsum("nji,njk->nik", ref.obj_rot[env.frame], sim.object_pose()[0]))
    assert np.allclose(env._reward()[2], want.magnitude(), atol=1e-9)
    # and the reward's wrist term 0.6 exp(−θ) uses the wrist's: removing it changes r by exactly that
    theta_w = Rotation.from_matrix(np.einsum("nji,njk->nik", ref.wrist_rot[env.frame], sim.wrist_pose()[0]))
    r = env._reward()[0]
    env._wrist_q_inv = env._wrist_q_inv.copy()
    env._wrist_q_inv[env.frame] = quat_conj(sim.wrist_quat())       # the reference = the simulated wrist
    sim._cache.clear()
    assert np.allclose(r - env._reward()[0], 0.6 * (np.exp(-theta_w.magnitude()) - 1.0), atol=1e-9)
    sim.diverged[1] = True
    sim._cache.clear()
    assert np.array_equal(env._observe().numpy()[1, o_at:o_at + 3], np.zeros(3))
    assert env._reward()[2][1] == np.pi and np.isinf(env._reward()[1][1])


def test_action_targets_rotate_the_reference_wrist_in_the_world_frame(hand):
    """`targets`' wrist quaternion is exp(residual) ⊗ q_ref of the next frame (scipy's
    from_rotvec(a · rot_scale) · R_ref), the reference itself for a zero action; `quat_exp`
    is scipy's rotation vector → quaternion, also near 0."""
    from scipy.spatial.transform import Rotation

    from c2dex_flow.sim.batch import quat_exp, quats_of

    rng = np.random.default_rng(0)
    v = rng.normal(size=(200, 3)) * np.concatenate([np.full(100, 1e-9), np.full(100, 1.0)])[:, None]
    want = Rotation.from_rotvec(v).as_quat()[:, [3, 0, 1, 2]]
    assert np.allclose(quat_exp(v), want, atol=1e-15, rtol=1e-12)
    assert np.array_equal(quat_exp(np.zeros((1, 3))), [[1.0, 0.0, 0.0, 0.0]])
    traj, obj, g = palm_carry(hand, T=30)
    sim, index = _sim(hand, obj, g, n=3)
    env = ResidualEnv(sim, make_reference(traj, index, obj), EnvConfig(num_envs=3, threads=1))
    env.reset_to(np.array([3, 12, 20]))
    ref, k1 = env.ref, np.array([4, 13, 21])
    a = rng.uniform(-1, 1, (3, env.num_actions))
    _, quat, transl = env.targets(a)
    R = Rotation.from_rotvec(a[:, 3:6] * env.cfg.rot_scale).as_matrix() @ ref.wrist_rot[k1]
    assert np.allclose(np.abs(np.einsum("ni,ni->n", quat, quats_of(R))), 1.0, atol=1e-12)
    assert np.allclose(transl, ref.wrist_transl[k1] + a[:, :3] * env.cfg.pos_scale)
    assert np.array_equal(env.targets(np.zeros_like(a))[1], quats_of(ref.wrist_rot[k1]))


def test_reset_to_puts_each_copy_at_its_own_frame(hand):
    traj, obj, g = palm_carry(hand, T=30)
    sim, index = _sim(hand, obj, g, n=3)
    env = ResidualEnv(sim, make_reference(traj, index, obj), EnvConfig(num_envs=3, threads=1))
    env.reset_to(np.array([3, 12, 20]))
    assert env.frame.tolist() == [3, 12, 20]
    assert np.allclose(sim.wrist_pose()[1], env.ref.wrist_transl[[3, 12, 20]])
    env.reset_to(5)
    assert env.frame.tolist() == [5, 5, 5]
