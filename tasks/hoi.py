"""Contact-consistent HOI reconstruction as pipeline tasks (paper Sec. III-A), and its evaluation
against the ground truth. Thin: the library computes; these functions read artifacts, call it,
and write tables."""

import numpy as np
from c2dex_tasks.objects import note_repair, read_parts
from c2dex_tasks.provenance import generator

from c2dex_flow.contacts.observe import ContactObservations, observe_contacts
from c2dex_flow.contacts.segments import hand_segments
from c2dex_flow.contacts.stable import frame_targets, framewise_targets, stable_contacts
from c2dex_flow.geometry import ObjectModel
from c2dex_flow.geometry.camera import camera_centres
from c2dex_flow.hand import load_track_hand
from c2dex_flow.hand.trajectory import pose_hand, trajectory_keypoints
from c2dex_flow.hoi.contact_causes import SWAPS, ChainConfig, contact_causes
from c2dex_flow.hoi.evaluate import EvalConfig, score_contacts, score_hand, score_truth
from c2dex_flow.hoi.solve import MM, HOISolveConfig, solve_hoi
from c2dex_flow.io.hoi import read_held_labels, read_hoi, write_hoi
from c2dex_flow.io.truth import Truth, read_truth, write_truth
from c2dex_flow.report.tables import markdown_table, method_means
from c2dex_flow.sim.displacement import SDConfig


def _hand_model(ctx, track):
    return load_track_hand(track.hand.backend, track.hand.side, ctx.params["hand.mano_dir"], ctx.root)


def contact_obs(ctx):
    return _contact_obs(ctx, "perception")


def gt_contact_obs(ctx):
    """`contact_obs` on the ground-truth track (Table III's input; the same code)."""
    return _contact_obs(ctx, "ground_truth")


def _contact_obs(ctx, track_input: str) -> dict:
    track = read_hoi(ctx.input(track_input))
    out = pose_hand(_hand_model(ctx, track), track.hand.pose, track.hand.betas, track.hand.rot,
                    track.hand.transl)
    obs = observe_contacts(out.vertices.numpy().astype(np.float64), out.normals.numpy().astype(np.float64),
                           out.faces.numpy(), track.object.mesh, track.object.poses, track.camera,
                           ctx.params["contacts.gamma_n"], ctx.params["contacts.max_distance"],
                           hit=ctx.params["contacts.hit"], depth_window=ctx.params["contacts.depth_window"],
                           depth_quantile=ctx.params["contacts.depth_quantile"],
                           valid=track.hand.valid & track.object.valid)
    ctx.out.info["observations"] = int(len(obs.frame))
    return {"table": obs.columns()}


def segments(ctx):
    return _segments_of(ctx, "perception")


def gt_segments(ctx):
    """`segments` on the ground-truth track (the same code)."""
    return _segments_of(ctx, "ground_truth")


def _segments_of(ctx, track_input: str) -> dict:
    track = read_hoi(ctx.input(track_input))
    wrist = trajectory_keypoints(_hand_model(ctx, track), track.hand)[:, 0]
    p = ctx.params
    segs = hand_segments(track.hand.pose, track.hand.rot, wrist, track.object.poses,
                         camera_centres(track.camera.world_to_cam, len(wrist)), p["segments.eps_theta"],
                         p["segments.eps_trans"], p["segments.eps_rot"], smooth=p["segments.smooth"],
                         valid=track.hand.valid, eps_depth=p["segments.eps_depth"])
    starts = np.array([a for a, _ in segs], np.int64)
    ends = np.array([b for _, b in segs], np.int64)
    ctx.out.info["segments"] = len(segs)
    return {"table": {"segment": np.arange(len(segs)), "start": starts, "end": ends}}


def _segments(artifact) -> list[tuple[int, int]]:
    t = artifact.table()
    return [(int(a), int(b)) for a, b in zip(t["start"], t["end"], strict=True)]


def stable(ctx):
    _stable_of(ctx, "perception", "contact_obs", "segments")


def gt_stable(ctx):
    """`stable_contacts` on the ground-truth track, from `gt_contact_obs` and `gt_segments`: the
    same observation → segments → DBSCAN code and parameters as the perception chain."""
    _stable_of(ctx, "ground_truth", "gt_contact_obs", "gt_segments")


def _stable_of(ctx, track_input: str, obs_input: str, segments_input: str) -> None:
    track = read_hoi(ctx.input(track_input))
    obs = ContactObservations.from_columns(ctx.input(obs_input).table())
    segs = _segments(ctx.input(segments_input))
    if ctx.params["contacts.stabilize"]:
        st = stable_contacts(obs, segs, ctx.params["contacts.dbscan_eps"], ctx.params["contacts.min_samples"],
                             ctx.params["contacts.min_support"])
        frame, vertex, target = frame_targets(st, segs, track.object.poses)
        if ctx.params["contacts.fill_unstable"]:  # frames no stable segment covers: observed targets
            f2, v2, x2 = framewise_targets(obs, track.object.poses)
            free = ~np.isin(f2, frame)
            frame, vertex = np.concatenate([frame, f2[free]]), np.concatenate([vertex, v2[free]])
            target = np.concatenate([np.asarray(target).reshape(-1, 3), np.asarray(x2).reshape(-1, 3)[free]])
        ctx.out.write_table("stable", st.columns())
        ctx.out.info["stable_contacts"] = len(st)
    else:  # the "w/o CC" ablation: every frame-wise observation is a target
        frame, vertex, target = framewise_targets(obs, track.object.poses)
    ctx.out.info["targets"] = int(len(frame))
    ctx.out.write_table("targets", {"frame": np.asarray(frame, np.int64),
                                    "vertex": np.asarray(vertex, np.int64),
                                    "target": np.asarray(target, np.float64).reshape(-1, 3)})


def hoi_solve(ctx):
    track = read_hoi(ctx.input("perception"))
    params = dict(ctx.params["hoi"])
    if not params.pop("refine"):  # the keypoint pipelines of Table I: the imported HOI, unrefined
        write_hoi(ctx.out, track)
        ctx.out.info["refined"] = False
        return
    t = ctx.input("stable_contacts").table("targets")
    cfg = HOISolveConfig(**params)
    model = ObjectModel.from_trimesh(track.object.mesh, name=track.object.name)
    note_repair(ctx, model)
    result = solve_hoi(_hand_model(ctx, track), track.hand, model, track.object.poses,
                       (t["frame"], t["vertex"], t["target"].reshape(-1, 3)), cfg,
                       camera_centres=camera_centres(track.camera.world_to_cam, track.n_frames))
    track.hand = result.hand
    if result.object_poses is not None:  # hoi.refine_object: the object's pose shared the correction
        shift = np.linalg.norm(result.object_poses[:, :3, 3] - track.object.poses[:, :3, 3], axis=1)
        track.object.poses = result.object_poses
        ctx.out.info.update({"object_shift_mm_mean": float(MM * shift.mean()),
                             "object_shift_mm_max": float(MM * shift.max())})
    write_hoi(ctx.out, track)
    ctx.out.info.update({"loss_curve": result.loss_curve, "wall_s": result.wall_s,
                         "per_iteration_s": result.per_iteration_s})


# -- evaluation against the ground truth --------------------------------------------------------

def _eval_config(ctx) -> EvalConfig:
    return EvalConfig(sd_frames=ctx.params["eval.sd_frames"], cd_frames=ctx.params["eval.cd_frames"],
                      sd=SDConfig(**ctx.params["sim.sd"]))


def build_truth(ctx):
    """The ground truth as the evaluations judge against it, built once per sequence whatever
    the variants: the true object's SDF grid and the true hand pass (c2dex_flow/io/truth.py)."""
    art = ctx.input("ground_truth")
    track = read_hoi(art)
    built = Truth.build(_hand_model(ctx, track), track, held_labels=read_held_labels(art))
    write_truth(ctx.out, built, art.digest)
    ctx.out.info.update({"contacts": int(built.contact.sum()), "held_frames": int(built.held.sum()),
                         "sdf_nodes": int(built.model.sdf_grid.values.size)})


def _truth(ctx) -> Truth:
    """The `truth` artifact with the convex parts of the true object (simulation displacement)."""
    return read_truth(ctx.input("truth"), ctx.input("ground_truth"), read_parts(ctx.input("gt_convex")))


def _rows(rows: dict[str, dict[str, float]]) -> dict[str, object]:
    columns: dict[str, object] = {"stage": list(rows)}
    keys = list(next(iter(rows.values())))
    for key in keys:
        columns[key] = np.array([rows[s].get(key, np.nan) for s in rows], np.float64)
    return columns


def init_eval(ctx):
    """The imported estimate (`init`) and the ground-truth hand itself (`truth`, the floor)."""
    init = read_hoi(ctx.input("perception"))
    hand_model = _hand_model(ctx, init)
    truth = _truth(ctx)
    cfg = _eval_config(ctx)
    estimate = ObjectModel.from_trimesh(init.object.mesh, name=init.object.name)
    return {"table": _rows({"init": score_hand(hand_model, init, truth, cfg, estimate),
                            "truth": score_truth(hand_model, truth, cfg)})}


def hoi_eval(ctx):
    """The solved hand of this variant and the contacts it was solved towards."""
    solved = read_hoi(ctx.input("hoi_solve"))
    hand_model = _hand_model(ctx, solved)
    truth = _truth(ctx)
    art = ctx.input("stable_contacts")
    t = art.table("targets")
    n_stable = int(art.info.get("stable_contacts", 0))  # (segment, vertex) rows; 0 for w/o CC
    obs = ctx.input("contact_obs").table(columns=["frame", "vertex"])
    estimate = ObjectModel.from_trimesh(solved.object.mesh, name=solved.object.name)
    row = score_hand(hand_model, solved, truth, _eval_config(ctx), estimate)
    row.update(score_contacts((t["frame"], t["vertex"], t["target"].reshape(-1, 3)), n_stable,
                              (obs["frame"], obs["vertex"]), truth))
    return {"table": {**_rows({"solved": row}), "generator": [generator(ctx.source)]}}


METRIC_COLUMNS = ["pen_max_mm", "pen_frac_5mm", "contact_precision", "contact_recall", "contact_f1",
                  "target_err_mm", "n_stable_contacts", "mpjpe_mm", "rr_mpjpe_mm", "pmpjpe_mm",
                  "obj_mpjpe_mm", "obj_depth_mm", "obj_t_depth_mm", "jitter_mm", "sd_cm", "cd_cm2", "f5_pct",
                  "obs_precision", "obs_recall", "target_precision", "target_recall", "est_pen_max_mm"]


def hoi_metrics(ctx):
    """One row per (sequence, variant, stage): `init` and `truth` from `init_eval` (shared by the
    variants), `solved` from each variant's `hoi_eval`."""
    rows = []
    for name in ("init_eval", "hoi_eval"):
        for label, art in sorted(ctx.input(name).items()):
            variant, seq = label.split("/", 1)
            t = art.table()
            for i, stage in enumerate(t["stage"]):
                rows.append([seq, variant, stage] + [float(t[k][i]) if k in t else float("nan")
                                                      for k in METRIC_COLUMNS])
    order = {"truth": 0, "init": 1, "solved": 2}
    rows.sort(key=lambda r: (r[0], r[1], order.get(r[2], 3)))
    ctx.out.write_csv("hoi_metrics.csv", ["seq", "variant", "stage", *METRIC_COLUMNS], rows)


# -- where the wrong contact observations come from (issue 23) ---------------------------------

def _chain_config(ctx) -> ChainConfig:
    seg = ctx.params["segments"]
    return ChainConfig(gamma_n=ctx.params["contacts.gamma_n"],
                       max_distance=ctx.params["contacts.max_distance"],
                       depth_window=ctx.params["contacts.depth_window"],
                       depth_quantile=ctx.params["contacts.depth_quantile"],
                       hit=ctx.params["contacts.hit"], dbscan_eps=ctx.params["contacts.dbscan_eps"],
                       min_samples=ctx.params["contacts.min_samples"],
                       min_support=ctx.params["contacts.min_support"], eps_theta=seg["eps_theta"],
                       eps_trans=seg["eps_trans"], eps_rot=seg["eps_rot"], smooth=seg["smooth"],
                       eps_depth=seg["eps_depth"])


def contact_cause_eval(ctx):
    """The contact chain re-run with one input swapped for the truth at a time, scored against
    the true contacts, and the estimate's wrong observations binned (c2dex_flow/hoi/contact_causes.py)."""
    estimate = read_hoi(ctx.input("perception"))
    gt_art = ctx.input("ground_truth")
    truth = read_truth(ctx.input("truth"), gt_art)
    rows, bins = contact_causes(_hand_model(ctx, estimate), estimate, read_hoi(gt_art), truth,
                                _chain_config(ctx))
    ctx.out.info.update({"estimate_target_precision": rows["estimate"]["target_precision"], **bins})
    columns = _rows(rows)
    columns.update({k: np.full(len(rows), v) for k, v in bins.items()})
    return {"table": columns}


CAUSE_COLUMNS = ["obs_precision", "obs_recall", "target_precision", "target_recall", "target_err_mm",
                 "wrong_removed", "observations", "n_stable_contacts", "segments"]


def contact_causes_table(ctx):
    """Per swap, the NaN-free means over the sequences (and each sequence's row):
    results/<dataset>/contact_causes.{csv,md}."""
    evals = sorted(ctx.input("contact_cause_eval").items())
    per_seq = {label.split("/", 1)[1]: art.table() for label, art in evals}
    if not per_seq:
        raise ValueError("contact_causes: no sequence has a contact_cause_eval")
    rows, by_swap = [], {swap: [] for swap in SWAPS}
    for seq, t in per_seq.items():
        for i, swap in enumerate(t["stage"]):
            rows.append([seq, swap] + [float(t[k][i]) for k in CAUSE_COLUMNS])
            by_swap[swap].append({k: float(t[k][i]) for k in t if k != "stage"})
    ctx.out.write_csv("contact_causes.csv", ["seq", "swap", *CAUSE_COLUMNS], rows)
    bin_keys = [k for k in by_swap["estimate"][0] if k.startswith("wrong_") and k != "wrong_removed"]
    n = len(per_seq)
    text = markdown_table(["swap", "n", *CAUSE_COLUMNS], method_means(by_swap, CAUSE_COLUMNS, SWAPS),
                          f"Contact observations and targets against the truth, one input swapped for the "
                          f"truth at a time; NaN-free means over {n} sequences of `{ctx.dataset}`.", digits=3)
    bins = method_means({"estimate": by_swap["estimate"]}, bin_keys)
    text += "\n" + markdown_table(["", "n", *bin_keys], bins,
                                  "The estimate's wrong observations by the true vertex's distance from "
                                  "the true surface (shares; means over sequences).", digits=3)
    ctx.out.path("contact_causes.md").write_text(text)
