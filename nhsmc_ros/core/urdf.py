"""The diffdrive system's parameters read from a robot's URDF (no ROS import here).

Conventions assumed (refused, with the reason, where the file breaks them):
- the root link is the robot's body frame, REP-103 (x forward, y left, z up), e.g. base_link
  or base_footprint; every joint at position zero;
- two drive wheels: the `wheel_joints` given, else the continuous joints (revolute ones
  too, if exactly two are continuous or none are) whose child link has an inertial; their
  axes along the lateral axis, their origins on one axle (equal x and z), the right wheel at
  negative y;
- every other link, casters included, is rigid with the chassis: the chassis's mass, centre
  of mass and yaw inertia are composed from all their inertials with the parallel-axis terms;
- the wheel radius is the wheel link's collision cylinder's (else its visual cylinder's, else
  a sphere's), or given (`wheel_radius`) for a mesh wheel.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .errors import ConfigError

Array = np.ndarray


class UrdfError(ConfigError):
    """A URDF this reader cannot turn into a diffdrive's parameters; the message says why."""


@dataclass(frozen=True)
class Inertial:
    mass: float
    com: Array
    """Centre of mass in the root frame."""
    inertia: Array
    """3x3 about the centre of mass, root frame axes."""


@dataclass(frozen=True)
class DiffdriveModel:
    """What the URDF gives: the `system.*` parameters of a diffdrive and the checks."""

    wheel_joints: tuple[str, str]
    """(right, left)."""
    mass: float
    inertia: float
    com_offset: float
    wheel_mass: float
    wheel_inertia: float
    wheel_inertia_diameter: float
    half_axle: float
    wheel_radius: float
    total_mass: float
    yaw_inertia_axle: float
    """The whole robot's yaw inertia about the vertical through the axle midpoint."""
    lateral_com: float
    """m of the chassis's centre of mass left of the centre line (the model takes it as 0)."""
    notes: tuple[str, ...] = ()

    def system_params(self) -> dict[str, float | str]:
        return {"type": "diffdrive", "mass": self.mass, "inertia": self.inertia,
                "com_offset": self.com_offset, "wheel_mass": self.wheel_mass,
                "wheel_inertia": self.wheel_inertia,
                "wheel_inertia_diameter": self.wheel_inertia_diameter,
                "half_axle": self.half_axle, "wheel_radius": self.wheel_radius}


def _floats(text: str | None, n: int, what: str) -> Array:
    if text is None:
        return np.zeros(n)
    try:
        values = np.array([float(v) for v in text.split()])
    except ValueError:
        raise UrdfError(f"{what}: {text!r} is not {n} numbers") from None
    if len(values) != n or not np.isfinite(values).all():
        raise UrdfError(f"{what}: {text!r} is not {n} finite numbers")
    return values


def _rotation(rpy: Array) -> Array:
    """URDF's fixed-axis roll, pitch, yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    (cr, sr), (cp, sp), (cy, sy) = ((math.cos(a), math.sin(a)) for a in rpy)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _origin(element: ET.Element | None, what: str) -> tuple[Array, Array]:
    if element is None:
        return np.eye(3), np.zeros(3)
    return (_rotation(_floats(element.get("rpy"), 3, f"{what} origin rpy")),
            _floats(element.get("xyz"), 3, f"{what} origin xyz"))


def _child(joint: ET.Element) -> str:
    el = joint.find("child")
    if el is None or not el.get("link"):
        raise UrdfError(f"joint {joint.get('name')!r} lacks a child link")
    return el.get("link", "")


def _parent(joint: ET.Element) -> str:
    el = joint.find("parent")
    if el is None or not el.get("link"):
        raise UrdfError(f"joint {joint.get('name')!r} lacks a parent link")
    return el.get("link", "")


def parse(text: str) -> ET.Element:
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise UrdfError(f"not XML: {exc}") from None
    if root.tag != "robot":
        raise UrdfError(f"the root element is <{root.tag}>, not <robot>")
    if any(el.tag.startswith("{") and "xacro" in el.tag for el in root.iter()):
        raise UrdfError("a xacro file: expand it first (xacro robot.urdf.xacro > robot.urdf)")
    return root


def from_urdf(text: str, wheel_joints: Sequence[str] = (),
              wheel_radius: float | None = None) -> DiffdriveModel:
    """The diffdrive parameters of the robot in URDF `text` (UrdfError if it cannot)."""
    robot = parse(text)
    links = {el.get("name", ""): el for el in robot.findall("link")}
    joints = {el.get("name", ""): el for el in robot.findall("joint")}
    children = {_child(j): j for j in joints.values()}
    for name, j in joints.items():
        for link in (_child(j), _parent(j)):
            if link not in links:
                raise UrdfError(f"joint {name!r}: no link {link!r}")
    roots = [name for name in links if name not in children]
    if len(roots) != 1:
        raise UrdfError(f"expected one root link, found {roots or 'none (a loop)'}")
    frames = _frames(roots[0], links, joints)
    inertials = {name: _inertial(links[name], *frames[name]) for name in links}
    wheels = _wheel_joints(joints, inertials, wheel_joints)
    axle = []
    for name in wheels:
        j = joints[name]
        rot, pos = frames[_child(j)]
        axis_el = j.find("axis")
        axis = rot @ _floats(axis_el.get("xyz") if axis_el is not None else "1 0 0", 3,
                             f"joint {name} axis")
        axis = axis / np.linalg.norm(axis)
        if abs(abs(axis[1]) - 1.0) > 1e-6:
            raise UrdfError(f"wheel joint {name}: axis {axis.round(6).tolist()} in the root "
                            "frame is not lateral (+-y): not a differential drive's wheel")
        axle.append((pos, axis))
    (p_a, _), (p_b, _) = axle
    if abs(p_a[0] - p_b[0]) > 1e-6 or abs(p_a[2] - p_b[2]) > 1e-6:
        raise UrdfError(f"wheel joints {list(wheels)} are not on one axle: origins "
                        f"{p_a.round(6).tolist()} and {p_b.round(6).tolist()}")
    if p_a[1] > p_b[1]:
        wheels, axle = (wheels[1], wheels[0]), [axle[1], axle[0]]
    right, left = wheels
    mid: Array = 0.5 * (axle[0][0] + axle[1][0])
    half_axle = 0.5 * abs(axle[1][0][1] - axle[0][0][1])
    if half_axle <= 0.0:
        raise UrdfError(f"wheel joints {list(wheels)} are at the same place")
    wheel_links = [_child(joints[w]) for w in wheels]
    wheel_in = [i for w in wheel_links if (i := inertials[w]) is not None]
    if len(wheel_in) != 2:
        raise UrdfError(f"wheel link(s) without an inertial: {wheel_links}")
    chassis = [i for n, i in inertials.items() if n not in wheel_links and i is not None]
    if not chassis:
        raise UrdfError("no link but the wheels has an inertial: no chassis mass")
    mass = sum(i.mass for i in chassis)
    com: Array = np.sum([i.mass * i.com for i in chassis], axis=0) / mass
    inertia = sum(i.inertia[2, 2] + i.mass * float(np.sum((i.com[:2] - com[:2]) ** 2))
                  for i in chassis)
    notes = []
    w_mass = [w.mass for w in wheel_in]
    if abs(w_mass[0] - w_mass[1]) > 1e-6 * max(w_mass):
        notes.append(f"the wheels' masses differ ({w_mass[0]:g}, {w_mass[1]:g} kg): their "
                     "mean is taken")
    spin = [float(axis @ w.inertia @ axis) for (_, axis), w in zip(axle, wheel_in)]
    yaw_w = [float(w.inertia[2, 2]) for w in wheel_in]
    lateral = float(com[1] - mid[1])
    if abs(lateral) > 1e-3:
        notes.append(f"the chassis's centre of mass is {lateral:+.4f} m off the centre line: "
                     "the model takes it on the line")
    radius = wheel_radius if wheel_radius is not None else _radius(links, wheel_links)
    total = mass + sum(w_mass)
    yaw_axle = sum(i.inertia[2, 2] + i.mass * float(np.sum((i.com[:2] - mid[:2]) ** 2))
                   for i in [*chassis, *wheel_in])
    return DiffdriveModel((right, left), mass, float(inertia), float(com[0] - mid[0]),
                          float(np.mean(w_mass)), float(np.mean(spin)), float(np.mean(yaw_w)),
                          float(half_axle), float(radius), float(total), float(yaw_axle),
                          lateral, tuple(notes))


def _frames(root: str, links: dict[str, ET.Element], joints: dict[str, ET.Element]
            ) -> dict[str, tuple[Array, Array]]:
    """Each link's (rotation, position) in the root frame, every joint at zero."""
    frames = {root: (np.eye(3), np.zeros(3))}
    by_parent: dict[str, list[ET.Element]] = {}
    for j in joints.values():
        by_parent.setdefault(_parent(j), []).append(j)
    todo = [root]
    while todo:
        name = todo.pop()
        rot, pos = frames[name]
        for j in by_parent.get(name, []):
            child = _child(j)
            if child not in links:
                raise UrdfError(f"joint {j.get('name')!r}: no link {child!r}")
            r, p = _origin(j.find("origin"), f"joint {j.get('name')}")
            frames[child] = (rot @ r, pos + rot @ p)
            todo.append(child)
    return frames


def _inertial(link: ET.Element, rot: Array, pos: Array) -> Inertial | None:
    el = link.find("inertial")
    if el is None:
        return None
    name = link.get("name")
    m_el, i_el = el.find("mass"), el.find("inertia")
    if m_el is None or i_el is None:
        raise UrdfError(f"link {name!r}: an inertial needs <mass> and <inertia>")
    mass = float(_floats(m_el.get("value"), 1, f"link {name} mass")[0])
    if mass <= 0.0:
        raise UrdfError(f"link {name!r}: mass {mass:g} kg")
    ixx, ixy, ixz, iyy, iyz, izz = (float(_floats(i_el.get(k), 1, f"link {name} {k}")[0])
                                    for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"))
    tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    r, p = _origin(el.find("origin"), f"link {name} inertial")
    world = rot @ r
    return Inertial(mass, pos + rot @ p, world @ tensor @ world.T)


def _wheel_joints(joints: dict[str, ET.Element], inertials: dict[str, Inertial | None],
                  given: Sequence[str]) -> tuple[str, str]:
    if given:
        missing = [w for w in given if w not in joints]
        if len(given) != 2 or missing:
            why = f"no {', '.join(missing)}" if missing else f"not {len(given)}"
            raise UrdfError(f"wheel_joints {list(given)}: two joints of the file, {why}")
        return given[0], given[1]

    def driven(kind: str) -> list[str]:
        return [n for n, j in joints.items() if j.get("type") == kind
                and inertials.get(_child(j)) is not None]

    found = driven("continuous")
    if len(found) != 2 and not found:
        found = driven("revolute")
    if len(found) != 2:
        raise UrdfError(f"{len(found)} wheel joints found ({found}): a differential drive has "
                        "two; name them (--wheel-joints RIGHT,LEFT)" if found else
                        "no continuous or revolute joint with a massive child: a caster-only "
                        "robot, or a file without inertials, has no drive wheels")
    return found[0], found[1]


def _radius(links: dict[str, ET.Element], wheel_links: Sequence[str]) -> float:
    radii = []
    for name in wheel_links:
        r = None
        for kind in ("collision", "visual"):
            for shape in ("cylinder", "sphere"):
                el = links[name].find(f"{kind}/geometry/{shape}")
                if el is not None and r is None:
                    r = float(_floats(el.get("radius"), 1, f"link {name} {shape} radius")[0])
        if r is None or r <= 0.0:
            raise UrdfError(f"wheel link {name!r} has no cylinder or sphere to take its "
                            "radius from (a mesh?): give it (--wheel-radius)")
        radii.append(r)
    if abs(radii[0] - radii[1]) > 1e-9:
        raise UrdfError(f"the wheels' radii differ ({radii[0]:g}, {radii[1]:g} m): the model "
                        "has one")
    return radii[0]


def urdf_params_text(model: DiffdriveModel, source: str) -> str:
    """A ROS parameters file with the system.* and wheel_joints of `model` for plant_node and
    smc_node, and the system type for reference_node."""
    right, left = model.wheel_joints
    system = ", ".join(f"{k}: {v if isinstance(v, str) else repr(float(v))}"
                       for k, v in model.system_params().items())
    lines = [f"# nhsmc model --from-urdf {source}: a differential drive, wheels {right} (right), "
             f"{left} (left)",
             f"# whole robot {model.total_mass:g} kg, yaw inertia {model.yaw_inertia_axle:.6g} "
             "kg m^2 about the axle midpoint",
             *(f"# note: {n}" for n in model.notes)]
    for node in ("plant_node", "smc_node"):
        lines += [f"/**/{node}:", "  ros__parameters:", f"    system: {{{system}}}",
                  f"    wheel_joints: [{right}, {left}]"]
    lines += ["/**/reference_node:", "  ros__parameters:", "    system: {type: diffdrive}"]
    return "\n".join(lines) + "\n"
