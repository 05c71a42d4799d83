"""Retargeting benchmark on one SynthHOI sequence (perception track + its stable contacts):

- `retarget_solve`: time per sequence and per iteration, and the ratio of one iteration to one
  bare robot FK forward+backward (keypoints of every frame) on the same frames (goal ≤ 2),
  also measured with the two interleaved round by round (`*_interleaved`, the robust one on a
  shared machine);
- `retarget_init` time per frame against dex-retargeting's vector and DexPilot per-frame
  times on the same trajectory (goal: faster).

One torch thread. Writes results/bench/retarget.json; medians over `--repeats`. Times are
wall clock (`perf_counter`) and, beside them, this thread's CPU time (`thread_time`, `*_cpu_*`):
on a shared machine the wall times grow with the load, the CPU times much less.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from report import write_result

from c2dex_flow.contacts.observe import observe_contacts
from c2dex_flow.contacts.segments import stable_segments, wrist_in_object
from c2dex_flow.contacts.stable import frame_targets, stable_contacts
from c2dex_flow.hand import load_human_hand
from c2dex_flow.hand.trajectory import pose_hand, trajectory_keypoints
from c2dex_flow.io.upstream import UpstreamPaths, load_upstream
from c2dex_flow.retarget import InitConfig, SolveConfig, hoi_inputs, retarget_init, retarget_solve
from c2dex_flow.retarget.baselines import dex_retarget
from c2dex_flow.robot import load_robot_hand
from c2dex_flow.runtime import torch_threads
from c2dex_flow.synth.config import SynthConfig
from c2dex_flow.synth.generate import generate_sequence
from c2dex_flow.synth.layout import SequencePaths


def bare_fk_ms(hand, frames: int, repeats: int) -> tuple[float, float]:
    """One forward+backward of the robot keypoints over `frames` frames: median wall and
    thread-CPU time (ms)."""
    q = hand.rest_pose().expand(frames, -1).clone().requires_grad_(True)
    wall, cpu = [], []
    for i in range(repeats + 3):
        start, start_cpu = time.perf_counter(), time.thread_time()
        hand.keypoints(q).positions.sum().backward()
        if i >= 3:
            wall.append(time.perf_counter() - start)
            cpu.append(time.thread_time() - start_cpu)
    return 1e3 * statistics.median(wall), 1e3 * statistics.median(cpu)



def interleaved_ms(hand, init, inputs, rounds: int) -> tuple[float, float]:
    """Median thread-CPU ms of one solve iteration (as in `retarget_solve`: the fused loss with
    its near-set refresh every 10, backward, Adam) and of one bare FK forward+backward, the two
    alternating round by round, so a shared machine's load shifts both alike."""
    from c2dex_flow.retarget.adam import FlatAdam
    from c2dex_flow.retarget.motion import ObjectFrameMotion
    from c2dex_flow.retarget.solve import RetargetObjective, params_from

    cfg = SolveConfig()
    objective = RetargetObjective(hand, inputs, cfg)
    params = params_from(hand, init, cfg.transl_scale)
    motion = ObjectFrameMotion(params, objective.obj_rot, objective.obj_transl)
    opt = FlatAdam(params.x, cfg.lr)
    q = hand.rest_pose().expand(len(init.q), -1).clone().requires_grad_(True)
    solve, bare = [], []
    for i in range(rounds + 10):
        start = time.thread_time()
        opt.zero_grad()
        objective.loss(motion, refresh=i % cfg.refresh_every == 0).backward()
        opt.step()
        mid = time.thread_time()
        hand.keypoints(q).positions.sum().backward()
        if i >= 10:
            solve.append(mid - start)
            bare.append(time.thread_time() - mid)
    return 1e3 * statistics.median(solve), 1e3 * statistics.median(bare)


def sequence(seed: int):
    human = load_human_hand("anny")
    with tempfile.TemporaryDirectory(prefix="c2dex-ret-") as tmp:
        cfg = SynthConfig(n=1, seed=seed, objects=("005_tomato_soup_can",))
        generate_sequence(Path(tmp), 0, cfg, human)
        p = SequencePaths(Path(tmp) / "seq_0000")
        track = load_upstream(UpstreamPaths(p.dynhamr, p.sam3d, p.ob_in_cam), fps=cfg.fps)
    h = track.hand
    out = pose_hand(human, h.pose, h.betas, h.rot, h.transl)
    obs = observe_contacts(out.vertices.numpy().astype(np.float64), out.normals.numpy().astype(np.float64),
                           out.faces.numpy(), track.object.mesh, track.object.poses, track.camera, 0.5, 0.02)
    wrist = trajectory_keypoints(human, h)[:, 0]
    segs = stable_segments(h.pose, wrist_in_object(h.rot, wrist, track.object.poses))
    targets = frame_targets(stable_contacts(obs, segs, 0.01, 5), segs, track.object.poses)
    return human, track, targets


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--hand", default="inspire")
    parser.add_argument("--iterations", type=int, default=3000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=2,
                        help="SynthHOI seed of the sequence (2: a grasp with stable contacts)")
    parser.add_argument("--rounds", type=int, default=1000, help="interleaved iteration/FK rounds")
    parser.add_argument("--out", default="results/bench/retarget.json")
    args = parser.parse_args()
    with torch_threads(1):
        human, track, targets = sequence(args.seed)
        hand = load_robot_hand(args.hand)
        inputs = hoi_inputs(human, track, targets)
        if not inputs.contact_active.any():  # the contact term must act in what is timed
            raise SystemExit(f"bench_retarget: seed {args.seed} gives no active contact finger; "
                             "pick a seed whose sequence has stable contacts")
        inputs.object_model.sdf(torch.zeros(1, 3))  # build the grid outside the timing
        T = track.n_frames
        init_s = []
        for _ in range(args.repeats):
            start = time.perf_counter()
            init = retarget_init(hand, inputs.human_keypoints, InitConfig(), fps=track.fps)
            init_s.append(time.perf_counter() - start)
        solves = [retarget_solve(hand, init, inputs, SolveConfig(iterations=args.iterations))
                  for _ in range(args.repeats)]
        per_it = 1e3 * statistics.median(s.info["seconds"] / args.iterations for s in solves)
        per_it_cpu = 1e3 * statistics.median(s.info["cpu_seconds"] / args.iterations for s in solves)
        bare, bare_cpu = bare_fk_ms(hand, T, 50)
        inter_it, inter_bare = interleaved_ms(hand, init, inputs, args.rounds)
        dex = {m: statistics.median(dex_retarget(hand, inputs.human_keypoints, m).info["ms_per_frame"]
                                    for _ in range(args.repeats)) for m in ("vector", "dexpilot")}
    init_ms = 1e3 * statistics.median(init_s) / T
    terms = solves[0].info["terms"]
    result = {
        "hand": hand.name, "frames": T, "active_finger_frames": int(inputs.contact_active.sum()),
        "spheres": int(len(hand.sphere_radii)), "self_pairs": int(len(hand.self_collision_pairs)),
        "iterations": args.iterations, "repeats": args.repeats, "torch_threads": 1,
        "retarget_solve_s_per_sequence": round(statistics.median(s.info["seconds"] for s in solves), 3),
        "per_iteration_ms": round(per_it, 3), "bare_fk_fwd_bwd_ms": round(bare, 3),
        "iteration_to_bare_fk_ratio": round(per_it / bare, 2), "goal_ratio": 2.0,
        "per_iteration_cpu_ms": round(per_it_cpu, 3), "bare_fk_fwd_bwd_cpu_ms": round(bare_cpu, 3),
        "iteration_to_bare_fk_ratio_cpu": round(per_it_cpu / bare_cpu, 2),
        "interleaved_rounds": args.rounds, "interleaved_iteration_cpu_ms": round(inter_it, 3),
        "interleaved_bare_fk_cpu_ms": round(inter_bare, 3),
        "iteration_to_bare_fk_ratio_interleaved": round(inter_it / inter_bare, 2),
        "retarget_init_ms_per_frame": round(init_ms, 3),
        "dex_retargeting_vector_ms_per_frame": round(dex["vector"], 3),
        "dex_retargeting_dexpilot_ms_per_frame": round(dex["dexpilot"], 3),
        "init_faster_than_dex_retargeting": bool(init_ms < min(dex.values())),
        "final_terms": {k: float(f"{v:.4g}") for k, v in terms.items()},
    }
    write_result(args.out, result)


if __name__ == "__main__":
    main()
