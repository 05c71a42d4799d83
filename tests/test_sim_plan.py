"""The sampling-based refiner (`sim.refine: cem`, sim/plan.py) on a hand-made palm carry whose
reference asks the object to ride higher than the trajectory carries it: the plan must raise
the wrist (it acts), its execution reproduces what the planning model predicted, the zero
residual is plain replay, and a seed fixes the result."""

from __future__ import annotations

import numpy as np
import pytest
from sim_scenes import FPS, cube, palm_carry

from c2dex_flow.robot import load_robot_hand
from c2dex_flow.sim.batch import BatchSim, Reference, make_reference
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


def _in_copies(scene, plan, env=ENV, cfg=CFG):
    """`plan(copies, world, ref, env, cfg)` with `cfg.samples` planning copies and a one-copy world
    of the scene (`plan_with_feedback`, `plan_until_tracked`)."""
    model, index, ref = scene
    sim = BatchSim(model, index, FPS, n=cfg.samples, threads=cfg.threads)
    try:
        return plan(sim, BatchSim(model, index, FPS, n=1), ref, env, cfg)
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
    ex, result = _in_copies(scene, plan_with_feedback)
    open_loop = _plan(scene)
    assert np.allclose(result.actions, open_loop.actions, atol=1e-12)
    assert ex.valid and tracking_error(ex, ref) == pytest.approx(open_loop.tracking_error_m, abs=1e-6)
    assert result.tracking_error_m == pytest.approx(open_loop.tracking_error_m, abs=1e-6)


def test_early_stopping_costs_one_model_rollout_where_the_open_loop_tracks(scene):
    """The zero residual keeps the object within the env's thresholds (12 mm < `term_pos` 6 cm):
    nothing is planned, one rollout of the model's copies is spent, and replay is executed."""
    from c2dex_flow.sim.plan import plan_until_tracked
    from c2dex_flow.sim.ppo import tracks

    model, index, ref = scene
    ex, result = _in_copies(scene, plan_until_tracked)
    assert result.passes == 0 and result.stopped == "open loop tracks"
    assert result.env_frames == CFG.samples * (T - 1) and not result.actions.any()
    assert ex.valid and tracks(ex, ref, ENV)
    plain = replay(BatchSim(model, index, FPS, n=1), ref)
    assert np.allclose(ex.obj_transl, plain.obj_transl, atol=1e-9)


def test_passes_run_until_one_tracks_or_the_budget_is_spent(scene):
    """With thresholds the zero residual breaks (5 mm), passes of new seeds run while the budget
    allows another; the cheapest is kept, and the frames used stay within the budget. Where a
    pass tracks (within 11 mm, which a stronger plan meets and the zero residual does not), it stops."""
    from dataclasses import replace

    from c2dex_flow.sim.plan import plan_until_tracked
    from c2dex_flow.sim.ppo import tracks

    model, index, ref = scene
    one = _plan(scene).env_frames
    tight = EnvConfig(num_envs=1, threads=1, term_pos=0.005)
    cfg = replace(CFG, budget=int(2.5 * one) + 2 * CFG.samples * (T - 1), feedback=False)
    ex, result = _in_copies(scene, plan_until_tracked, tight, cfg)
    assert ex is None                                   # open loop: the caller executes the actions
    assert result.stopped == "budget" and result.passes == 2 and len(result.pass_costs) == 2
    assert result.env_frames <= cfg.budget
    assert result.cost == min(result.pass_costs) and result.pass_costs[0] != result.pass_costs[1]
    # a stronger pass keeps the object within 11 mm (measured 8.8), the zero residual not (14.8)
    strong = replace(cfg, samples=16, iterations=3, elites=4)
    loose = EnvConfig(num_envs=1, threads=1, term_pos=0.011)
    assert not tracks(replay(BatchSim(model, index, FPS, n=1), ref), ref, loose)
    _, stopped = _in_copies(scene, plan_until_tracked, loose, strong)
    assert stopped.stopped == "tracks" and stopped.passes == 1


def test_the_grip_term_costs_a_held_frame_without_fingertip_force():
    """`w_grip` · exp(−ΣF/(m g)) over the fingertips the reference has in contact: a held frame
    with no force costs `w_grip` more, one squeezed at the object's weight e⁻¹ of that, a frame
    the reference does not hold nothing; without the forces it refuses."""
    from dataclasses import replace

    from c2dex_flow.sim.plan import frame_cost

    frames, n, A = 3, 3, 8
    eye, zero = np.tile(np.eye(3), (frames, 1, 1)), np.zeros((frames, 3))
    active = np.zeros((frames, 5), bool)
    active[1, :2] = True                         # frame 1: thumb and index hold
    ref = Reference(np.zeros((frames, 1)), ["j"], np.zeros((frames, 1)), eye, zero, eye, zero, active, FPS)
    rot, transl = np.tile(np.eye(3), (n, 1, 1)), np.zeros((n, 3))
    act, ok = np.zeros((n, A)), np.zeros(n, bool)
    # copies: no force; the object's weight (2 N) on the holders; force on fingers not holding only
    force = np.array([[0.0] * 5, [1.0, 1.0, 0, 0, 0], [0, 0, 9.0, 9.0, 9.0]])
    grip = replace(CFG, w_grip=4.0)
    base = frame_cost(rot, transl, ref, 1, act, ok, CFG, force, 2.0)
    cost = frame_cost(rot, transl, ref, 1, act, ok, grip, force, 2.0) - base
    # (the third: force on fingers not holding does not count)
    assert cost == pytest.approx([4.0, 4.0 * np.exp(-1.0), 4.0])
    assert np.array_equal(frame_cost(rot, transl, ref, 0, act, ok, grip, force, 2.0),
                          frame_cost(rot, transl, ref, 0, act, ok, CFG, force, 2.0))
    with pytest.raises(ValueError, match="w_grip needs the fingertip forces"):
        frame_cost(rot, transl, ref, 1, act, ok, grip)
    with pytest.raises(ValueError, match="w_grip must be ≥ 0"):
        replace(CFG, w_grip=-1.0)


def test_the_grip_term_makes_the_plan_press_the_fingertips():
    """The cube on the palm under the fingers, the reference's fingers curled to half their
    range (short of it) and every fingertip held: with only the grip term to lower (no object
    error), the plan presses the fingertips on the cube, harder than the plan without it and
    than replay (which does not touch it)."""
    from dataclasses import replace

    from c2dex_flow.sim.rl_env import object_weight

    hand = load_robot_hand("inspire")
    traj, obj, g = palm_carry(hand, T=T, height=0.0)
    obj[:, 2, 3] += 0.05                      # 5 cm along the palm towards the fingers
    model, index = build_scene(hand, cube(), obj[0], g, SceneConfig(table=False))
    curl = 0.5 * model.actuator_ctrlrange[:, 1]
    curl[:2] = 0.0                            # the thumb stays open
    ref = make_reference(traj, index, obj, start=obj[0], ctrl=np.tile(curl, (T, 1)))
    ref = replace(ref, contact_active=np.ones_like(ref.contact_active))
    env = EnvConfig(num_envs=1, threads=1, finger_scale=0.5)
    weight = object_weight(BatchSim(model, index, FPS, n=1))
    squeeze = {"replay": replay(BatchSim(model, index, FPS, n=1), ref).tip_force}
    for w in (0.0, 20.0):
        cfg = replace(CFG, w_pos=0.0, w_rot=0.0, w_grip=w)
        sim = BatchSim(model, index, FPS, n=cfg.samples, threads=cfg.threads)
        try:
            squeeze[w] = plan_residual(sim, ref, env, cfg).predicted.tip_force
        finally:
            sim.close()
    term = {k: float(np.exp(-f[1:].sum(axis=1) / weight).mean()) for k, f in squeeze.items()}
    assert term["replay"] == pytest.approx(1.0, abs=1e-3)   # replay never touches it
    assert term[20.0] < 0.5 * term[0.0], term
    assert squeeze[20.0][5:].sum(axis=1).mean() > 1.0


def test_the_smoothness_term_costs_the_change_of_the_action_and_makes_the_plan_smoother(scene):
    """`w_smooth` · the mean squared change from the previous frame's action: its value per copy,
    a refusal without the previous actions; and a plan that changes its residual less from frame
    to frame than the plan without it."""
    from dataclasses import replace

    from c2dex_flow.sim.plan import frame_cost

    model, index, ref = scene
    n, A = 2, 6 + model.nu
    rot, transl, ok = np.tile(np.eye(3), (n, 1, 1)), np.zeros((n, 3)), np.zeros(n, bool)
    act, prev = np.zeros((n, A)), np.zeros((n, A))
    act[1, 0] = 0.5                               # copy 1 moved its first action by 0.5
    smooth = replace(CFG, w_smooth=8.0)
    plain = frame_cost(rot, transl, ref, 5, act, ok, CFG)
    added = frame_cost(rot, transl, ref, 5, act, ok, smooth, prev=prev) - plain
    assert added == pytest.approx([0.0, 8.0 * 0.25 / A])
    with pytest.raises(ValueError, match="w_smooth needs the previous frame's actions"):
        frame_cost(rot, transl, ref, 5, act, ok, smooth)
    with pytest.raises(ValueError, match="w_smooth must be ≥ 0"):
        replace(CFG, w_smooth=-1.0)
    jerk = {w: np.mean(np.diff(_plan(scene, replace(CFG, w_smooth=w)).actions[1:], axis=0) ** 2)
            for w in (0.0, 200.0)}
    assert jerk[200.0] < 0.7 * jerk[0.0], jerk      # measured 0.026 against 0.043


def test_commit_best_commits_the_best_sample_it_costed(scene):
    """With `commit_best` a plan's committed mean is the cheapest sample of its iterations: its
    cost, re-run from the same state, is the reported best (the elites' mean is no sample: its
    cost is another, here lower on the first plan). Over six seeds the plans that commit the best
    sample cost less in total."""
    from dataclasses import replace

    from c2dex_flow.sim.plan import _improve, _Model

    model, index, ref = scene
    sim = BatchSim(model, index, FPS, n=CFG.samples, threads=CFG.threads)
    try:
        A = 6 + model.nu
        h = CFG.horizon
        per_frame = {}
        for best in (False, True):
            cfg = replace(CFG, commit_best=best)
            m = _Model(sim, ref, ENV, cfg)
            sim.reset(range(sim.n), ref, [0] * sim.n)
            snap = sim.snapshot(0)
            mean, reported = _improve(m, snap, np.zeros((h, A)), 0, h, np.random.default_rng(3), np.zeros(A))
            sim.restore(snap)
            cost, prev = np.zeros(sim.n), np.zeros((sim.n, A))
            for j in range(h):
                cost += m.step_cost(np.repeat(mean[j][None], sim.n, 0), 1 + j, prev)
                prev = np.repeat(mean[j][None], sim.n, 0)
            per_frame[best] = (cost[0] / h, reported)
    finally:
        sim.close()
    assert per_frame[True][0] == pytest.approx(per_frame[True][1], rel=1e-9)
    assert per_frame[False][0] != pytest.approx(per_frame[False][1], rel=1e-3)   # 0.69 against 0.84
    totals = {best: sum(_plan(scene, replace(CFG, seed=s, commit_best=best)).cost for s in range(3, 9))
              for best in (False, True)}
    assert totals[True] < 0.9 * totals[False], totals    # measured 227 against 293
