"""Batched, differentiable forward kinematics of a `HandDescription` in torch.

Links are processed level by level (breadth first), so a tree of depth D costs D batched
matrix products whatever its width. Poses are expressed in a chosen `base` frame, rigidly
attached to the root link.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from .description import HandDescription
from .transforms import invert


def _skew(axis: np.ndarray) -> np.ndarray:
    x, y, z = axis
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def breadth_first(desc: HandDescription) -> list[list[str]]:
    """Link names grouped by depth (level 0 = the root)."""
    levels = [[desc.root]]
    while True:
        nxt = [j.child for name in levels[-1] for j in desc.children(name)]
        if not nxt:
            return levels
        levels.append(nxt)


class KinematicTree(torch.nn.Module):
    """Full joint vector (…, J) → link rotations (…, L, 3, 3) and positions (…, L, 3).

    `link_names` gives the output order (breadth first). `base_from_root` (4×4) maps root-link
    coordinates to the output frame.
    """

    def __init__(self, desc: HandDescription, joint_names: Sequence[str],
                 base_from_root: np.ndarray | None = None) -> None:
        super().__init__()
        levels = breadth_first(desc)
        self.link_names: list[str] = [n for lvl in levels for n in lvl]
        self.level_sizes = [len(lvl) for lvl in levels]
        col = {n: i for i, n in enumerate(joint_names)}
        n_links = len(self.link_names)
        rot_o, trans_o = np.tile(np.eye(3), (n_links, 1, 1)), np.zeros((n_links, 3))
        skew, prism = np.zeros((n_links, 3, 3)), np.zeros((n_links, 3))
        anchor, ref = np.zeros((n_links, 3)), np.zeros(n_links)
        joint_col = np.full(n_links, len(joint_names), dtype=np.int64)
        parent_local = np.zeros(n_links, dtype=np.int64)
        pos = {n: i for i, n in enumerate(self.link_names)}
        offsets = np.cumsum([0, *self.level_sizes])
        for i, name in enumerate(self.link_names):
            joint = desc.parent_joint(name)
            if joint is None:
                root_tf = np.eye(4) if base_from_root is None else base_from_root
                rot_o[i], trans_o[i] = root_tf[:3, :3], root_tf[:3, 3]
                continue
            level = int(np.searchsorted(offsets, i, side="right")) - 1
            parent_local[i] = pos[joint.parent] - offsets[level - 1]
            rot_o[i], trans_o[i] = joint.origin[:3, :3], joint.origin[:3, 3]
            if joint.movable:
                joint_col[i] = col[joint.name]
                ref[i] = joint.ref
                anchor[i] = joint.anchor
                if joint.kind == "prismatic":
                    prism[i] = joint.axis
                else:
                    skew[i] = _skew(joint.axis)
        f64 = torch.float64
        self.register_buffer("rot_o", torch.as_tensor(rot_o, dtype=f64))
        self.register_buffer("trans_o", torch.as_tensor(trans_o, dtype=f64))
        self.register_buffer("skew", torch.as_tensor(skew, dtype=f64))
        self.register_buffer("skew2", torch.as_tensor(skew @ skew, dtype=f64))
        self.register_buffer("rot_o_skew", torch.as_tensor(rot_o @ skew, dtype=f64))
        self.register_buffer("rot_o_skew2", torch.as_tensor(rot_o @ skew @ skew, dtype=f64))
        self.register_buffer("prism", torch.as_tensor(prism, dtype=f64))
        self.register_buffer("anchor", torch.as_tensor(anchor, dtype=f64))
        self.register_buffer("ref", torch.as_tensor(ref, dtype=f64))
        self.register_buffer("joint_col", torch.as_tensor(joint_col))
        self.register_buffer("parent_local", torch.as_tensor(parent_local))
        self.has_anchor = bool(np.any(anchor != 0))
        self.has_prism = bool(np.any(prism != 0))
        self.n_joints = len(joint_names)

    def local(self, q_full: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Parent-from-child rotations and translations of every link (root: base-from-root).

        R = R_o (I + sin θ K + (1 − cos θ) K²) = R_o + sin θ (R_o K) + (1 − cos θ)(R_o K²),
        with the products precomputed.
        """
        dt = q_full.dtype
        pad = torch.zeros((*q_full.shape[:-1], 1), dtype=dt, device=q_full.device)
        theta = gather(torch.cat([q_full, pad], dim=-1), self.joint_col, -1)
        theta = theta - self.ref.to(dt)
        cos, sin = cos_sin(theta)
        s = sin[..., None, None]
        c1 = (1.0 - cos)[..., None, None]
        rot = self.rot_o.to(dt) + s * self.rot_o_skew.to(dt) + c1 * self.rot_o_skew2.to(dt)
        trans = self.trans_o.to(dt).expand(rot.shape[:-1])
        if self.has_anchor or self.has_prism:
            t_j = torch.zeros_like(trans)
            if self.has_prism:
                t_j = t_j + self.prism.to(dt) * theta[..., None]
            if self.has_anchor:
                # (I − R_j) a = −(sin θ K a + (1 − cos θ) K² a)
                a = self.anchor.to(dt)
                ka = matvec(self.skew.to(dt), a)
                k2a = matvec(self.skew2.to(dt), a)
                t_j = t_j - s[..., 0] * ka - c1[..., 0] * k2a
            trans = trans + matvec(self.rot_o.to(dt), t_j)
        return rot, trans

    def forward(self, q_full: torch.Tensor, base: tuple[torch.Tensor, torch.Tensor] | None = None
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """Link frames; with `base` = (rot (…, 3, 3), trans (…, 3)) they are posed by it (the
        base frame → another frame, composed once at the root instead of on every link)."""
        rot_l, trans_l = self.local(q_full)
        rots, transs = [rot_l[..., :1, :, :]], [trans_l[..., :1, :]]
        if base is not None:
            rot_b = base[0][..., None, :, :]
            rots, transs = [rot_b @ rots[0]], [matvec(rot_b, transs[0]) + base[1][..., None, :]]
        start = 1
        for size in self.level_sizes[1:]:
            sl = slice(start, start + size)
            par = self.parent_local[sl]
            rp, tp = gather(rots[-1], par, -3), gather(transs[-1], par, -2)
            rots.append(rp @ rot_l[..., sl, :, :])
            transs.append(matvec(rp, trans_l[..., sl, :]) + tp)
            start += size
        return torch.cat(rots, dim=-3), torch.cat(transs, dim=-2)


def cos_sin(theta: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """cos θ, sin θ through one complex `polar`: unlike `torch.sin`, it does not start an
    OpenMP region for small tensors, which stalls when another process holds a core."""
    unit = torch.view_as_real(torch.polar(torch.ones_like(theta), theta))
    return unit[..., 0], unit[..., 1]


def gather(x: torch.Tensor, index: torch.Tensor, dim: int) -> torch.Tensor:
    """`x` indexed by `index` along `dim` (index_select: no OpenMP region for small sizes,
    unlike advanced indexing)."""
    return x.index_select(dim, index)


def matvec(a: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Batched (…, 3, 3) · (…, 3)."""
    return (a @ v[..., None])[..., 0]


def base_from_root(desc: HandDescription, base_link: str, link_from_base: np.ndarray) -> np.ndarray:
    """4×4 root-to-base transform for a base frame rigidly attached to `base_link`."""
    root_from_link = np.eye(4)
    name = base_link
    while name != desc.root:
        joint = desc.parent_joint(name)
        root_from_link = joint.origin @ root_from_link
        name = joint.parent
    return invert(root_from_link @ link_from_base)


def to_homogeneous(rot: torch.Tensor, trans: torch.Tensor) -> torch.Tensor:
    """(…, 3, 3) and (…, 3) → (…, 4, 4)."""
    top = torch.cat([rot, trans[..., None]], dim=-1)
    bottom = torch.zeros((*rot.shape[:-2], 1, 4), dtype=rot.dtype, device=rot.device)
    bottom[..., 0, 3] = 1.0
    return torch.cat([top, bottom], dim=-2)
