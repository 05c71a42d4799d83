"""The project's own Inspire RH56 hand description (right and left), authored in code.

Kinematics: joint origins, axes, limits and mimic couplings of the public Inspire joint table
(the dex-urdf numbers, see `docs/robots.md`); no licensed file is copied. Collision geometry:
our own primitives (a box palm, a wrist cylinder, capsules per phalanx) sized to the links.
The `base` root follows dex-retargeting: x out of the palm, z wrist → fingers, y toward the
thumb (right hand). The left hand is the mirror image (y → −y in `base`), built by
`mirror_description`, with the same joint names and signs.

`write_inspire_assets(dir)` regenerates the shipped `inspire_hand_{right,left}.{urdf,yaml}`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from .description import Geometry, HandDescription, Joint, Link, Mimic, mirror_description
from .inertia import primitives_inertial
from .transforms import make_transform, xyz_rpy
from .urdf import write_urdf

DENSITY = 1000.0  # kg/m³, approximate: gives ≈0.4 kg for the whole hand
FINGERS = ("index", "middle", "ring", "pinky")
HUMAN_FINGER = {"index": "index", "middle": "middle", "ring": "ring", "pinky": "little"}


@dataclass(frozen=True)
class JointRow:
    name: str
    parent: str
    child: str
    axis: tuple[float, float, float]
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    lower: float
    upper: float
    mimic: tuple[str, float, float] | None = None


_FINGER_INTERMEDIATE = (-0.0024229, 0.032041, -0.001)
JOINTS: tuple[JointRow, ...] = (
    JointRow("thumb_proximal_yaw_joint", "hand_base_link", "thumb_proximal_base", (0, 0, -1),
             (-0.01696, -0.0691, -0.02045), (1.5708, -1.5708, 0), 0.0, 1.308),
    JointRow("thumb_proximal_pitch_joint", "thumb_proximal_base", "thumb_proximal", (0, 0, 1),
             (-0.0088099, 0.010892, -0.00925), (1.5708, 0, 2.8587), 0.0, 0.6),
    JointRow("thumb_intermediate_joint", "thumb_proximal", "thumb_intermediate", (0, 0, 1),
             (0.04407, 0.034553, -0.0008), (0, 0, 0), 0.0, 0.8,
             ("thumb_proximal_pitch_joint", 1.334, 0.0)),
    JointRow("thumb_distal_joint", "thumb_intermediate", "thumb_distal", (0, 0, 1),
             (0.020248, 0.010156, -0.0012), (0, 0, 0), 0.0, 0.4,
             ("thumb_proximal_pitch_joint", 0.667, 0.0)),
    JointRow("index_proximal_joint", "hand_base_link", "index_proximal", (0, 0, 1),
             (0.00028533, -0.13653, -0.032268), (-3.1067, 0, 0), 0.0, 1.47),
    JointRow("index_intermediate_joint", "index_proximal", "index_intermediate", (0, 0, 1),
             (-0.0026138, 0.032026, -0.001), (0, 0, 0), -0.04545, 1.56,
             ("index_proximal_joint", 1.06399, -0.04545)),
    JointRow("middle_proximal_joint", "hand_base_link", "middle_proximal", (0, 0, 1),
             (0.00028533, -0.1371, -0.01295), (-3.1416, 0, 0), 0.0, 1.47),
    JointRow("middle_intermediate_joint", "middle_proximal", "middle_intermediate", (0, 0, 1),
             _FINGER_INTERMEDIATE, (0, 0, 0), -0.04545, 1.56,
             ("middle_proximal_joint", 1.06399, -0.04545)),
    JointRow("ring_proximal_joint", "hand_base_link", "ring_proximal", (0, 0, 1),
             (0.00028533, -0.13691, 0.0062872), (3.0892, 0, 0), 0.0, 1.47),
    JointRow("ring_intermediate_joint", "ring_proximal", "ring_intermediate", (0, 0, 1),
             _FINGER_INTERMEDIATE, (0, 0, 0), -0.04545, 1.56,
             ("ring_proximal_joint", 1.06399, -0.04545)),
    JointRow("pinky_proximal_joint", "hand_base_link", "pinky_proximal", (0, 0, 1),
             (0.00028533, -0.13571, 0.025488), (3.0369, 0, 0), 0.0, 1.47),
    JointRow("pinky_intermediate_joint", "pinky_proximal", "pinky_intermediate", (0, 0, 1),
             _FINGER_INTERMEDIATE, (0, 0, 0), -0.04545, 1.56,
             ("pinky_proximal_joint", 1.06399, -0.04545)),
)

#: Fixed tip frames: parent link and offset (fingertip end, mid-plane).
TIPS: dict[str, tuple[str, tuple[float, float, float]]] = {
    "thumb_tip": ("thumb_distal", (0.0202, 0.0140, -0.006)),
    "index_tip": ("index_intermediate", (-0.0008, 0.045, -0.005)),
    "middle_tip": ("middle_intermediate", (-0.001, 0.048, -0.005)),
    "ring_tip": ("ring_intermediate", (-0.0008, 0.045, -0.005)),
    "pinky_tip": ("pinky_intermediate", (-0.0008, 0.037, -0.005)),
}

#: `base` → `hand_base_link` (CAD frame: fingers −y, palm normal −x, index at −z).
BASE_RPY = (-math.pi / 2, 0.0, math.pi)
EFFORT, VELOCITY = 1.0, 0.5

# Own collision primitives, right hand, link frames. In finger links +y runs along the
# finger, z is the flexion axis (finger mid-plane at z ≈ −0.005) and the palmar side is −x.
PALM_BOX = ((0.001, -0.079, -0.0035), (0.0175, 0.051, 0.0405))  # centre, half extents
WRIST_CYLINDER = ((0.0, -0.014, 0.0), 0.024, 0.014)  # centre, radius, half length (axis y)
PROXIMAL_CAPSULE = ((0.0005, 0.0, -0.006), (-0.0015, 0.030, -0.006), 0.0075)
INTERMEDIATE_RADIUS = 0.007
THUMB_CAPSULES = {
    "thumb_proximal_base": ((0.0, 0.0, -0.002), (-0.0075, 0.0095, -0.008), 0.008),
    "thumb_proximal": ((0.006, 0.0047, -0.003), (0.040, 0.0314, -0.003), 0.009),
    "thumb_intermediate": ((0.003, 0.0015, -0.004), (0.0175, 0.0088, -0.004), 0.0085),
    "thumb_distal": ((0.002, 0.0014, -0.006), (0.0140, 0.0097, -0.006), 0.0075),
}


def capsule_between(p0, p1, radius: float, name: str) -> Geometry:
    """A capsule geometry whose axis runs from p0 to p1 (link frame)."""
    p0, p1 = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
    d = p1 - p0
    length = float(np.linalg.norm(d))
    z = d / length
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    rot = np.stack([x, np.cross(z, x), z], axis=1)
    return Geometry("capsule", make_transform(0.5 * (p0 + p1), rot), (radius, 0.5 * length), name)


def _intermediate_capsule(finger: str) -> tuple[tuple, tuple, float]:
    tip = TIPS[f"{finger}_tip"][1]
    r = INTERMEDIATE_RADIUS
    return (0.001, 0.002, -0.005), (0.0, tip[1] - r, -0.005), r


def _collisions() -> dict[str, list[Geometry]]:
    centre, half = PALM_BOX
    wc, wr, wh = WRIST_CYLINDER
    out = {
        "hand_base_link": [
            Geometry("box", make_transform(centre), half, "palm"),
            Geometry("cylinder", xyz_rpy(wc, (math.pi / 2, 0, 0)), (wr, wh), "wrist"),
        ],
    }
    for link, (p0, p1, r) in THUMB_CAPSULES.items():
        out[link] = [capsule_between(p0, p1, r, link)]
    for f in FINGERS:
        out[f"{f}_proximal"] = [capsule_between(*PROXIMAL_CAPSULE[:2], PROXIMAL_CAPSULE[2],
                                                f"{f}_proximal")]
        p0, p1, r = _intermediate_capsule(f)
        out[f"{f}_intermediate"] = [capsule_between(p0, p1, r, f"{f}_intermediate")]
    return out


def right_description() -> HandDescription:
    """The right Inspire hand: 19 links, 6 actuated + 6 mimic revolute joints."""
    collisions = _collisions()
    names = ["base", "hand_base_link", *[r.child for r in JOINTS], *TIPS]
    links = [Link(n, collisions.get(n, []), primitives_inertial(collisions.get(n, []), DENSITY))
             for n in names]
    joints = [Joint("base_joint", "fixed", "base", "hand_base_link", xyz_rpy((0, 0, 0), BASE_RPY))]
    for r in JOINTS:
        mimic = Mimic(*r.mimic) if r.mimic else None
        joints.append(Joint(r.name, "revolute", r.parent, r.child, xyz_rpy(r.xyz, r.rpy),
                            np.array(r.axis, dtype=float), r.lower, r.upper, EFFORT, VELOCITY,
                            mimic))
    for tip, (parent, offset) in TIPS.items():
        joints.append(Joint(f"{tip}_joint", "fixed", parent, tip, make_transform(offset)))
    return HandDescription("inspire_hand_right", links, joints)


def _thumb_pad(link: str, at: float) -> dict:
    """Pad on a thumb capsule's flexion side (the side that leads when the joint flexes:
    positive rotation about local +z), `at` of the way from p0 to p1."""
    p0, p1, r = (np.asarray(v, dtype=float) if i < 2 else v
                 for i, v in enumerate(THUMB_CAPSULES[link]))
    u = (p1 - p0) / np.linalg.norm(p1 - p0)
    normal = np.cross([0.0, 0.0, 1.0], u)
    normal /= np.linalg.norm(normal)
    return {"link": link, "offset": list(p0 + at * (p1 - p0) + r * normal),
            "normal": list(normal)}


def _right_points() -> tuple[dict, dict]:
    """Keypoints and pads of the right hand: link → offset (and normal), link frames."""
    kp: dict[str, dict] = {"wrist": {"link": "base", "offset": [0.0, 0.0, 0.0]}}
    kp["thumb1"] = {"link": "thumb_proximal", "offset": [0.0, 0.0, -0.003]}
    kp["thumb2"] = {"link": "thumb_intermediate", "offset": [0.0, 0.0, -0.004]}
    kp["thumb3"] = {"link": "thumb_distal", "offset": [0.0, 0.0, -0.006]}
    kp["thumb_tip"] = {"link": "thumb_tip", "offset": [0.0, 0.0, 0.0]}
    pads: dict[str, dict] = {"thumb": _thumb_pad("thumb_distal", 0.6)}
    for f in FINGERS:
        human = HUMAN_FINGER[f]
        tip = np.asarray(TIPS[f"{f}_tip"][1])
        kp[f"{human}1"] = {"link": f"{f}_proximal", "offset": [0.0, 0.0, -0.006]}
        kp[f"{human}2"] = {"link": f"{f}_intermediate", "offset": [0.0, 0.0, -0.005]}
        kp[f"{human}3"] = {"link": f"{f}_intermediate",
                              "offset": [0.55 * tip[0], 0.55 * tip[1], -0.005]}
        kp[f"{human}_tip"] = {"link": f"{f}_tip", "offset": [0.0, 0.0, 0.0]}
        pads[human] = {"link": f"{f}_intermediate", "offset": [-0.006, tip[1] - 0.012, -0.005],
                       "normal": [-1.0, 0.0, 0.0]}
    for f in FINGERS:
        pads[f"{HUMAN_FINGER[f]}_proximal"] = {"link": f"{f}_proximal",
                                               "offset": [-0.008, 0.016, -0.006],
                                               "normal": [-1.0, 0.0, 0.0]}
    pads["thumb_proximal"] = _thumb_pad("thumb_intermediate", 0.5)
    pc, ph = PALM_BOX
    pads["palm"] = {"link": "hand_base_link", "offset": [pc[0] - ph[0], -0.085, pc[2]],
                    "normal": [-1.0, 0.0, 0.0]}
    return kp, pads


def inspire_hand(side: str = "right") -> tuple[HandDescription, dict]:
    """(description, YAML map dict) of the Inspire hand for `side`."""
    desc = right_description()
    kp, pads = _right_points()
    if side == "left":
        desc, refl = mirror_description(desc, "inspire_hand_left", np.diag([1.0, -1.0, 1.0]),
                                        np.diag([1.0, 1.0, -1.0]))
        for entry in [*kp.values(), *pads.values()]:
            n = refl[entry["link"]]
            entry["offset"] = list(n @ np.asarray(entry["offset"]))
            if "normal" in entry:
                entry["normal"] = list(n @ np.asarray(entry["normal"]))
    elif side != "right":
        raise ValueError(f"side must be 'right' or 'left', got {side!r}")
    clean = lambda v: [round(float(x), 9) + 0.0 for x in v]  # noqa: E731
    for entry in [*kp.values(), *pads.values()]:
        for key in ("offset", "normal"):
            if key in entry:
                entry[key] = clean(entry[key])
    hand_map = {
        "name": f"inspire_{side}",
        "side": side,
        "urdf": f"{desc.name}.urdf",
        "base": {"link": "base"},
        "actuated": ["thumb_proximal_yaw_joint", "thumb_proximal_pitch_joint",
                     *[f"{f}_proximal_joint" for f in FINGERS]],
        "keypoints": kp,
        "pads": pads,
    }
    return desc, hand_map


HEADER = ("C2Dex Inspire RH56 {side} hand, the project's own description. Kinematics from the "
          "public Inspire joint table (dex-urdf numbers); primitive collision geometry and "
          "inertia are our own. Generated by c2dex_flow.robot.inspire.write_inspire_assets; "
          "do not edit by hand.")


def _dump_map(hand_map: dict) -> str:
    """YAML text with one flow-style line per keypoint and pad."""
    def flow(value) -> str:
        text = yaml.safe_dump(value, default_flow_style=True, width=1000, sort_keys=False)
        return text.removesuffix("\n...\n").strip()

    lines = [f"{k}: {flow(v)}" for k, v in hand_map.items() if k not in ("keypoints", "pads")]
    for section in ("keypoints", "pads"):
        lines.append(f"{section}:")
        lines += [f"  {k}: {flow(v)}" for k, v in hand_map[section].items()]
    return "\n".join(lines) + "\n"


def write_inspire_assets(directory: str | Path) -> list[Path]:
    """Write `inspire_hand_{right,left}.urdf` and `.yaml` into `directory`."""
    directory = Path(directory)
    written = []
    for side in ("right", "left"):
        desc, hand_map = inspire_hand(side)
        urdf = directory / f"{desc.name}.urdf"
        urdf.write_text(write_urdf(desc, HEADER.format(side=side)))
        ymap = directory / f"{desc.name}.yaml"
        ymap.write_text(f"# {HEADER.format(side=side)}\n" + _dump_map(hand_map))
        written += [urdf, ymap]
    return written


if __name__ == "__main__":
    for p in write_inspire_assets(Path(__file__).parent / "assets"):
        print(p)
