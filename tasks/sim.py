"""Execution in physics as pipeline tasks (issue 10): open-loop replay of a robot trajectory,
residual PPO refinement, and the end-to-end success table. Thin: `c2dex_flow.sim` simulates,
`c2dex_flow.metrics.execution` judges.

Both stages start the object at its true initial pose (the ground truth's first frame) and
are judged against the true object trajectory; the refinement's reward follows the
*reconstructed* object trajectory (`hoi_solve`), never the truth.
"""

import logging

import numpy as np
from c2dex_tasks.objects import read_parts
from c2dex_tasks.provenance import generator

from c2dex_flow.geometry import ObjectModel
from c2dex_flow.io.executed import write_executed
from c2dex_flow.io.hoi import read_hoi
from c2dex_flow.io.robot_traj import read_robot_traj
from c2dex_flow.metrics.execution import execution_metrics
from c2dex_flow.robot import load_robot_hand
from c2dex_flow.runtime import torch_threads
from c2dex_flow.sim.alignment import initial_registration, register_poses
from c2dex_flow.sim.batch import BatchSim, make_reference
from c2dex_flow.sim.grip import GripConfig, grip_targets
from c2dex_flow.sim.ppo import PPOConfig, rollout, select_execution, tracking_error, train_residual
from c2dex_flow.sim.rl_env import EnvConfig
from c2dex_flow.sim.scene import SceneConfig, build_scene

log = logging.getLogger("c2dex_flow.tasks.sim")
METRICS = ("ate_pos_m", "ate_rot_rad", "success_relaxed", "success_strict")


def _setup(ctx):
    """The robot trajectory registered to the simulator's world, the truth, the scene, and the
    reconstructed object trajectory (registered alike) the refinement follows."""
    traj = read_robot_traj(ctx.input("retarget_solve"))
    gt = read_hoi(ctx.input("ground_truth"))
    if gt.gravity is None:
        raise ValueError(f"{ctx.seq}: the ground truth has no gravity direction; the scene needs one")
    hoi = read_hoi(ctx.input("hoi_solve"))
    parts = read_parts(ctx.input("gt_convex"))
    hand = load_robot_hand(traj.hand, side=traj.side)
    model, index = build_scene(hand, parts, gt.object.poses[0], gt.gravity,
                               SceneConfig(**ctx.params["sim.scene"]))
    follow = hoi.object.poses.copy()
    if ctx.params["sim.register"]:
        reg = initial_registration(hoi.object.poses[0], gt.object.poses[0])
        traj.wrist_rot, traj.wrist_transl = register_poses(reg, traj.wrist_rot, traj.wrist_transl)
        follow = reg @ follow
        offset = np.linalg.norm(hoi.object.poses[0, :3, 3] - gt.object.poses[0, :3, 3])
        ctx.out.info["registration_mm"] = round(float(1000 * offset), 2)  # the initial object offset
    grip = GripConfig(**ctx.params["sim.grip"])
    ctrl = None
    if grip.enabled:
        with torch_threads(1):
            ctrl, gripping = grip_targets(hand, traj, index.ctrl_joints,
                                          ObjectModel.from_trimesh(hoi.object.mesh), follow, grip)
        ctx.out.info["grip_frames"] = int(gripping.sum())
    return traj, gt, model, index, follow, ctrl


def _finish(ctx, ex, gt, stage: str, method: str) -> None:
    m = execution_metrics(ex.obj_rot, ex.obj_transl, gt.object.poses[:, :3, :3], gt.object.poses[:, :3, 3],
                          ex.valid)
    write_executed(ctx.out, ex)
    ctx.out.write_table("metrics", {"stage": [stage], "method": [method],
                                    "generator": [generator(ctx.source)],
                                    **{k: np.array([float(getattr(m, k))]) for k in METRICS}})
    ctx.out.info.update({"stage": stage, **ex.summary(), **{k: float(getattr(m, k)) for k in METRICS}})


def replay(ctx):
    """Open-loop execution of the robot trajectory."""
    traj, gt, model, index, _, ctrl = _setup(ctx)
    sim = BatchSim(model, index, traj.fps, n=1)
    ref = make_reference(traj, index, gt.object.poses, ctrl=ctrl)
    with torch_threads(1):
        ex = rollout(sim, ref, None, EnvConfig(num_envs=1, threads=1))
    _finish(ctx, ex, gt, "replay", traj.method)


def _curve_png(path, curve) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3), dpi=100)
    ax.plot(np.arange(1, len(curve) + 1), curve)
    ax.set_xlabel("PPO iteration")
    ax.set_ylabel("mean reward per step")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def rl_refine(ctx):
    """Residual PPO on top of the robot trajectory, then the deterministic rollout."""
    import torch

    traj, gt, model, index, follow, ctrl = _setup(ctx)
    env_cfg = EnvConfig(**ctx.params["sim.env"])
    ppo = PPOConfig(**{**ctx.params["sim.ppo"], "hidden": tuple(ctx.params["sim.ppo.hidden"])})
    ref = make_reference(traj, index, follow, start=gt.object.poses[0], ctrl=ctrl)
    with torch_threads(1):
        sim = BatchSim(model, index, traj.fps, n=env_cfg.num_envs, threads=env_cfg.threads)
        try:
            result = train_residual(sim, ref, env_cfg, ppo)
        finally:
            sim.close()
        ex = rollout(BatchSim(model, index, traj.fps, n=1), ref, result.policy, env_cfg)
        if ctx.params["sim.select"]:  # the reconstruction decides; the truth only judges
            plain = rollout(BatchSim(model, index, traj.fps, n=1), ref, None, env_cfg)
            ctx.out.info["tracking_error_m"] = {"refined": tracking_error(ex, ref),
                                                "open_loop": tracking_error(plain, ref)}
            ex, ctx.out.info["selected"] = select_execution(ex, plain, ref)
    torch.save(result.policy.state_dict(), ctx.out.path("policy.pt"))
    _curve_png(ctx.out.path("curve.png"), result.curve)
    ctx.out.info.update({"curve": [round(float(v), 4) for v in result.curve], "train_s": result.seconds,
                         "env_steps": result.env_steps})
    _finish(ctx, ex, gt, "rl", traj.method)


def rl_eval(ctx):
    """rl_success.csv: one row per (sequence, method, stage). `method` is the trajectory's
    retargeting method, with the variant appended when a variant other than `full` shares it
    (e.g. `c2dex/wo_lap`), so rows of one run never collide."""
    rows = []
    for name in ("replay", "rl_refine"):
        for label, art in sorted(ctx.input(name).items()):
            variant, seq = label.split("/", 1) if "/" in label else ("full", label)
            t = art.table("metrics")
            method = str(t["method"][0])
            if variant not in ("full", method):
                method = f"{method}/{variant}"
            rows.append([seq, method, t["stage"][0], float(t["ate_pos_m"][0]),
                         float(t["ate_rot_rad"][0]), int(bool(t["success_relaxed"][0])),
                         int(bool(t["success_strict"][0]))])
    rows.sort(key=lambda r: (r[0], r[1], r[2] != "replay"))
    ctx.out.write_csv("rl_success.csv", ["seq", "method", "stage", "ate_pos_m", "ate_rot_rad",
                                         "success_relaxed", "success_strict"], rows)
    for stage in ("replay", "rl"):
        sel = [r for r in rows if r[2] == stage]
        if sel:
            log.info("%s: relaxed success %d/%d, strict %d/%d", stage, sum(r[5] for r in sel), len(sel),
                     sum(r[6] for r in sel), len(sel))


__all__ = ["replay", "rl_eval", "rl_refine"]
