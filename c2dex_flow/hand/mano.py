"""MANO backend: the user's MANO model files, full LBS with shape and pose blend shapes."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch

from c2dex_flow.hand.base import HumanHand, RestState
from c2dex_flow.hand.layout import NUM_POSE_JOINTS, check_side
from c2dex_flow.hand.mano_pickle import ManoData, load_mano_data, mano_file
from c2dex_flow.hand.vertex_sets import hand_vertex_sets

# Fingertip vertices (thumb, index, middle, ring, little) used by manopth/manotorch.
MANO_TIP_VERTICES = {"right": (745, 317, 444, 556, 673), "left": (745, 317, 445, 556, 673)}


@dataclass(frozen=True)
class ManoConfig:
    """How to read and drive a MANO model.

    ``use_pca``: the pose input is ``num_pca`` PCA coefficients of the 45 finger angles
    (DexYCB: ``use_pca=True, num_pca=45, flat_hand_mean=False``). ``flat_hand_mean``: a zero
    pose is the flat hand (Dyn-HaMR, HaMeR, TACO); when False, ``hands_mean`` is added to the
    finger angles, as manopth and smplx do. ``fix_left_shapedirs`` negates the x part of the
    left model's shape directions (the known MANO_LEFT bug, smplx issue #48); keep it False to
    reproduce data fitted with the file as shipped (e.g. DexYCB).
    """

    model_dir: str | Path | None = None
    side: str = "right"
    use_pca: bool = False
    num_pca: int = 45
    flat_hand_mean: bool = True
    fix_left_shapedirs: bool = False
    dtype: torch.dtype = torch.float32


class ManoHand(HumanHand):
    """The MANO hand (778 vertices, 1538 faces) read from ``MANO_RIGHT.pkl``/``MANO_LEFT.pkl``."""

    backend = "mano"

    def __init__(self, config: ManoConfig) -> None:
        side = check_side(config.side)
        if not 1 <= config.num_pca <= 3 * NUM_POSE_JOINTS:
            raise ValueError(f"num_pca must be in 1..45, got {config.num_pca}")
        path = mano_file(config.model_dir, side)
        data = load_mano_data(path)
        dtype = config.dtype
        shapedirs = torch.as_tensor(data.shapedirs)
        if side == "left" and config.fix_left_shapedirs:
            shapedirs[:, 0, :] *= -1
        tips = torch.as_tensor(MANO_TIP_VERTICES[side])
        super().__init__(
            side=side,
            faces=torch.as_tensor(data.faces),
            weights=torch.as_tensor(data.weights, dtype=dtype),
            tip_vertices=tips,
            vertex_sets=_vertex_sets(data, side),
        )
        self.config = config
        self.path = path
        self.use_pca = config.use_pca
        self.pose_dim = config.num_pca if config.use_pca else 3 * NUM_POSE_JOINTS
        mean = data.hands_mean if not config.flat_hand_mean else 0.0 * data.hands_mean
        self.register_buffer("v_template", torch.as_tensor(data.v_template, dtype=dtype), False)
        self.register_buffer("shapedirs", shapedirs.to(dtype), False)
        posedirs = torch.as_tensor(data.posedirs, dtype=dtype).permute(1, 0, 2).contiguous()
        self.register_buffer("posedirs", posedirs, False)  # planar (3, 778, 135)
        self.register_buffer("j_regressor", torch.as_tensor(data.j_regressor, dtype=dtype), False)
        components = torch.as_tensor(data.hands_components[: config.num_pca], dtype=dtype)
        self.register_buffer("pca_components", components, False)  # (num_pca, 45)
        self.register_buffer("pose_mean", torch.as_tensor(mean, dtype=dtype), False)

    def joint_axis_angles(self, pose: torch.Tensor) -> torch.Tensor:
        angles = pose @ self.pca_components if self.use_pca else pose
        return (angles + self.pose_mean).reshape(pose.shape[0], NUM_POSE_JOINTS, 3)

    def rest_state(self, shape: torch.Tensor) -> RestState:
        vertices = self.v_template + torch.einsum("vck,sk->svc", self.shapedirs, shape)
        joints = torch.einsum("jv,svc->sjc", self.j_regressor, vertices)
        return RestState(vertices=vertices, joints=joints)

    def pose_offsets(self, rotations: torch.Tensor) -> torch.Tensor:
        eye = torch.eye(3, dtype=rotations.dtype, device=rotations.device)
        features = (rotations - eye).reshape(rotations.shape[0], -1)
        return self.posedirs @ features.T


def _vertex_sets(data: ManoData, side: str) -> dict:
    vertices = torch.as_tensor(data.v_template)
    joints = torch.as_tensor(data.j_regressor) @ vertices
    return hand_vertex_sets(
        vertices, torch.as_tensor(data.faces), torch.as_tensor(data.weights), joints, side
    )
