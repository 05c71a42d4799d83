"""Read a URDF into a `HandDescription` and write a description back as URDF text.

Geometry support: box, sphere, cylinder, capsule (the common `<capsule radius length>`
extension), mesh (vertices loaded with trimesh when the file resolves; skipped with a warning
otherwise, as kinematics never needs it).
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from .description import Geometry, HandDescription, Inertial, Joint, Link, Mimic
from .errors import RobotDescriptionError
from .transforms import matrix_rpy, xyz_rpy


def _floats(text: str | None, n: int, default: float = 0.0) -> list[float]:
    if text is None:
        return [default] * n
    vals = [float(v) for v in text.split()]
    if len(vals) != n:
        raise ValueError(f"expected {n} numbers, got {text!r}")
    return vals


def _origin(elem: ET.Element | None) -> np.ndarray:
    if elem is None:
        return np.eye(4)
    return xyz_rpy(_floats(elem.get("xyz"), 3), _floats(elem.get("rpy"), 3))


def resolve_mesh_path(filename: str, base_dir: Path) -> Path | None:
    """Find a mesh file named in a URDF (relative, absolute, package:// or file://)."""
    name = filename
    for prefix in ("file://",):
        if name.startswith(prefix):
            name = name[len(prefix):]
    candidates: list[Path] = []
    if name.startswith("package://"):
        rest = Path(name[len("package://"):])
        parts = rest.parts
        for up in [base_dir, *base_dir.parents][:4]:
            candidates.append(up / rest)
            if len(parts) > 1:
                candidates.append(up / Path(*parts[1:]))
    else:
        path = Path(name)
        candidates.append(path if path.is_absolute() else base_dir / path)
    return next((c for c in candidates if c.is_file()), None)


def _load_mesh_vertices(path: Path, scale: list[float]) -> np.ndarray | None:
    try:
        import trimesh

        mesh = trimesh.load(path, force="mesh", process=False)
        return np.asarray(mesh.vertices, dtype=float) * np.asarray(scale)
    except Exception as exc:  # noqa: BLE001 - any unreadable mesh is only skipped
        warnings.warn(f"{path}: cannot read mesh ({exc}); collision proxy skipped", stacklevel=3)
        return None


def _geometry(elem: ET.Element, link: str, idx: int, base_dir: Path) -> Geometry | None:
    geo = elem.find("geometry")
    if geo is None or len(geo) == 0:
        return None
    shape = geo[0]
    origin = _origin(elem.find("origin"))
    name = elem.get("name") or f"{link}_collision_{idx}"
    if shape.tag == "box":
        size = tuple(0.5 * v for v in _floats(shape.get("size"), 3))
        return Geometry("box", origin, size, name)
    if shape.tag == "sphere":
        return Geometry("sphere", origin, (float(shape.get("radius", 0)),), name)
    if shape.tag in ("cylinder", "capsule"):
        radius, length = float(shape.get("radius", 0)), float(shape.get("length", 0))
        return Geometry(shape.tag, origin, (radius, 0.5 * length), name)
    if shape.tag == "mesh":
        filename = shape.get("filename", "")
        path = resolve_mesh_path(filename, base_dir)
        if path is None:
            warnings.warn(f"mesh {filename!r} of link {link!r} not found; skipped", stacklevel=3)
            return None
        scale = _floats(shape.get("scale"), 3, 1.0)
        verts = _load_mesh_vertices(path, scale)
        if verts is None:
            return None
        return Geometry("mesh", origin, (), name, mesh_file=str(path), vertices=verts)
    warnings.warn(f"link {link!r}: unsupported geometry <{shape.tag}> skipped", stacklevel=3)
    return None


def _inertial(elem: ET.Element | None) -> Inertial | None:
    if elem is None:
        return None
    mass = float(elem.find("mass").get("value", 0)) if elem.find("mass") is not None else 0.0
    origin = _origin(elem.find("origin"))
    ie = elem.find("inertia")
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    vals = {k: float(ie.get(k, 0)) for k in keys} if ie is not None else dict.fromkeys(keys, 0.0)
    tensor = np.array([
        [vals["ixx"], vals["ixy"], vals["ixz"]],
        [vals["ixy"], vals["iyy"], vals["iyz"]],
        [vals["ixz"], vals["iyz"], vals["izz"]],
    ])
    rot = origin[:3, :3]
    return Inertial(mass, origin[:3, 3].copy(), rot @ tensor @ rot.T)


def read_urdf(path: str | Path) -> HandDescription:
    """Parse a URDF file (collision elements only; visuals are ignored)."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise RobotDescriptionError(f"{path}: cannot parse URDF ({exc})") from exc
    if root.tag != "robot":
        raise RobotDescriptionError(f"{path}: root element is <{root.tag}>, expected <robot>")
    links = []
    for le in root.findall("link"):
        name = le.get("name")
        geoms = [_geometry(ce, name, i, path.parent) for i, ce in enumerate(le.findall("collision"))]
        links.append(Link(name, [g for g in geoms if g is not None], _inertial(le.find("inertial"))))
    joints = []
    for je in root.findall("joint"):
        name, kind = je.get("name"), je.get("type")
        if kind == "floating" or kind == "planar":
            raise RobotDescriptionError(f"{path}: joint {name!r}: type {kind!r} not supported")
        limit = je.find("limit")
        lower = float(limit.get("lower", 0)) if limit is not None else 0.0
        upper = float(limit.get("upper", 0)) if limit is not None else 0.0
        if kind == "continuous":
            lower, upper = -np.inf, np.inf
        mimic_el = je.find("mimic")
        mimic = None
        if mimic_el is not None:
            mimic = Mimic(mimic_el.get("joint"), float(mimic_el.get("multiplier", 1.0)),
                          float(mimic_el.get("offset", 0.0)))
        axis = np.array(_floats(je.find("axis").get("xyz") if je.find("axis") is not None
                                else "1 0 0", 3))
        joints.append(Joint(
            name=name, kind=kind, parent=je.find("parent").get("link"),
            child=je.find("child").get("link"), origin=_origin(je.find("origin")), axis=axis,
            lower=lower, upper=upper,
            effort=float(limit.get("effort", 1.0)) if limit is not None else 1.0,
            velocity=float(limit.get("velocity", 1.0)) if limit is not None else 1.0,
            mimic=mimic,
        ))
    try:
        return HandDescription(root.get("name", path.stem), links, joints)
    except RobotDescriptionError as exc:
        raise RobotDescriptionError(f"{path}: {exc}") from exc


def _fmt(values) -> str:
    return " ".join(f"{float(v):.10g}" if abs(float(v)) > 1e-12 else "0" for v in values)


def _origin_attrs(tf: np.ndarray) -> dict[str, str]:
    return {"xyz": _fmt(tf[:3, 3]), "rpy": _fmt(matrix_rpy(tf[:3, :3]))}


def _geometry_element(parent: ET.Element, g: Geometry) -> None:
    ce = ET.SubElement(parent, "collision", name=g.name)
    ET.SubElement(ce, "origin", _origin_attrs(g.origin))
    ge = ET.SubElement(ce, "geometry")
    if g.kind == "box":
        ET.SubElement(ge, "box", size=_fmt(2 * np.asarray(g.size)))
    elif g.kind == "sphere":
        ET.SubElement(ge, "sphere", radius=_fmt(g.size[:1]))
    elif g.kind in ("cylinder", "capsule"):
        ET.SubElement(ge, g.kind, radius=_fmt(g.size[:1]), length=_fmt([2 * g.size[1]]))
    else:
        ET.SubElement(ge, "mesh", filename=str(g.mesh_file))


def write_urdf(desc: HandDescription, header: str = "") -> str:
    """URDF text of a description (collision geometry and inertia; no visuals)."""
    robot = ET.Element("robot", name=desc.name)
    for link in desc.links:
        le = ET.SubElement(robot, "link", name=link.name)
        if link.inertial is not None:
            ie = ET.SubElement(le, "inertial")
            ET.SubElement(ie, "origin", xyz=_fmt(link.inertial.com), rpy="0 0 0")
            ET.SubElement(ie, "mass", value=_fmt([link.inertial.mass]))
            i = link.inertial.inertia
            ET.SubElement(ie, "inertia", ixx=_fmt([i[0, 0]]), ixy=_fmt([i[0, 1]]),
                          ixz=_fmt([i[0, 2]]), iyy=_fmt([i[1, 1]]), iyz=_fmt([i[1, 2]]),
                          izz=_fmt([i[2, 2]]))
        for g in link.collisions:
            _geometry_element(le, g)
    for j in desc.joints:
        if np.any(np.abs(j.anchor) > 1e-12) or j.ref != 0.0:
            raise RobotDescriptionError(
                f"{desc.name}: joint {j.name!r} has an off-origin anchor or a reference "
                "position, which URDF cannot express"
            )
        je = ET.SubElement(robot, "joint", name=j.name, type=j.kind)
        ET.SubElement(je, "origin", _origin_attrs(j.origin))
        ET.SubElement(je, "parent", link=j.parent)
        ET.SubElement(je, "child", link=j.child)
        if j.movable:
            ET.SubElement(je, "axis", xyz=_fmt(j.axis))
            attrs = {"effort": _fmt([j.effort]), "velocity": _fmt([j.velocity])}
            if j.kind != "continuous":
                attrs |= {"lower": _fmt([j.lower]), "upper": _fmt([j.upper])}
            ET.SubElement(je, "limit", attrs)
        if j.mimic is not None:
            ET.SubElement(je, "mimic", joint=j.mimic.source,
                          multiplier=_fmt([j.mimic.multiplier]), offset=_fmt([j.mimic.offset]))
    ET.indent(robot, space="  ")
    body = ET.tostring(robot, encoding="unicode")
    comment = f"<!-- {header} -->\n" if header else ""
    return f'<?xml version="1.0"?>\n{comment}{body}\n'

