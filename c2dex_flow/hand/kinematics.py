"""Kinematic chain and linear blend skinning (MANO/SMPL convention), batched and differentiable.

Convention: every joint's rest orientation is the model frame's, so a joint rotation R_j is
expressed in the model's axes and applied about the joint's rest position. The posed chain is
G_j = G_parent(j) [R_j | J_j - J_parent(j)], with the root's G_0 = [R_0 | J_0].
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class KinematicTree:
    """Joint levels of a tree whose root is joint 0 (precomputed once per model)."""

    parents: tuple[int, ...]
    levels: tuple[tuple[int, ...], ...]  # joints by depth, level 0 = (0,)
    level_parents: tuple[tuple[int, ...], ...]  # parent position within the previous level
    inverse: tuple[int, ...]  # position of each joint in the concatenated levels

    @staticmethod
    def from_parents(parents: Sequence[int]) -> KinematicTree:
        parents = tuple(int(p) for p in parents)
        if parents[0] >= 0 or any(p < 0 for p in parents[1:]):
            raise ValueError(f"kinematic tree needs a single root at joint 0, got {parents}")
        levels: list[tuple[int, ...]] = [(0,)]
        level_parents: list[tuple[int, ...]] = [(0,)]
        placed = {0}
        while len(placed) < len(parents):
            previous = levels[-1]
            level = tuple(j for j in range(len(parents)) if parents[j] in previous)
            if not level:
                raise ValueError(f"joints unreachable from the root in parents {parents}")
            levels.append(level)
            level_parents.append(tuple(previous.index(parents[j]) for j in level))
            placed.update(level)
        order = [j for level in levels for j in level]
        inverse = [0] * len(order)
        for position, joint in enumerate(order):
            inverse[joint] = position
        return KinematicTree(parents, tuple(levels), tuple(level_parents), tuple(inverse))


def forward_kinematics(
    tree: KinematicTree, rotations: torch.Tensor, rest_joints: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Posed joint frames.

    Args:
        rotations: (T, J, 3, 3) joint rotations, the root's being the global rotation.
        rest_joints: (S, J, 3) rest joint positions, S = 1 or T.
    Returns:
        world rotations (T, J, 3, 3) and posed joint positions (T, J, 3).
    """
    parents = list(tree.parents)
    parents[0] = 0
    offsets = rest_joints - rest_joints[:, parents]
    offsets = torch.cat((rest_joints[:, :1], offsets[:, 1:]), dim=1)
    offsets = offsets.expand(rotations.shape[0], -1, -1)
    rots = [rotations[:, :1]]
    poss = [offsets[:, :1]]
    for level, local in zip(tree.levels[1:], tree.level_parents[1:], strict=True):
        parent_rot = rots[-1][:, list(local)]
        parent_pos = poss[-1][:, list(local)]
        level = list(level)
        rots.append(parent_rot @ rotations[:, level])
        poss.append(parent_pos + (parent_rot @ offsets[:, level, :, None]).squeeze(-1))
    inverse = list(tree.inverse)
    return torch.cat(rots, dim=1)[:, inverse], torch.cat(poss, dim=1)[:, inverse]


def skin(
    rest_vertices: torch.Tensor,
    weights: torch.Tensor,
    world_rotations: torch.Tensor,
    posed_joints: torch.Tensor,
    rest_joints: torch.Tensor,
) -> torch.Tensor:
    """Linear blend skinning in planar layout (one coordinate plane per axis, fast on CPU).

    Args:
        rest_vertices: (3, V, S) rest vertices (with any blend shapes applied), S = 1 or T.
        weights: (V, J) skinning weights, rows summing to one.
        world_rotations, posed_joints: output of :func:`forward_kinematics`, (T, J, ...).
        rest_joints: (S, J, 3) the rest joints the chain was posed from.
    Returns:
        (3, V, T) posed vertices.
    """
    frames, joints = posed_joints.shape[:2]
    t = posed_joints - (world_rotations @ rest_joints[..., None]).squeeze(-1)
    frame_of_joint = torch.cat((world_rotations, t[..., None]), dim=-1)  # (T, J, 3, 4)
    if rest_vertices.shape[-1] == 1:
        # v = sum_j w_vj [R_j | t_j] [v; 1]: per-vertex (V, 4J) features times per-frame
        # (3, 4J, T) matrices, one product per axis.
        ones = torch.ones_like(rest_vertices[:1])
        homogeneous = torch.cat((rest_vertices, ones), dim=0)[..., 0].T  # (V, 4)
        features = (weights[:, :, None] * homogeneous[:, None, :]).reshape(-1, joints * 4)
        per_frame = frame_of_joint.permute(2, 1, 3, 0).reshape(3, joints * 4, frames)
        return features @ per_frame
    blended = weights @ frame_of_joint.permute(2, 3, 1, 0).reshape(12, joints, frames)
    blended = blended.view(3, 4, -1, frames)  # (3, 4, V, T): blended [R | t] per vertex
    return (blended[:, :3] * rest_vertices[None]).sum(1) + blended[:, 3]
