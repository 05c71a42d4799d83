"""Named vertex sets (finger pads, palm) found from a hand's rest geometry and skinning.

The same rules serve every topology, so no licensed index list is needed:

- ``<finger>_pad``: vertices skinned mostly to the finger's distal joint whose rest normal
  faces the pad side (the palm side for the four fingers; for the thumb, the side facing the
  index finger's base, between palmar and radial);
- ``palm``: vertices skinned mostly to the wrist or the four proximal finger joints, lying
  between the wrist and the knuckles and between the little and index knuckles, whose normal
  faces out of the palm.
"""

from __future__ import annotations

import numpy as np
import torch

from c2dex_flow.hand.layout import FINGER_JOINTS, FINGERS
from c2dex_flow.hand.mesh import vertex_normals

PAD_COS = 0.5  # pad normals within 60 degrees of the pad direction
PALM_COS = 0.6  # palm normals within 53 degrees of the palm normal


def palm_normal(joints: torch.Tensor, side: str) -> torch.Tensor:
    """Unit normal out of the palm from the (16, 3) rest joints (MANO order)."""
    wrist, index1, little1 = joints[0], joints[FINGER_JOINTS["index"][0]], joints[7]
    n = torch.linalg.cross(index1 - wrist, little1 - wrist, dim=-1)
    n = n / n.norm()
    return n if side == "right" else -n


def hand_vertex_sets(
    vertices: torch.Tensor,
    faces: torch.Tensor,
    weights: torch.Tensor,
    joints: torch.Tensor,
    side: str,
) -> dict[str, np.ndarray]:
    """Pad and palm index arrays from rest vertices (V, 3), faces, weights (V, 16), joints."""
    vertices, weights, joints = (x.detach().double() for x in (vertices, weights, joints))
    normals = vertex_normals(vertices.T[..., None], faces)[..., 0].T
    dominant = weights.argmax(dim=1)
    n_palm = palm_normal(joints, side)
    sets: dict[str, np.ndarray] = {}
    for finger in FINGERS:
        j1, _, j3 = FINGER_JOINTS[finger]
        direction = n_palm if finger != "thumb" else _thumb_pad_direction(joints, n_palm)
        pad = (dominant == j3) & (normals @ direction > PAD_COS)
        sets[f"{finger}_pad"] = _indices(pad)

    wrist = joints[0]
    knuckles = joints[[FINGER_JOINTS[f][0] for f in ("index", "middle", "ring", "little")]]
    axis = knuckles.mean(0) - wrist
    along = (vertices - wrist) @ axis / (axis @ axis)
    lateral_axis = knuckles[0] - knuckles[3]
    lateral = (vertices - knuckles[3]) @ lateral_axis / (lateral_axis @ lateral_axis)
    palm_joints = torch.tensor([0] + [FINGER_JOINTS[f][0] for f in FINGERS if f != "thumb"])
    palm = (
        torch.isin(dominant, palm_joints)
        & (normals @ n_palm > PALM_COS)
        & (along > 0.15)
        & (along < 1.0)
        & (lateral > -0.1)
        & (lateral < 1.1)
    )
    sets["palm"] = _indices(palm)
    return sets


def _thumb_pad_direction(joints: torch.Tensor, n_palm: torch.Tensor) -> torch.Tensor:
    """Half-way between out-of-palm and toward the index knuckle, normal to the thumb's tip bone."""
    j1, j2, j3 = FINGER_JOINTS["thumb"]
    bone = joints[j3] - joints[j2]
    bone = bone / bone.norm()
    toward_index = joints[FINGER_JOINTS["index"][0]] - joints[j3]
    direction = n_palm / n_palm.norm() + toward_index / toward_index.norm()
    direction = direction - (direction @ bone) * bone
    return direction / direction.norm()


def _indices(mask: torch.Tensor) -> np.ndarray:
    return torch.nonzero(mask).flatten().cpu().numpy().astype(np.int64)
