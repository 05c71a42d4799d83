"""The ``HumanHand`` interface: MANO-layout pose and shape in, posed mesh and keypoints out."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import torch

from c2dex_flow.hand.kinematics import KinematicTree, forward_kinematics, skin
from c2dex_flow.hand.layout import (
    KEYPOINT_FROM_JOINTS_AND_TIPS,
    KEYPOINT_NAMES,
    MANO_JOINT_NAMES,
    MANO_PARENTS,
    NUM_JOINTS,
    NUM_POSE_JOINTS,
    NUM_SHAPE,
    check_side,
)
from c2dex_flow.hand.mesh import VertexNormals
from c2dex_flow.hand.rotation import axis_angle_to_matrix


@dataclass(frozen=True)
class HandOutput:
    """One posed hand per frame, in metres, in the caller's frame.

    ``normals`` ((T, V, 3) unit vertex normals, out of the skin) are computed on first access,
    so a loss that does not read them does not pay for them.
    """

    vertices: torch.Tensor  # (T, V, 3)
    keypoints: torch.Tensor  # (T, 21, 3) in KEYPOINT_NAMES order
    joints: torch.Tensor  # (T, 16, 3) in MANO_JOINT_NAMES order
    faces: torch.Tensor  # (F, 3) int64, shared by all frames
    planar_vertices: torch.Tensor = field(repr=False)  # (3, V, T), the vertices' planar layout
    normal_operator: VertexNormals = field(repr=False)

    @cached_property
    def normals(self) -> torch.Tensor:
        return self.normal_operator(self.planar_vertices).permute(2, 1, 0).contiguous()


@dataclass(frozen=True)
class RestState:
    """A shaped hand in its rest (zero) pose, in the model frame."""

    vertices: torch.Tensor  # (S, V, 3)
    joints: torch.Tensor  # (S, 16, 3) MANO order


class HumanHand(torch.nn.Module):
    """Base class of the hand backends; subclasses provide the rest state for a shape vector.

    Call ``hand(pose, shape=None, global_rot=None, transl=None)``:

    - ``pose``: (T, 45) or (T, 15, 3) axis-angles of the 15 finger joints in MANO's joint order
      and MANO's model axes (a backend may accept another layout, e.g. MANO PCA coefficients);
    - ``shape``: (10,), (1, 10) or (T, 10); zeros (the mean hand) when None;
    - ``global_rot``: (T, 3) axis-angles or (T, 3, 3) matrices (always 3-D), applied about the
      wrist joint;
    - ``transl``: (T, 3), added last (the wrist lands at rest wrist + transl whatever the pose).

    (3,)-shaped rotations and translations broadcast over frames. Everything is differentiable.
    """

    backend: str = ""
    pose_dim: int = NUM_POSE_JOINTS * 3  # values per frame of the pose input
    keypoint_names: tuple[str, ...] = KEYPOINT_NAMES
    joint_names: tuple[str, ...] = MANO_JOINT_NAMES

    def __init__(
        self,
        side: str,
        faces: torch.Tensor,
        weights: torch.Tensor,
        tip_vertices: torch.Tensor,
        vertex_sets: dict[str, np.ndarray],
    ) -> None:
        super().__init__()
        self.side = check_side(side)
        if weights.shape[1] != NUM_JOINTS:
            raise ValueError(f"skinning weights need {NUM_JOINTS} columns, got {weights.shape}")
        self.register_buffer("faces", faces.to(torch.int64), persistent=False)
        self.register_buffer("weights", weights, persistent=False)
        self.register_buffer("tip_vertices", tip_vertices.to(torch.int64), persistent=False)
        self.vertex_sets = {k: np.asarray(v, dtype=np.int64) for k, v in vertex_sets.items()}
        self.tree = KinematicTree.from_parents(MANO_PARENTS)
        self.normal_operator = VertexNormals(faces, weights.shape[0])
        self._rest_cache: tuple[tuple, RestState] | None = None

    # -- backend hooks -------------------------------------------------------------------

    def rest_state(self, shape: torch.Tensor) -> RestState:
        """The rest state for (S, 10) shape vectors."""
        raise NotImplementedError

    def joint_axis_angles(self, pose: torch.Tensor) -> torch.Tensor:
        """(T, pose_dim) pose input -> (T, 15, 3) joint axis-angles."""
        return pose.reshape(pose.shape[0], NUM_POSE_JOINTS, 3)

    def pose_offsets(self, rotations: torch.Tensor) -> torch.Tensor | None:
        """Pose-dependent rest offsets, planar (3, V, T), from (T, 15, 3, 3) joint rotations."""
        return None

    # -- public --------------------------------------------------------------------------

    @property
    def dtype(self) -> torch.dtype:
        return self.weights.dtype

    @property
    def device(self) -> torch.device:
        return self.weights.device

    @property
    def num_vertices(self) -> int:
        return int(self.weights.shape[0])

    def rest(self, shape: torch.Tensor | None = None) -> RestState:
        """The rest state of one shape (or of (S, 10) shapes), cached while the shape is fixed."""
        shape = self._shape_input(shape)
        if shape.requires_grad:
            return self.rest_state(shape)
        key = (tuple(shape.shape), shape.detach().cpu().numpy().tobytes(), self.dtype, self.device)
        if self._rest_cache is None or self._rest_cache[0] != key:
            with torch.no_grad():
                self._rest_cache = (key, self.rest_state(shape))
        return self._rest_cache[1]

    def forward(
        self,
        pose: torch.Tensor,
        shape: torch.Tensor | None = None,
        global_rot: torch.Tensor | None = None,
        transl: torch.Tensor | None = None,
    ) -> HandOutput:
        pose = self._tensor(pose)
        one_frame = (NUM_POSE_JOINTS, 3) if self.pose_dim == 3 * NUM_POSE_JOINTS else None
        if pose.dim() == 1 or tuple(pose.shape) == one_frame:
            pose = pose.reshape(1, -1)
        pose = pose.reshape(pose.shape[0], -1)
        if pose.shape[1] != self.pose_dim:
            raise ValueError(f"pose needs {self.pose_dim} values per frame, got {pose.shape}")
        frames = pose.shape[0]
        rest = self.rest(shape)
        if rest.joints.shape[0] not in (1, frames):
            raise ValueError(f"shape batch {rest.joints.shape[0]} does not match {frames} frames")

        joint_rot = axis_angle_to_matrix(self.joint_axis_angles(pose))
        rotations = torch.cat((self._global_rotation(global_rot, frames), joint_rot), dim=1)
        world_rot, joints = forward_kinematics(self.tree, rotations, rest.joints)
        rest_vertices = rest.vertices.permute(2, 1, 0)  # planar (3, V, S) from here on
        offsets = self.pose_offsets(joint_rot)
        if offsets is not None:
            rest_vertices = rest_vertices + offsets
        vertices = skin(rest_vertices, self.weights, world_rot, joints, rest.joints)
        if transl is not None:
            shift = self._tensor(transl)
            if shift.shape[-1] != 3 or shift.reshape(-1, 3).shape[0] not in (1, frames):
                raise ValueError(f"transl needs (T, 3) or (3,), got {tuple(shift.shape)}")
            shift = shift.reshape(-1, 3)
            vertices = vertices + shift.T[:, None, :]
            joints = joints + shift[:, None]
        tips = vertices[:, self.tip_vertices].permute(2, 1, 0)
        keypoints = torch.cat((joints, tips), dim=1)[:, list(KEYPOINT_FROM_JOINTS_AND_TIPS)]
        return HandOutput(
            vertices=vertices.permute(2, 1, 0).contiguous(),
            keypoints=keypoints,
            joints=joints,
            faces=self.faces,
            planar_vertices=vertices,
            normal_operator=self.normal_operator,
        )

    # -- input handling ------------------------------------------------------------------

    def _tensor(self, value) -> torch.Tensor:
        return torch.as_tensor(value).to(dtype=self.dtype, device=self.device)

    def _shape_input(self, shape: torch.Tensor | None) -> torch.Tensor:
        if shape is None:
            return torch.zeros(1, NUM_SHAPE, dtype=self.dtype, device=self.device)
        shape = self._tensor(shape)
        shape = shape.reshape(1, -1) if shape.dim() == 1 else shape
        if shape.dim() != 2 or shape.shape[1] != NUM_SHAPE:
            raise ValueError(f"shape needs (10,) or (T, 10) values, got {tuple(shape.shape)}")
        return shape

    def _global_rotation(self, global_rot: torch.Tensor | None, frames: int) -> torch.Tensor:
        if global_rot is None:
            eye = torch.eye(3, dtype=self.dtype, device=self.device)
            return eye.expand(frames, 1, 3, 3)
        rot = self._tensor(global_rot)
        if rot.dim() == 3 and rot.shape[-2:] == (3, 3):
            pass
        elif rot.dim() <= 2 and rot.shape[-1] == 3:
            rot = axis_angle_to_matrix(rot.reshape(-1, 3))
        else:
            raise ValueError(f"global_rot needs (T, 3) or (T, 3, 3), got {tuple(rot.shape)}")
        if rot.shape[0] not in (1, frames):
            raise ValueError(f"global_rot has {rot.shape[0]} frames, pose has {frames}")
        return rot.expand(frames, 3, 3)[:, None]
