"""A tiny URDF writer: links with box / cylinder / sphere / mesh geometry, materials,
inertials, contact parameters and fixed / revolute / continuous / prismatic joints.

Units are SI (metres, kilograms, kg m^2, radians). Origins are ``xyz`` plus ``rpy`` with the
URDF (and pybullet) convention R = Rz(yaw) @ Ry(pitch) @ Rx(roll). Mesh file names are
written as given; pybullet resolves relative names against the URDF file's folder.

Example::

    robot = Robot("thing")
    robot.add_link(Link("base", visuals=[Visual(Box((0.1, 0.1, 0.1)), material=GREY)],
                        collisions=[Collision(Box((0.1, 0.1, 0.1)))],
                        inertial=Inertial.box(1.0, (0.1, 0.1, 0.1))))
    robot.write("thing.urdf")
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

Vec3 = tuple[float, float, float]

# --------------------------------------------------------------------------------------
# Rotation helpers
# --------------------------------------------------------------------------------------


def rpy_to_matrix(rpy: Sequence[float]) -> np.ndarray:
    """URDF roll-pitch-yaw (radians) -> 3x3 rotation, R = Rz(y) Ry(p) Rx(r)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def matrix_to_rpy(m: np.ndarray) -> Vec3:
    """3x3 rotation -> URDF roll-pitch-yaw (radians), inverse of :func:`rpy_to_matrix`."""
    m = np.asarray(m, dtype=np.float64)
    sp = -m[2, 0]
    if abs(sp) < 1.0 - 1e-12:
        pitch = math.asin(sp)
        roll = math.atan2(m[2, 1], m[2, 2])
        yaw = math.atan2(m[1, 0], m[0, 0])
    else:  # gimbal lock: put everything into yaw
        pitch = math.copysign(math.pi / 2, sp)
        roll = 0.0
        yaw = math.atan2(-m[0, 1], m[1, 1])
    return (roll, pitch, yaw)


def rotation_z_to(direction: Sequence[float]) -> np.ndarray:
    """A rotation taking +z onto the unit vector along ``direction``."""
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    z = np.array([0.0, 0.0, 1.0])
    c = float(z @ d)
    if c > 1 - 1e-12:
        return np.eye(3)
    if c < -1 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])  # half turn about x
    axis = np.cross(z, d)
    s = np.linalg.norm(axis)
    k = axis / s
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * kx + (1 - c) * (kx @ kx)


# --------------------------------------------------------------------------------------
# Geometry, materials, inertia
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Box:
    """Box of full ``size`` (x, y, z) metres, centred on its origin."""

    size: Vec3


@dataclass(frozen=True)
class Cylinder:
    """Cylinder along the local z axis, centred on its origin, metres."""

    radius: float
    length: float


@dataclass(frozen=True)
class Sphere:
    radius: float


@dataclass(frozen=True)
class Mesh:
    """A mesh file (OBJ/STL), path relative to the URDF file or absolute; scale per axis."""

    filename: str
    scale: Vec3 = (1.0, 1.0, 1.0)


Geometry = Box | Cylinder | Sphere | Mesh


@dataclass(frozen=True)
class Material:
    """A named colour, ``rgba`` each in [0, 1]."""

    name: str
    rgba: tuple[float, float, float, float]


@dataclass
class Visual:
    geometry: Geometry
    xyz: Sequence[float] = (0.0, 0.0, 0.0)
    rpy: Sequence[float] = (0.0, 0.0, 0.0)
    material: Material | None = None
    name: str | None = None


@dataclass
class Collision:
    geometry: Geometry
    xyz: Sequence[float] = (0.0, 0.0, 0.0)
    rpy: Sequence[float] = (0.0, 0.0, 0.0)
    name: str | None = None


@dataclass
class Inertial:
    """Mass (kg), centre of mass ``xyz`` (m) and inertia axes ``rpy`` in the link frame,
    and the inertia tensor about the centre of mass in those axes (kg m^2)."""

    mass: float
    xyz: Sequence[float] = (0.0, 0.0, 0.0)
    rpy: Sequence[float] = (0.0, 0.0, 0.0)
    ixx: float = 0.0
    iyy: float = 0.0
    izz: float = 0.0
    ixy: float = 0.0
    ixz: float = 0.0
    iyz: float = 0.0

    @classmethod
    def box(cls, mass: float, size: Sequence[float], xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> Inertial:
        """Solid box of ``size`` (m)."""
        x, y, z = (float(v) for v in size)
        k = mass / 12.0
        return cls(mass, xyz, rpy, k * (y * y + z * z), k * (x * x + z * z), k * (x * x + y * y))

    @classmethod
    def cylinder(
        cls, mass: float, radius: float, length: float, xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)
    ) -> Inertial:
        """Solid cylinder along the inertia frame's z axis."""
        side = mass * (3 * radius * radius + length * length) / 12.0
        return cls(mass, xyz, rpy, side, side, 0.5 * mass * radius * radius)

    @classmethod
    def sphere(cls, mass: float, radius: float, xyz=(0.0, 0.0, 0.0)) -> Inertial:
        i = 0.4 * mass * radius * radius
        return cls(mass, xyz, (0.0, 0.0, 0.0), i, i, i)


@dataclass
class Link:
    """A link. ``contact`` holds pybullet contact parameters written as
    ``<contact><NAME value=.../></contact>``, e.g. ``{"lateral_friction": 1.0}``."""

    name: str
    visuals: list[Visual] = field(default_factory=list)
    collisions: list[Collision] = field(default_factory=list)
    inertial: Inertial | None = None
    contact: dict[str, float] | None = None


JOINT_TYPES = ("fixed", "revolute", "continuous", "prismatic")


@dataclass
class Joint:
    """A joint from ``parent`` to ``child``: the child frame is the parent frame moved by
    the origin (``xyz``, ``rpy``) and then by the joint motion about/along ``axis``.

    ``lower``/``upper`` (rad or m), ``effort`` (N m or N) and ``velocity`` (rad/s or m/s)
    are required for revolute and prismatic joints; ``damping`` and ``friction`` optional.
    """

    name: str
    type: str
    parent: str
    child: str
    xyz: Sequence[float] = (0.0, 0.0, 0.0)
    rpy: Sequence[float] = (0.0, 0.0, 0.0)
    axis: Sequence[float] = (0.0, 0.0, 1.0)
    lower: float | None = None
    upper: float | None = None
    effort: float | None = None
    velocity: float | None = None
    damping: float | None = None
    friction: float | None = None


def _fmt(v: float) -> str:
    v = float(v)
    if not math.isfinite(v):
        raise ValueError(f"URDF: non-finite number {v}")
    if abs(v) < 1e-12:  # rounding noise such as 6e-17 from rotation helpers
        return "0"
    return f"{v:.12g}"


def _vec(values: Sequence[float]) -> str:
    return " ".join(_fmt(v) for v in values)


def _geometry(parent: ET.Element, g: Geometry) -> None:
    el = ET.SubElement(parent, "geometry")
    if isinstance(g, Box):
        ET.SubElement(el, "box", size=_vec(g.size))
    elif isinstance(g, Cylinder):
        ET.SubElement(el, "cylinder", radius=_fmt(g.radius), length=_fmt(g.length))
    elif isinstance(g, Sphere):
        ET.SubElement(el, "sphere", radius=_fmt(g.radius))
    elif isinstance(g, Mesh):
        ET.SubElement(el, "mesh", filename=str(g.filename), scale=_vec(g.scale))
    else:
        raise TypeError(f"URDF: unknown geometry {g!r}")


def _origin(parent: ET.Element, xyz, rpy) -> None:
    ET.SubElement(parent, "origin", xyz=_vec(xyz), rpy=_vec(rpy))


class Robot:
    """A URDF robot: links and joints in insertion order.

    pybullet numbers the links (= joints) in the order of a depth-first walk from the root
    that visits children in the order their joints were added, so for a chain the joint
    index equals the insertion order of the joint.
    """

    def __init__(self, name: str):
        self.name = name
        self.links: list[Link] = []
        self.joints: list[Joint] = []

    def add_link(self, link: Link) -> Link:
        if any(lk.name == link.name for lk in self.links):
            raise ValueError(f"URDF: duplicate link name {link.name!r}")
        self.links.append(link)
        return link

    def add_joint(self, joint: Joint) -> Joint:
        if joint.type not in JOINT_TYPES:
            raise ValueError(f"URDF: joint {joint.name!r} has unknown type {joint.type!r}")
        if any(j.name == joint.name for j in self.joints):
            raise ValueError(f"URDF: duplicate joint name {joint.name!r}")
        if joint.type in ("revolute", "prismatic") and None in (joint.lower, joint.upper, joint.effort, joint.velocity):
            raise ValueError(f"URDF: {joint.type} joint {joint.name!r} needs lower, upper, effort, velocity")
        self.joints.append(joint)
        return joint

    def link(self, name: str) -> Link:
        for lk in self.links:
            if lk.name == name:
                return lk
        raise KeyError(name)

    def validate(self) -> None:
        """Check that the joints form one tree over the links."""
        names = {lk.name for lk in self.links}
        children = set()
        for j in self.joints:
            for end in (j.parent, j.child):
                if end not in names:
                    raise ValueError(f"URDF: joint {j.name!r} refers to unknown link {end!r}")
            if j.child in children:
                raise ValueError(f"URDF: link {j.child!r} has two parent joints")
            children.add(j.child)
        roots = names - children
        if len(roots) != 1:
            raise ValueError(f"URDF: expected exactly one root link, found {sorted(roots)}")

    def to_xml(self) -> str:
        self.validate()
        root = ET.Element("robot", name=self.name)
        for lk in self.links:
            le = ET.SubElement(root, "link", name=lk.name)
            if lk.contact:
                ce = ET.SubElement(le, "contact")
                for key, value in lk.contact.items():
                    ET.SubElement(ce, key, value=_fmt(value))
            if lk.inertial is not None:
                i = lk.inertial
                ie = ET.SubElement(le, "inertial")
                _origin(ie, i.xyz, i.rpy)
                ET.SubElement(ie, "mass", value=_fmt(i.mass))
                ET.SubElement(
                    ie, "inertia",
                    ixx=_fmt(i.ixx), ixy=_fmt(i.ixy), ixz=_fmt(i.ixz),
                    iyy=_fmt(i.iyy), iyz=_fmt(i.iyz), izz=_fmt(i.izz),
                )  # fmt: skip
            for v in lk.visuals:
                ve = ET.SubElement(le, "visual", **({"name": v.name} if v.name else {}))
                _origin(ve, v.xyz, v.rpy)
                _geometry(ve, v.geometry)
                if v.material is not None:
                    me = ET.SubElement(ve, "material", name=v.material.name)
                    ET.SubElement(me, "color", rgba=_vec(v.material.rgba))
            for c in lk.collisions:
                ce = ET.SubElement(le, "collision", **({"name": c.name} if c.name else {}))
                _origin(ce, c.xyz, c.rpy)
                _geometry(ce, c.geometry)
        for j in self.joints:
            je = ET.SubElement(root, "joint", name=j.name, type=j.type)
            ET.SubElement(je, "parent", link=j.parent)
            ET.SubElement(je, "child", link=j.child)
            _origin(je, j.xyz, j.rpy)
            if j.type != "fixed":
                ET.SubElement(je, "axis", xyz=_vec(j.axis))
            if j.type in ("revolute", "prismatic", "continuous") and j.effort is not None:
                attrs = {"effort": _fmt(j.effort), "velocity": _fmt(j.velocity or 0.0)}
                if j.type != "continuous":
                    attrs.update(lower=_fmt(j.lower), upper=_fmt(j.upper))
                ET.SubElement(je, "limit", **attrs)
            if j.damping is not None or j.friction is not None:
                ET.SubElement(je, "dynamics", damping=_fmt(j.damping or 0.0), friction=_fmt(j.friction or 0.0))
        ET.indent(root)
        return '<?xml version="1.0"?>\n<!-- generated by lerobot_transporter.envs.assets.urdf -->\n' + ET.tostring(
            root, encoding="unicode"
        ) + "\n"

    def write(self, path) -> Path:
        """Write the URDF (atomically: temporary file, then rename). Returns the path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_text(self.to_xml())
        os.replace(tmp, path)
        return path
