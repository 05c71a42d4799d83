"""The residual PPO's curriculum and early stopping (sim/curriculum.py, `train_residual`) on the
palm carry: the assist really changes the training physics (zero gravity, three times the
object's friction, looser thresholds) and decays to none; it lives in a copy of the model, so
every early-stopping check and the evaluated rollout run with the true physics (the tests fail
if they do not); a check that passes ends training and the frames are counted."""

from __future__ import annotations

import numpy as np
import pytest
from sim_scenes import FPS, cube, palm_carry

from c2dex_flow.robot import load_robot_hand
from c2dex_flow.sim.batch import BatchSim, make_reference
from c2dex_flow.sim.curriculum import Assist, CurriculumConfig, training_model
from c2dex_flow.sim.ppo import PPOConfig, rollout, tracks, train_residual
from c2dex_flow.sim.rl_env import EnvConfig, ResidualEnv
from c2dex_flow.sim.scene import SceneConfig, build_scene

ENV = EnvConfig(num_envs=4, threads=2)


def _build():
    hand = load_robot_hand("inspire")
    traj, obj, g = palm_carry(hand, T=30)
    model, index = build_scene(hand, cube(), obj[0], g, SceneConfig(table=False))
    return model, index, make_reference(traj, index, obj)


@pytest.fixture(scope="module")
def scene():
    return _build()


def test_the_assist_changes_the_training_physics_and_decays_to_none(scene):
    model, index, ref = scene
    cur = CurriculumConfig(iterations=4)
    train = training_model(model, cur)
    assert train is not model
    env = ResidualEnv(BatchSim(train, index, FPS, n=4), ref, ENV)
    env.base_cfg = env.cfg
    assist = Assist(train, model, index.object_geoms, cur)
    others = np.setdiff1d(np.arange(model.ngeom), index.object_geoms)
    assert assist.set(0, env) == {"gravity": 0.0, "friction": 3.0, "term": 2.9}
    assert np.array_equal(train.opt.gravity, [0.0, 0.0, 0.0])
    assert np.allclose(train.geom_friction[index.object_geoms], 3 * model.geom_friction[index.object_geoms])
    assert np.array_equal(train.geom_friction[others], model.geom_friction[others])   # the hand's stay
    assert env.cfg.term_pos == pytest.approx(2.9 * ENV.term_pos)
    assert assist.set(2, env)["gravity"] == pytest.approx(0.5)
    assert assist.set(4, env) == {"gravity": 1.0, "friction": 1.0, "term": 1.0}
    assert np.array_equal(train.opt.gravity, model.opt.gravity) and env.cfg == ENV
    with pytest.raises(ValueError, match="must be a copy"):
        Assist(model, model, index.object_geoms, cur)


def test_checks_and_the_evaluation_see_the_true_physics_only(scene):
    model, index, ref = scene
    true_gravity, true_friction = model.opt.gravity.copy(), model.geom_friction.copy()
    ppo = PPOConfig(iterations=4, steps_per_env=8, mini_batches=2, seed=1, check_every=1, curriculum=2)
    cur = ppo.curriculum_config()
    train = training_model(model, cur)
    sim = BatchSim(train, index, FPS, n=4, threads=2)
    calls = []

    def stop(policy) -> bool:
        calls.append((train.opt.gravity.copy(), model.opt.gravity.copy(), model.geom_friction.copy()))
        rollout(BatchSim(model, index, FPS, n=1), ref, policy, ENV)
        return False

    try:
        assist = Assist(train, model, index.object_geoms, cur)
        res = train_residual(sim, ref, ENV, ppo, assist=assist, stop=stop)
    finally:
        sim.close()
    assert [a["gravity"] for a in res.assist] == [0.0, 0.5, 1.0, 1.0]      # the assist acted, then went
    assert len(calls) == 2 and res.stopped_at is None         # after iterations 3 and 4: the unhelped ones
    for train_g, g, friction in calls:
        assert np.array_equal(g, true_gravity) and np.array_equal(friction, true_friction)
        assert np.array_equal(train_g, true_gravity)       # no check while the training had help
    # the evaluated rollout equals one in a model that no curriculum ever touched
    fresh, findex, fref = _build()
    ex = rollout(BatchSim(model, index, FPS, n=1), ref, res.policy, ENV)
    again = rollout(BatchSim(fresh, findex, FPS, n=1), fref, res.policy, ENV)
    assert np.array_equal(ex.obj_transl, again.obj_transl) and np.array_equal(ex.q, again.q)


def test_a_check_that_passes_ends_training_and_frames_are_counted(scene):
    model, index, ref = scene
    ppo = PPOConfig(iterations=6, steps_per_env=8, mini_batches=2, seed=1, check_every=2)
    sim = BatchSim(model, index, FPS, n=4, threads=2)
    try:   # the palm carry's object rides on the palm: the policy's execution tracks at once
        res = train_residual(sim, ref, ENV, ppo, stop=lambda p: tracks(
            rollout(BatchSim(model, index, FPS, n=1), ref, p, ENV), ref, ENV))
    finally:
        sim.close()
    assert res.stopped_at == 2 and len(res.curve) == 2 and res.env_steps == 2 * 8 * 4


def test_a_curriculum_that_outlasts_training_is_refused():
    with pytest.raises(ValueError, match=r"curriculum \(40 iterations\) must end before training"):
        PPOConfig(iterations=40, curriculum=40)
    with pytest.raises(ValueError, match="friction_from must be ≥ 0"):
        PPOConfig(iterations=40, curriculum=4, curriculum_friction=-1.0)
