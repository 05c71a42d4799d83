"""The sampling-based refiner (`sim.refine: cem`, sim/plan.py) on a hand-made palm carry whose
reference asks the object to ride higher than the trajectory carries it: the plan must raise
the wrist (it acts), its execution reproduces what the planning model predicted, the zero
residual is plain replay, and a seed fixes the result."""

from __future__ import annotations

import numpy as np
import pytest
from sim_scenes import FPS, cube, palm_carry

from c2dex_flow.robot import load_robot_hand
from c2dex_flow.sim.batch import BatchSim, make_reference
from c2dex_flow.sim.plan import PlannerConfig, execute, plan_residual
from c2dex_flow.sim.ppo import tracking_error
from c2dex_flow.sim.replay import replay
from c2dex_flow.sim.rl_env import EnvConfig
from c2dex_flow.sim.scene import SceneConfig, build_scene

CFG = PlannerConfig(samples=8, horizon=8, commit=2, iterations=2, elites=3, threads=2, seed=3)
ENV = EnvConfig(num_envs=1, threads=1)
T = 30


@pytest.fixture(scope="module")
def scene():
    hand = load_robot_hand("inspire")
    traj, obj, g = palm_carry(hand, T=T, height=0.06)
    model, index = build_scene(hand, cube(), obj[0], g, SceneConfig(table=False))
    higher = obj.copy()
    higher[10:, 0, 3] += 0.012          # the object asked to ride 12 mm above where the palm carries it
    return model, index, make_reference(traj, index, higher, start=obj[0])


def _plan(scene, cfg=CFG):
    model, index, ref = scene
    sim = BatchSim(model, index, FPS, n=cfg.samples, threads=cfg.threads)
    try:
        return plan_residual(sim, ref, ENV, cfg)
    finally:
        sim.close()


def test_the_plan_raises_the_wrist_and_follows_the_object_better(scene):
    model, index, ref = scene
    result = _plan(scene)
    assert result.actions.shape == (T, 6 + model.nu) and np.abs(result.actions).max() <= 1.0
    assert result.cost < result.open_loop_cost
    assert result.tracking_error_m < 0.6 * result.open_loop_tracking_error_m
    # the wrist residual along the lift (world +x, against gravity) is what moved it
    assert result.actions[12:, 0].mean() > 0.2
    ex = execute(BatchSim(model, index, FPS, n=1), ref, result.actions, ENV)
    assert ex.valid
    # the execution in the same model is what the planner predicted
    assert tracking_error(ex, ref) == pytest.approx(result.tracking_error_m, abs=1e-6)
    assert result.env_frames > 0 and len(result.curve) == int(np.ceil((T - 1) / CFG.commit))


def test_the_zero_residual_is_replay_and_a_seed_fixes_the_plan(scene):
    model, index, ref = scene
    plain = execute(BatchSim(model, index, FPS, n=1), ref, np.zeros((T, 6 + model.nu)), ENV)
    again = replay(BatchSim(model, index, FPS, n=1), ref)
    assert np.allclose(plain.obj_transl, again.obj_transl, atol=1e-9)
    assert np.allclose(plain.q, again.q, atol=1e-9)
    assert np.array_equal(_plan(scene).actions, _plan(scene).actions)


def test_bad_settings_are_named_at_once():
    with pytest.raises(ValueError, match="elites .* samples.*commit .* horizon"):
        PlannerConfig(samples=4, elites=5, horizon=2, commit=3)
    with pytest.raises(ValueError, match="3 copies, the config 2 samples"):
        pass_through = PlannerConfig(samples=2, elites=1, horizon=2, commit=1)
        model_hand = load_robot_hand("inspire")
        traj, obj, g = palm_carry(model_hand, T=5)
        model, index = build_scene(model_hand, cube(), obj[0], g, SceneConfig(table=False))
        sim = BatchSim(model, index, FPS, n=3)
        plan_residual(sim, make_reference(traj, index, obj), ENV, pass_through)


def test_feedback_in_the_model_itself_is_the_open_loop_plan(scene):
    """Re-planning from the executed state changes nothing where the world is the model (the
    oracle's case); the world's execution is what the planner predicted."""
    from c2dex_flow.sim.plan import plan_with_feedback

    model, index, ref = scene
    sim = BatchSim(model, index, FPS, n=CFG.samples, threads=CFG.threads)
    try:
        ex, result = plan_with_feedback(sim, BatchSim(model, index, FPS, n=1), ref, ENV, CFG)
    finally:
        sim.close()
    open_loop = _plan(scene)
    assert np.allclose(result.actions, open_loop.actions, atol=1e-12)
    assert ex.valid and tracking_error(ex, ref) == pytest.approx(open_loop.tracking_error_m, abs=1e-6)
    assert result.tracking_error_m == pytest.approx(open_loop.tracking_error_m, abs=1e-6)
