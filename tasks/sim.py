"""Execution in physics as pipeline tasks (issue 10): open-loop replay of a robot trajectory,
residual PPO refinement, and the end-to-end success table. Thin: `c2dex_flow.sim` simulates,
`c2dex_flow.metrics.execution` judges.

Both stages start the object at its true initial pose (the ground truth's first frame) and
are judged against the true object trajectory; the refinement's reward follows the
*reconstructed* object trajectory (`hoi_solve`), never the truth.

Calibration rows (`calibration`, over the `full` variant only): `static`, the object never
moved (its true first pose held, scored by the same functions; no simulator), and `oracle`,
the ground-truth HOI through the same C2Dex retargeting (`gt_retarget_solve`, Table III's)
and the same replay and refinement, following the true object: the ceiling of retargeting
plus physics under perfect perception.
"""

import dataclasses
import logging

import numpy as np
from c2dex_tasks.objects import read_parts
from c2dex_tasks.provenance import generator

from c2dex_flow.geometry import ObjectModel
from c2dex_flow.hand import load_track_hand
from c2dex_flow.hand.trajectory import trajectory_vertices
from c2dex_flow.io.executed import Commands, write_commands, write_executed
from c2dex_flow.io.hoi import read_held_labels, read_hoi
from c2dex_flow.io.robot_traj import read_robot_traj
from c2dex_flow.metrics.contact import held_frames
from c2dex_flow.metrics.execution import (
    CALIBRATION,
    EXECUTION_COLUMNS,
    MANIPULATION_COLUMNS,
    SUCCESS_COLUMNS,
    execution_metrics,
    manipulation_metrics,
    static_trajectory,
)
from c2dex_flow.metrics.pose import rotation_angle, translation_error
from c2dex_flow.robot import load_robot_hand
from c2dex_flow.runtime import torch_threads
from c2dex_flow.sim.alignment import initial_registration, register_poses
from c2dex_flow.sim.batch import BatchSim, make_reference
from c2dex_flow.sim.curriculum import Assist, training_model
from c2dex_flow.sim.grip import (
    GripConfig,
    Holding,
    acceleration,
    grip_targets,
    plan_grasp,
    reconstructed_mass,
)
from c2dex_flow.sim.human import HumanHandPhysics, human_execution
from c2dex_flow.sim.plan import PlannerConfig, execute, plan_until_tracked
from c2dex_flow.sim.ppo import PPOConfig, rollout, select_execution, tracking_error, tracks, train_residual
from c2dex_flow.sim.rl_env import EnvConfig
from c2dex_flow.sim.scene import SceneConfig, build_scene

log = logging.getLogger("c2dex_flow.tasks.sim")


def _truth(ctx):
    """(true HOI track, its held frames (T,)); the scene and the lift need its gravity."""
    art = ctx.input("ground_truth")
    gt = read_hoi(art)
    if gt.gravity is None:
        raise ValueError(f"{ctx.seq}: the ground truth has no gravity direction; the scene needs one")
    return gt, held_frames(gt.object.poses, read_held_labels(art))


def _setup(ctx, oracle: bool = False):
    """The robot trajectory registered to the simulator's world, the truth, the scene, and the
    reconstructed object trajectory (registered alike) the refinement follows. `oracle`: the
    ground-truth HOI's retargeting, following the true object (nothing to register)."""
    traj = read_robot_traj(ctx.input("gt_retarget_solve" if oracle else "retarget_solve"))
    gt, held = _truth(ctx)
    hoi = gt if oracle else read_hoi(ctx.input("hoi_solve"))
    parts = read_parts(ctx.input("gt_convex"))
    hand = load_robot_hand(traj.hand, side=traj.side)
    scene = SceneConfig(**ctx.params["sim.scene"])
    model, index = build_scene(hand, parts, gt.object.poses[0], gt.gravity, scene, object_name=gt.object.name)
    ctx.out.info["object_mass_kg"] = round(index.mass, 4)
    true_model = ObjectModel.from_trimesh(gt.object.mesh)
    follow = hoi.object.poses.copy()
    if not oracle and ctx.params["sim.register"]:
        reg = initial_registration(hoi.object.poses[0], gt.object.poses[0])
        traj.wrist_rot, traj.wrist_transl = register_poses(reg, traj.wrist_rot, traj.wrist_transl)
        follow = reg @ follow
        offset = np.linalg.norm(hoi.object.poses[0, :3, 3] - gt.object.poses[0, :3, 3])
        ctx.out.info["registration_mm"] = round(float(1000 * offset), 2)  # the initial object offset
    grip = GripConfig(**ctx.params["sim.grip"])
    ctrl, gripping = None, np.zeros(traj.n_frames, bool)
    if grip.enabled:  # (a shortcut: with the grip off `grip.gripping` grips nothing)
        # what the method knows: the reconstructed object's volume at the scene's density, its
        # reconstructed motion, the scene's friction and servo stiffness
        hold = Holding(mass=reconstructed_mass(hoi.object.mesh, scene.density),
                       accel=acceleration(follow[:, :3, 3], traj.fps), friction=scene.friction, kp=scene.kp)
        with torch_threads(1):
            known = true_model if oracle else ObjectModel.from_trimesh(hoi.object.mesh)
            ctrl, gripping = grip_targets(hand, traj, index.ctrl_joints, known, follow, grip, hold)
        ctx.out.info["grip_frames"] = int(gripping.sum())
        ctx.out.info["grip_mass_kg"] = round(hold.mass, 4)
    # diagnosis (docs/sim.md): where are the plan's pads on the true object at the grasp onset,
    # and do they oppose each other while it is held? (the truth only measures: the commands
    # above never see it)
    with torch_threads(1):
        opp, gap = plan_grasp(hand, traj, true_model, gt.object.poses)
    held_opp = opp[held & np.isfinite(opp)]
    ctx.out.info["opposition"] = round(float(np.median(held_opp)), 3) if len(held_opp) else None
    if held.any():
        onset = int(np.argmax(held))
        ctx.out.info["onset_gap_mm"] = {f: round(1000 * float(g), 2) for f, g in zip(hand.fingers, gap[onset],
                                                                                    strict=True)}
    return traj, (gt, held), scene, model, index, follow, ctrl, gripping


def judge(rot, transl, truth, valid: bool = True, force=None, n_contacts=None) -> dict[str, float]:
    """Every execution metric (`EXECUTION_COLUMNS`) of an object trajectory (T, 3, 3), (T, 3) against
    `truth` = (true HOI track, held frames)."""
    gt, held = truth
    R, t = gt.object.poses[:, :3, :3], gt.object.poses[:, :3, 3]
    m = execution_metrics(rot, transl, R, t, valid)
    manip = manipulation_metrics(rot, transl, R, t, gt.gravity, held, force, n_contacts)
    return {**{k: float(getattr(m, k)) for k in SUCCESS_COLUMNS},
            **{k: float(getattr(manip, k)) for k in MANIPULATION_COLUMNS},
            "peak_rise_m": manip.peak_rise_m, "true_peak_rise_m": manip.true_peak_rise_m}


def _write_metrics(ctx, rows: dict[str, dict[str, float]], method: str) -> None:
    """The `metrics` table: one row per stage."""
    stages = list(rows)
    ctx.out.write_table("metrics", {"stage": stages, "method": [method] * len(stages),
                                    "generator": [generator(ctx.source)] * len(stages),
                                    **{k: np.array([rows[s][k] for s in stages]) for k in EXECUTION_COLUMNS}})


def _finish(ctx, ex, truth, stage: str, method: str) -> None:
    values = judge(ex.obj_rot, ex.obj_transl, truth, ex.valid, ex.force, ex.n_contacts)
    write_executed(ctx.out, ex)
    _write_metrics(ctx, {stage: values}, method)
    ctx.out.info.update({"stage": stage, **ex.summary(), **values})


def _replay(ctx, oracle: bool) -> None:
    traj, truth, scene, model, index, follow, ctrl, gripping = _setup(ctx, oracle)
    sim = BatchSim(model, index, traj.fps, n=1, cfg=scene)
    ref = make_reference(traj, index, truth[0].object.poses, ctrl=ctrl)
    with torch_threads(1):
        ex = rollout(sim, ref, None, EnvConfig(num_envs=1, threads=1))
    # what was sent: the method's output for a position-controlled hand (`c2dex export --stage commanded`)
    write_commands(ctx.out, Commands(ref.ctrl, ref.wrist_rot, ref.wrist_transl, follow[:, :3, :3],
                                     follow[:, :3, 3], gripping, list(index.ctrl_joints)))
    # diagnosis: how far the simulated wrist yields from its command while held (finite frames:
    # none after a divergence)
    dist = translation_error(ex.wrist_transl, ref.wrist_transl)[truth[1]]
    angle = rotation_angle(ex.wrist_rot, ref.wrist_rot)[truth[1]]
    if np.isfinite(dist).any():
        ctx.out.info["wrist_track_mm"] = round(1000 * float(np.nanmedian(dist)), 2)
        ctx.out.info["wrist_track_deg"] = round(float(np.degrees(np.nanmedian(angle))), 2)
    _finish(ctx, ex, truth, "replay", "oracle" if oracle else traj.method)


def replay(ctx):
    """Open-loop execution of the robot trajectory."""
    _replay(ctx, oracle=False)


def oracle_replay(ctx):
    """Open-loop execution of the ground-truth HOI's C2Dex retargeting (calibration: `oracle`)."""
    _replay(ctx, oracle=True)


def static_exec(ctx):
    """The null execution (calibration: `static`): the object at its true first pose throughout,
    scored by the same metrics for both stages."""
    gt, held = _truth(ctx)
    rot, transl = static_trajectory(gt.object.poses[:, :3, :3], gt.object.poses[:, :3, 3])
    values = judge(rot, transl, (gt, held))
    _write_metrics(ctx, {"replay": values, "rl": values}, "static")
    ctx.out.info.update(values)


def human_exec(ctx):
    """The human's own hand, welded to the truth in the execution physics, scored like every
    execution (diagnosis: can the truth's grasp carry the object? sim/human.py, docs/sim.md)."""
    gt, held = _truth(ctx)
    hand = load_track_hand(gt.hand.backend, gt.hand.side, ctx.params["hand.mano_dir"], ctx.root)
    vertices = trajectory_vertices(hand, gt.hand)
    scene = SceneConfig(**ctx.params["sim.scene"])
    weights = hand.weights.detach().cpu().numpy()
    with torch_threads(1):
        sdf = ObjectModel.from_trimesh(gt.object.mesh).sdf
        rep = human_execution(vertices, weights, read_parts(ctx.input("gt_convex")), gt.object.poses,
                              held, sdf, gt.gravity, gt.fps, scene, gt.object.name,
                              HumanHandPhysics(**ctx.params["sim.human"]))
    values = judge(rep.obj_rot, rep.obj_transl, (gt, held), rep.valid, rep.force, rep.n_contacts)
    _write_metrics(ctx, {"replay": values}, "human")
    ctx.out.info.update({"stage": "replay", "fit_residual_mm": round(1000 * rep.fit_residual_m, 2), **values})


def _curve_png(path, curve, xlabel: str = "PPO iteration", ylabel: str = "mean reward per step") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3), dpi=100)
    ax.plot(np.arange(1, len(curve) + 1), curve)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _refine(ctx, oracle: bool) -> None:
    if ctx.params["sim.refine"] == "cem":
        _plan(ctx, oracle)
    else:
        _train(ctx, oracle)


BACKENDS = {"mujoco": "rollout", "warp": "warp"}   # `sim.backend` → the stepper of the refiner's copies


def _stepper(ctx) -> str:
    return BACKENDS[ctx.params["sim.backend"]]       # its choices are checked at load (pipeline.yaml)


def _planning_scene(ctx, traj, scene: SceneConfig, start: np.ndarray, gravity: np.ndarray):
    """(model, index) a method's planner rolls out in: the *perceived* object's convex parts at
    the granted initial pose, its mass from their volume at `scene.density` (a method knows no
    object's name). The `oracle` row plans in the true scene (perfect perception)."""
    parts = read_parts(ctx.input("object_convex"))
    hand = load_robot_hand(traj.hand, side=traj.side)
    return build_scene(hand, parts, start, gravity, dataclasses.replace(scene, mass_source="density"))


def _plan(ctx, oracle: bool) -> None:
    """`sim.refine: cem`: a residual planned by receding-horizon CEM (sim/plan.py) in the
    planning scene, then executed open-loop in the true one."""
    traj, truth, scene, model, index, follow, ctrl, _ = _setup(ctx, oracle)
    gt = truth[0]
    env_cfg = EnvConfig(**ctx.params["sim.env"])
    cem = PlannerConfig(**ctx.params["sim.cem"])
    ref = make_reference(traj, index, follow, start=gt.object.poses[0], ctrl=ctrl)
    plan_model, plan_index = (model, index) if oracle else _planning_scene(
        ctx, traj, scene, gt.object.poses[0], gt.gravity)
    with torch_threads(1):
        sim = BatchSim(plan_model, plan_index, traj.fps, n=cem.samples, threads=cem.threads, cfg=scene,
                       stepper=_stepper(ctx))
        world = BatchSim(model, index, traj.fps, n=1, cfg=scene)
        try:   # with feedback, what ran in the world is the execution
            ex, result = plan_until_tracked(sim, world, ref, env_cfg, cem)
        finally:
            sim.close()
        actions = result.actions
        ctx.out.info["model_tracking_error_m"] = {"refined": result.tracking_error_m,
                                                  "open_loop": result.open_loop_tracking_error_m}
        ctx.out.info["selected"] = "refined" if result.passes else "open_loop"
        if ex is None:
            if ctx.params["sim.select"] and result.open_loop_cost < result.cost:   # the model decides
                actions, ctx.out.info["selected"] = np.zeros_like(actions), "open_loop"
            ex = execute(world, ref, actions, env_cfg)
    np.save(ctx.out.path("residual.npy"), actions)
    _curve_png(ctx.out.path("curve.png"), result.curve, "plan (every commit frames)", "best cost per frame")
    ctx.out.info.update({"refiner": "cem", "curve": [round(float(v), 4) for v in result.curve],
                         "train_s": result.seconds, "env_steps": result.env_frames,
                         "env_steps_budget": cem.budget, "passes": result.passes, "stopped": result.stopped,
                         "pass_costs": [round(float(c), 3) for c in result.pass_costs],
                         "model_cost": {"refined": result.cost, "open_loop": result.open_loop_cost}})
    _finish(ctx, ex, truth, "rl", "oracle" if oracle else traj.method)


def _train(ctx, oracle: bool) -> None:
    """`sim.refine: ppo`: residual PPO in the scene, then the deterministic rollout."""
    import torch

    traj, truth, scene, model, index, follow, ctrl, _ = _setup(ctx, oracle)
    gt = truth[0]
    env_cfg = EnvConfig(**ctx.params["sim.env"])
    ppo = PPOConfig(**{**ctx.params["sim.ppo"], "hidden": tuple(ctx.params["sim.ppo.hidden"])})
    ref = make_reference(traj, index, follow, start=gt.object.poses[0], ctrl=ctrl)
    curriculum = ppo.curriculum_config()
    train_model = training_model(model, curriculum)     # the assist lives in a copy: never evaluated

    def tracked(policy) -> bool:   # early stopping: the true physics, judged on the reconstruction
        return tracks(rollout(BatchSim(model, index, traj.fps, n=1, cfg=scene), ref, policy, env_cfg),
                      ref, env_cfg)

    with torch_threads(1):
        sim = BatchSim(train_model, index, traj.fps, n=env_cfg.num_envs, threads=env_cfg.threads, cfg=scene,
                       stepper=_stepper(ctx))
        try:
            assist = Assist(train_model, model, index.object_geoms, curriculum) if curriculum.on else None
            result = train_residual(sim, ref, env_cfg, ppo, assist=assist, stop=tracked)
        finally:
            sim.close()
        ex = rollout(BatchSim(model, index, traj.fps, n=1, cfg=scene), ref, result.policy, env_cfg)
        if ctx.params["sim.select"]:  # the reconstruction decides; the truth only judges
            plain = rollout(BatchSim(model, index, traj.fps, n=1, cfg=scene), ref, None, env_cfg)
            ctx.out.info["tracking_error_m"] = {"refined": tracking_error(ex, ref),
                                                "open_loop": tracking_error(plain, ref)}
            ex, ctx.out.info["selected"] = select_execution(ex, plain, ref)
    torch.save(result.policy.state_dict(), ctx.out.path("policy.pt"))
    _curve_png(ctx.out.path("curve.png"), result.curve)
    ctx.out.info.update({"curve": [round(float(v), 4) for v in result.curve], "train_s": result.seconds,
                         "env_steps": result.env_steps,
                         "env_steps_budget": ppo.iterations * ppo.steps_per_env * env_cfg.num_envs,
                         "stopped_at_iteration": result.stopped_at,
                         "curriculum": [{k: round(v, 4) for k, v in a.items()} for a in result.assist]})
    _finish(ctx, ex, truth, "rl", "oracle" if oracle else traj.method)


def rl_refine(ctx):
    """Residual PPO on top of the robot trajectory, then the deterministic rollout."""
    _refine(ctx, oracle=False)


def oracle_rl_refine(ctx):
    """The same refinement of the ground-truth HOI's retargeting (calibration: `oracle`)."""
    _refine(ctx, oracle=True)


def _metric_rows(artifacts: dict) -> list[list]:
    """rl_success.csv rows [seq, method, stage, *EXECUTION_COLUMNS] of `variant/seq`-labelled executions.
    `method` is the trajectory's method, with the variant appended when a variant other than
    `full` shares it (e.g. `c2dex/wo_lap`); a row shared by variants (`static`) appears once."""
    rows, seen = [], set()
    for label, art in sorted(artifacts.items()):
        variant, seq = label.split("/", 1) if "/" in label else ("full", label)
        t = art.table("metrics")
        for i, stage in enumerate(t["stage"]):
            method = str(t["method"][i])
            if variant not in ("full", method) and method not in CALIBRATION:
                method = f"{method}/{variant}"
            if (seq, method, stage) in seen:
                continue
            seen.add((seq, method, stage))
            rows.append([seq, method, str(stage), *(float(t[k][i]) for k in EXECUTION_COLUMNS)])
    return rows


def calibration(ctx):
    """The calibration rows of every sequence (`static`, `oracle`; both stages), in one table
    the end-to-end tables and rl_success.csv read."""
    rows = []
    for name in ("static_exec", "oracle_replay", "oracle_rl_refine"):
        rows += _metric_rows(ctx.input(name))
    gens = {label.split("/", 1)[1]: str(art.table("metrics")["generator"][0])
            for label, art in ctx.input("static_exec").items()}
    ctx.out.write_table("calibration", {
        "seq": [r[0] for r in rows], "method": [r[1] for r in rows], "stage": [r[2] for r in rows],
        "generator": [gens.get(r[0], "unknown") for r in rows],
        **{k: np.array([r[3 + j] for r in rows], np.float64) for j, k in enumerate(EXECUTION_COLUMNS)}})


def rl_eval(ctx):
    """rl_success.csv: one row per (sequence, method, stage), the calibration rows (`static`,
    `oracle`) among them. `method` as `_metric_rows` names it."""
    rows = _metric_rows(ctx.input("replay")) + _metric_rows(ctx.input("rl_refine"))
    cal = ctx.input("calibration").table("calibration")
    rows += [[str(cal["seq"][i]), str(cal["method"][i]), str(cal["stage"][i]),
              *(float(cal[k][i]) for k in EXECUTION_COLUMNS)] for i in range(len(cal["seq"]))]
    rows.sort(key=lambda r: (r[0], r[1], r[2] != "replay"))
    counts = {3 + EXECUTION_COLUMNS.index(k)
              for k in ("success_relaxed", "success_strict", "lifted", "contact_frames")}   # integers
    ctx.out.write_csv("rl_success.csv", ["seq", "method", "stage", *EXECUTION_COLUMNS],
                      [[int(v) if i in counts and v == v else v for i, v in enumerate(r)] for r in rows])
    for stage in ("replay", "rl"):
        for method in sorted({r[1] for r in rows if r[2] == stage}):
            sel = [r for r in rows if r[2] == stage and r[1] == method]
            lifted = [r[3 + EXECUTION_COLUMNS.index("lifted")] for r in sel]
            log.info("%s %s: relaxed success %d/%d, strict %d/%d, lifted %d/%d", stage, method,
                     sum(r[5] for r in sel), len(sel), sum(r[6] for r in sel), len(sel),
                     sum(v == 1 for v in lifted), sum(v == v for v in lifted))


__all__ = ["calibration", "judge", "oracle_replay", "oracle_rl_refine", "replay", "rl_eval", "rl_refine",
           "static_exec"]
