"""Contact-consistent HOI reconstruction as pipeline tasks (paper Sec. III-A). Thin: the
library computes; these functions read artifacts, call it, and write tables."""

import numpy as np

from c2dex_flow.contacts.observe import ContactObservations, observe_contacts
from c2dex_flow.contacts.segments import stable_segments, wrist_in_object
from c2dex_flow.contacts.stable import frame_targets, framewise_targets, stable_contacts
from c2dex_flow.geometry import ObjectModel
from c2dex_flow.hand import load_human_hand
from c2dex_flow.hand.trajectory import pose_hand, trajectory_keypoints
from c2dex_flow.hoi.solve import HOISolveConfig, solve_hoi
from c2dex_flow.io.hoi import read_hoi, write_hoi
from c2dex_flow.metrics.contact import (
    contact_jitter,
    contact_switches,
    observed_vertices,
    penetration,
    to_object_frame,
)
from c2dex_flow.metrics.pose import mpjpe, pa_mpjpe


def _hand_model(track):
    return load_human_hand(track.hand.backend, side=track.hand.side)


def _hand_to_object(track) -> np.ndarray:
    """(T, 4, 4) the hand's wrist pose in the object frame."""
    wrist = trajectory_keypoints(_hand_model(track), track.hand)[:, 0]
    return wrist_in_object(track.hand.rot, wrist, track.object.poses)


def contact_obs(ctx):
    track = read_hoi(ctx.input("perception"))
    out = pose_hand(_hand_model(track), track.hand.pose, track.hand.betas, track.hand.rot, track.hand.transl)
    obs = observe_contacts(out.vertices.numpy().astype(np.float64), out.normals.numpy().astype(np.float64),
                           out.faces.numpy(), track.object.mesh, track.object.poses, track.camera,
                           ctx.params["contacts.gamma_n"], ctx.params["contacts.max_distance"],
                           valid=track.hand.valid & track.object.valid)
    ctx.out.info["observations"] = int(len(obs.frame))
    return {"table": {"frame": obs.frame, "vertex": obs.vertex, "point_cam": obs.point_cam.reshape(-1, 3),
                      "point_canonical": obs.point_canonical.reshape(-1, 3), "score": obs.score}}


def segments(ctx):
    track = read_hoi(ctx.input("perception"))
    segs = stable_segments(track.hand.pose, _hand_to_object(track), ctx.params["segments.eps_theta"],
                           ctx.params["segments.eps_trans"], ctx.params["segments.eps_rot"],
                           smooth=ctx.params["segments.smooth"], valid=track.hand.valid)
    starts = np.array([a for a, _ in segs], np.int64)
    ends = np.array([b for _, b in segs], np.int64)
    ctx.out.info["segments"] = len(segs)
    return {"table": {"segment": np.arange(len(segs)), "start": starts, "end": ends}}


def _segments(artifact) -> list[tuple[int, int]]:
    t = artifact.table()
    return [(int(a), int(b)) for a, b in zip(t["start"], t["end"], strict=True)]


def _observations(artifact) -> ContactObservations:
    t = artifact.table()
    return ContactObservations(t["frame"], t["vertex"], t["point_cam"].reshape(-1, 3),
                               t["point_canonical"].reshape(-1, 3), t["score"])


def stable(ctx):
    track = read_hoi(ctx.input("perception"))
    obs = _observations(ctx.input("contact_obs"))
    segs = _segments(ctx.input("segments"))
    if ctx.params["contacts.stabilize"]:
        st = stable_contacts(obs, segs, ctx.params["contacts.dbscan_eps"], ctx.params["contacts.min_samples"])
        frame, vertex, target = frame_targets(st, segs, track.object.poses)
        if ctx.params["contacts.fill_unstable"]:  # frames no stable segment covers: observed targets
            f2, v2, x2 = framewise_targets(obs, track.object.poses)
            free = ~np.isin(f2, frame)
            frame, vertex = np.concatenate([frame, f2[free]]), np.concatenate([vertex, v2[free]])
            target = np.concatenate([np.asarray(target).reshape(-1, 3), np.asarray(x2).reshape(-1, 3)[free]])
        ctx.out.write_table("stable", {"segment": st.segment, "vertex": st.vertex,
                                       "point_canonical": st.point_canonical.reshape(-1, 3),
                                       "support": st.support, "spread": st.spread})
    else:  # the "w/o CC" ablation: every frame-wise observation is a target
        frame, vertex, target = framewise_targets(obs, track.object.poses)
    ctx.out.info["targets"] = int(len(frame))
    ctx.out.write_table("targets", {"frame": np.asarray(frame, np.int64),
                                    "vertex": np.asarray(vertex, np.int64),
                                    "target": np.asarray(target, np.float64).reshape(-1, 3)})


def hoi_solve(ctx):
    track = read_hoi(ctx.input("perception"))
    t = ctx.input("stable_contacts").table("targets")
    cfg = HOISolveConfig(**ctx.params["hoi"])
    model = ObjectModel.from_trimesh(track.object.mesh, name=track.object.name)
    result = solve_hoi(_hand_model(track), track.hand, model, track.object.poses,
                       (t["frame"], t["vertex"], t["target"].reshape(-1, 3)), cfg)
    track.hand = result.hand
    write_hoi(ctx.out, track)
    ctx.out.info.update({"loss_curve": result.loss_curve, "wall_s": result.wall_s,
                         "per_iteration_s": result.per_iteration_s})


def _stage_metrics(hand_model, model, track, gt, segs, held) -> dict:
    verts = pose_hand(hand_model, track.hand.pose, track.hand.betas, track.hand.rot,
                      track.hand.transl).vertices.numpy().astype(np.float64)
    local = to_object_frame(verts, track.object.poses)
    import torch

    with torch.no_grad():
        sdf = model.sdf(torch.as_tensor(local, dtype=torch.float32)).numpy().astype(np.float64)
    pen_max, pen_frac = penetration(sdf)
    row = {"pen_max_mm": 1e3 * pen_max, "pen_frac_5mm": pen_frac,
           "jitter_mm": 1e3 * contact_jitter(local, segs, held),
           "switches": contact_switches(sdf), "mpjpe_mm": float("nan"), "pmpjpe_mm": float("nan")}
    if gt is not None:
        kp, kp_gt = trajectory_keypoints(hand_model, track.hand), trajectory_keypoints(hand_model, gt.hand)
        row["mpjpe_mm"], row["pmpjpe_mm"] = 1e3 * mpjpe(kp, kp_gt), 1e3 * pa_mpjpe(kp, kp_gt)
    return row


def hoi_eval(ctx):
    init = read_hoi(ctx.input("perception"))
    solved = read_hoi(ctx.input("hoi_solve"))
    gt_art = ctx.inputs.get("ground_truth")
    gt = read_hoi(gt_art) if gt_art is not None else None
    segs = _segments(ctx.input("segments"))
    obs = ctx.input("contact_obs").table(columns=["frame", "vertex"])
    held = observed_vertices(obs["frame"], obs["vertex"], segs)
    hand_model = _hand_model(init)
    model = ObjectModel.from_trimesh(init.object.mesh, name=init.object.name)
    rows = {"init": _stage_metrics(hand_model, model, init, gt, segs, held),
            "solved": _stage_metrics(hand_model, model, solved, gt, segs, held)}
    columns = {"stage": list(rows)}
    for key in rows["init"]:
        columns[key] = np.array([rows[s][key] for s in rows], np.float64)
    return {"table": columns}


def hoi_metrics(ctx):
    lines = ["seq,variant,stage,pen_max_mm,pen_frac_5mm,jitter_mm,switches,mpjpe_mm,pmpjpe_mm"]
    for label, art in sorted(ctx.input("hoi_eval").items()):
        variant, seq = label.split("/", 1)
        t = art.table()
        for i, stage in enumerate(t["stage"]):
            values = [t[k][i] for k in ("pen_max_mm", "pen_frac_5mm", "jitter_mm", "switches", "mpjpe_mm",
                                        "pmpjpe_mm")]
            lines.append(",".join([seq, variant, stage] + [f"{v:.4f}" for v in values]))
    ctx.out.path("hoi_metrics.csv").write_text("\n".join(lines) + "\n")
