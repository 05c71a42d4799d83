"""The HOI solve: refine θ_t (articulation, global rotation) and τ_t (translation) of the hand,
with the object trajectory fixed, for λ_c·L_contact + λ_sdf·L_sdf + λ_reg·L_reg.

Terms (units chosen so that the default weights 8.0 / 0.01 / 10.0 balance):
- L_contact: mean over frames of the mean over that frame's stable-contact targets of
  ‖v_{t,i} − x^stab_{t,i}‖² (cm²); frames without targets do not count.
- L_sdf: mean over frames of Σ_v max(0, −φ(v))² (mm²), φ the object's signed distance
  (positive outside) at every hand vertex v in the object frame.
- L_reg: anchors to the initial estimate and suppresses temporal variation —
  a·‖θ − θ⁰‖² + b·‖ω − ω⁰‖² + c·‖τ − τ⁰‖² + d·‖Δ²τ‖² + e·‖Δ²ω‖² + f·‖Δθ‖² (rad², cm²; each a
  mean over frames and joints), with the sub-weights a–f in `HOISolveConfig` (`reg_*`).
Adam, lr 0.005 on all variables (translation in centimetres, rotations in radians).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch

from ..geometry import ObjectModel
from ..hand.rotation import axis_angle_to_matrix
from ..io.hoi import HandTrajectory
from ..runtime import torch_threads

MM = 1000.0
CM = 100.0


@dataclass(frozen=True)
class HOISolveConfig:
    iterations: int = 1000
    lr: float = 0.005
    w_contact: float = 8.0
    w_sdf: float = 0.01
    w_reg: float = 10.0
    near_band: float = 0.01      # m: vertices farther than this from the object skip the SDF query
    refresh_every: int = 50      # iterations between updates of the near-vertex set
    log_every: int = 10
    # sub-weights of L_reg (anchors to the initial estimate; temporal terms)
    reg_pose: float = 5.0        # ‖θ − θ⁰‖²
    reg_rot: float = 1.0         # ‖ω − ω⁰‖²
    reg_transl: float = 1.0      # ‖τ − τ⁰‖² (cm²)
    reg_transl_accel: float = 10.0  # ‖Δ²τ‖² (cm²)
    reg_rot_accel: float = 10.0     # ‖Δ²ω‖²
    reg_pose_velocity: float = 50.0  # ‖Δθ‖²
    threads: int = 1             # torch threads (see c2dex_flow.runtime.torch_threads)


@dataclass
class SolveResult:
    hand: HandTrajectory
    loss_curve: dict[str, list[float]] = field(default_factory=dict)
    wall_s: float = 0.0
    per_iteration_s: float = 0.0


def _second_difference(x: torch.Tensor) -> torch.Tensor:
    return x[2:] - 2 * x[1:-1] + x[:-2] if len(x) > 2 else x[:0]


def solve_hoi(hand_model, init: HandTrajectory, model: ObjectModel, object_poses: np.ndarray,
              targets: tuple[np.ndarray, np.ndarray, np.ndarray], cfg: HOISolveConfig) -> SolveResult:
    """Refine `init` towards the contact targets (frame (K,), vertex (K,), world point (K,3))."""
    with torch_threads(cfg.threads):
        return _solve(hand_model, init, model, object_poses, targets, cfg)


def _solve(hand_model, init: HandTrajectory, model: ObjectModel, object_poses: np.ndarray,
           targets: tuple[np.ndarray, np.ndarray, np.ndarray], cfg: HOISolveConfig) -> SolveResult:
    T = len(init.pose)
    for name, arr in (("pose", init.pose), ("rot", init.rot), ("transl", init.transl)):
        if not np.isfinite(arr).all():
            frame = int(np.argwhere(~np.isfinite(arr.reshape(T, -1)))[0][0])
            raise ValueError(f"initial hand {name} contains NaN or inf at frame {frame}")
    f32 = torch.float32
    pose0 = torch.as_tensor(init.pose, dtype=f32)
    rot0 = torch.as_tensor(init.rot, dtype=f32)
    t0_cm = torch.as_tensor(init.transl, dtype=f32) * 100
    betas = torch.as_tensor(init.betas, dtype=f32)
    obj_R = torch.as_tensor(object_poses[:, :3, :3], dtype=f32)
    obj_t = torch.as_tensor(object_poses[:, :3, 3], dtype=f32)
    frames, verts, points = (np.asarray(a) for a in targets)
    tgt_f = torch.as_tensor(frames, dtype=torch.long)
    tgt_v = torch.as_tensor(verts, dtype=torch.long)
    tgt_x = torch.as_tensor(points, dtype=f32)
    counts = torch.bincount(tgt_f, minlength=T).clamp(min=1).to(f32)
    n_contact_frames = max(1, int((torch.bincount(tgt_f, minlength=T) > 0).sum()))

    pose = pose0.clone().requires_grad_(True)
    d_rot = torch.zeros(T, 3, requires_grad=True)
    t_cm = t0_cm.clone().requires_grad_(True)
    opt = torch.optim.Adam([pose, d_rot, t_cm], lr=cfg.lr)
    curve: dict[str, list[float]] = {"iteration": [], "total": [], "contact": [], "sdf": [], "reg": []}
    near_f = None
    start = time.perf_counter()
    for it in range(cfg.iterations):
        opt.zero_grad()
        rot = axis_angle_to_matrix(d_rot) @ rot0
        v = hand_model(pose, betas, rot, t_cm / 100).vertices            # (T, V, 3) world, metres
        if near_f is None or it % cfg.refresh_every == 0:
            with torch.no_grad():  # (frame, vertex) pairs close enough to the object to matter
                local_all = torch.einsum("tji,tvj->tvi", obj_R, v - obj_t[:, None])
                near_f, near_v = torch.nonzero(model.sdf(local_all) < cfg.near_band, as_tuple=True)
        sel = v[near_f, near_v]                                           # (K, 3)
        local = torch.einsum("kji,kj->ki", obj_R[near_f], sel - obj_t[near_f])  # object frame
        phi = model.sdf(local)
        l_sdf = torch.relu(-phi * MM).pow(2).sum() / T
        if len(tgt_f):
            d2 = ((v[tgt_f, tgt_v] - tgt_x) * CM).pow(2).sum(-1)
            l_contact = (torch.zeros(T).index_add(0, tgt_f, d2) / counts).sum() / n_contact_frames
        else:
            l_contact = torch.zeros(())
        l_reg = (cfg.reg_pose * (pose - pose0).pow(2).sum(-1).mean()
                 + cfg.reg_rot * d_rot.pow(2).sum(-1).mean()
                 + cfg.reg_transl * (t_cm - t0_cm).pow(2).sum(-1).mean()
                 + cfg.reg_transl_accel * _second_difference(t_cm).pow(2).sum(-1).mean().nan_to_num(0.0)
                 + cfg.reg_rot_accel * _second_difference(d_rot).pow(2).sum(-1).mean().nan_to_num(0.0)
                 + cfg.reg_pose_velocity * (pose[1:] - pose[:-1]).pow(2).sum(-1).mean().nan_to_num(0.0))
        loss = cfg.w_contact * l_contact + cfg.w_sdf * l_sdf + cfg.w_reg * l_reg
        loss.backward()
        opt.step()
        if it % cfg.log_every == 0 or it == cfg.iterations - 1:
            for k, val in (("iteration", it), ("total", loss), ("contact", l_contact), ("sdf", l_sdf),
                           ("reg", l_reg)):
                curve[k].append(float(val.detach()) if torch.is_tensor(val) else float(val))
    wall = time.perf_counter() - start
    with torch.no_grad():
        rot = (axis_angle_to_matrix(d_rot) @ rot0).numpy().astype(np.float64)
    solved = HandTrajectory(init.side, pose.detach().numpy().astype(np.float64), rot,
                            (t_cm.detach() / 100).numpy().astype(np.float64), init.betas, init.valid,
                            init.backend)
    return SolveResult(solved, curve, wall, wall / max(1, cfg.iterations))
