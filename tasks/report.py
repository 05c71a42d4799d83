"""The per-sequence report (issue 11, docs/report.md): overlay video, contact heat map, error
curves, the physics timeline (object rise, hand forces, contacts), a rerun recording and a
summary. Thin: `c2dex_flow.report` draws and writes.

The robot hand shown is the executed one (`rl_refine`, else `replay`) when a simulation ran,
else the retargeted trajectory. Ground truth (with its `truth` artifact) and replay are optional
inputs: an own video (no ground truth, hence no simulation) still gets its overlay, heat map,
recording and penetration curves (against the estimated object). A capture without video (no
`frames`) gets the same report drawn over a blank canvas. The refinement is read only
where it was trained (`if_computed:`, `c2dex run rl`): a report never trains it, and says "not
computed" otherwise.
"""

import logging

import cv2
import numpy as np

from c2dex_flow.geometry import ObjectModel
from c2dex_flow.hand import load_track_hand
from c2dex_flow.hand.trajectory import pose_hand
from c2dex_flow.io.arm_traj import read_arm_ik, read_arm_traj
from c2dex_flow.io.executed import read_executed
from c2dex_flow.io.hoi import read_hoi
from c2dex_flow.io.poses import pose_matrix
from c2dex_flow.io.robot_traj import read_robot_traj
from c2dex_flow.io.truth import read_truth
from c2dex_flow.joints import joint_columns
from c2dex_flow.metrics.execution import EXECUTION_COLUMNS
from c2dex_flow.report.curves import (
    Curve,
    ErrorCurves,
    contact_frequency,
    hand_penetration,
    object_errors,
    physics_of,
    robot_penetration,
)
from c2dex_flow.report.overlay import write_overlay
from c2dex_flow.report.plots import arm_tracking_plot, contact_heatmap, error_plots, physics_timeline
from c2dex_flow.report.rrd import RecordingConfig, write_recording
from c2dex_flow.report.scene import ReportScene, robot_track
from c2dex_flow.robot import load_robot_hand
from c2dex_flow.robot.arm import load_g1_arm
from c2dex_flow.sim.scene import FINGERS

log = logging.getLogger("c2dex_flow.tasks.report")
STAGES = (("rl_refine", "rl"), ("replay", "replay"))   # preferred executed trajectory first


def _executed(ctx):
    """{label: Executed} of the simulation stages that ran, best first, their metrics rows, and
    the grasp diagnosis of the plan they executed (its manifest: pad gaps at the grasp onset,
    opposition; docs/sim.md)."""
    out, metrics, grasp = {}, {}, {}
    for name, label in STAGES:
        art = ctx.input(name)
        if art is not None:
            out[label] = read_executed(art)
            t = art.table("metrics")
            metrics[label] = {k: float(t[k][0]) for k in EXECUTION_COLUMNS}
            grasp = grasp or {k: art.info[k] for k in ("opposition", "onset_gap_mm") if k in art.info}
    return out, metrics, grasp


def _stages(executed: dict, truth) -> dict[str, str]:
    """What the report says of each simulation stage: shown, not computed (the refinement is
    read only where trained) or unavailable (no ground truth, so no simulation)."""
    return {label: "shown" if label in executed else "unavailable (no ground truth)" if truth is None
            else "not computed" for _, label in STAGES}


BLANK = 48   # grey level of the canvas a capture without video is drawn on


def _frames(art) -> list[str]:
    names = sorted(n for n in art.files() if n.startswith("frames/"))
    if not names:
        raise ValueError("the frames artifact has no frames/ images")
    return names


def _images(frames_art, names: list[str], camera, n: int):
    """The `n` frames to draw over: the decoded video's, else a blank canvas of the camera's size."""
    if frames_art is None:
        return (np.full((camera.height, camera.width, 3), BLANK, np.uint8) for _ in range(n))
    return (_read_frame(frames_art.file(name)) for name in names)


def report(ctx):
    solved = read_hoi(ctx.input("hoi_solve"))
    gt_art = ctx.input("ground_truth")
    judged = read_truth(ctx.input("truth"), gt_art) if gt_art is not None else None  # the truth artifact
    truth = judged.track if judged is not None else None
    traj = read_robot_traj(ctx.input("retarget_solve"))
    targets = ctx.input("stable_contacts").table("targets")
    executed, metrics, grasp = _executed(ctx)
    stages = _stages(executed, truth)
    missing = "; ".join(f"{label}: {state}" for label, state in stages.items() if state != "shown")
    frames_art = ctx.input("frames")
    T = solved.n_frames
    names = _frames(frames_art) if frames_art is not None else []
    if frames_art is not None and len(names) != T:
        raise ValueError(f"{ctx.seq}: {len(names)} frames, the HOI track has {T}")

    hand = load_track_hand(solved.hand.backend, solved.hand.side, ctx.params["hand.mano_dir"], ctx.root)
    robot = load_robot_hand(traj.hand, side=traj.side)
    exec_label, ex = next(iter(executed.items()), ("", None))
    if ex is not None:
        robot_view = robot_track(robot, joint_columns(ex.joint_names, ex.q, robot.joint_names),
                                 ex.wrist_rot, ex.wrist_transl, exec_label)
    else:
        robot_view = robot_track(robot, traj.q, traj.wrist_rot, traj.wrist_transl, "retargeted")
    exec_poses = pose_matrix(ex.obj_rot, ex.obj_transl) if ex is not None else None
    human = pose_hand(hand, solved.hand.pose, solved.hand.betas, solved.hand.rot, solved.hand.transl)
    scene = ReportScene(
        seq=ctx.seq, variant=ctx.variant, fps=solved.fps, camera=solved.camera,
        object_mesh=solved.object.mesh, object_poses=solved.object.poses,
        hand_vertices=human.vertices.numpy().astype(np.float64),  # one forward for both
        hand_faces=hand.faces.numpy(), hand_keypoints=human.keypoints.numpy().astype(np.float64),
        robot=robot_view, contact_frame=np.asarray(targets["frame"], np.int64),
        contact_point=np.asarray(targets["target"], np.float64).reshape(-1, 3),
        executed_poses=exec_poses, executed_label=exec_label,
        truth_poses=truth.object.poses if truth is not None else None,
        truth_mesh=truth.object.mesh if truth is not None else None)

    # error curves: object error of each executed trajectory; penetration of both hands
    curves = ErrorCurves(reference="truth" if truth is not None else "estimate")
    if truth is not None:
        curves.position_m, curves.rotation_rad = object_errors(
            {k: pose_matrix(e.obj_rot, e.obj_transl) for k, e in executed.items()}, truth.object.poses)
    if judged is not None:   # the true object's SDF grid, built once per sequence by `truth`
        model, ref_poses = judged.model, truth.object.poses
    else:
        model, ref_poses = ObjectModel.from_trimesh(solved.object.mesh, name=solved.object.name), \
            solved.object.poses
    curves.penetration_m = [
        Curve("human hand (HOI solve)", hand_penetration(model, ref_poses, scene.hand_vertices)),
        Curve("robot hand (retargeted)", robot_penetration(robot, traj.q, traj.wrist_rot, traj.wrist_transl,
                                                           model, ref_poses))]

    cfg = ctx.params["report"]
    title = f"{ctx.seq} [{ctx.variant}]"
    videos = {"mp4v": ctx.out.path("overlay.mp4"), "VP80": ctx.out.path("overlay.webm")}  # webm: browsers
    n = write_overlay(videos, _images(frames_art, names, solved.camera, T), scene)
    freq = contact_frequency(solved.object.mesh.vertices, scene.contacts_canonical(), scene.contact_frame, T,
                             cfg["contact_radius"])
    contact_heatmap(ctx.out.path("contacts.png"), solved.object.mesh.vertices, freq,
                    f"{title}: contact frequency (radius {1000 * cfg['contact_radius']:.0f} mm)")
    error_plots(ctx.out.path("errors.png"), curves, title)
    gravity = truth.gravity if truth is not None else solved.gravity
    held = judged.held if judged is not None else None
    physics = physics_of(executed, gravity, FINGERS, truth.object.poses if truth is not None else None, held)
    physics_timeline(ctx.out.path("physics.png"), physics,
                     f"{title}: in the simulator" + (f" ({missing})" if missing else ""))
    arm = _arm_tracking(ctx, traj.fps, title)
    scene.arm_chain = _arm_chain(ctx)
    encoded = None if frames_art is None else (frames_art.file(nm).read_bytes() for nm in names)
    write_recording(ctx.out.path("scene.rrd"), scene, curves, encoded,
                    RecordingConfig(images=cfg["images"] and frames_art is not None))
    summary = {"seq": ctx.seq, "variant": ctx.variant, "frames": n, "robot": robot_view.label,
               "method": traj.method, "contact_targets": int(len(scene.contact_frame)),
               "contact_frames": int(len(np.unique(scene.contact_frame))),
               "max_contact_frequency": float(freq.max()) if len(freq) else 0.0,
               "penetration_reference": curves.reference, "video": frames_art is not None,
               **{f"{k}.{stage}": v for stage, row in metrics.items() for k, v in row.items()},
               **{k: v for k, v in curves.summary().items() if k.startswith("pen_max_m")},
               **physics.summary(), **grasp,
               "executed_status": {k: e.status for k, e in executed.items()},
               **{f"stage.{label}": state for label, state in stages.items()}, **arm}
    ctx.out.write_json("summary.json", summary)
    ctx.out.info.update({"frames": n, "robot": robot_view.label, "penetration_reference": curves.reference,
                         "stages": stages})
    log.info("%s: report of %d frames (robot: %s%s)", ctx.seq, n, robot_view.label,
             f"; {missing}" if missing else "")


def _arm_chain(ctx):
    """(T, k, 3) the G1 arm of `arm_ik` in the world (robot base, joint axes' anchor points,
    hand base), for the recording; None where not computed."""
    art = ctx.input("arm_ik") if "arm_ik" in ctx.inputs or "arm_ik" in ctx.if_computed else None
    if art is None:
        return None
    arm_traj = read_arm_traj(art)
    waist = "free" if any(n.startswith("waist") for n in arm_traj.joint_names) else "locked"
    arm = load_g1_arm(arm_traj.side, waist=waist)
    poses = arm.poses(arm_traj.q)
    T = arm_traj.n_frames
    pts = np.concatenate([np.zeros((T, 1, 3)), poses.anchors, poses.tip[:, None, :3, 3]], axis=1)
    robot_to_world = np.linalg.inv(np.asarray(art.info["world_to_robot"], np.float64))
    return pts @ robot_to_world[:3, :3].T + robot_to_world[:3, 3]


def _arm_tracking(ctx, fps: float, title: str) -> dict:
    """arm_tracking.png (issue 25): the G1 arm's hand-base tracking error, IK and simulated,
    where `arm_ik` / `arm_replay` were computed (`if_computed:`: a report never runs them);
    their summary numbers for summary.json."""
    ik_art, sim_art = (ctx.input(n) if n in ctx.inputs or n in ctx.if_computed else None
                       for n in ("arm_ik", "arm_replay"))   # (a pipeline.yaml without the arm tasks)
    ik = read_arm_ik(ik_art) if ik_art is not None else None
    sim = sim_art.table("arm_executed") if sim_art is not None else None
    arm_tracking_plot(ctx.out.path("arm_tracking.png"), fps, ik, sim,
                      f"{title}: G1 arm tracking of the hand base")
    out = {"arm.ik": "shown" if ik is not None else "not computed",
           "arm.replay": "shown" if sim is not None else "not computed"}
    if ik_art is not None:
        out.update({"arm.executable": bool(ik_art.info["executable"]),
                    "arm.pos_err_max_mm": float(np.max(ik["pos_err_mm"]))})
    if sim_art is not None:
        out.update({f"arm_replay.{k}": float(sim_art.info[k])
                    for k in ("lifted", "success_relaxed", "success_strict")
                    if sim_art.info.get(k) is not None})
    return out


__all__ = ["report"]


def _read_frame(path) -> np.ndarray:
    """A video frame image (BGR); a one-line error names one OpenCV cannot decode."""
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise ValueError(f"{path}: not an image OpenCV can decode")
    return image
