"""The MuJoCo model of a planar wheeled robot of the class, generated from the system's own
parameters (no MuJoCo import here), and the settings of the MuJoCo plant (`plant.mujoco.*`).

The model: a floor; a chassis `base_link` on a free joint, its frame at the axle midpoint
(REP-103: x forward, z up), with the robot's mass and yaw inertia; two wheels on hinge joints
`<actuator>_joint` about the axle, driven by torque motors named as the controller's actuators,
each touching the floor at one point (a sphere of the wheel radius: the thin rolling disc of the
kinematics; a cylinder's two rim contacts scrub against each other in every turn); two
frictionless ball casters ahead of and behind the axle. Nothing imposes the nonholonomic
constraints: the wheels roll and do not slide sideways only as far as contact friction holds.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, fields

from .errors import ConfigError
from .specs import ParamSpec
from .systems import DifferentialDriveRobot, NonholonomicSystem, WheeledMobileRobot

INTEGRATORS = ("implicitfast", "Euler", "RK4", "implicit")
CONES = ("elliptic", "pyramidal")
WMR_WHEEL_MASS_SHARE = 0.01
"""The Section IV robot's model has massless wheels; its MuJoCo wheels each carry this share of
its mass (solid discs), taken from the chassis so that mass and yaw inertia stay the paper's."""
CASTER_GAP = 0.002
"""m between the floor and a caster the centre of mass does not lean on (the chassis rocks
onto it under pitching moments only)."""


@dataclass(frozen=True)
class MujocoSettings:
    """How the MuJoCo plant is built and stepped (README: the MuJoCo plant)."""

    friction: tuple[float, float, float] = (1.0, 0.0, 0.0)
    """Sliding, torsional (m) and rolling (m) friction of the wheel-floor contact: by default
    sliding only, the point contact of a thin rolling disc; torsional friction (a contact
    patch's radius) adds a scrub torque against every turn, rolling friction a rolling
    resistance."""
    timestep: float = 0.0005
    """Longest MuJoCo step in s: a control period is split into equal steps no longer."""
    integrator: str = "implicitfast"
    cone: str = "elliptic"
    impratio: float = 10.0
    solref: tuple[float, float] = (0.01, 1.0)
    """Contact time constant (s) and damping ratio (MuJoCo's solref)."""
    noslip_iterations: int = 0
    com_height: float = 0.0
    """Height of the chassis's centre of mass above the floor in m (generated model): at 0 the
    drive forces, which act at the floor, transfer no load between wheels and casters, as the
    planar model assumes; higher, the chassis pitches and rolls onto its casters."""
    max_wheel_speed: float = 0.0
    """rad/s at which a wheel's motor has no torque left to drive it faster (the no-load
    speed of its torque-speed line; 0 = an ideal torque source)."""
    model_file: str = ""
    """A user's MJCF or URDF instead of the generated model."""
    base_body: str = "base_link"
    wheel_joints: tuple[str, ...] = ()
    """Hinge joints of the driven wheels, one per actuator (default <actuator>_joint)."""
    actuators: tuple[str, ...] = ()
    """The model's actuators for the system's (default: the same names)."""

    def __post_init__(self) -> None:
        if len(self.friction) != 3 or not all(math.isfinite(f) and f >= 0.0
                                              for f in self.friction):
            raise ConfigError(f"plant.friction needs 3 finite values >= 0 (sliding, torsional, "
                              f"rolling), got {list(self.friction)}")
        if self.integrator not in INTEGRATORS:
            raise ConfigError(f"plant.mujoco.integrator must be one of {INTEGRATORS}, got "
                              f"{self.integrator!r}")
        if self.cone not in CONES:
            raise ConfigError(f"plant.mujoco.cone must be one of {CONES}, got {self.cone!r}")
        if not (math.isfinite(self.max_wheel_speed) and self.max_wheel_speed >= 0.0):
            raise ConfigError(f"plant.mujoco.max_wheel_speed must be >= 0 rad/s (0 = no "
                              f"limit), got {self.max_wheel_speed}")
        if not (math.isfinite(self.com_height) and self.com_height >= 0.0):
            raise ConfigError(f"plant.mujoco.com_height must be >= 0 m, got {self.com_height}")
        if len(self.solref) != 2 or not all(math.isfinite(v) and v > 0 for v in self.solref):
            raise ConfigError(f"plant.mujoco.solref needs 2 positive values (time constant s, "
                              f"damping ratio), got {list(self.solref)}")

        if self.model_file:
            own = [f.name for f in fields(self) if f.name in GENERATED_ONLY
                   and getattr(self, f.name) != getattr(_DEFAULTS, f.name)
                   and (f.name == "com_height" or not self.urdf)]
            if own:
                raise ConfigError(
                    f"{', '.join(GENERATED_ONLY[n] for n in own)} describe the generated model "
                    "(and complete a URDF): with an MJCF plant.model_file its own contacts and "
                    "options apply (set them in the file)")

    @property
    def urdf(self) -> bool:
        """plant.model_file is a URDF (which the plant completes: free joint, motors, floor)."""
        return self.model_file.lower().endswith(".urdf")

    def condim(self) -> int:
        """3 (sliding), 4 (and torsional) or 6 (and rolling friction)."""
        return 6 if self.friction[2] > 0 else 4 if self.friction[1] > 0 else 3


_DEFAULTS = MujocoSettings()
GENERATED_ONLY = {"friction": "plant.friction", "integrator": "plant.mujoco.integrator",
                  "cone": "plant.mujoco.cone", "impratio": "plant.mujoco.impratio",
                  "solref": "plant.mujoco.solref",
                  "noslip_iterations": "plant.mujoco.noslip_iterations",
                  "com_height": "plant.mujoco.com_height"}
"""Settings of the generated model; a model file brings its own."""


@dataclass(frozen=True)
class Geometry:
    """The planar robot's physical layout as the generated model builds it."""

    wheel_radius: float
    half_axle: float
    chassis_mass: float
    chassis_yaw_inertia: float
    com_offset: float
    wheel_mass: float
    wheel_spin_inertia: float
    wheel_diameter_inertia: float
    yaw_offset: float
    """Body yaw minus the system's heading coordinate (Section IV: pi/2)."""


def geometry(system: NonholonomicSystem) -> Geometry:
    """The layout of a built-in robot (ConfigError for a system without one)."""
    base = getattr(system, "base", system)
    if isinstance(base, DifferentialDriveRobot):
        return Geometry(base.wheel_radius, base.half_axle, base.mass, base.inertia,
                        base.com_offset, base.wheel_mass, base.wheel_inertia,
                        base.wheel_inertia_diameter, 0.0)
    if isinstance(base, WheeledMobileRobot):
        r, b = base.wheel_radius, base.half_axle
        mw = WMR_WHEEL_MASS_SHARE * base.mass
        width = 0.1 * r
        i_d = mw * (3 * r * r + width * width) / 12.0
        return Geometry(r, b, base.mass - 2 * mw, base.inertia - 2 * (mw * b * b + i_d), 0.0,
                        mw, 0.5 * mw * r * r, i_d, 0.5 * math.pi)
    raise ConfigError(f"no MuJoCo model is generated for system {system.name!r}: give "
                      "plant.model_file")


def robot_mjcf(system: NonholonomicSystem, settings: MujocoSettings) -> str:
    """The MJCF text of `system` (`settings` give the contact and the solver)."""
    g = geometry(system)
    r, b, d = g.wheel_radius, g.half_axle, g.com_offset
    if g.chassis_mass <= 0 or g.chassis_yaw_inertia <= 0:
        raise ConfigError(f"the chassis of {system.name!r} would have no mass or inertia left "
                          "once the wheels are taken out")
    friction = _num(*settings.friction)
    root = ET.Element("mujoco", model=system.name)
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    ET.SubElement(root, "option", timestep=_num(settings.timestep),
                  integrator=settings.integrator, cone=settings.cone,
                  impratio=_num(settings.impratio),
                  noslip_iterations=str(settings.noslip_iterations))
    ET.SubElement(ET.SubElement(root, "default"), "geom", solref=_num(*settings.solref))
    world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "geom", name="floor", type="plane", size="0 0 0.1", condim="1",
                  friction=friction)
    base = ET.SubElement(world, "body", name="base_link", pos=_num(0, 0, r))
    ET.SubElement(base, "freejoint", name="root")
    i_yaw = g.chassis_yaw_inertia
    ET.SubElement(base, "inertial", pos=_num(d, 0, settings.com_height - r),
                  mass=_num(g.chassis_mass), diaginertia=_num(0.5 * i_yaw, 0.5 * i_yaw, i_yaw))
    ET.SubElement(base, "geom", name="chassis", type="box", size=_num(0.6 * b, 0.6 * b, 0.1 * r),
                  contype="0", conaffinity="0", rgba="0.2 0.4 0.8 1")
    rc, reach = 0.25 * r, max(b, 2.0 * abs(d))
    for name, x in (("caster_front", reach), ("caster_rear", -reach)):
        leans = d != 0.0 and math.copysign(1.0, x) == math.copysign(1.0, d)
        ET.SubElement(base, "geom", name=name, type="sphere", size=_num(rc),
                      pos=_num(x, 0, -r + rc + (0.0 if leans else CASTER_GAP)), condim="1",
                      rgba="0.3 0.3 0.3 1")
    actuators = ET.Element("actuator")
    for actuator, y in zip(system.actuator_names, (-b, b)):
        wheel = ET.SubElement(base, "body", name=actuator, pos=_num(0, y, 0))
        ET.SubElement(wheel, "joint", name=f"{actuator}_joint", type="hinge", axis="0 1 0")
        ET.SubElement(wheel, "inertial", pos="0 0 0", mass=_num(g.wheel_mass),
                      diaginertia=_num(g.wheel_diameter_inertia, g.wheel_spin_inertia,
                                       g.wheel_diameter_inertia))
        ET.SubElement(wheel, "geom", name=f"{actuator}_tyre", type="sphere", size=_num(r),
                      condim=str(settings.condim()), friction=friction, rgba="0.1 0.1 0.1 1")
        ET.SubElement(actuators, "motor", name=actuator, joint=f"{actuator}_joint", gear="1")
    root.append(actuators)
    ET.indent(root)
    return (f"<!-- The {system.name} robot as nhsmc_ros's MuJoCo plant generates it from its "
            "parameters (`nhsmc model`). Edit a copy and give it as plant.model_file: the "
            "base body, the wheel joints and the actuators are found by name. -->\n"
            + ET.tostring(root, encoding="unicode") + "\n")


def _num(*values: float) -> str:
    """Numbers as MJCF writes them: shortest round-trip form, space-separated."""
    return " ".join(repr(float(v)) if not float(v).is_integer() else str(int(v))
                    for v in values)


_MJ = MujocoSettings()
SPECS = (
    ParamSpec("plant.friction", list(_MJ.friction), "mujoco: wheel-floor friction: sliding, "
              "torsional (m), rolling (m)"),
    ParamSpec("plant.model_file", _MJ.model_file, "mujoco: the robot's MJCF (or URDF) file "
              "instead of the generated model (empty = generated from plant.system.*)"),
    ParamSpec("plant.mujoco.timestep", _MJ.timestep, "mujoco: longest step in s (a control "
              "period is split into equal steps no longer)", min_value=1e-6, max_value=0.1),
    ParamSpec("plant.mujoco.integrator", _MJ.integrator, "mujoco: integrator", INTEGRATORS),
    ParamSpec("plant.mujoco.cone", _MJ.cone, "mujoco: friction cone", CONES),
    ParamSpec("plant.mujoco.impratio", _MJ.impratio, "mujoco: friction-to-normal impedance "
              "ratio (elliptic cones)", min_value=1.0),
    ParamSpec("plant.mujoco.solref", list(_MJ.solref), "mujoco: contact time constant in s and "
              "damping ratio (solref; the time constant at least 2 timesteps)"),
    ParamSpec("plant.mujoco.noslip_iterations", _MJ.noslip_iterations,
              "mujoco: noslip solver iterations (0 = off)", min_value=0, max_value=1000),
    ParamSpec("plant.mujoco.com_height", _MJ.com_height, "mujoco, generated model: height of "
              "the chassis's centre of mass above the floor in m (0: no load transfer, as the "
              "planar model)", min_value=0.0),
    ParamSpec("plant.mujoco.max_wheel_speed", _MJ.max_wheel_speed, "mujoco: rad/s at which "
              "each wheel motor's driving torque has fallen linearly to zero (a DC motor's "
              "no-load speed; 0 = an ideal torque source)", min_value=0.0),
    ParamSpec("plant.mujoco.base_body", _MJ.base_body, "mujoco: the chassis body (free joint; "
              "frame at the axle midpoint, x forward, z up)"),
    ParamSpec("plant.mujoco.wheel_joints", [], "mujoco: the driven wheels' hinge joints, right "
              "then left (empty = <actuator>_joint)", item=str),
    ParamSpec("plant.mujoco.actuators", [], "mujoco: the model's torque actuators for the "
              "system's actuators, in order (empty = the same names)", item=str),
)
"""plant.friction, plant.model_file and plant.mujoco.*: the MuJoCo plant."""
