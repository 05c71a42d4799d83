"""Anny backend: the openly licensed hand of the ``anny`` package, driven in MANO's layout.

Construction builds anny's hand-only model (rig ``anny-hand.R``, topology ``hand.R``; anny
caches it under ``~/.cache/anny`` on the first build, about a minute, offline) and keeps its
shape machinery. Each shape vector gives a rest hand that is

1. re-expressed in MANO's canonical axes (fingers along -x, thumb side +z, back of the hand
   +y) with the wrist joint at ``wrist_position`` (MANO's mean rest wrist by default);
2. straightened into a flat hand (the phalanges' rest flexion removed, as MANO's template);
3. mirrored in x for the left hand.

Posing then runs the same MANO-style chain as the MANO backend over the 16 joints of
``ANNY_BONE_OF_JOINT`` (anny's metacarpal bones, which MANO lacks, ride with the wrist), so
a MANO-layout trajectory drives this hand unchanged. See docs/hand.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from c2dex_flow.hand.base import HumanHand, RestState
from c2dex_flow.hand.kinematics import KinematicTree, forward_kinematics, skin
from c2dex_flow.hand.layout import FINGER_JOINTS, FINGERS, MANO_PARENTS, NUM_JOINTS, check_side
from c2dex_flow.hand.mesh import outward_faces
from c2dex_flow.hand.rotation import rotation_between
from c2dex_flow.hand.vertex_sets import hand_vertex_sets

# anny bone posed by each MANO joint (MANO joint order).
ANNY_BONE_OF_JOINT: tuple[str, ...] = (
    "wrist.R",
    "finger2-1.R", "finger2-2.R", "finger2-3.R",  # index
    "finger3-1.R", "finger3-2.R", "finger3-3.R",  # middle
    "finger5-1.R", "finger5-2.R", "finger5-3.R",  # little
    "finger4-1.R", "finger4-2.R", "finger4-3.R",  # ring
    "finger1-1.R", "finger1-2.R", "finger1-3.R",  # thumb
)  # fmt: skip
# Bones without a MANO joint: their skinning weight goes to the wrist.
ANNY_BONES_ON_WRIST: tuple[str, ...] = (
    "root", "metacarpal1.R", "metacarpal2.R", "metacarpal3.R", "metacarpal4.R",
)  # fmt: skip

# Shape slots 0-3: anny local changes (value = slot * LOCAL_CHANGE_PER_UNIT, both signs);
# slots 4-9: anny phenotypes (value = 0.5 + slot * PHENOTYPE_PER_UNIT, clamped to [0, 1]).
ANNY_LOCAL_CHANGES: tuple[str, ...] = (
    "r-hand-scale-incr",
    "r-hand-fingers-length-incr",
    "r-hand-fingers-diameter-incr",
    "r-hand-fingers-distance-incr",
)
ANNY_PHENOTYPES: tuple[str, ...] = ("gender", "age", "muscle", "weight", "height", "proportions")
LOCAL_CHANGE_PER_UNIT = 1.0 / 3.0
PHENOTYPE_PER_UNIT = 1.0 / 6.0

# MANO_RIGHT's rest wrist joint (J_0 for zero shape), in metres, as used in public MANO code.
MANO_MEAN_WRIST_RIGHT: tuple[float, float, float] = (0.09566994, 0.00638343, 0.0061863)
_MIRROR_X = (-1.0, 1.0, 1.0)


@dataclass(frozen=True)
class AnnyHandConfig:
    """Options of the anny hand. ``wrist_position``: the rest wrist joint in the model frame of
    this side (default: MANO's mean wrist, mirrored for the left hand); ``straighten``: remove
    anny's rest finger flexion so that a zero pose is a flat hand, as in MANO."""

    side: str = "right"
    wrist_position: tuple[float, float, float] | None = None
    straighten: bool = True
    dtype: torch.dtype = torch.float32


def build_anny_hand_model():
    """anny's right-hand model with the hand local changes (built offline, cached by anny)."""
    import anny

    return anny.Anny(
        rig="anny-hand.R",
        topology="hand.R",
        local_changes=list(ANNY_LOCAL_CHANGES),
        skinning_method="lbs",
    )


class AnnyHand(HumanHand):
    """The anny hand (1609 vertices, 3196 triangles) behind the MANO-layout interface."""

    backend = "anny"

    def __init__(self, config: AnnyHandConfig) -> None:
        side = check_side(config.side)
        model = build_anny_hand_model()
        labels = list(model.bone_labels)
        if list(model.phenotype_labels) != list(ANNY_PHENOTYPES):
            raise ValueError(f"unexpected anny phenotypes {model.phenotype_labels}")
        bone_index = [labels.index(b) for b in ANNY_BONE_OF_JOINT]
        dense = model.dense_vertex_bone_weights.double()
        weights = dense[:, bone_index].clone()
        weights[:, 0] += dense[:, [labels.index(b) for b in ANNY_BONES_ON_WRIST]].sum(1)
        faces = model.faces if model.faces.shape[1] == 3 else model.get_triangular_faces()
        wrist = config.wrist_position
        if wrist is None:
            right_wrist = MANO_MEAN_WRIST_RIGHT
        else:
            right_wrist = tuple(wrist) if side == "right" else _mirrored(wrist)

        tips = _tip_vertices(model, dense, labels)
        rest = _canonical(model, weights, tips, right_wrist, config.straighten, side, None)
        faces = outward_faces(rest.vertices[0], faces.to(torch.int64))
        sets = hand_vertex_sets(rest.vertices[0], faces, weights, rest.joints[0], side)
        super().__init__(
            side=side,
            faces=faces,
            weights=weights.to(config.dtype),
            tip_vertices=tips,
            vertex_sets=sets,
        )
        self.config = config
        self.anny = model.to(config.dtype)
        self.register_buffer(
            "right_wrist", torch.as_tensor(right_wrist, dtype=config.dtype), persistent=False
        )

    def rest_state(self, shape: torch.Tensor) -> RestState:
        return _canonical(
            self.anny,
            self.weights,
            self.tip_vertices,
            self.right_wrist,
            self.config.straighten,
            self.side,
            shape,
        )


def _mirrored(p: tuple[float, float, float]) -> tuple[float, float, float]:
    return (-p[0], p[1], p[2])


def anny_parameters(shape: torch.Tensor, local_order: tuple[int, ...]):
    """(S, 10) shape slots -> anny phenotype values (S, 6) and local-change values (S, 4)."""
    phenotypes = 0.5 + shape[:, 4:10] * PHENOTYPE_PER_UNIT
    local = shape[:, 0:4] * LOCAL_CHANGE_PER_UNIT
    return phenotypes, local[:, list(local_order)]


def _tip_vertices(model, dense: torch.Tensor, labels: list[str]) -> torch.Tensor:
    """Per finger (FINGERS order), the distal-bone vertex farthest along the distal bone."""
    with torch.no_grad():
        out = model(None)
    vertices = out["rest_vertices"][0]
    poses = out["rest_bone_poses"][0]
    tips = []
    for finger in FINGERS:
        bone = labels.index(ANNY_BONE_OF_JOINT[FINGER_JOINTS[finger][2]])
        axis, head = poses[bone, :3, 1], poses[bone, :3, 3]
        reach = (vertices - head) @ axis
        reach = torch.where(dense[:, bone] > 0.5, reach, torch.full_like(reach, -torch.inf))
        tips.append(int(reach.argmax()))
    return torch.tensor(tips, dtype=torch.int64)


def _canonical(
    model,
    weights: torch.Tensor,
    tips: torch.Tensor,
    right_wrist,
    straighten: bool,
    side: str,
    shape: torch.Tensor | None,
) -> RestState:
    """The rest hand of ``shape`` (None: zero) in MANO axes, flat if ``straighten``."""
    dtype = model.template_vertices.dtype
    if shape is None:
        shape = torch.zeros(1, 10, dtype=dtype)
    labels = list(model.bone_labels)
    local_order = [ANNY_LOCAL_CHANGES.index(label) for label in model.local_change_labels]
    phenotypes, local = anny_parameters(shape.to(dtype), tuple(local_order))
    out = model(None, phenotype_kwargs=phenotypes, local_changes_kwargs=local)
    vertices = out["rest_vertices"]
    joints = out["rest_bone_heads"][:, [labels.index(b) for b in ANNY_BONE_OF_JOINT]]
    wrist = torch.as_tensor(right_wrist, dtype=dtype, device=vertices.device)
    vertices, joints = to_mano_axes(vertices, joints, wrist)
    weights = weights.to(dtype)
    if straighten:
        vertices, joints = straighten_fingers(vertices, joints, weights, tips)
    if side == "left":
        mirror = torch.tensor(_MIRROR_X, dtype=dtype, device=vertices.device)
        vertices, joints = vertices * mirror, joints * mirror
    return RestState(vertices=vertices, joints=joints)


def to_mano_axes(
    vertices: torch.Tensor, joints: torch.Tensor, wrist_position: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Rigidly move a right hand into MANO's axes: x from the middle knuckle to the wrist, z
    toward the index knuckle (thumb side), y = z x x (the back of the hand); wrist at
    ``wrist_position``. (S, V, 3), (S, 16, 3) -> same."""
    wrist = joints[:, 0]
    x = wrist - joints[:, FINGER_JOINTS["middle"][0]]
    x = x / x.norm(dim=-1, keepdim=True)
    lateral = joints[:, FINGER_JOINTS["index"][0]] - joints[:, FINGER_JOINTS["little"][0]]
    z = lateral - (lateral * x).sum(-1, keepdim=True) * x
    z = z / z.norm(dim=-1, keepdim=True)
    y = torch.linalg.cross(z, x, dim=-1)
    axes = torch.stack((x, y, z), dim=-2)  # rows: the new axes in anny's frame

    def move(p: torch.Tensor) -> torch.Tensor:
        return (p - wrist[:, None]) @ axes.transpose(-1, -2) + wrist_position

    return move(vertices), move(joints)


def straighten_fingers(
    vertices: torch.Tensor, joints: torch.Tensor, weights: torch.Tensor, tips: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Pose a right hand in MANO axes flat: each finger (the thumb included) straight, along its
    first bone turned into the palm plane (its direction's y part removed)."""
    tree = KinematicTree.from_parents(MANO_PARENTS)
    eye = torch.eye(3, dtype=vertices.dtype, device=vertices.device).expand(vertices.shape[0], 3, 3)
    rotations = [eye] * NUM_JOINTS
    no_y = torch.tensor([1.0, 0.0, 1.0], dtype=vertices.dtype, device=vertices.device)
    for k, finger in enumerate(FINGERS):
        j1, j2, j3 = FINGER_JOINTS[finger]
        d1 = joints[:, j2] - joints[:, j1]
        d2 = joints[:, j3] - joints[:, j2]
        d3 = vertices[:, tips[k]] - joints[:, j3]
        target = d1 * no_y
        w1 = rotation_between(d1, target)
        w2 = rotation_between(d2, target)
        w3 = rotation_between(d3, target)
        rotations[j1] = w1
        rotations[j2] = w1.transpose(-1, -2) @ w2
        rotations[j3] = w2.transpose(-1, -2) @ w3
    world, posed = forward_kinematics(tree, torch.stack(rotations, dim=1), joints)
    straight = skin(vertices.permute(2, 1, 0), weights, world, posed, joints)
    return straight.permute(2, 1, 0), posed
