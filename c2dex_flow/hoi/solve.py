"""The HOI solve: refine θ_t (articulation, global rotation) and τ_t (translation) of the hand,
with the object trajectory fixed (the paper), for λ_c·L_contact + λ_sdf·L_sdf + λ_reg·L_reg.

With `refine_object` (our option, issue 23) the object's pose shares the correction: a per-frame
rotation δω_o (about the object's origin, applied on the left in the world frame) and
translation δτ_o (cm) become variables too. The contact targets are fixed in the object's frame
and move with it; L_sdf pushes hand and object apart; L_reg gains
g·‖δω_o‖² + h·‖δτ_o‖² + i·‖Δ²(τ⁰_o + δτ_o)‖² + j·‖Δ²δω_o‖² (`reg_object_*`), the object's
counterparts of the hand's anchors and smoothness terms.

Terms (units chosen so that the default weights 8.0 / 0.01 / 10.0 balance):
- L_contact: mean over frames of the mean over that frame's stable-contact targets of
  ‖v_{t,i} − x^stab_{t,i}‖² (cm²); frames without targets do not count. With `contact_scale`
  ρ > 0 each term is ρ²·d²/(d² + ρ²) instead (Geman–McClure, our option): a target far from its
  vertex — most often a wrong association — pulls with bounded force.
- L_sdf: mean over frames of Σ_v max(0, −φ(v))² (mm²), φ the object's signed distance
  (positive outside) at every hand vertex v in the object frame (vertices farther than
  `near_band` from the object, re-selected every `refresh_every` iterations, are skipped).
- L_reg: anchors to the initial estimate and suppresses temporal variation —
  a·‖θ − θ⁰‖² + b·‖ω − ω⁰‖² + c·‖τ − τ⁰‖² + d·‖Δ²τ‖² + e·‖Δ²ω‖² + f·‖Δθ‖² (rad², cm²; each a
  mean over frames and joints), with the sub-weights a–f in `HOISolveConfig` (`reg_*`). With
  `reg_transl_depth` k ≠ 1 (our option) the translation anchor is anisotropic,
  c·(‖δτ_⊥‖² + k·(δτ·u_t)²), u_t the camera ray through τ⁰_t: a monocular hand's translation
  is ten times less certain along the ray than across it (docs/synthetic.md), so k < 1 lets
  the contacts move the hand in depth while the image keeps it in place laterally;
  `reg_object_transl_depth` does the same for the object's anchor under `refine_object`, so
  that hand and object meet in depth between their two estimates.
- `object_freedom: depth` (with `refine_object`) keeps the object's correction to a per-frame
  step s_t along the camera ray through its imported position, δτ_o = s_t·u_o,t, and its
  rotation fixed: the monocular tracker's error is mostly depth (its scale ambiguity and
  jumps), and a free 6-DoF correction moves the object where the image holds it (CD worse,
  docs/tuning.md). The anchor is then h·k_o·s² (h = `reg_object_transl`, k_o =
  `reg_object_transl_depth`), the smoothness term i·‖Δ²(τ⁰_o + s u_o)‖². On v3 dev it moved the
  object farther from the truth too (docs/tuning.md, "The object along its camera ray only").
Adam, lr 0.005 on all variables (translation in centimetres, rotations in radians).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch
from torch.autograd.function import once_differentiable

from ..geometry import ObjectModel
from ..hand.rotation import axis_angle_to_matrix
from ..io.hoi import HandTrajectory
from ..runtime import torch_threads

MM = 1000.0
CM = 100.0
OBJECT_FREEDOMS = ("pose", "depth")


@dataclass(frozen=True)
class HOISolveConfig:
    iterations: int = 1000
    lr: float = 0.005
    w_contact: float = 8.0
    w_sdf: float = 0.01
    w_reg: float = 10.0
    near_band: float = 0.003     # m: vertices farther than this from the object skip the SDF query
    refresh_every: int = 10      # iterations between updates of the near-vertex set
    log_every: int = 10
    threads: int = 1             # torch threads (see c2dex_flow.runtime.torch_threads)
    # sub-weights of L_reg (anchors to the initial estimate; temporal terms)
    reg_pose: float = 15.0       # ‖θ − θ⁰‖²  (variant paper_solve's; pipeline.yaml's: docs/tuning.md)
    reg_rot: float = 10.0        # ‖ω − ω⁰‖²
    reg_transl: float = 1.0      # ‖τ − τ⁰‖² (cm²)
    reg_transl_depth: float = 1.0   # × the anchor's along-ray part (1: the paper; needs the camera)
    reg_transl_accel: float = 10.0  # ‖Δ²τ‖² (cm²)
    reg_rot_accel: float = 10.0     # ‖Δ²ω‖²
    reg_pose_velocity: float = 50.0  # ‖Δθ‖²
    contact_scale: float = 2.0   # cm: > 0 makes L_contact robust (Geman–McClure with this scale; 0: squared)
    # the object's pose as a variable too (our option; off: the paper's fixed object)
    refine_object: bool = False
    object_freedom: str = "pose"          # pose: δω_o, δτ_o; depth: δτ_o along the camera ray only
    reg_object_rot: float = 10.0          # ‖δω_o‖²
    reg_object_transl: float = 1.0        # ‖δτ_o‖² (cm²)
    reg_object_transl_depth: float = 1.0  # × its along-ray part (as `reg_transl_depth`, the object's ray)
    reg_object_transl_accel: float = 10.0  # ‖Δ²(τ⁰_o + δτ_o)‖² (cm²)
    reg_object_rot_accel: float = 10.0     # ‖Δ²δω_o‖²


@dataclass
class SolveResult:
    hand: HandTrajectory
    object_poses: np.ndarray | None = None   # (T, 4, 4) refined object poses; None: the object was fixed
    loss_curve: dict[str, list[float]] = field(default_factory=dict)
    wall_s: float = 0.0
    per_iteration_s: float = 0.0


def _mean_sq(x: torch.Tensor) -> torch.Tensor:
    """Mean over rows of the squared norm of the last axis; 0 for no rows."""
    return x.pow(2).sum(-1).mean() if x.shape[0] else x.new_zeros(())


def _unit_rays(points: np.ndarray, camera_centres: np.ndarray, dtype: torch.dtype) -> torch.Tensor:
    """(T, 3) unit camera rays from each frame's camera centre (T, 3) through `points` (T, 3)."""
    ray = np.asarray(points, np.float64) - np.asarray(camera_centres, np.float64).reshape(-1, 3)
    return torch.tensor(ray / np.linalg.norm(ray, axis=1, keepdims=True), dtype=dtype)


def _second_difference(x: torch.Tensor) -> torch.Tensor:
    return x[2:] - 2 * x[1:-1] + x[:-2]


def _combine(c: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
    """Σ_j c[j] · m[j] for planar c (3, P) and m (3, 3, P): per point mᵀc, spelled out as row
    products (the same value as a batched 3×3 product, several times faster on long rows)."""
    return c[0] * m[0] + c[1] * m[1] + c[2] * m[2]


def _columns(m: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """m[:, :, index] for a contiguous (3, 3, N) m, through its (9, N) view (an index along the
    last axis of the 3-D tensor is ten times slower)."""
    return m.view(9, -1).index_select(1, index).view(3, 3, -1)


class _VertexTerms(torch.autograd.Function):
    """L_contact and L_sdf of the planar vertices (3, V, T) as one autograd node with a
    hand-written backward. The same values as `HOIObjective.__call__` (the same operations on
    the same numbers, in the same order), but two column gathers forward and one scatter per
    term backward instead of autograd through an object-frame product of every vertex, its
    gathers and their zero-filled scatters (most of the solve's cost beyond the hand itself).

    obj_R (T, 3, 3), obj_t (T, 3): the object's poses; with `refine_object` they carry
    gradients (∂L/∂R_t = Σ (x − t) ⊗ ∇_local L for the SDF, Σ ∇_target L ⊗ c for a target
    c in the object's frame), otherwise they are the objective's constants."""

    @staticmethod
    def forward(ctx, p, obj_R, obj_t, objective):  # type: ignore[override]
        o, T = objective, p.shape[2]
        flat = p.detach().reshape(3, -1)  # column vertex·T + frame
        ctx.shape = p.shape
        ctx.sdf_grad = ctx.contact_grad = None
        moving = o.cfg.refine_object
        if moving:  # the near pairs' and targets' poses from the current object poses
            Rp = obj_R.detach().permute(1, 2, 0).contiguous()
            near_R = _columns(Rp, o.near_f)
            near_Rt = near_R.transpose(0, 1).contiguous()
            near_t = obj_t.detach().T.contiguous().index_select(1, o.near_f)
        else:
            near_R, near_Rt, near_t = o.near_R, o.near_Rt, o.near_t
        # L_sdf over the near pairs; only φ < 0 has a value and a gradient
        offset = flat.index_select(1, o.near_col) - near_t
        local = _combine(offset, near_R)  # Rᵀ(x − t)
        phi, dphi = (torch.from_numpy(a) for a in o.model.sdf_grid.evaluate(local.T.numpy()))
        depth = torch.relu(-phi * MM)
        sdf = depth.pow(2).sum() / T
        hit = torch.nonzero(depth > 0).flatten()
        ctx.object_terms = []  # (frames, ∂L/∂R rows (n, 9), ∂L/∂t rows (n, 3)) per term
        if len(hit):
            # ∂L_sdf/∂x = R · (−2 MM depth / T) ∇φ
            g_local = (dphi.index_select(0, hit) * (depth.index_select(0, hit) * (-2.0 * MM / T))[:, None])
            ctx.sdf_grad = _combine(g_local.T.contiguous(), _columns(near_Rt, hit))
            ctx.sdf_cols = o.near_col.index_select(0, hit)
            if moving:
                d = offset.index_select(1, hit).T
                ctx.object_terms.append(("sdf", o.near_f.index_select(0, hit),
                                         (d[:, :, None] * g_local[:, None, :]).reshape(-1, 9),
                                         -ctx.sdf_grad.T))
        if len(o.tgt_f):
            if moving:  # targets fixed in the object's frame: R_f c + t_f
                R_ft = _columns(obj_R.detach().transpose(1, 2).permute(1, 2, 0).contiguous(), o.tgt_f)
                tgt = _combine(o.tgt_cp, R_ft) + obj_t.detach().T.index_select(1, o.tgt_f)
            else:
                tgt = o.tgt_xp
            diff = (flat.index_select(1, o.tgt_col) - tgt) * CM
            sq = diff.pow(2)
            d2 = sq[0] + sq[1] + sq[2]
            slope = o.tgt_w  # ∂L_contact/∂d² per target
            if o.cfg.contact_scale > 0:
                rho2 = o.cfg.contact_scale ** 2
                slope = slope * (rho2 / (d2 + rho2)).pow(2)
                d2 = rho2 * d2 / (d2 + rho2)
            per_frame = torch.zeros(T, dtype=d2.dtype).index_add(0, o.tgt_f, d2) / o.counts
            contact = per_frame.sum() / o.n_contact_frames
            ctx.contact_grad = diff * (slope * (2.0 * CM))
            ctx.contact_cols = o.tgt_col
            if moving:
                g = -ctx.contact_grad.T  # ∂L/∂target
                rows_R = (g[:, :, None] * o.tgt_cp.T[:, None, :]).reshape(-1, 9)
                ctx.object_terms.append(("contact", o.tgt_f, rows_R, g))
        else:
            contact = p.new_zeros(())
        return contact, sdf

    @staticmethod
    @once_differentiable
    def backward(ctx, grad_contact, grad_sdf):  # type: ignore[override]
        out = torch.zeros(3, ctx.shape[1] * ctx.shape[2], dtype=grad_sdf.dtype)
        if ctx.contact_grad is not None:
            out.index_add_(1, ctx.contact_cols, ctx.contact_grad * grad_contact)
        if ctx.sdf_grad is not None:
            out.index_add_(1, ctx.sdf_cols, ctx.sdf_grad * grad_sdf)
        g_R = g_t = None
        if ctx.needs_input_grad[1] or ctx.needs_input_grad[2]:
            T = ctx.shape[2]
            g_R, g_t = torch.zeros(T, 9, dtype=out.dtype), torch.zeros(T, 3, dtype=out.dtype)
            for term, frames, rows_R, rows_t in ctx.object_terms:
                scale = grad_sdf if term == "sdf" else grad_contact
                g_R.index_add_(0, frames, rows_R * scale)
                g_t.index_add_(0, frames, rows_t * scale)
            g_R = g_R.view(T, 3, 3) if ctx.needs_input_grad[1] else None
        return out.view(ctx.shape), g_R, g_t, None


class _Regulariser(torch.autograd.Function):
    """L_reg (`HOIObjective._reg`, the same value) as one node with its gradient written out:
    the anchors' 2c·(x − x⁰), the first difference's and second differences' scatters."""

    @staticmethod
    def forward(ctx, pose, d_rot, t_cm, objective):  # type: ignore[override]
        cfg = objective.cfg
        pose, d_rot, t_cm = pose.detach(), d_rot.detach(), t_cm.detach()
        parts = ((cfg.reg_pose, pose - objective.pose0), (cfg.reg_rot, d_rot),
                 (cfg.reg_transl, objective.depth_weighted(t_cm - objective.t0_cm)),
                 (cfg.reg_transl_accel, _second_difference(t_cm)),
                 (cfg.reg_rot_accel, _second_difference(d_rot)),
                 (cfg.reg_pose_velocity, pose[1:] - pose[:-1]))
        total = None
        for weight, x in parts:
            term = weight * _mean_sq(x)
            total = term if total is None else total + term
        # ∂(w · mean_sq(x))/∂x = (2w / rows) x, rows = x's rows of the last axis
        ctx.scaled = [x * (2.0 * w / max(1, x.numel() // x.shape[-1])) for w, x in parts]
        ctx.objective = objective
        return total

    @staticmethod
    @once_differentiable
    def backward(ctx, grad):  # type: ignore[override]
        anchor_pose, anchor_rot, anchor_t, accel_t, accel_rot, velocity = (x * grad for x in ctx.scaled)
        g_pose = anchor_pose.clone()
        g_pose[1:] += velocity
        g_pose[:-1] -= velocity
        # the anchor is w·mean_sq(M d) with M = I + g u uᵀ symmetric: its gradient is M·(the scaled M d)
        g_rot, g_t = anchor_rot.clone(), ctx.objective.depth_weighted(anchor_t)
        for g, accel in ((g_rot, accel_rot), (g_t, accel_t)):
            g[2:] += accel
            g[1:-1] -= 2 * accel
            g[:-2] += accel
        return g_pose, g_rot, g_t, None


class _Adam:
    """`torch.optim.Adam`'s update (its single-tensor path on CPU, operation for operation, so
    the same numbers) on a fixed list of leaves, minus the optimiser's per-step bookkeeping."""

    def __init__(self, params: list[torch.Tensor], lr: float, betas: tuple[float, float] = (0.9, 0.999),
                 eps: float = 1e-8) -> None:
        self.params, self.lr, self.betas, self.eps = params, lr, betas, eps
        self.m = [torch.zeros_like(x) for x in params]
        self.v = [torch.zeros_like(x) for x in params]
        self.t = 0

    def zero_grad(self) -> None:
        for x in self.params:
            x.grad = None

    @torch.no_grad()
    def step(self) -> None:
        b1, b2 = self.betas
        self.t += 1
        step_size = self.lr / (1 - b1 ** self.t)
        bias_correction2_sqrt = (1 - b2 ** self.t) ** 0.5
        for x, m, v in zip(self.params, self.m, self.v, strict=True):
            g = x.grad
            m.lerp_(g, 1 - b1)
            v.mul_(b2).addcmul_(g, g, value=1 - b2)
            x.addcdiv_(m, (v.sqrt() / bias_correction2_sqrt).add_(self.eps), value=-step_size)


class HOIObjective:
    """The three loss terms of the solve as a function of (θ, Δω, τ in cm)."""

    def __init__(self, hand_model, init: HandTrajectory, model: ObjectModel, object_poses: np.ndarray,
                 targets: tuple[np.ndarray, np.ndarray, np.ndarray], cfg: HOISolveConfig,
                 dtype: torch.dtype = torch.float32, camera_centres: np.ndarray | None = None) -> None:
        T = len(init.pose)
        for name, arr in (("pose", init.pose), ("rot", init.rot), ("transl", init.transl)):
            bad = ~np.isfinite(np.asarray(arr).reshape(T, -1)).all(axis=1)
            if bad.any():
                frame = int(np.flatnonzero(bad)[0])
                raise ValueError(f"initial hand {name} contains NaN or inf at frame {frame}")
        if cfg.object_freedom not in OBJECT_FREEDOMS:
            raise ValueError(f"object_freedom must be one of {', '.join(OBJECT_FREEDOMS)}, "
                             f"got {cfg.object_freedom!r}")
        self.hand_model, self.model, self.cfg, self.init, self.dtype = hand_model, model, cfg, init, dtype
        self.T = T
        as_t = lambda a: torch.tensor(np.asarray(a), dtype=dtype)  # noqa: E731 (copies: inputs may be read-only)
        self.pose0, self.rot0 = as_t(init.pose), as_t(init.rot)
        self.t0_cm = as_t(init.transl) * CM
        self.betas = as_t(init.betas)
        self.obj_R, self.obj_t = as_t(object_poses[:, :3, :3]), as_t(object_poses[:, :3, 3])
        frames, verts, points = (np.array(a) for a in targets)  # copies: artifacts are read-only
        self.tgt_f = torch.as_tensor(frames, dtype=torch.long)
        self.tgt_v = torch.as_tensor(verts, dtype=torch.long)
        self.tgt_x = as_t(points).reshape(-1, 3)
        per_frame = torch.bincount(self.tgt_f, minlength=T)
        self.counts = per_frame.clamp(min=1).to(dtype)
        self.n_contact_frames = max(1, int((per_frame > 0).sum()))
        # the fused path's layout: planar (3, V·T) vertices, column vertex·T + frame
        self.tgt_col = self.tgt_v * T + self.tgt_f
        self.tgt_xp = self.tgt_x.T.contiguous()
        self.tgt_w = 1.0 / (self.counts[self.tgt_f] * self.n_contact_frames)  # ∂L_contact/∂d² (squared)
        # the targets in their frame's object frame, c = R⁰ᵀ(x − t⁰) (`refine_object` moves them)
        self.tgt_c = torch.einsum("kji,kj->ki", self.obj_R[self.tgt_f], self.tgt_x - self.obj_t[self.tgt_f])
        self.tgt_cp = self.tgt_c.T.contiguous()
        self.near_f = self.near_v = None
        self.radius = float(np.linalg.norm(model.mesh.vertices, axis=1).max())
        self.hand_depth = self._along_ray_scaling("reg_transl_depth", init.transl, camera_centres)
        self.object_depth = self._along_ray_scaling("reg_object_transl_depth", object_poses[:, :3, 3],
                                                    camera_centres)
        self.depth_only = cfg.refine_object and cfg.object_freedom == "depth"
        if self.depth_only:
            if camera_centres is None:
                raise ValueError("object_freedom 'depth' needs the camera centres (the along-ray direction)")
            self.object_ray = _unit_rays(object_poses[:, :3, 3], camera_centres, dtype)

    def _along_ray_scaling(self, name: str, points: np.ndarray,
                      camera_centres: np.ndarray | None) -> tuple[float, torch.Tensor] | None:
        """(√k − 1, the unit camera rays (T, 3) through `points`) for the anchor weight `name`'s
        k; None for k = 1 (isotropic)."""
        k = getattr(self.cfg, name)
        if k == 1.0:
            return None
        if not k > 0:
            raise ValueError(f"{name} must be > 0, got {k}")
        if camera_centres is None:
            raise ValueError(f"{name} != 1 needs the camera centres (the along-ray direction)")
        return float(np.sqrt(k) - 1.0), _unit_rays(points, camera_centres, self.dtype)

    @staticmethod
    def _weighted(d: torch.Tensor, scaling: tuple[float, torch.Tensor] | None) -> torch.Tensor:
        """M_t d_t with M_t = I + (√k − 1) u_t u_tᵀ: ‖M d‖² = ‖d_⊥‖² + k (d·u)² (identity for k = 1)."""
        if scaling is None:
            return d
        gain, u = scaling
        return d + gain * (d * u).sum(-1, keepdim=True) * u

    def depth_weighted(self, d: torch.Tensor) -> torch.Tensor:
        """The hand translation anchor's M_t d_t (`reg_transl_depth`)."""
        return self._weighted(d, self.hand_depth)

    def initial_variables(self) -> tuple[torch.Tensor, ...]:
        """(θ, Δω, τ cm) of the hand, then with `refine_object` the object's: (δω_o, δτ_o cm),
        or (s cm (T, 1),) with `object_freedom: depth`."""
        hand = (self.pose0.clone().requires_grad_(True), torch.zeros(self.T, 3, dtype=self.dtype,
                requires_grad=True), self.t0_cm.clone().requires_grad_(True))
        if not self.cfg.refine_object:
            return hand
        shapes = [(self.T, 1)] if self.depth_only else [(self.T, 3), (self.T, 3)]
        return hand + tuple(torch.zeros(shape, dtype=self.dtype, requires_grad=True) for shape in shapes)

    def object_correction(self, object_vars: tuple[torch.Tensor, ...]
                          ) -> tuple[torch.Tensor | None, torch.Tensor | None]:
        """(δω_o or None, δτ_o cm or None) of the object's variables (none: the imported poses)."""
        if not object_vars:
            return None, None
        if self.depth_only:
            (s,) = object_vars
            return None, s * self.object_ray
        obj_rot, obj_t_cm = object_vars
        return obj_rot, obj_t_cm

    def object_pose(self, obj_rot: torch.Tensor | None = None,
                    obj_t_cm: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """The object's rotations (T, 3, 3) and positions (T, 3, m) for its corrections (each
        None: the imported one)."""
        R = self.obj_R if obj_rot is None else axis_angle_to_matrix(obj_rot) @ self.obj_R
        t = self.obj_t if obj_t_cm is None else self.obj_t + obj_t_cm / CM
        return R, t

    def posed(self, pose: torch.Tensor, d_rot: torch.Tensor, t_cm: torch.Tensor):
        """The hand model's output (`HandOutput`) for the variables: world frame, metres."""
        rot = axis_angle_to_matrix(d_rot) @ self.rot0
        return self.hand_model(pose, self.betas, rot, t_cm / CM)

    def vertices(self, pose: torch.Tensor, d_rot: torch.Tensor, t_cm: torch.Tensor) -> torch.Tensor:
        return self.posed(pose, d_rot, t_cm).vertices   # (T, V, 3) world, metres

    def refresh(self, pose: torch.Tensor, d_rot: torch.Tensor, t_cm: torch.Tensor,
                *object_vars: torch.Tensor) -> None:
        """Re-select the (frame, vertex) pairs close enough to the object to need the SDF."""
        with torch.no_grad():
            self._select(self.posed(pose, d_rot, t_cm).planar_vertices,
                         *self.object_pose(*self.object_correction(object_vars)))

    def _select(self, planar: torch.Tensor, obj_R: torch.Tensor, obj_t: torch.Tensor) -> None:
        """The near pairs from planar vertices (3, V, T) for object poses (T, 3, 3), (T, 3), in
        (frame, vertex) order."""
        with torch.no_grad():
            T = self.T
            obj_Rp, obj_tp = obj_R.detach().permute(1, 2, 0).contiguous(), obj_t.detach().T.contiguous()
            d = (planar - obj_tp[:, None]).reshape(3, -1)  # v − t, column vertex·T + frame
            sq = d.pow(2)
            # a vertex outside the object's bounding sphere (+ band) cannot be near its surface
            # (‖Rᵀ(v − t)‖ = ‖v − t‖: the test needs no rotation of every vertex)
            inside = sq[0] + sq[1] + sq[2] < (self.radius + self.cfg.near_band) ** 2
            # (frame, vertex) order, as the SDF sums expect
            f, i = torch.nonzero(inside.view(-1, T).T, as_tuple=True)
            cols = i * T + f
            R = _columns(obj_Rp, f)  # (3, 3, C)
            local = _combine(d.index_select(1, cols), R)  # Rᵀ(v − t), the same numbers as __call__'s
            near = torch.nonzero(self.model.sdf(local.T) < self.cfg.near_band).flatten()
            self.near_f, self.near_v = f[near], i[near]
            # the fused path's constants of these pairs: planar columns, each one's object pose
            self.near_col = cols[near]
            self.near_R = _columns(R, near)                             # (3, 3, P): [j, i] = R[j, i]
            self.near_Rt = self.near_R.transpose(0, 1).contiguous()     # (3, 3, P): [i, j] = R[j, i]
            self.near_t = obj_tp.index_select(1, self.near_f)           # (3, P)

    def __call__(self, pose: torch.Tensor, d_rot: torch.Tensor, t_cm: torch.Tensor,
                 *object_vars: torch.Tensor, refresh: bool = False) -> dict[str, torch.Tensor]:
        cfg, T = self.cfg, self.T
        v = self.vertices(pose, d_rot, t_cm)
        obj_rot, obj_t_cm = self.object_correction(object_vars)
        obj_R, obj_t = self.object_pose(obj_rot, obj_t_cm)
        if refresh or self.near_f is None:
            self._select(v.detach().permute(2, 1, 0), obj_R, obj_t)
        f, i = self.near_f, self.near_v
        # all vertices to the object frame in one batched product, then the near ones
        local = torch.bmm(v - obj_t[:, None], obj_R)[f, i]
        sdf = torch.relu(-self.model.sdf(local) * MM).pow(2).sum() / T
        if len(self.tgt_f):
            if not object_vars:   # the imported poses
                target = self.tgt_x
            else:  # targets fixed in the object's frame move with it
                target = torch.einsum("kji,ki->kj", obj_R[self.tgt_f], self.tgt_c) + obj_t[self.tgt_f]
            d2 = ((v[self.tgt_f, self.tgt_v] - target) * CM).pow(2).sum(-1)
            if cfg.contact_scale > 0:  # a wrong target (far from its vertex) pulls with bounded force
                rho2 = cfg.contact_scale ** 2
                d2 = rho2 * d2 / (d2 + rho2)
            per_frame = torch.zeros(T, dtype=d2.dtype).index_add(0, self.tgt_f, d2) / self.counts
            contact = per_frame.sum() / self.n_contact_frames
        else:
            contact = v.new_zeros(())
        reg = self._reg(pose, d_rot, t_cm) + self._object_reg(obj_rot, obj_t_cm)
        total = cfg.w_contact * contact + cfg.w_sdf * sdf + cfg.w_reg * reg
        return {"total": total, "contact": contact, "sdf": sdf, "reg": reg}

    def fused(self, pose: torch.Tensor, d_rot: torch.Tensor, t_cm: torch.Tensor,
              *object_vars: torch.Tensor, refresh: bool = False) -> dict[str, torch.Tensor]:
        """`__call__`'s terms (the same values; gradients equal up to round-off) with L_contact
        and L_sdf as one node (`_VertexTerms`) on the hand's planar vertices and L_reg as
        another (`_Regulariser`): the solve's path; `__call__` is the plain reference."""
        cfg = self.cfg
        planar = self.posed(pose, d_rot, t_cm).planar_vertices
        obj_rot, obj_t_cm = self.object_correction(object_vars)
        obj_R, obj_t = self.object_pose(obj_rot, obj_t_cm)
        if refresh or self.near_f is None:
            self._select(planar.detach(), obj_R, obj_t)
        contact, sdf = _VertexTerms.apply(planar, obj_R, obj_t, self)
        reg = _Regulariser.apply(pose, d_rot, t_cm, self) + self._object_reg(obj_rot, obj_t_cm)
        total = cfg.w_contact * contact + cfg.w_sdf * sdf + cfg.w_reg * reg
        return {"total": total, "contact": contact, "sdf": sdf, "reg": reg}

    def _reg(self, pose: torch.Tensor, d_rot: torch.Tensor, t_cm: torch.Tensor) -> torch.Tensor:
        """L_reg through autograd (the reference of `_Regulariser`)."""
        cfg = self.cfg
        return (cfg.reg_pose * _mean_sq(pose - self.pose0) + cfg.reg_rot * _mean_sq(d_rot)
                + cfg.reg_transl * _mean_sq(self.depth_weighted(t_cm - self.t0_cm))
                + cfg.reg_transl_accel * _mean_sq(_second_difference(t_cm))
                + cfg.reg_rot_accel * _mean_sq(_second_difference(d_rot))
                + cfg.reg_pose_velocity * _mean_sq(pose[1:] - pose[:-1]))

    def _object_reg(self, obj_rot: torch.Tensor | None, obj_t_cm: torch.Tensor | None) -> torch.Tensor:
        """The object's part of L_reg (0 without object variables): anchors to the imported poses,
        smoothness of the corrected translation and of the rotation's correction (none with
        `object_freedom: depth`, whose rotation stays the imported one)."""
        if obj_t_cm is None:
            return self.pose0.new_zeros(())
        cfg = self.cfg
        reg = (cfg.reg_object_transl * _mean_sq(self._weighted(obj_t_cm, self.object_depth))
               + cfg.reg_object_transl_accel * _mean_sq(_second_difference(self.obj_t * CM + obj_t_cm)))
        if obj_rot is not None:
            reg = reg + cfg.reg_object_rot * _mean_sq(obj_rot) + cfg.reg_object_rot_accel * _mean_sq(
                _second_difference(obj_rot))
        return reg

    def object_poses(self, *object_vars: torch.Tensor) -> np.ndarray:
        """(T, 4, 4) float64 object poses of the object's variables."""
        with torch.no_grad():
            R, t = self.object_pose(*self.object_correction(object_vars))
        out = np.tile(np.eye(4), (self.T, 1, 1))
        out[:, :3, :3], out[:, :3, 3] = R.numpy(), t.numpy()
        return out

    def hand(self, pose: torch.Tensor, d_rot: torch.Tensor, t_cm: torch.Tensor) -> HandTrajectory:
        with torch.no_grad():
            rot = (axis_angle_to_matrix(d_rot) @ self.rot0).numpy().astype(np.float64)
        init = self.init
        return HandTrajectory(init.side, pose.detach().numpy().astype(np.float64), rot,
                              (t_cm.detach() / CM).numpy().astype(np.float64), init.betas, init.valid,
                              init.backend)


def solve_hoi(hand_model, init: HandTrajectory, model: ObjectModel, object_poses: np.ndarray,
              targets: tuple[np.ndarray, np.ndarray, np.ndarray], cfg: HOISolveConfig,
              reference: bool = False, dtype: torch.dtype = torch.float32,
              camera_centres: np.ndarray | None = None) -> SolveResult:
    """Refine `init` towards the contact targets (frame (K,), vertex (K,), world point (K,3)).

    `reference`: the plain path (autograd through `HOIObjective.__call__`, `torch.optim.Adam`)
    instead of the fused one, for tests and the benchmark's before/after; `dtype`: the solve's
    float type (float64 with a float64 hand for comparisons below float32 round-off);
    `camera_centres` (T, 3) world: needed by `reg_transl_depth` ≠ 1.
    """
    with torch_threads(cfg.threads):
        objective = HOIObjective(hand_model, init, model, object_poses, targets, cfg, dtype=dtype,
                                 camera_centres=camera_centres)
        variables = objective.initial_variables()
        opt = torch.optim.Adam(list(variables), lr=cfg.lr) if reference else _Adam(list(variables), cfg.lr)
        evaluate = objective if reference else objective.fused
        curve: dict[str, list[float]] = {"iteration": [], "total": [], "contact": [], "sdf": [], "reg": []}
        start = time.perf_counter()
        for it in range(cfg.iterations):
            opt.zero_grad()
            terms = evaluate(*variables, refresh=it % cfg.refresh_every == 0)
            terms["total"].backward()
            opt.step()
            if it % cfg.log_every == 0 or it == cfg.iterations - 1:
                curve["iteration"].append(it)
                for k, value in terms.items():
                    curve[k].append(float(value.detach()))
        wall = time.perf_counter() - start
        poses = objective.object_poses(*variables[3:]) if cfg.refine_object else None
        return SolveResult(objective.hand(*variables[:3]), poses, curve, wall, wall / max(1, cfg.iterations))
