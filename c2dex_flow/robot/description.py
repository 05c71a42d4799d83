"""Kinematic description of a hand: links, joints, collision primitives (format-neutral).

URDF and MJCF readers produce a `HandDescription`; the torch FK, the collision proxies and the
MJCF writer consume it. Conventions: lengths in metres, angles in radians, 4×4 transforms map
child coordinates to parent coordinates; capsule and cylinder axes are the local z axis.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field, replace

import numpy as np

from .errors import RobotDescriptionError

GEOMETRY_KINDS = ("box", "sphere", "capsule", "cylinder", "mesh")
JOINT_KINDS = ("revolute", "continuous", "prismatic", "fixed")


@dataclass(eq=False)
class Geometry:
    """A collision primitive in its link's frame.

    `size`: box → half extents (3); sphere → (radius,); capsule/cylinder → (radius, half
    length along local z); mesh → () with `vertices` (N, 3) in the geometry frame when known.
    """

    kind: str
    origin: np.ndarray
    size: tuple[float, ...] = ()
    name: str = ""
    mesh_file: str | None = None
    vertices: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.kind not in GEOMETRY_KINDS:
            raise RobotDescriptionError(f"geometry {self.name!r}: unknown kind {self.kind!r}")


@dataclass(eq=False)
class Inertial:
    """Mass (kg), centre of mass (link frame) and inertia tensor about the centre of mass."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray


@dataclass(eq=False)
class Link:
    """A rigid body: collision primitives and optional inertia."""

    name: str
    collisions: list[Geometry] = field(default_factory=list)
    inertial: Inertial | None = None


@dataclass(frozen=True)
class Mimic:
    """q_joint = multiplier · q_source + offset."""

    source: str
    multiplier: float = 1.0
    offset: float = 0.0


@dataclass(eq=False)
class Joint:
    """A joint from `parent` to `child`.

    Child pose = parent pose · origin · M(q), where M(q) rotates by (q − ref) about `axis`
    through `anchor` (revolute/continuous) or translates by (q − ref)·axis (prismatic).
    `anchor` is zero for URDF joints; MJCF joints may sit off the body origin.
    """

    name: str
    kind: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    lower: float = -np.inf
    upper: float = np.inf
    effort: float = 1.0
    velocity: float = 1.0
    mimic: Mimic | None = None
    anchor: np.ndarray = field(default_factory=lambda: np.zeros(3))
    ref: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in JOINT_KINDS:
            raise RobotDescriptionError(f"joint {self.name!r}: unknown type {self.kind!r}")
        norm = float(np.linalg.norm(self.axis))
        if self.kind != "fixed":
            if norm < 1e-9:
                raise RobotDescriptionError(f"joint {self.name!r}: zero axis")
            self.axis = np.asarray(self.axis, dtype=float) / norm

    @property
    def movable(self) -> bool:
        return self.kind != "fixed"


@dataclass(eq=False)
class HandDescription:
    """A kinematic tree of links and joints, validated on construction."""

    name: str
    links: list[Link]
    joints: list[Joint]

    def __post_init__(self) -> None:
        self._links = {link.name: link for link in self.links}
        self._joints = {joint.name: joint for joint in self.joints}
        if len(self._links) != len(self.links):
            raise RobotDescriptionError(f"{self.name}: duplicate link names")
        if len(self._joints) != len(self.joints):
            raise RobotDescriptionError(f"{self.name}: duplicate joint names")
        self._parent_joint: dict[str, Joint] = {}
        for joint in self.joints:
            for end in (joint.parent, joint.child):
                if end not in self._links:
                    raise RobotDescriptionError(
                        f"{self.name}: joint {joint.name!r} names unknown link {end!r}"
                    )
            if joint.child in self._parent_joint:
                raise RobotDescriptionError(f"{self.name}: link {joint.child!r} has two parents")
            self._parent_joint[joint.child] = joint
        roots = [link.name for link in self.links if link.name not in self._parent_joint]
        if len(roots) != 1:
            raise RobotDescriptionError(f"{self.name}: expected one root link, found {roots}")
        self.root = roots[0]
        if len(list(self.iter_links())) != len(self.links):
            raise RobotDescriptionError(f"{self.name}: the joints do not form a tree")
        for joint in self.joints:
            if joint.mimic is not None:
                src = self._joints.get(joint.mimic.source)
                if src is None or not src.movable:
                    raise RobotDescriptionError(
                        f"{self.name}: joint {joint.name!r} mimics unknown or fixed joint "
                        f"{joint.mimic.source!r}"
                    )

    def link(self, name: str) -> Link:
        return self._links[name]

    def joint(self, name: str) -> Joint:
        return self._joints[name]

    def has_link(self, name: str) -> bool:
        return name in self._links

    def parent_joint(self, link: str) -> Joint | None:
        """The joint whose child is `link` (None for the root)."""
        return self._parent_joint.get(link)

    def parent_link(self, link: str) -> str | None:
        joint = self._parent_joint.get(link)
        return None if joint is None else joint.parent

    def children(self, link: str) -> list[Joint]:
        return [j for j in self.joints if j.parent == link]

    def iter_links(self) -> Iterator[str]:
        """Link names parent-before-child (depth first, in joint order)."""
        stack = [self.root]
        while stack:
            name = stack.pop()
            yield name
            stack.extend(reversed([j.child for j in self.children(name)]))

    @property
    def movable_joints(self) -> list[Joint]:
        """Movable joints in declaration order (the full joint vector)."""
        return [j for j in self.joints if j.movable]

    def ancestors(self, link: str) -> list[str]:
        """Links from `link`'s parent up to the root."""
        out = []
        parent = self.parent_link(link)
        while parent is not None:
            out.append(parent)
            parent = self.parent_link(parent)
        return out


def mirror_description(
    desc: HandDescription,
    name: str,
    root_reflection: np.ndarray,
    link_reflection: np.ndarray,
) -> tuple[HandDescription, dict[str, np.ndarray]]:
    """Mirror image of a hand, with right-handed link frames and unchanged joint signs.

    The root frame is reflected by `root_reflection` (e.g. diag(1, −1, 1): y → −y) and every
    other link frame by `link_reflection` (a reflection in link coordinates). A pose T of the
    original becomes N_parent · T · N_child, so a point p in a link frame maps to N_link · p.
    Returns the mirrored description and the per-link reflections (to mirror offsets in maps).
    """
    refl = {ln.name: (root_reflection if ln.name == desc.root else link_reflection)
            for ln in desc.links}
    for mat in refl.values():
        if not np.isclose(np.linalg.det(mat), -1.0):
            raise ValueError("mirror reflections must have determinant -1")
    geom_refl = np.diag([1.0, 1.0, -1.0])

    def conj(a: np.ndarray, tf: np.ndarray, b: np.ndarray) -> np.ndarray:
        out = tf.copy()
        out[:3, :3] = a @ tf[:3, :3] @ b
        out[:3, 3] = a @ tf[:3, 3]
        return out

    links = []
    for link in desc.links:
        n = refl[link.name]
        geoms = []
        for g in link.collisions:
            if g.kind == "mesh":
                raise RobotDescriptionError(f"{desc.name}: cannot mirror mesh geometry {g.name!r}")
            geoms.append(replace(g, origin=conj(n, g.origin, geom_refl)))
        inertial = None
        if link.inertial is not None:
            i = link.inertial
            inertial = Inertial(i.mass, n @ i.com, n @ i.inertia @ n)
        links.append(Link(link.name, geoms, inertial))
    joints = []
    for j in desc.joints:
        np_, nc = refl[j.parent], refl[j.child]
        # Rotation about a through reflection N (det −1): N R(a) N = R(−N a).
        axis = -nc @ j.axis if j.kind in ("revolute", "continuous") else nc @ j.axis
        joints.append(replace(j, origin=conj(np_, j.origin, nc), axis=axis, anchor=nc @ j.anchor))
    return HandDescription(name, links, joints), refl
