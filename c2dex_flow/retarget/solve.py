"""`retarget_solve`: contact-interaction-preserving retargeting (paper Sec. III-B).

Starting from `retarget_init`, all frames at once, Adam minimises

    λ_contact L_contact + λ_Lap L_Lap + λ_pene L_pene + λ_smooth L_smooth

- L_contact: per frame, Σ over active fingers of ‖robot pad − stable object-side target‖²;
- L_Lap: the interaction mesh of human keypoints + N_o object surface points
  (`InteractionMesh`), the robot keypoints in place of the human ones;
- L_pene: Σ over collision spheres of relu(r − sdf(centre))² against the object (SDF in the
  object frame) plus Σ over self-collision pairs of their squared penetration depth;
- L_smooth: squared frame-to-frame differences of joints and wrist pose.

Every term is a mean over frames of per-frame sums. Joints stay inside their limits by the
sigmoid parameterisation of `MotionParams`.

Every point is computed in the object's frame of its frame (one FK, the object pose folded
into the wrist pose): the SDF reads it as it is, and the other terms are distances, so their
targets (contact targets, human keypoints) are moved into that frame once, at set-up.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
import torch
from torch.autograd.function import once_differentiable

from c2dex_flow.geometry import ObjectModel
from c2dex_flow.io.robot_traj import RobotTrajectory
from c2dex_flow.robot import RobotHand

from .adam import FlatAdam
from .config import SolveConfig
from .contacts import robot_pads
from .fused import (
    PENE_SAFETY,
    PenetrationRef,
    SelfPairsRef,
    add_pairs,
    penetration_np,
    self_overlap_np,
    sphere_overlap,
    squared_motion,
)
from .init import motion_trajectory, smoothness
from .laplacian import InteractionMesh
from .motion import ObjectFrameMotion
from .params import MotionParams

log = logging.getLogger(__name__)

BOX_SLACK = 0.005  # m: allowance of the near-set box test for the grid SDF's error off the mesh


@dataclass
class RetargetInputs:
    """What the solve reads besides the robot hand and its initial trajectory (world frame)."""

    human_keypoints: np.ndarray   # (T, 21, 3)
    object_model: ObjectModel
    object_poses: np.ndarray      # (T, 4, 4) object → world
    contact_active: np.ndarray    # (T, 5) bool, per human finger
    contact_targets: np.ndarray   # (T, 5, 3)
    fps: float = 30.0
    palm_active: np.ndarray | None = None   # (T,) bool: the human palm has stable contacts
    palm_targets: np.ndarray | None = None  # (T, 3) their mean target

    def check(self) -> RetargetInputs:
        T = len(self.human_keypoints)
        shapes = {"human_keypoints": (self.human_keypoints.shape, (T, 21, 3)),
                  "object_poses": (self.object_poses.shape, (T, 4, 4)),
                  "contact_active": (self.contact_active.shape, (T, 5)),
                  "contact_targets": (self.contact_targets.shape, (T, 5, 3))}
        if self.palm_active is not None:
            shapes.update({"palm_active": (self.palm_active.shape, (T,)),
                           "palm_targets": (np.shape(self.palm_targets), (T, 3))})
        for name, (got, want) in shapes.items():
            if tuple(got) != want:
                raise ValueError(f"RetargetInputs.{name} has shape {tuple(got)}, expected {want}")
        return self


class RetargetObjective(torch.nn.Module):
    """The solve's loss terms for one trajectory (constants built once)."""

    def __init__(self, hand: RobotHand, inputs: RetargetInputs, config: SolveConfig) -> None:
        super().__init__()
        inputs.check()
        self.hand, self.cfg, self.model = hand, config, inputs.object_model
        dt = hand.limits.dtype
        T = len(inputs.human_keypoints)
        self.T = T
        poses = torch.tensor(np.array(inputs.object_poses), dtype=dt)  # a copy: the input may be read-only
        self.register_buffer("obj_rot", poses[:, :3, :3].contiguous())
        self.register_buffer("obj_transl", poses[:, :3, 3].contiguous())
        # contact: active human fingers that the robot has a pad for
        pads = robot_pads(hand)
        with_pad = np.flatnonzero(pads >= 0)  # human fingers the robot has a pad for
        active = np.asarray(inputs.contact_active, bool) & (pads >= 0)[None]
        pad_index, weight = pads[with_pad], active[:, with_pad].astype(np.float64)
        targets = _to_object(inputs.contact_targets[:, with_pad], inputs.object_poses)
        palm = np.zeros(T, bool)
        if config.lambda_palm > 0 and inputs.palm_active is not None and "palm" in hand.pad_names:
            palm = np.asarray(inputs.palm_active, bool)
        # surface: (frame, finger column) pads asked onto the surface instead of their targets
        surface = weight.astype(bool) & palm[:, None] if config.palm_surface else np.zeros_like(weight, bool)
        weight[surface] = 0.0
        if palm.any():  # the palm pad as one more column, weighted λ_palm / λ_contact
            pad_index = np.append(pad_index, hand.pad_names.index("palm"))
            weight = np.concatenate([weight, palm[:, None] * (config.lambda_palm / config.lambda_contact)], 1)
            palm_local = _to_object(inputs.palm_targets[:, None], inputs.object_poses)
            targets = np.concatenate([targets, palm_local], 1)
            surface = np.concatenate([surface, np.zeros((T, 1), bool)], 1)
        self.register_buffer("pad_index", torch.as_tensor(pad_index, dtype=torch.long))
        self.register_buffer("active", torch.as_tensor(weight, dtype=dt))
        self.register_buffer("targets", torch.as_tensor(targets, dtype=dt))
        self.surface_np = surface
        self.surface = torch.as_tensor(surface)
        self.has_targets = bool((weight > 0).any())   # any pad (fingers or palm) with a target
        self.active_np = active
        # (T,) the penetration margin of each frame: `pene_margin`, wider before and after a grasp
        self.margin = approach_margin(active.any(axis=1), config)
        self._flat_margin = np.repeat(self.margin, len(hand.sphere_radii))   # (T · S,) per flat sphere
        # interaction mesh: mapped keypoints, then the posed canonical object points
        self.kp_index = torch.nonzero(hand.keypoint_mask).flatten()
        pts = inputs.object_model.sample(config.n_object_points, config.object_seed).points
        posed = np.einsum("tij,nj->tni", inputs.object_poses[:, :3, :3], pts) + \
            inputs.object_poses[:, None, :3, 3]
        self.register_buffer("object_points", torch.as_tensor(posed, dtype=dt))
        self.mesh = None
        if config.use_lap:  # topology and weights from the world frame; the loss is invariant
            human = np.concatenate([inputs.human_keypoints[:, self.kp_index.numpy()], posed], 1)
            self.mesh = InteractionMesh(human, len(self.kp_index), dt)
            local = _to_object(inputs.human_keypoints[:, self.kp_index.numpy()], inputs.object_poses)
            self.mesh.human = torch.as_tensor(local, dtype=dt)
        pairs = hand.self_collision_pairs
        self.has_self = len(pairs) > 0
        self.register_buffer("pair_i", pairs[:, 0].contiguous())
        self.register_buffer("pair_j", pairs[:, 1].contiguous())
        # every point the terms read, posed by one gather and one product: pads, keypoints, spheres
        links = [hand._pad_link.index_select(0, self.pad_index),
                 hand._kp_link.index_select(0, self.kp_index), hand._sph_link]
        offsets = [hand._pad_offset.index_select(0, self.pad_index),
                   hand._kp_offset.index_select(0, self.kp_index), hand._sph_centre]
        self.register_buffer("point_link", torch.cat(links))
        self.register_buffer("point_offset", torch.cat(offsets).to(dt))
        self.split = [len(x) for x in links]
        self.register_buffer("point_map", _point_map(self.point_link, self.point_offset,
                                                     len(hand.link_names)))
        self._fuse_quadratic(dt)
        self.near: torch.Tensor | None = None
        self.near_radii: torch.Tensor | None = None
        self.near_margin: torch.Tensor | None = None
        self.self_ref: SelfPairsRef | None = None
        self.pene_ref: PenetrationRef | None = None
        self._pairs_np: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.centres_ref: np.ndarray | None = None  # (N, 3) sphere centres at the last selection
        self._box = np.asarray(inputs.object_model.mesh.bounds, np.float64)  # (2, 3), object frame

    def _fuse_quadratic(self, dt: torch.dtype) -> None:
        """L_contact and L_Lap as one quadratic form per frame over e = (pads − targets,
        keypoints − human keypoints): (T, M, M) block diagonal λ_contact·diag(active) and
        λ_Lap·LᵀL, with the references (T, M, 3); None when both terms are off."""
        cfg, n_pad, T = self.cfg, len(self.pad_index), self.T
        n_kp = len(self.kp_index)
        self.n_quad = n_pad + n_kp
        contact = cfg.use_contact and self.has_targets
        if not contact and self.mesh is None:
            self.quad = self.quad_ref = None
            return
        quad = torch.zeros(T, self.n_quad, self.n_quad, dtype=dt)
        ref = torch.zeros(T, self.n_quad, 3, dtype=dt)
        if contact:
            quad[:, :n_pad, :n_pad] = cfg.lambda_contact * torch.diag_embed(self.active)
            ref[:, :n_pad] = self.targets
        if self.mesh is not None:
            quad[:, n_pad:, n_pad:] = cfg.lambda_lap * self.mesh._gram
            ref[:, n_pad:] = self.mesh.human
        self.quad, self.quad_ref = quad, ref

    def select_all(self) -> None:
        """Every sphere and self-collision pair again (e.g. for the final terms)."""
        self.near = self.near_radii = self.pene_ref = self.self_ref = None

    def _self_pairs(self, radii: torch.Tensor) -> tuple[tuple[torch.Tensor, torch.Tensor], torch.Tensor]:
        """Flat (frame · S + sphere) indices (i, j) of every self-collision pair of every frame,
        and their reach (sum of radii)."""
        S = len(radii)
        frames = torch.arange(self.T, device=radii.device)[:, None] * S
        i = (frames + self.pair_i).reshape(-1)
        j = (frames + self.pair_j).reshape(-1)
        reach = (radii.index_select(0, self.pair_i) + radii.index_select(0, self.pair_j)).repeat(self.T)
        return (i, j), reach

    def points_in_object(self, q: torch.Tensor, rot: torch.Tensor, transl: torch.Tensor
                         ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Pads, keypoints and sphere centres (T, ·, 3) in each frame's object frame (`_points`)."""
        return self._points(q, rot, transl).split(self.split, dim=-2)

    def _points(self, q: torch.Tensor, rot: torch.Tensor, transl: torch.Tensor) -> torch.Tensor:
        """Pads, keypoints and sphere centres, in that order, (T, P, 3) in each frame's object
        frame, from one FK: the wrist pose seen from the object, R_oᵀ R_w and R_oᵀ (t_w − t_o),
        poses the FK's root link (`_points_local`)."""
        obj_rot_t = self.obj_rot.to(q.dtype).transpose(1, 2)
        rot_o = obj_rot_t @ rot
        transl_o = (obj_rot_t @ (transl - self.obj_transl.to(q.dtype))[..., None])[..., 0]
        return self._points_local(q, rot_o, transl_o)

    def _points_local(self, q: torch.Tensor, rot_o: torch.Tensor, transl_o: torch.Tensor) -> torch.Tensor:
        """`_points` from the wrist pose in each frame's object frame: the FK posed at its root,
        then one matrix product of the (T, 3, 4L) link transforms with the constant (4L, P)
        point map gives every point (instead of a 3×3 product per point)."""
        rot_l, trans_l = self.hand.link_frames(q, (rot_o, transl_o))  # posed at the FK's root
        return self._posed(rot_l, trans_l).transpose(1, 2)

    def _posed(self, rot_l: torch.Tensor, trans_l: torch.Tensor) -> torch.Tensor:
        """Every point (T, 3, P) from link frames (T, L, 3, 3), (T, L, 3): one product of the
        (3T, 4L) link transforms with the point map."""
        T, L = rot_l.shape[0], rot_l.shape[1]
        links = torch.cat([rot_l, trans_l[..., None]], dim=-1).transpose(1, 2).reshape(T * 3, 4 * L)
        return (links @ self.point_map.to(rot_l.dtype)).reshape(T, 3, -1)

    def _pairs(self, dtype: np.dtype) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`_self_pairs` in numpy (flat i, j and reach), built once."""
        if self._pairs_np is None:
            (i, j), reach = self._self_pairs(self.hand.sphere_radii.to(torch.float64))
            self._pairs_np = (i.numpy(), j.numpy(), reach.numpy())
        i, j, reach = self._pairs_np
        return i, j, reach.astype(dtype, copy=False)

    def world_points(self, q: torch.Tensor, rot: torch.Tensor, transl: torch.Tensor
                     ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """`points_in_object` in the world frame (pads, keypoints, sphere centres)."""
        dt = q.dtype
        return tuple(p @ self.obj_rot.to(dt).transpose(1, 2) + self.obj_transl.to(dt)[:, None]
                     for p in self.points_in_object(q, rot, transl))

    @torch.no_grad()
    def select_near(self, q: torch.Tensor, rot: torch.Tensor, transl: torch.Tensor) -> int:
        """Keep the (frame, sphere) pairs whose sphere is within `near_band` of the object's
        surface (+ its radius) for the penetration term, and the self-collision pairs within
        `near_band` of touching, at joints q and wrist pose (rot, transl); returns how many
        spheres are near."""
        return self._refresh(self.points_in_object(q, rot, transl)[2].reshape(-1, 3))

    @torch.no_grad()
    def _refresh(self, local: torch.Tensor) -> int:
        """`select_near` at flat sphere centres (N, 3) in the object frames. The references
        the iterations' prefilters measure the spheres' motion from (`fused.PenetrationRef`,
        `fused.SelfPairsRef`) are taken here."""
        cfg, c = self.cfg, local.detach().numpy()
        radii = self.hand.sphere_radii.to(local.dtype).repeat(self.T)
        margin = self._sphere_margin(c.dtype)
        band = radii.numpy() + margin + cfg.near_band
        # the surface lies in the mesh's box: a centre farther from the box than its band (plus
        # the grid's error allowance) is not near, and its SDF is not needed
        outside = np.maximum(np.maximum(self._box[0] - c, c - self._box[1]), 0.0)
        candidates = np.flatnonzero(np.einsum("ki,ki->k", outside, outside) < (band + BOX_SLACK) ** 2)
        phi = np.full(len(c), np.inf, c.dtype)
        phi[candidates] = self.model.sdf_grid.evaluate(np.take(c, candidates, axis=0))[0]
        near = np.flatnonzero(phi < band)
        self.near = torch.as_tensor(near)
        self.near_margin = torch.as_tensor(margin[near])
        self.near_radii = radii.index_select(0, self.near)
        reach = self.near_radii.numpy() + margin[near]
        clearance = ((phi[near] - reach) / PENE_SAFETY).astype(c.dtype)
        self.pene_ref = PenetrationRef(near, reach, clearance, self.model.sdf_grid)
        self.centres_ref = c.copy()
        if self.has_self:  # every pair of every frame, then those within `near_band`
            i, j, pair_reach = self._pairs(c.dtype)
            d = np.take(c, i, axis=0) - np.take(c, j, axis=0)  # (take: faster than c[i] for rows)
            gap2 = np.einsum("ki,ki->k", d, d)
            k = np.flatnonzero(gap2 < (pair_reach + cfg.near_band) ** 2)
            slack = (0.5 * (np.sqrt(gap2[k]) - pair_reach[k])).astype(c.dtype)
            self.self_ref = SelfPairsRef(i[k], j[k], pair_reach[k], i[k] // len(self.hand.sphere_radii),
                                         slack, self.T)
        return len(near)

    def _self_term(self, centres: torch.Tensor, radii: torch.Tensor) -> torch.Tensor:
        """Σ squared overlap of every self-collision pair (flat centres (N, 3)); pairs that do
        not overlap add nothing and have no gradient (`fused.sphere_overlap`)."""
        (i, j), reach = self._self_pairs(radii)
        return sphere_overlap(centres, torch.cat([i, j]), reach)

    def terms(self, q: torch.Tensor, rot: torch.Tensor, transl: torch.Tensor
              ) -> dict[str, torch.Tensor]:
        """Each (unweighted) term for wrist pose (rot, transl) and joints q, all (T, …)."""
        hand, cfg, T = self.hand, self.cfg, self.T
        pad, kp, local = self.points_in_object(q, rot, transl)  # one FK for every point set
        out: dict[str, torch.Tensor] = {}
        zero = q.sum() * 0.0
        if cfg.use_contact and self.has_targets:
            out["contact"] = ((pad - self.targets).square().sum(-1) * self.active).sum() / T
        else:
            out["contact"] = zero
        if cfg.use_contact and self.surface_np.any():
            out["surface"] = self.model.sdf(pad[self.surface]).square().sum() / T
        else:
            out["surface"] = zero
        out["lap"] = self.mesh.loss(kp) if self.mesh is not None else zero
        radii = hand.sphere_radii.to(q.dtype)
        out["pene"] = self._pene(local.reshape(-1, 3)) / T
        out["self"] = self._self_term(local.reshape(-1, 3), radii) / T if self.has_self else zero
        out["smooth"] = smoothness(q, rot, transl, cfg.transl_scale) / T
        return out

    def _pene(self, local: torch.Tensor) -> torch.Tensor:
        """Σ relu(r + margin − φ)² over the (near) spheres, flat centres (N, 3) in the object frame."""
        if self.near is not None:  # only spheres near the object can penetrate it
            pts = local.index_select(0, self.near)
            reach = self.near_radii.to(local.dtype) + self.near_margin.to(local.dtype)
        else:
            pts = local
            reach = self.hand.sphere_radii.to(local.dtype).repeat(self.T) + \
                torch.as_tensor(self._sphere_margin(np.float64), dtype=local.dtype)
        if not len(pts):  # (the SDF query has a fixed cost: skip it when no sphere is near)
            return local.new_zeros(())
        return torch.relu(reach - self.model.sdf(pts)).square().sum()

    def _sphere_margin(self, dtype) -> np.ndarray:
        """(T · S,) each flat sphere's penetration margin (its frame's, `approach_margin`)."""
        return self._flat_margin.astype(dtype, copy=False)

    def loss(self, motion: ObjectFrameMotion, refresh: bool = False) -> torch.Tensor:
        """The weighted total of `forward` with fewer operations, for the iterations: the
        motion in the object frames with L_smooth as one node (`ObjectFrameMotion`), contact
        and Laplacian terms as one quadratic form (`_fuse_quadratic`), penetration and
        self-collision only where the spheres' motion since `select_near` allows any
        (`refresh`: select again at this iteration's spheres first)."""
        q, rot_o, transl_o, smooth = motion()
        rot_l, trans_l = self.hand.link_frames(q, (rot_o, transl_o))  # posed at the FK's root
        points = _PointTerms.apply(rot_l, trans_l, self, refresh)
        return (smooth * self.cfg.lambda_smooth + points) / self.T

    def _point_terms(self, rot_l: torch.Tensor, trans_l: torch.Tensor, refresh: bool
                     ) -> tuple[float, torch.Tensor, torch.Tensor]:
        """λ_contact L_contact + λ_Lap L_Lap + λ_pene L_pene + λ_self L_self (sums over frames)
        of link frames (T, L, 3, 3), (T, L, 3) in the object frames, and its gradients to them.

        Every point by one product with the point map, then numpy: the quadratic form,
        penetration and self-collision through their prefilters (`fused.penetration_np`,
        `fused.self_overlap_np`), and the gradients back through the same product."""
        cfg, T, L = self.cfg, rot_l.shape[0], rot_l.shape[1]
        point_map = self.point_map.to(rot_l.dtype)
        posed = self._posed(rot_l, trans_l).numpy()  # (T, 3, P)
        n = self.n_quad
        grad = np.zeros_like(posed)
        value = 0.0
        if self.quad is not None:
            e = posed[:, :, :n].transpose(0, 2, 1) - self.quad_ref.numpy()
            he = np.matmul(self.quad.numpy(), e)
            value += float(np.einsum("tmc,tmc->", e, he))
            grad[:, :, :n] = 2.0 * he.transpose(0, 2, 1)
        if cfg.use_contact and self.surface_np.any():  # Σ φ(pad)², its gradient 2 φ ∇φ
            t_idx, f_idx = np.nonzero(self.surface_np)
            phi, g = self.model.sdf_grid.evaluate(np.ascontiguousarray(posed[t_idx, :, f_idx]))
            value += cfg.lambda_contact * float(np.dot(phi, phi))
            np.add.at(grad, (t_idx, slice(None), f_idx), (2.0 * cfg.lambda_contact * phi)[:, None] * g)
        centres = np.ascontiguousarray(posed[:, :, n:].transpose(0, 2, 1)).reshape(-1, 3)
        if refresh:
            self._refresh(torch.from_numpy(centres))
        if self.pene_ref is None or (self.has_self and self.self_ref is None):  # never selected:
            self._select_every(centres)  # every sphere, every pair
        g_centres = np.zeros_like(centres)
        moved2 = squared_motion(centres, self.centres_ref)  # both prefilters measure from there
        if len(self.pene_ref.near):
            v, index, g = penetration_np(centres, self.pene_ref, moved2)
            value += cfg.lambda_pene * v
            g_centres[index] += cfg.lambda_pene * g
        if self.has_self:
            v, i, j, g = self_overlap_np(centres, self.self_ref, moved2)
            value += cfg.lambda_self * v
            add_pairs(g_centres, i, j, cfg.lambda_self * g)
        grad[:, :, n:] = g_centres.reshape(T, -1, 3).transpose(0, 2, 1)
        g_links = torch.from_numpy(grad).reshape(T * 3, -1) @ point_map.T
        g_links = g_links.reshape(T, 3, L, 4).transpose(1, 2)
        return value, g_links[..., :3], g_links[..., 3]

    def _select_every(self, centres: np.ndarray) -> None:
        """References that check every sphere and every self-collision pair (no refresh)."""
        dt = centres.dtype
        radii = self.hand.sphere_radii.to(torch.float64).repeat(self.T).numpy().astype(dt)
        self.pene_ref = PenetrationRef(np.arange(len(centres)), radii + self._sphere_margin(dt),
                                       np.full(len(centres), -np.inf, dt), self.model.sdf_grid)
        self.centres_ref = centres.copy()
        if self.has_self:
            i, j, reach = self._pairs(dt)
            self.self_ref = SelfPairsRef(i, j, reach, i // len(self.hand.sphere_radii),
                                         np.full(len(i), -np.inf, dt), self.T)

    def forward(self, q: torch.Tensor, rot: torch.Tensor, transl: torch.Tensor
                ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        t = self.terms(q, rot, transl)
        c = self.cfg
        total = (c.lambda_contact * (t["contact"] + t["surface"]) + c.lambda_lap * t["lap"]
                 + c.lambda_pene * t["pene"]
                 + c.lambda_self * t["self"] + c.lambda_smooth * t["smooth"])
        return total, t


class _PointTerms(torch.autograd.Function):
    """`RetargetObjective._point_terms` as one autograd node (its gradient computed with it)."""

    @staticmethod
    def forward(ctx, rot_l, trans_l, objective, refresh):  # type: ignore[override]
        value, ctx.g_rot, ctx.g_trans = objective._point_terms(rot_l.detach(), trans_l.detach(), refresh)
        return torch.as_tensor(value, dtype=rot_l.dtype)

    @staticmethod
    @once_differentiable
    def backward(ctx, grad):  # type: ignore[override]
        return ctx.g_rot * grad, ctx.g_trans * grad, None, None


def approach_margin(any_active: np.ndarray, cfg: SolveConfig) -> np.ndarray:
    """(T,) the penetration margin per frame (m): `pene_margin`, and before the first frame with an
    active contact (the approach) and after the last (the release) `approach_clearance` more,
    reached `approach_frames` frames away from it (linear); gaps between active frames keep
    `pene_margin` (a reconstruction's contacts drop out mid-hold, and a wider margin there opens
    the hand); unchanged where no frame has an active contact (nothing to approach)."""
    any_active = np.asarray(any_active, bool)
    out = np.full(len(any_active), cfg.pene_margin)
    if cfg.approach_clearance <= 0 or not any_active.any():
        return out
    on = np.flatnonzero(any_active)
    t = np.arange(len(any_active))
    d = np.maximum(on[0] - t, 0) + np.maximum(t - on[-1], 0)
    return out + cfg.approach_clearance * np.minimum(1.0, d / cfg.approach_frames)


def _to_object(points: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """World points (T, K, 3) in each frame's object frame (poses (T, 4, 4) object → world)."""
    return np.einsum("tki,tij->tkj", points - poses[:, None, :3, 3], poses[:, :3, :3])


def _point_map(link: torch.Tensor, offset: torch.Tensor, n_links: int) -> torch.Tensor:
    """(4L, P): column p holds point p's offset (and a 1) in the rows of its link, so that
    [R_l | t_l] (3, 4L) times it is every point R_l(p) o_p + t_l(p)."""
    out = torch.zeros(n_links, 4, len(link), dtype=offset.dtype)
    cols = torch.arange(len(link))
    out[link, :3, cols] = offset
    out[link, 3, cols] = 1.0
    return out.reshape(4 * n_links, len(link))


def params_from(hand: RobotHand, traj: RobotTrajectory, transl_scale: float) -> MotionParams:
    """Optimisation parameters starting at a trajectory (its wrist pose is the reference)."""
    dt = hand.limits.dtype  # (torch.tensor copies: a trajectory read from Parquet is read-only)
    return MotionParams(hand.limits, torch.tensor(traj.q, dtype=dt), torch.tensor(traj.wrist_rot, dtype=dt),
                        torch.tensor(traj.wrist_transl, dtype=dt), transl_scale)


def retarget_solve(hand: RobotHand, init: RobotTrajectory, inputs: RetargetInputs,
                   config: SolveConfig | None = None, method: str = "c2dex") -> RobotTrajectory:
    """The C2Dex retargeting of `inputs` to `hand`, starting at `init` (see module).

    The result's `info` holds the final terms and a loss curve (every 100 iterations).
    """
    cfg = config or SolveConfig()
    if init.actuated != hand.joint_names:
        raise ValueError(f"init trajectory is for joints {init.actuated[:3]}…, not {hand.name}'s")
    objective = RetargetObjective(hand, inputs, cfg)
    params = params_from(hand, init, cfg.transl_scale)
    motion = ObjectFrameMotion(params, objective.obj_rot, objective.obj_transl)
    gamma = (cfg.lr_final / cfg.lr) ** (1.0 / max(cfg.iterations, 1))
    opt = FlatAdam(params.x, cfg.lr, gamma)  # Adam, exponentially decaying learning rate
    curve: list[float] = []
    start, start_cpu = time.perf_counter(), time.thread_time()
    for it in range(cfg.iterations):
        opt.zero_grad()
        loss = objective.loss(motion, refresh=cfg.refresh_every > 0 and it % cfg.refresh_every == 0)
        loss.backward()
        opt.step()
        if it % 100 == 0:
            curve.append(float(loss.detach()))
    elapsed, elapsed_cpu = time.perf_counter() - start, time.thread_time() - start_cpu
    objective.select_all()  # the final terms over every sphere and pair
    with torch.no_grad():
        loss, terms = objective(*params())
    traj = motion_trajectory(hand, params, objective.active_np, inputs.fps, method)
    traj.info = {"loss": float(loss), "terms": {k: float(v) for k, v in terms.items()},
                 "curve": curve, "seconds": elapsed, "cpu_seconds": elapsed_cpu, "iterations": cfg.iterations,
                 "n_edges": 0 if objective.mesh is None else objective.mesh.n_edges}
    log.info("retarget_solve %s: %d iterations in %.1f s, loss %.4g", hand.name, cfg.iterations,
             elapsed, float(loss))
    return traj
