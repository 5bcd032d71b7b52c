"""Tiny URDF text builder: primitives, inertials, links and joints as XML strings.

Only what our generators need (boxes, cylinders, spheres, fixed/revolute/prismatic joints).
Numbers are written with 10 significant digits so that a regenerated file is byte-identical.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

Vec3 = tuple[float, float, float]


def fmt(v: float) -> str:
    """A float as URDF text (10 significant digits, no '-0')."""
    s = f"{float(v):.10g}"
    return "0" if s in ("-0", "0") else s


def fmt3(v: Sequence[float]) -> str:
    return " ".join(fmt(x) for x in v)


def origin(xyz: Sequence[float] = (0.0, 0.0, 0.0), rpy: Sequence[float] = (0.0, 0.0, 0.0)) -> str:
    return f'<origin xyz="{fmt3(xyz)}" rpy="{fmt3(rpy)}"/>'


@dataclass(frozen=True)
class Box:
    """Box primitive: full sizes (m) and pose of its centre in the link frame."""

    size: Vec3
    xyz: Vec3 = (0.0, 0.0, 0.0)
    rpy: Vec3 = (0.0, 0.0, 0.0)

    def geometry(self) -> str:
        return f'<geometry><box size="{fmt3(self.size)}"/></geometry>'


@dataclass(frozen=True)
class Cylinder:
    """Cylinder primitive along its local z: radius, length (m), pose in the link frame."""

    radius: float
    length: float
    xyz: Vec3 = (0.0, 0.0, 0.0)
    rpy: Vec3 = (0.0, 0.0, 0.0)

    def geometry(self) -> str:
        return (f'<geometry><cylinder radius="{fmt(self.radius)}" '
                f'length="{fmt(self.length)}"/></geometry>')


@dataclass(frozen=True)
class Mesh:
    """Mesh file (visual only in our models); the file must exist when the URDF is loaded."""

    filename: str
    scale: Vec3 = (1.0, 1.0, 1.0)
    xyz: Vec3 = (0.0, 0.0, 0.0)
    rpy: Vec3 = (0.0, 0.0, 0.0)

    def geometry(self) -> str:
        return f'<geometry><mesh filename="{self.filename}" scale="{fmt3(self.scale)}"/></geometry>'


Shape = Box | Cylinder | Mesh


@dataclass(frozen=True)
class Inertial:
    """Mass (kg), CoM in the link frame (m), tensor about the CoM in link axes (kg m^2):
    (ixx, ixy, ixz, iyy, iyz, izz)."""

    mass: float
    com: Vec3
    inertia: tuple[float, float, float, float, float, float]

    def xml(self) -> str:
        ixx, ixy, ixz, iyy, iyz, izz = self.inertia
        return (f"<inertial>{origin(self.com)}<mass value=\"{fmt(self.mass)}\"/>"
                f'<inertia ixx="{fmt(ixx)}" ixy="{fmt(ixy)}" ixz="{fmt(ixz)}" iyy="{fmt(iyy)}" '
                f'iyz="{fmt(iyz)}" izz="{fmt(izz)}"/></inertial>')


@dataclass
class Link:
    name: str
    inertial: Inertial | None = None
    visuals: list[Shape] = field(default_factory=list)
    collisions: list[Shape] = field(default_factory=list)
    material: str = "grey"
    comment: str = ""

    def xml(self) -> str:
        out = []
        if self.comment:
            out.append(f"  <!-- {self.comment} -->")
        out.append(f'  <link name="{self.name}">')
        if self.inertial is not None:
            out.append("    " + self.inertial.xml())
        for v in self.visuals:
            out.append(f'    <visual>{origin(v.xyz, v.rpy)}{v.geometry()}'
                       f'<material name="{self.material}"/></visual>')
        for c in self.collisions:
            out.append(f"    <collision>{origin(c.xyz, c.rpy)}{c.geometry()}</collision>")
        out.append("  </link>")
        return "\n".join(out)


@dataclass
class Joint:
    name: str
    kind: str  # fixed | revolute | prismatic
    parent: str
    child: str
    xyz: Vec3 = (0.0, 0.0, 0.0)
    rpy: Vec3 = (0.0, 0.0, 0.0)
    axis: Vec3 = (0.0, 0.0, 1.0)
    lower: float = 0.0
    upper: float = 0.0
    velocity: float = 0.0
    effort: float = 0.0
    damping: float | None = None
    comment: str = ""

    def xml(self) -> str:
        out = []
        if self.comment:
            out.append(f"  <!-- {self.comment} -->")
        out.append(f'  <joint name="{self.name}" type="{self.kind}">')
        out.append(f'    <parent link="{self.parent}"/><child link="{self.child}"/>'
                   f"{origin(self.xyz, self.rpy)}")
        if self.kind != "fixed":
            out.append(f'    <axis xyz="{fmt3(self.axis)}"/>')
            out.append(f'    <limit lower="{fmt(self.lower)}" upper="{fmt(self.upper)}" '
                       f'velocity="{fmt(self.velocity)}" effort="{fmt(self.effort)}"/>')
            if self.damping is not None:
                out.append(f'    <dynamics damping="{fmt(self.damping)}" friction="0"/>')
        out.append("  </joint>")
        return "\n".join(out)


MATERIALS = {
    "grey": (0.7, 0.7, 0.72, 1.0),
    "dark": (0.25, 0.25, 0.28, 1.0),
    "white": (0.93, 0.93, 0.93, 1.0),
    "blue": (0.25, 0.45, 0.85, 1.0),
    "orange": (0.95, 0.55, 0.15, 1.0),
    "green": (0.3, 0.7, 0.35, 1.0),
    "wood": (0.72, 0.58, 0.42, 1.0),
}


def robot_xml(name: str, links: list[Link], joints: list[Joint], header: str = "") -> str:
    """The whole URDF document."""
    out = ['<?xml version="1.0"?>']
    if header:
        out.append("<!--\n" + header.rstrip() + "\n-->")
    out.append(f'<robot name="{name}">')
    used = sorted({lk.material for lk in links if lk.visuals})
    for m in used:
        rgba = " ".join(fmt(x) for x in MATERIALS[m])
        out.append(f'  <material name="{m}"><color rgba="{rgba}"/></material>')
    for lk in links:
        out.append(lk.xml())
    for j in joints:
        out.append(j.xml())
    out.append("</robot>")
    return "\n".join(out) + "\n"


def usual_file_mode() -> int:
    """The mode ``open()`` gives a new file: 0o666 less the umask (mkstemp makes 0600)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def write_atomic(path: str | os.PathLike, write: Callable[[str], object]) -> Path:
    """Have ``write(tmp)`` fill a temporary file beside ``path`` (same suffix, so writers that
    pick a format by it still work), then rename it to ``path``: nothing half-written. The
    file gets the usual mode (`usual_file_mode`), not mkstemp's 0600."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, usual_file_mode())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write to a temporary file in the same folder, then rename (nothing half-written)."""
    return write_atomic(path, lambda tmp: Path(tmp).write_text(text))
