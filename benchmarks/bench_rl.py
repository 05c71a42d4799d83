"""Execution-in-physics benchmark on one SynthHOI sequence (its true object's CoACD parts, a
robot trajectory retargeted from its true hand keypoints by `retarget_init`); by default the
v3 dev set's seq_0000 (seed 111, index 0: docs/tuning.md), generated into a temporary folder,
or `--seq` a sequence folder:

- the residual `VecEnv`'s physics steps per second (`num_envs` copies, `threads` threads,
  zero actions, observations and rewards included) against raw `mujoco.rollout` of the same
  physics (`vecenv_vs_rollout`, goal ≥ 0.7): `--repeats` blocks of `--frames` env steps, each
  starting every copy at its own random reference frame (termination off in this env, so no
  copy resets inside a block); after each block one raw rollout call from the block's start
  states and warm starts through the substep controls the env produced (servo targets and the
  tracked wrist path, `BatchSim.record_controls`); the ratio of the median rates and the median
  of the pairs' ratios. The raw rollout runs the scene without the read-out sensors
  (`build_scene(sensors=False)`: the same physics, no sensor work or sensor output). Also the
  raw rollout of the reference with the wrist target held per frame, the denominator used
  until 2026-12-24 (`vecenv_vs_held_reference_rollout`; other physics: the env tracks the wrist);
- with `--warp N`: the same VecEnv on the MuJoCo Warp stepper (`sim.backend: warp`), N worlds,
  on Warp's device (CUDA where present, else its CPU device), with the device's name
  (`warp_env_frames_per_s`; kernels compiled before the timing);
- `rl_refine` wall time per sequence at the default budget (pipeline.yaml `sim.env`,
  `sim.ppo`): training + the deterministic rollout (`rl_refine_s_per_seq`); training's env
  frames per second (`train_env_steps_per_s`), as physics steps against the raw rollout's rate
  above (`train_vs_rollout`, goal ≥ 0.5), and the share of training's wall time spent inside
  `mujoco.rollout` (`train_physics_share`), and the physics time per env frame in training and
  in the VecEnv's zero-action blocks (`train_physics_ms_per_env_frame`,
  `vecenv_physics_ms_per_env_frame`): the policy's exploration can make costlier physics than
  the reference motion the raw rate is measured on, and then the share, not the ratio, says how
  much of training is overhead;
- the default refiner, `sim.refine: cem` (pipeline.yaml `sim.cem`): one feedback planning pass
  (`plan_with_feedback`) timed for throughput — copy-frames per second, as physics steps against
  the raw rollout's rate (`cem_vs_rollout`, the same goal of 0.5 as training: planning is this
  refiner's training), the share of its wall time inside `mujoco.rollout` — and then the refiner
  as `rl_refine` runs it (`plan_until_tracked`, budget and early stopping):
  `cem_env_steps_budget`, `cem_env_steps` (copy-frames used), `cem_stopped`,
  `cem_rl_refine_s_per_seq`. `--no-cem` skips it.

Writes results/bench/rl.json.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np
import torch
import yaml
from mujoco import rollout as mj_rollout
from report import write_result

from c2dex_flow.geometry import ConvexDecompositionConfig, ObjectModel
from c2dex_flow.hand import load_track_hand
from c2dex_flow.hand.trajectory import trajectory_keypoints
from c2dex_flow.retarget import InitConfig, retarget_init
from c2dex_flow.robot import load_robot_hand
from c2dex_flow.sim.batch import BatchSim, make_reference
from c2dex_flow.sim.plan import PlannerConfig, plan_until_tracked, plan_with_feedback
from c2dex_flow.sim.ppo import PPOConfig, rollout, train_residual
from c2dex_flow.sim.rl_env import EnvConfig, ResidualEnv
from c2dex_flow.sim.scene import SceneConfig, build_scene
from c2dex_flow.synth.layout import SequencePaths, read_gt
from c2dex_flow.synth.truth import ground_truth_in_camera

ROOT = Path(__file__).resolve().parents[1]


def _dev_sequence(folder: Path) -> Path:
    """The v3 dev set's seq_0000 (docs/tuning.md: seed 111, medium), generated into `folder`."""
    from c2dex_flow.synth.config import SynthConfig
    from c2dex_flow.synth.generate import generate_sequence

    generate_sequence(folder, 0, SynthConfig(n=10, seed=111, difficulty="medium"))
    return folder / "seq_0000"


def _setup(seq: Path):
    track = ground_truth_in_camera(read_gt(SequencePaths(seq)))
    params = yaml.safe_load((ROOT / "pipeline.yaml").read_text())["params"]
    hand = load_robot_hand("inspire", side=track.hand.side)
    kp = trajectory_keypoints(load_track_hand(track.hand.backend, track.hand.side, None), track.hand)
    traj = retarget_init(hand, kp, InitConfig(**params["retarget"]["init"]), fps=track.fps)
    model = ObjectModel.from_trimesh(track.object.mesh, name=track.object.name)
    parts = model.convex_decomposition(ConvexDecompositionConfig(**params["objects"]["convex"]))
    scene = SceneConfig(**params["sim"]["scene"])
    mj, index = build_scene(hand, parts, track.object.poses[0], track.gravity, scene)
    raw, _ = build_scene(hand, parts, track.object.poses[0], track.gravity, scene, sensors=False)
    return track, traj, mj, raw, index, params


def paired_rates(mj, raw_mj, index, ref, cfg: EnvConfig, frames: int, blocks: int
                 ) -> tuple[dict[str, list[float]], int]:
    """(rates, the sim's substeps per frame). Per block of `frames` env steps (physics steps per
    second of wall and of this process's CPU time): the VecEnv (`vec`, `vec_cpu`); a raw
    `mujoco.rollout` of exactly the motion the VecEnv's copies just ran — one call from the
    block's start states and warm starts through the substep controls the env produced
    (`BatchSim.record_controls`: servo targets, the tracked wrist path) — run just after it
    (`raw`, `raw_cpu`); and the raw rollout of the reference with the wrist target held per
    frame, the denominator used before 2026-12-24
    (`held`, `held_cpu`: other physics, see docs/sim.md).

    Each block starts every copy at its own random reference frame (a reset, as the env's
    RSI does) with termination off in this env only, so that no copy resets inside the block
    and the raw rollout runs the same physics the env ran."""
    if ref.n_frames < frames + 2:
        raise SystemExit(f"bench_rl: the sequence has {ref.n_frames} frames; blocks of {frames} "
                         f"frames need at least {frames + 2} (--frames)")
    bench_cfg = EnvConfig(**{**vars(cfg), "term_pos": float("inf"), "term_rot": float("inf")})
    sim = BatchSim(mj, index, ref.fps, n=cfg.num_envs, threads=cfg.threads)
    env = ResidualEnv(sim, ref, bench_cfg)
    zeros = torch.zeros(cfg.num_envs, env.num_actions)
    env.step(zeros)
    raw_mj.opt.timestep = mj.opt.timestep           # as BatchSim set it
    steps = frames * cfg.num_envs * sim.substeps
    rng = np.random.default_rng(0)
    out: dict[str, list[float]] = {k: [] for k in ("vec", "vec_cpu", "raw", "raw_cpu", "held", "held_cpu",
                                                   "vec_physics_ms")}
    data = [mujoco.MjData(raw_mj) for _ in range(cfg.threads)]
    for _ in range(blocks):
        first = rng.integers(0, ref.n_frames - frames - 1, cfg.num_envs)
        env.reset_to(first)
        states, warm = sim.state.copy(), sim.warmstart.copy()
        sim.record_controls = []
        physics0 = sim.physics_s
        start, cpu = time.perf_counter(), time.process_time()
        for _ in range(frames):
            env.step(zeros)
        out["vec"].append(steps / (time.perf_counter() - start))
        out["vec_physics_ms"].append(1e3 * (sim.physics_s - physics0) / (frames * cfg.num_envs))
        out["vec_cpu"].append(steps / (time.process_time() - cpu))
        control = np.ascontiguousarray(np.concatenate(sim.record_controls, axis=1))
        sim.record_controls = None
        held = held_reference(ref, first, frames, sim.substeps)
        for key, ctl, ws in (("raw", control, warm), ("held", held, None)):
            wall, cpu_rate = rollout_rate(raw_mj, data, states, ctl, ws)
            out[key].append(wall)
            out[key + "_cpu"].append(cpu_rate)
    sim.close()
    return out, sim.substeps


def warp_rate(mj, index, ref, cfg: EnvConfig, worlds: int, frames: int) -> dict:
    """The VecEnv's env frames and physics steps per second with `worlds` Warp worlds."""
    import warp as wp

    wcfg = EnvConfig(**{**vars(cfg), "num_envs": worlds})
    sim = BatchSim(mj, index, ref.fps, n=worlds, stepper="warp")
    env = ResidualEnv(sim, ref, wcfg)
    zeros = torch.zeros(worlds, env.num_actions)
    env.step(zeros)                                 # compiles the kernels (cached after the first run)
    start = time.perf_counter()
    for _ in range(frames):
        env.step(zeros)
    dt = time.perf_counter() - start
    device = wp.get_device(sim._warp.device)
    return {"warp_device": f"{device.alias}: {device.name}", "warp_worlds": worlds, "warp_frames": frames,
            "warp_env_frames_per_s": round(frames * worlds / dt, 1),
            "warp_physics_steps_per_s": round(frames * worlds * sim.substeps / dt, 1)}


def cem_rates(mj, index, ref, env_cfg: EnvConfig, cem: PlannerConfig, raw_steps_per_s: float,
              substeps: int) -> dict:
    """The planner's throughput (one feedback pass) and its per-sequence cost (`plan_until_tracked`,
    as `rl_refine` runs it), on the same scene as the VecEnv blocks."""
    out: dict = {}
    sim = BatchSim(mj, index, ref.fps, n=cem.samples, threads=cem.threads)
    try:
        _, res = plan_with_feedback(sim, BatchSim(mj, index, ref.fps, n=1), ref, env_cfg, cem)
        rate = res.env_frames / res.seconds
        out.update({"cem_samples": cem.samples, "cem_threads": cem.threads,
                    "cem_pass_s": round(res.seconds, 2), "cem_pass_copy_frames": res.env_frames,
                    "cem_copy_frames_per_s": round(rate, 1),
                    "cem_vs_rollout": round(rate * substeps / raw_steps_per_s, 3), "goal_cem_vs_rollout": 0.5,
                    "cem_physics_share": round(sim.physics_s / res.seconds, 3),
                    "cem_physics_ms_per_copy_frame": round(1e3 * sim.physics_s / res.env_frames, 4)})
    finally:
        sim.close()
    start = time.perf_counter()
    sim = BatchSim(mj, index, ref.fps, n=cem.samples, threads=cem.threads)
    try:
        _, res = plan_until_tracked(sim, BatchSim(mj, index, ref.fps, n=1), ref, env_cfg, cem)
    finally:
        sim.close()
    out.update({"cem_env_steps_budget": cem.budget, "cem_env_steps": res.env_frames,
                "cem_passes": res.passes, "cem_stopped": res.stopped,
                "cem_rl_refine_s_per_seq": round(time.perf_counter() - start, 2)})
    return out


def held_reference(ref, first: np.ndarray, frames: int, substeps: int) -> np.ndarray:
    """Substep controls (n, frames · substeps, ncontrol) of the reference from frames `first`
    on, the wrist target held per frame (no interpolation, no lead)."""
    from scipy.spatial.transform import Rotation

    k = np.minimum(first[:, None] + 1 + np.arange(frames)[None], ref.n_frames - 1)       # (n, frames)
    quat = Rotation.from_matrix(ref.wrist_rot.reshape(-1, 3, 3)).as_quat()[:, [3, 0, 1, 2]]
    per_frame = np.concatenate([ref.ctrl[k], ref.wrist_transl[k], quat[k]], axis=2)
    return np.ascontiguousarray(np.repeat(per_frame, substeps, axis=1))


def rollout_rate(mj, data, states: np.ndarray, control: np.ndarray, warmstart: np.ndarray | None
                 ) -> tuple[float, float]:
    """Raw `mujoco.rollout` of `mj` (the scene without read-out sensors) from `states` through
    `control` (n, nstep, ncontrol): physics steps per second of wall and of CPU time."""
    if mj.nsensordata:
        raise ValueError("bench_rl: the raw rollout's model should have no sensors")
    st = mujoco.mjtState
    spec = st.mjSTATE_CTRL | st.mjSTATE_MOCAP_POS | st.mjSTATE_MOCAP_QUAT
    kw = {} if warmstart is None else {"initial_warmstart": warmstart}
    mj_rollout.rollout(mj, data, states, control[:, :10], control_spec=spec, persistent_pool=True, **kw)
    start, cpu = time.perf_counter(), time.process_time()
    mj_rollout.rollout(mj, data, states, control, control_spec=spec, persistent_pool=True, **kw)
    dt, dcpu = time.perf_counter() - start, time.process_time() - cpu
    return control.shape[0] * control.shape[1] / dt, control.shape[0] * control.shape[1] / dcpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seq", type=Path, default=None,
                    help="a SynthHOI sequence folder (default: the v3 dev set's seq_0000, generated)")
    ap.add_argument("--frames", type=int, default=25, help="env steps in a timed block")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "bench" / "rl.json")
    ap.add_argument("--repeats", type=int, default=16, help="timed blocks (pairs)")
    ap.add_argument("--warp", type=int, default=0, metavar="N",
                    help="also time the VecEnv on the MuJoCo Warp stepper with N worlds (needs '.[warp]')")
    ap.add_argument("--no-train", action="store_true", help="skip the rl_refine timing (PPO)")
    ap.add_argument("--no-cem", action="store_true", help="skip the planner's timing (sim.refine: cem)")
    ap.add_argument("--cem-budget", type=int, default=None,
                    help="the planner's copy-frame budget (default: pipeline.yaml sim.cem.budget)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory(prefix="c2dex-bench-rl-") as tmp:
        seq = args.seq or _dev_sequence(Path(tmp))
        track, traj, mj, raw_mj, index, params = _setup(seq)
    env_cfg = EnvConfig(**params["sim"]["env"])
    ref = make_reference(traj, index, track.object.poses)
    load = [round(x, 2) for x in os.getloadavg()]
    r, substeps = paired_rates(mj, raw_mj, index, ref, env_cfg, args.frames, args.repeats)
    med = {k: float(np.median(v)) for k, v in r.items()}
    result = {"seq": str(args.seq) if args.seq else "synth3_dev/seq_0000 (seed 111, generated)",
              "num_envs": env_cfg.num_envs, "threads": env_cfg.threads,
              "substeps_per_frame": substeps, "timestep_s": float(mj.opt.timestep),
              "vecenv_physics_steps_per_s": round(med["vec"], 1),
              "vecenv_physics_ms_per_env_frame": round(med["vec_physics_ms"], 4),
              "rollout_physics_steps_per_s": round(med["raw"], 1),
              "vecenv_vs_rollout": round(med["vec"] / med["raw"], 3), "goal_vecenv_vs_rollout": 0.7,
              "vecenv_vs_rollout_each": [round(a / b, 3) for a, b in zip(r["vec"], r["raw"], strict=True)],
              "vecenv_vs_rollout_median_of_pairs": round(float(np.median(np.divide(r["vec"], r["raw"]))), 3),
              "cpu_time_vecenv_vs_rollout": round(med["vec_cpu"] / med["raw_cpu"], 3),
              "held_reference_rollout_physics_steps_per_s": round(med["held"], 1),
              "vecenv_vs_held_reference_rollout": round(med["vec"] / med["held"], 3),
              "frames_per_block": args.frames, "blocks": args.repeats,
              "vecenv_physics_steps_per_s_each": [round(a, 1) for a in r["vec"]],
              "rollout_physics_steps_per_s_each": [round(b, 1) for b in r["raw"]],
              "machine": {"cpus": os.cpu_count(), "load_average_1_5_15_min_before": load,
                          "load_average_1_5_15_min_after": [round(x, 2) for x in os.getloadavg()]}}
    if args.warp:
        result.update(warp_rate(mj, index, ref, env_cfg, args.warp, args.frames))
    if not args.no_train:
        ppo_p = params["sim"]["ppo"]
        ppo = PPOConfig(**{**ppo_p, "hidden": tuple(ppo_p["hidden"])})
        start = time.perf_counter()
        sim = BatchSim(mj, index, ref.fps, n=env_cfg.num_envs, threads=env_cfg.threads)
        res = train_residual(sim, ref, env_cfg, ppo)
        sim.close()
        rollout(BatchSim(mj, index, ref.fps, n=1), ref, res.policy, env_cfg)
        train_rate = res.env_steps / res.seconds
        result.update({"rl_refine_s_per_seq": round(time.perf_counter() - start, 2),
                       "ppo_iterations": ppo.iterations, "env_steps": res.env_steps,
                       "train_env_steps_per_s": round(train_rate, 1),
                       "train_vs_rollout": round(train_rate * substeps / med["raw"], 3),
                       "goal_train_vs_rollout": 0.5,
                       "train_physics_share": round(sim.physics_s / res.seconds, 3),
                       "train_physics_ms_per_env_frame": round(1e3 * sim.physics_s / res.env_steps, 4)})
    if not args.no_cem:
        cem_params = dict(params["sim"]["cem"])
        if args.cem_budget is not None:
            cem_params["budget"] = args.cem_budget
        result.update(cem_rates(mj, index, ref, env_cfg, PlannerConfig(**cem_params), med["raw"], substeps))
    write_result(args.out, result)


if __name__ == "__main__":
    main()
