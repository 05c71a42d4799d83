"""HOI-solve benchmark: wall time per sequence and per iteration, and the ratio of one
iteration to one bare forward+backward of the hand model on the same frames (goal ≤ 2), for
the solve's fused path and for the plain autograd reference, with both final losses.

Runs on a SynthHOI sequence (generated into a temporary folder), with the pipeline's
contact targets (observations → segments → DBSCAN stable contacts) and solve settings, all
read from pipeline.yaml's `params`, and writes
results/bench/hoi.json. Medians over `--repeats` runs of `--iterations` each.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from dataclasses import fields
from pathlib import Path

import numpy as np
import torch
import yaml
from report import write_result

from c2dex_flow.contacts.observe import observe_contacts
from c2dex_flow.contacts.segments import hand_segments
from c2dex_flow.contacts.stable import frame_targets, stable_contacts
from c2dex_flow.geometry import ObjectModel
from c2dex_flow.geometry.camera import camera_centres
from c2dex_flow.hand import load_human_hand
from c2dex_flow.hand.trajectory import pose_hand, trajectory_keypoints
from c2dex_flow.hoi.solve import HOISolveConfig, solve_hoi
from c2dex_flow.io.upstream import UpstreamPaths, load_upstream
from c2dex_flow.runtime import torch_threads
from c2dex_flow.synth.config import SynthConfig
from c2dex_flow.synth.generate import generate_sequence
from c2dex_flow.synth.layout import SequencePaths


def bare_hand_ms(hand, track, repeats: int) -> float:
    f32 = torch.float32
    pose = torch.as_tensor(track.hand.pose, dtype=f32).requires_grad_(True)
    rot = torch.as_tensor(track.hand.rot, dtype=f32).requires_grad_(True)
    transl = torch.as_tensor(track.hand.transl, dtype=f32).requires_grad_(True)
    betas = torch.as_tensor(track.hand.betas, dtype=f32)
    times = []
    with torch_threads(1):
        for i in range(repeats + 3):
            start = time.perf_counter()
            hand(pose, betas, rot, transl).vertices.sum().backward()
            if i >= 3:
                times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times)


def _sequence_with_targets(hand, seed: int, params: dict):
    """A SynthHOI soup-can sequence of `seed` and its stable-contact targets (pipeline settings)."""
    with tempfile.TemporaryDirectory(prefix="c2dex-hoi-") as tmp:
        cfg = SynthConfig(n=1, seed=seed, objects=("005_tomato_soup_can",))
        generate_sequence(Path(tmp), 0, cfg, hand)
        p = SequencePaths(Path(tmp) / "seq_0000")
        track = load_upstream(UpstreamPaths(p.dynhamr, p.sam3d, p.ob_in_cam), fps=cfg.fps)
    c, sg = params["contacts"], params["segments"]
    h = track.hand
    out = pose_hand(hand, h.pose, h.betas, h.rot, h.transl)
    obs = observe_contacts(out.vertices.numpy().astype(np.float64), out.normals.numpy().astype(np.float64),
                           out.faces.numpy(), track.object.mesh, track.object.poses, track.camera,
                           c["gamma_n"], c["max_distance"], hit=c["hit"])
    wrist = trajectory_keypoints(hand, h)[:, 0]
    centres = camera_centres(track.camera.world_to_cam, len(wrist))
    segs = hand_segments(h.pose, h.rot, wrist, track.object.poses, centres, sg["eps_theta"], sg["eps_trans"],
                         sg["eps_rot"], smooth=sg["smooth"], eps_depth=sg["eps_depth"])
    return track, frame_targets(stable_contacts(obs, segs, c["dbscan_eps"], c["min_samples"]), segs,
                                track.object.poses)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--iterations", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", default="results/bench/hoi.json")
    args = parser.parse_args()
    hand = load_human_hand("anny")
    params = yaml.safe_load((Path(__file__).parents[1] / "pipeline.yaml").read_text())["params"]
    # a speed benchmark needs an active contact term: the first seed from 7 whose sequence has
    # stable contacts (v2's seed 7 has none: the camera behind the object, > 5 cm depth error)
    for seed in range(7, 17):
        track, targets = _sequence_with_targets(hand, seed, params)
        if len(targets[0]):
            break
    else:
        raise SystemExit("bench_hoi: no stable contacts on seeds 7-16 (the contact term would be idle)")
    model = ObjectModel.from_trimesh(track.object.mesh)
    model.sdf(torch.zeros(1, 3))  # build the grid outside the timing
    # the solver's own settings of the `hoi` section (the section also holds task switches: refine)
    known = {f.name for f in fields(HOISolveConfig)}
    cfg = HOISolveConfig(**{**{k: v for k, v in params["hoi"].items() if k in known},
                            "iterations": args.iterations})
    # the solve's path and the plain reference (autograd through every term, torch.optim.Adam),
    # interleaved so that both see the same machine load
    centres = camera_centres(track.camera.world_to_cam, track.n_frames)  # the depth anchor's rays
    runs: dict[bool, list] = {False: [], True: []}
    for _ in range(args.repeats):
        for reference in (False, True):
            runs[reference].append(solve_hoi(hand, track.hand, model, track.object.poses, targets, cfg,
                                             reference=reference, camera_centres=centres))
    fused, plain = runs[False], runs[True]
    per_it = 1e3 * statistics.median(r.per_iteration_s for r in fused)
    per_it_plain = 1e3 * statistics.median(r.per_iteration_s for r in plain)
    final = {k: (fused[0].loss_curve[k][-1], plain[0].loss_curve[k][-1])
             for k in ("total", "contact", "sdf", "reg")}
    bare = bare_hand_ms(hand, track, 30)
    result = {
        "seed": seed, "frames": track.n_frames, "vertices": hand.num_vertices,
        "targets": int(len(targets[0])),
        "iterations": args.iterations, "repeats": args.repeats,
        "hoi_solve_s_per_sequence": round(statistics.median(r.wall_s for r in fused), 3),
        "per_iteration_ms": round(per_it, 3), "bare_hand_fwd_bwd_ms": round(bare, 3),
        "ratio_iteration_to_bare_hand": round(per_it / bare, 3), "goal_ratio": 2.0,
        "plain_per_iteration_ms": round(per_it_plain, 3),
        "plain_ratio_iteration_to_bare_hand": round(per_it_plain / bare, 3),
        "speedup_over_plain": round(per_it_plain / per_it, 3),
        # the final losses of both paths, to the printed digit (results unchanged)
        "final_loss_fused_vs_plain": {k: [f"{a:.6g}", f"{b:.6g}"] for k, (a, b) in final.items()},
        "torch_threads": 1,
    }
    write_result(args.out, result)


if __name__ == "__main__":
    main()
