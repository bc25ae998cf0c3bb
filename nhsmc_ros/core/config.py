"""Parameters of a scenario: one flat table of dotted names shared by the CLI and the ROS nodes
(files: param_files.py).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, cast

import numpy as np

from .controller import (ControllerSettings, TrackingController, controller_specs,
                         settings_of)
from .disturbances import KINDS as DISTURBANCE_KINDS
from .estimator import VelocityEstimator
from .disturbances import Disturbance
from .mjcf import CONES, INTEGRATORS, MujocoSettings
from .mujoco_plant import MujocoPlant
from .plant import METHODS, Plant, PlantProtocol
from .metrics import SLIP_TOLERANCE
from .record import RunRecord
from .navigation import NavigationReference, NavigationSettings
from .references import KINDS as REFERENCE_KINDS
from .references import Reference, make_reference
from .sensor import Sensor, SensorModel
from .simulation import simulate
from .systems import SYSTEMS, NonholonomicSystem, make_system, with_output
from .errors import ConfigError, ParameterError
from .specs import SEED_MAX, ParamSpec, check_value


ENGINES = ("exact", "mujoco")
_MJ = MujocoSettings()

PLANT_PARAMS = (
    ParamSpec("plant.method", "auto", "integration form (auto = fast path for wmr)", METHODS),
    ParamSpec("plant.substeps", 1, "RK4 substeps per integration period", min_value=1,
              max_value=1000),
    ParamSpec("plant.q0", [], "initial generalized coordinates q(0) (empty = zeros)"),
    ParamSpec("plant.qd0", [], "initial velocities q'(0) with A q' = 0 (empty = zeros)"),
    ParamSpec("plant.disturbance.type", "paper", "d(t) of (1)", DISTURBANCE_KINDS),
    ParamSpec("plant.disturbance.value", [], "constant d (n values)"),
    ParamSpec("plant.disturbance.amplitude", [], "sinusoid amplitude (n values)"),
    ParamSpec("plant.disturbance.frequency", 1.0, "sinusoid frequency in Hz"),
    ParamSpec("plant.disturbance.phase", 0.0, "sinusoid phase in rad"),
    ParamSpec("plant.disturbance.std", 0.1, "random: RMS per coordinate", min_value=0.0),
    ParamSpec("plant.disturbance.cutoff", 5.0, "random: band limit in Hz", min_value=1e-9),
    ParamSpec("plant.disturbance.seed", 0, "random: seed", min_value=0, max_value=SEED_MAX),
    ParamSpec("plant.disturbance.scale", 1.0, "factor on d(t) of any type (the paper's too)"),
    ParamSpec("plant.noise.q_std", [], "measurement noise: std of q per coordinate (1 or n "
              "values; empty = none), in the units of q"),
    ParamSpec("plant.noise.qd_std", [], "measurement noise: std of q' (1 or n values)"),
    ParamSpec("plant.noise.seed", 0, "measurement noise: seed", min_value=0,
              max_value=SEED_MAX),
    ParamSpec("plant.noise.q_step", [], "encoders: quantum of each measured coordinate (1 or "
              "n values, 0 = none; a 4096-tick wheel: 2 pi / 4096 rad)"),
    ParamSpec("plant.noise.qd_difference", 0, "encoders: q' measured as the change of the "
              "measured q over this many samples, as a drive reports it (0: q' measured "
              "itself)", min_value=0, max_value=1000),
    ParamSpec("plant.engine", "exact", "exact: the model's equations (1)-(2) integrated, the "
              "constraints imposed; mujoco: MuJoCo physics, the constraints held by wheel-floor "
              "friction (needs the mujoco package)", ENGINES),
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
    ParamSpec("plant.delay_samples", 0, "measurement delay: the state published (and used) is "
              "that of this many samples before", min_value=0, max_value=1000),
)

_NAV = NavigationSettings()
"""The navigation defaults (core/navigation.py)."""

REFERENCE_PARAMS = (
    ParamSpec("reference.type", "paper", "z_d generator", REFERENCE_KINDS),
    ParamSpec("reference.value", [], "constant: z_d (p values)"),
    ParamSpec("reference.amplitude", [], "sinusoid: amplitude per output (1 or p values)"),
    ParamSpec("reference.frequency", [0.1], "sinusoid/circle/figure8: frequency in Hz"),
    ParamSpec("reference.phase", [], "sinusoid: phase per output in rad"),
    ParamSpec("reference.offset", [], "sinusoid: offset per output"),
    ParamSpec("reference.radius", 1.0, "circle/figure8: radius"),
    ParamSpec("reference.center", [0.0, 0.0], "circle/figure8: center"),
    ParamSpec("reference.times", [], "spline: waypoint times in s"),
    ParamSpec("reference.waypoints", [], "spline: row-major waypoints (p per time)"),
    ParamSpec("reference.degree", 5, "spline degree: 5 (C4) or 3 (C2)"),
    ParamSpec("reference.file", "", "csv: file with columns t, z..., [z_dot...], [z_ddot...]"),
    ParamSpec("reference.max_velocity", list(_NAV.limits.max_velocity),
              "navigation: [linear m/s, angular rad/s] limits of the reference's twist"),
    ParamSpec("reference.max_acceleration", list(_NAV.limits.max_acceleration),
              "navigation: [m/s^2, rad/s^2] limits"),
    ParamSpec("reference.max_jerk", list(_NAV.limits.max_jerk),
              "navigation: [m/s^3, rad/s^3] limits"),
    ParamSpec("reference.path_speed", _NAV.path_speed,
              "navigation: speed in m/s along a path without times", min_value=1e-3),
    ParamSpec("reference.splice_time", _NAV.splice_time,
              "navigation: s over which a new path takes over from the old reference",
              min_value=1e-3),
)

RUN_PARAMS = (
    ParamSpec("simulation.duration", 10.0, "run length in s", min_value=1e-6),
    ParamSpec("simulation.rate", 1000.0, "control rate in Hz (zero-order hold)", min_value=1e-3,
              max_value=1e6),
    ParamSpec("metrics.threshold", 0.05, "||s|| threshold of reaching_time_s", min_value=0.0),
    ParamSpec("metrics.settle_s", 1.0, "start of the after-settle window in s", min_value=0.0),
    ParamSpec("metrics.slip_tolerance", SLIP_TOLERANCE, "mujoco: m/s of slip above which a "
              "sample counts as slipping (slip.slipping_share)", min_value=0.0),
)


SYSTEM_PRESETS: dict[str, dict[str, Any]] = {
    "wmr": {},
    "diffdrive": {
        "reference.type": "sinusoid",
        "reference.amplitude": [6.0, 3.0],
        "reference.frequency": [0.25, 0.25],
        "controller.k": [5.0, 5.0],
        "controller.switching": "saturation",
        "controller.boundary_layer": 0.5,
        "controller.eps_mode": "constant",
        "controller.eps0": 2.0,
        "controller.torque_limit": [20.0, 20.0],
        "controller.super_twisting.k1": [0.37, 0.37],
        "controller.super_twisting.k2": [2.9, 2.9],
    },
}
"""Defaults that differ by system (the Section IV values are the spec defaults)."""


def system_param_specs(kind: str, prefix: str = "system.") -> tuple[ParamSpec, ...]:
    """Physical parameters of a built-in system, with that system's defaults (SI units)."""
    cls = SYSTEMS.get(kind)
    if cls is None:
        raise ConfigError(f"unknown system {kind!r}; choose one of {sorted(SYSTEMS)}")
    units = {"mass": "kg", "inertia": "kg m^2", "wheel_mass": "kg", "wheel_inertia": "kg m^2",
             "wheel_inertia_diameter": "kg m^2", "half_axle": "m", "wheel_radius": "m",
             "com_offset": "m"}
    docs = getattr(cls, "parameter_docs", {})
    fields: tuple[dataclasses.Field, ...] = dataclasses.fields(cast(Any, cls))
    return tuple(ParamSpec(prefix + f.name, float(cast(float, f.default)),
                           f"{kind}: {docs.get(f.name, f'{f.name} in {units[f.name]}')}")
                 for f in fields)


def output_param_specs(kind: str) -> tuple[ParamSpec, ...]:
    """`system.output` (which z the controller tracks) and the look-ahead distance."""
    cls = SYSTEMS[kind]
    return (
        ParamSpec("system.output", cls.outputs[0],
                  f"outputs z: {cls.outputs[0]} (the system's own, {list(cls.output_names)}) or "
                  "lookahead ([x, y] of the point lookahead_distance ahead of the axle)",
                  cls.outputs, read_only=True),
        ParamSpec("system.lookahead_distance", cls.lookahead_default,
                  "look-ahead output: distance b > 0 in m ahead of the axle midpoint",
                  min_value=1e-6, read_only=True),
    )


SYSTEM_TYPE = ParamSpec("system.type", "wmr", "system of the class (fixed at start-up)",
                        tuple(SYSTEMS), read_only=True)


def with_presets(specs: Iterable[ParamSpec], kind: str) -> tuple[ParamSpec, ...]:
    """`specs` with the defaults of system `kind` (SYSTEM_PRESETS): every node, the CLI and
    `simulate` see the same defaults."""
    preset = SYSTEM_PRESETS.get(kind, {})
    return tuple(dataclasses.replace(s, default=preset[s.name]) if s.name in preset else s
                 for s in specs)


def all_specs(kind: str) -> dict[str, ParamSpec]:
    specs = [SYSTEM_TYPE, *system_param_specs(kind), *output_param_specs(kind),
             *system_param_specs(kind, "plant.system."),
             *controller_specs(), *PLANT_PARAMS, *REFERENCE_PARAMS, *RUN_PARAMS]
    return {s.name: s for s in with_presets(specs, kind)}


@dataclass(frozen=True)
class Scenario:
    """Everything a closed-loop run needs, validated."""

    model: NonholonomicSystem
    truth: NonholonomicSystem
    gains: ControllerSettings
    disturbance: Disturbance
    plant_method: str
    substeps: int
    q0: np.ndarray
    qd0: np.ndarray
    reference: Reference
    duration: float
    rate: float
    threshold: float
    settle_s: float
    sensor: SensorModel = SensorModel()
    engine: str = "exact"
    mujoco: MujocoSettings = MujocoSettings()
    slip_tolerance: float = SLIP_TOLERANCE

    def controller(self) -> TrackingController:
        """The controller on the model."""
        return TrackingController(self.model, self.gains)

    def plant(self) -> PlantProtocol:
        """The true system with its disturbance, at (q0, q0')."""
        plant = make_plant(self.engine, self.truth, self.disturbance, self.plant_method,
                           self.substeps, self.mujoco)
        plant.reset(self.q0, self.qd0)
        return plant

    def simulate(self) -> RunRecord:
        """The offline closed loop of this scenario (a navigation reference, without inputs
        offline, holds the robot's initial pose)."""
        if isinstance(self.reference, NavigationReference):
            self.reference.start(0.0, self.q0)
        return simulate(self.controller(), self.plant(), self.reference, self.duration,
                        self.rate, sensor=Sensor(self.sensor, self.truth.n, 1.0 / self.rate))

    def metrics(self, record: RunRecord) -> dict[str, Any]:
        return record.metrics(self.threshold, self.settle_s, self.slip_tolerance)


def resolve(params: Mapping[str, Any], kind: str | None = None) -> dict[str, Any]:
    """Defaults merged with `params`, every value checked against its spec."""
    kind = kind or str(params.get("system.type", SYSTEM_TYPE.default))
    specs = all_specs(kind)
    unknown = sorted(set(params) - set(specs))
    if unknown:
        raise ConfigError(f"unknown parameter(s) {unknown} for system {kind!r}")
    if kind not in SYSTEMS:
        raise ConfigError(f"system.type must be one of {tuple(SYSTEMS)}, got {kind!r}")
    values = {name: spec.default for name, spec in specs.items()}
    values["system.type"] = kind
    for name, value in params.items():
        if name != "system.type":
            values[name] = check_value(specs[name], value)
    return values


def build_system(values: Mapping[str, Any], prefix: str = "system.", outputs: bool = True
                 ) -> NonholonomicSystem:
    """The system with the outputs `system.output` (`outputs` False: its own, for a plant,
    whose outputs do not matter); a bad value is a ParameterError naming its parameter
    (`system.mass`)."""
    kind = values["system.type"]
    fields = {s.name[len(prefix):]: values[s.name] for s in system_param_specs(kind, prefix)}
    try:
        system = make_system(kind, **fields)
        if outputs:
            system = with_output(system, values["system.output"],
                                 values["system.lookahead_distance"])
        return system
    except ParameterError as exc:
        raise exc.renamed("system." if exc.name in ("output", "lookahead_distance")
                          else prefix) from None


def build_controller_settings(values: Mapping[str, Any], system: NonholonomicSystem
                              ) -> ControllerSettings:
    """Validated controller for `system`; a ParameterError names the parameter
    (`controller.k`)."""
    try:
        settings = settings_of(values).validated(system.p, system.r)
        VelocityEstimator(settings.estimator, system)  # checks the sizes per coordinate
        return settings
    except ParameterError as exc:
        raise exc.renamed("controller.") from None


def build_disturbance(values: Mapping[str, Any], n: int) -> Disturbance:
    v = "plant.disturbance."
    return Disturbance(n, values[v + "type"], tuple(values[v + "value"]),
                       tuple(values[v + "amplitude"]), values[v + "frequency"],
                       values[v + "phase"], values[v + "std"], values[v + "cutoff"],
                       values[v + "seed"], scale=values[v + "scale"])


def build_sensor_model(values: Mapping[str, Any]) -> SensorModel:
    """plant.noise.* and plant.delay_samples."""
    return SensorModel(tuple(values["plant.noise.q_std"]), tuple(values["plant.noise.qd_std"]),
                       values["plant.noise.seed"], values["plant.delay_samples"],
                       tuple(values["plant.noise.q_step"]), values["plant.noise.qd_difference"])


def build_mujoco_settings(values: Mapping[str, Any]) -> MujocoSettings:
    """plant.friction, plant.model_file and plant.mujoco.*."""
    mj = "plant.mujoco."
    return MujocoSettings(
        tuple(values["plant.friction"]), values[mj + "timestep"],
        values[mj + "integrator"], values[mj + "cone"], values[mj + "impratio"],
        tuple(values[mj + "solref"]), values[mj + "noslip_iterations"],
        values[mj + "com_height"], values[mj + "max_wheel_speed"], values["plant.model_file"],
        values[mj + "base_body"],
        tuple(values[mj + "wheel_joints"]), tuple(values[mj + "actuators"]))


def make_plant(engine: str, system: NonholonomicSystem, disturbance: Disturbance, method: str,
               substeps: int, mujoco: MujocoSettings) -> PlantProtocol:
    """The plant of `plant.engine` (at q = 0; reset it)."""
    if engine == "mujoco":
        return MujocoPlant(system, disturbance, mujoco)
    return Plant(system, disturbance, method, substeps)


def build_plant(values: Mapping[str, Any], system: NonholonomicSystem) -> PlantProtocol:
    """The plant of the resolved parameters `values` for the true `system`."""
    return make_plant(values["plant.engine"], system, build_disturbance(values, system.n),
                      values["plant.method"], values["plant.substeps"],
                      build_mujoco_settings(values))


def build_reference(values: Mapping[str, Any], system: NonholonomicSystem,
                    cmd_vel_timeout: float = 0.5) -> Reference:
    """z_d of `reference.type`; navigation: a NavigationReference (to be started at the
    robot's state)."""
    r = "reference."
    freq = values[r + "frequency"]
    kind = values[r + "type"]
    if kind == "navigation":
        return NavigationReference(system, NavigationSettings.from_values(values,
                                                                          cmd_vel_timeout))
    kw: dict[str, Any] = {
        "value": values[r + "value"], "amplitude": values[r + "amplitude"],
        "phase": values[r + "phase"], "offset": values[r + "offset"],
        "radius": values[r + "radius"], "center": values[r + "center"],
        "times": values[r + "times"], "waypoints": values[r + "waypoints"],
        "degree": values[r + "degree"], "file": values[r + "file"],
        "frequency": freq if kind == "sinusoid" else (freq[0] if freq else 0.1),
    }
    return make_reference(kind, system.p, system.output_names, **kw)


def initial_state(values: Mapping[str, Any], system: NonholonomicSystem
                  ) -> tuple[np.ndarray, np.ndarray]:
    """q(0), q'(0); ValueError unless q'(0) satisfies the constraints A(q0) q' = 0 of (1)."""
    n = system.n
    q0 = np.array(values["plant.q0"] or [0.0] * n, float)
    qd0 = np.array(values["plant.qd0"] or [0.0] * n, float)
    if q0.size != n or qd0.size != n:
        raise ConfigError(f"plant.q0 and plant.qd0 need {n} values (got {q0.size}, {qd0.size})")
    with np.errstate(all="ignore"):
        residual = float(np.abs(system.A(q0) @ qd0).max()) if system.m else 0.0
    if not residual <= 1e-9 * (1.0 + float(np.abs(qd0).max())):
        raise ConfigError(f"plant.qd0 violates the constraints A(q0) q' = 0 (residual "
                         f"{residual:.3g})")
    return q0, qd0


MAX_STEPS = 10_000_000
"""Most control periods of one offline run (its record takes about 160 bytes per period)."""


def scenario_from_params(params: Mapping[str, Any], kind: str | None = None) -> Scenario:
    """Validated Scenario from flat parameters; ValueError with the reason otherwise."""
    values = resolve(params, kind)
    model = build_system(values)
    for name in list(values):
        if name.startswith("system.") and "plant." + name not in params:
            values["plant." + name] = values[name]
    truth = build_system(values, "plant.system.", outputs=False)
    gains = build_controller_settings(values, model)
    q0, qd0 = initial_state(values, truth)
    Sensor(build_sensor_model(values), truth.n, 1.0 / values["simulation.rate"])  # checks sizes
    mujoco = build_mujoco_settings(values)
    steps = values["simulation.duration"] * values["simulation.rate"]
    if steps > MAX_STEPS:
        raise ConfigError(f"simulation.duration x simulation.rate = {steps:.3g} control periods, "
                         f"at most {MAX_STEPS:.0e}: shorten the run or lower the rate")
    return Scenario(model, truth, gains, build_disturbance(values, model.n),
                    values["plant.method"], values["plant.substeps"], q0, qd0,
                    build_reference(values, model), values["simulation.duration"],
                    values["simulation.rate"], values["metrics.threshold"],
                    values["metrics.settle_s"], build_sensor_model(values),
                    values["plant.engine"], mujoco, values["metrics.slip_tolerance"])


def scenario_names() -> set[str]:
    """Every scenario parameter name, of any built-in system (and any registered law)."""
    return set().union(*(all_specs(kind) for kind in SYSTEMS))
