"""The robot as deployed (issue 25, docs/arm.md): the Unitree G1's arm carrying the Inspire.
Thin: `c2dex_flow.robot.arm` places and solves, `c2dex_flow.sim.arm_scene` simulates,
tasks/sim.py's `_setup` gives the hand's servo targets (the grip included) and `judge` scores.

- `arm_ik`: per sequence, the retargeted hand-base trajectory (`retarget_solve`), carried onto
  the true initial object pose exactly as `replay` carries it (`sim.register`), turned so that
  gravity is the robot's −z, placed in front of the robot (`place_demonstration`, by the true
  object's initial pose; the table top at the object's resting face), then whole-arm IK.
  Writes `arm_q.parquet` (the joint trajectory) and `arm_ik.parquet` (per-frame errors,
  margins, flags; `io/arm_traj.py`); the manifest holds `executable`, the placement and the
  world → robot map.
- `arm_replay`: the IK's joint trajectory under position control (Unitree's gains) with the
  replay's servo targets on the fingers, the true object at its true pose on the placement's
  table; the same `metrics` and `executed` tables as `replay` (stage `arm_replay`) plus
  `arm_executed.parquet` (measured and commanded arm joints, hand-base tracking error).
- `arm_eval` (report): results/<dataset>/arm_success.csv, with the floating-wrist `replay`'s
  lifted / success of the same sequences beside each row.
"""

import logging

import numpy as np
from c2dex_tasks.objects import read_parts
from c2dex_tasks.sim import _finish, _setup, _truth

from c2dex_flow.io.arm_traj import ArmJointTrajectory, read_arm_ik, read_arm_traj, write_arm_traj
from c2dex_flow.io.hoi import read_hoi
from c2dex_flow.io.robot_traj import read_robot_traj
from c2dex_flow.robot import load_robot_hand
from c2dex_flow.robot.arm import G1Config, load_g1_arm
from c2dex_flow.robot.arm.ik import ArmIKConfig, solve_trajectory
from c2dex_flow.robot.arm.placement import Placement, PlacementConfig, place_demonstration
from c2dex_flow.sim.alignment import initial_registration, register_poses
from c2dex_flow.sim.arm_scene import ArmSimConfig, build_arm_scene, gravity_alignment, lowest_height, run_arm
from c2dex_flow.sim.batch import make_reference

log = logging.getLogger("c2dex_flow.tasks.arm")
ROBOTS = ("g1",)
WRIST_TOL = 1e-6  # m: arm_replay's wrist targets must be the ones arm_ik solved


def _arm(ctx, side: str):
    p = ctx.params
    if p["arm.robot"] not in ROBOTS:
        raise ValueError(f"arm.robot {p['arm.robot']!r}: expected one of {', '.join(ROBOTS)}")
    return load_g1_arm(side, config=G1Config(waist=p["arm.waist"], velocity_scale=p["arm.velocity_scale"]))


def _poses(rot: np.ndarray, transl: np.ndarray) -> np.ndarray:
    out = np.tile(np.eye(4), (len(rot), 1, 1))
    out[:, :3, :3], out[:, :3, 3] = rot, transl
    return out


def _registered(ctx, traj, gt):
    """The trajectory's wrist carried onto the true initial object pose, as tasks/sim.py's
    `_setup` carries it for `replay` (same functions, same parameter)."""
    if ctx.params["sim.register"]:
        hoi = read_hoi(ctx.input("hoi_solve"))
        reg = initial_registration(hoi.object.poses[0], gt.object.poses[0])
        traj.wrist_rot, traj.wrist_transl = register_poses(reg, traj.wrist_rot, traj.wrist_transl)
    return traj


def _fingers(arm, traj) -> dict[str, np.ndarray]:
    """The trajectory's finger joints by the arm model's names (its hand is the Inspire the
    trajectory drives), for the IK's collision checks."""
    prefix = f"{traj.side}_hand_"
    model = {arm.model.joint(j).name for j in range(arm.model.njnt)}
    return {prefix + n: traj.q_full[:, i] for i, n in enumerate(traj.full_joint_names) if prefix + n in model}


def arm_ik(ctx):
    """Placement and whole-arm IK of the (registered) retargeted wrist trajectory."""
    traj = read_robot_traj(ctx.input("retarget_solve"))
    gt, _ = _truth(ctx)
    traj = _registered(ctx, traj, gt)
    arm = _arm(ctx, traj.side)
    wrist = _poses(traj.wrist_rot, traj.wrist_transl)
    align = gravity_alignment(gt.gravity)
    obj0 = align @ gt.object.poses[0]
    above = float(obj0[2, 3] - lowest_height([gt.object.mesh], obj0))  # origin over the resting face
    pcfg = PlacementConfig(object_above_table=above)
    placement = place_demonstration(arm, align @ wrist, obj0, pcfg)
    world_to_robot = placement.matrix() @ align
    ik = ctx.params["arm.ik"]
    result = solve_trajectory(
        arm,
        world_to_robot @ wrist,
        traj.fps,
        ArmIKConfig(pos_tol=ik["pos_tol"], rot_tol_deg=ik["rot_tol_deg"]),
        table=placement.table,
        fixed=_fingers(arm, traj),
    )
    write_arm_traj(
        ctx.out,
        ArmJointTrajectory(
            ctx.params["arm.robot"], traj.side, arm.joint_names, result.q, traj.fps, result.executable
        ),
        result,
    )
    why = {
        "unreachable_frames": int((~result.reachable).sum()),
        "collision_frames": int(result.collision.sum()),
        "limit_frames": int((~result.within_limits).sum()),
        "velocity_limited_frames": int(result.velocity_limited.sum()),
    }
    ctx.out.info.update(
        {
            "executable": result.executable,
            "robot": ctx.params["arm.robot"],
            "side": traj.side,
            "method": traj.method,
            "joint_names": arm.joint_names,
            "placement": placement.to_dict(),
            "world_to_robot": world_to_robot.tolist(),
            "object_above_table_m": round(above, 5),
            "wrist0": wrist[0].tolist(),
            **result.summary(),
            **why,
        }
    )
    log.info(
        "%s: arm %s (%.0f%% of frames ok; pos err max %.1f mm)",
        ctx.seq,
        "executable" if result.executable else "NOT executable",
        100 * result.ok.mean(),
        1000 * result.pos_err.max(),
    )


def arm_replay(ctx):
    """The arm's joint trajectory executed in MuJoCo with the replay's finger servo targets."""
    traj, truth, scene_cfg, _, index, _, ctrl, _ = _setup(ctx)
    gt = truth[0]
    ik_art = ctx.input("arm_ik")
    arm_traj = read_arm_traj(ik_art)
    info = ik_art.info
    wrist0 = np.asarray(info["wrist0"], np.float64)
    gap = float(np.linalg.norm(wrist0[:3, 3] - traj.wrist_transl[0]))
    if arm_traj.n_frames != traj.n_frames or gap > WRIST_TOL:
        raise ValueError(
            f"{ctx.seq}: arm_ik solved {arm_traj.n_frames} frames from a wrist {1000 * gap:.3f} mm "
            f"off this replay's ({traj.n_frames} frames): its sim.register differs"
        )
    arm = _arm(ctx, traj.side)
    if arm.joint_names != arm_traj.joint_names:
        raise ValueError(
            f"{ctx.seq}: arm_ik's joints {arm_traj.joint_names} are not the arm's {arm.joint_names}"
        )
    placement = Placement.from_dict(info["placement"])
    hand = load_robot_hand(traj.hand, side=traj.side)
    parts = read_parts(ctx.input("gt_convex"))
    scene = build_arm_scene(
        arm,
        hand,
        parts,
        gt.object.poses[0],
        gt.gravity,
        np.asarray(info["world_to_robot"]),
        placement.table,
        index.ctrl_joints,
        scene_cfg,
        ArmSimConfig(**ctx.params["arm.sim"]),
        object_name=gt.object.name,
    )
    ref = make_reference(traj, index, gt.object.poses, ctrl=ctrl)  # the replay's servo targets
    ex, rec = run_arm(
        scene, arm, arm_traj.q, traj.q_full, traj.full_joint_names, ref.ctrl, gt.object.poses, traj.fps
    )
    T = len(rec.q)
    ctx.out.write_table(
        "arm_executed",
        {
            "frame": np.arange(T, dtype=np.int64),
            "q": rec.q,
            "q_des": rec.q_des,
            "base_pos_err_mm": 1000.0 * rec.base_pos_err,
            "base_rot_err_deg": rec.base_rot_err_deg,
            "robot_contacts": rec.robot_contacts.astype(np.int64),
        },
        {"joints": ",".join(rec.joints)},
    )
    err = rec.base_pos_err[np.isfinite(rec.base_pos_err)]
    ctx.out.info.update(
        {
            "executable": bool(info["executable"]),
            "arm_tracking_max_mm": round(1000 * float(err.max()), 3) if len(err) else None,
            "arm_tracking_mean_mm": round(1000 * float(err.mean()), 3) if len(err) else None,
            "table_top_m": round(scene.table_top, 5),
            "robot_contact_frames": int((rec.robot_contacts > 0).sum()),  # arm/body on object/table
        }
    )
    _finish(ctx, ex, truth, "arm_replay", traj.method)


ARM_CSV = (
    "seq",
    "method",
    "executable",
    "pos_err_max_mm",
    "rot_err_max_deg",
    "lifted",
    "success_relaxed",
    "success_strict",
    "replay_lifted",
    "replay_success_relaxed",
    "replay_success_strict",
)
_OUTCOME = ("lifted", "success_relaxed", "success_strict")


def _method(label: str, method: str) -> tuple[str, str]:
    variant, seq = label.split("/", 1) if "/" in label else ("full", label)
    return seq, method if variant in ("full", method) else f"{method}/{variant}"


def _outcomes(art) -> list[int | None]:
    t = art.table("metrics")
    return [int(v) if v == v else None for v in (float(t[k][0]) for k in _OUTCOME)]


def arm_eval(ctx):
    """arm_success.csv: per (sequence, method), the arm's verdict and IK errors, the arm
    replay's lifted / success, and the floating-wrist replay's beside them."""
    ik, sim, replay = ctx.input("arm_ik"), ctx.input("arm_replay"), ctx.input("replay")
    rows = []
    for label in sorted(ik):
        info = ik[label].info
        seq, method = _method(label, str(info.get("method", "")))
        table = read_arm_ik(ik[label])
        rows.append(
            [
                seq,
                method,
                bool(info["executable"]),
                float(table["pos_err_mm"].max()),
                float(table["rot_err_deg"].max()),
                *_outcomes(sim[label]),
                *_outcomes(replay[label]),
            ]
        )
    ctx.out.write_csv(
        "arm_success.csv",
        list(ARM_CSV),
        [["" if v is None else int(v) if isinstance(v, bool) else v for v in r] for r in rows],
        float_format="{:.3f}",
    )
    n = len(rows)
    if n:
        ex = sum(r[2] for r in rows)

        def count(i: int) -> int:
            return sum(1 for r in rows if r[i] == 1)

        log.info(
            "arm: executable %d/%d; arm_replay lifted %d, relaxed %d, strict %d; replay lifted %d, "
            "relaxed %d, strict %d (of %d)",
            ex,
            n,
            count(5),
            count(6),
            count(7),
            count(8),
            count(9),
            count(10),
            n,
        )
    ctx.out.info.update({"sequences": n, "executable": sum(r[2] for r in rows)})


__all__ = ["arm_eval", "arm_ik", "arm_replay"]
