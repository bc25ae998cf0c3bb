"""Parameters of a scenario: one flat table of dotted names shared by the CLI and the ROS nodes
(files: param_files.py).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, cast

import numpy as np

from .controller import (EPS_MODES, ETA_MODES, SWITCHING, ControllerGains,
                         SlidingModeController)
from .laws import LAWS, AdaptiveGains, ComputedTorqueGains, PidGains, SuperTwistingGains
from .disturbances import KINDS as DISTURBANCE_KINDS
from .estimator import KINDS as ESTIMATOR_KINDS
from .estimator import EstimatorSettings, VelocityEstimator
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
from .systems import SYSTEMS, NonholonomicSystem, ParameterError, make_system, with_output
from .errors import ConfigError


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: Any
    description: str
    choices: tuple[str, ...] = ()
    min_value: float | None = None
    max_value: float | None = None
    allow_inf: bool = False
    """A list entry may be inf (a limit that is off)."""
    max_len: int = 10_000
    """Most entries of a list parameter."""
    read_only: bool = False
    """Fixed once the node has started (ROS refuses a change)."""
    item: type = float
    """Type of a list parameter's entries: float, int (CPU numbers) or str (topic names)."""


INF = math.inf
SEED_MAX = 2 ** 62
"""Largest seed: the upper end of a node's integer range (nodes/parameters.py)."""

_PAPER = ControllerGains()
"""Section IV's gains: the one home of the controller defaults."""


def _values(gain: Any) -> list[float]:
    return np.atleast_1d(np.asarray(gain, dtype=float)).tolist()


_ST, _AD, _PID, _CT, _ES = (_PAPER.super_twisting, _PAPER.adaptive, _PAPER.pid,
                            _PAPER.computed_torque, _PAPER.estimator)

CONTROLLER_PARAMS = (
    ParamSpec("controller.law", _PAPER.law, "smc: law (14); super_twisting: second-order "
              "sliding mode on s; pid, computed_torque: baselines (docs/control.md)", LAWS),
    ParamSpec("controller.lambda", _values(_PAPER.lambda_),
              "Lambda of (9)-(10): p diagonal entries or p*p row-major, positive definite"),
    ParamSpec("controller.k", _values(_PAPER.k),
              "K of (14): p diagonal or p*p row-major, pos. def."),
    ParamSpec("controller.k_d", _values(_PAPER.k_d), "K_d of (14): p diagonal or p*p, pos. def."),
    ParamSpec("controller.eta_mode", _PAPER.eta_mode, "upper bound eta: constant or Lemma 1",
              ETA_MODES),
    ParamSpec("controller.eta", _PAPER.eta, "constant eta (Section IV: 5)", min_value=0.0),
    ParamSpec("controller.bbar", list(_PAPER.bbar),
              "bbar1..bbar4 of Lemma 1: eta = b1|zr''| + b2|zr'| + b3|zr'||q'| + b4"),
    ParamSpec("controller.eps_mode", _PAPER.eps_mode, "eps(t): constant or eps0 exp(-decay t)",
              EPS_MODES),
    ParamSpec("controller.eps0", _PAPER.eps0, "eps(0) > 0 of (14)", min_value=1e-12),
    ParamSpec("controller.eps_decay", _PAPER.eps_decay, "decay rate of eps(t) in 1/s",
              min_value=0.0),
    ParamSpec("controller.switching", _PAPER.switching, "switching function of the K_d term",
              SWITCHING),
    ParamSpec("controller.boundary_layer", _PAPER.boundary_layer,
              "boundary-layer width for saturation/tanh (units of s)", min_value=1e-12),
    ParamSpec("controller.torque_limit", _values(_PAPER.torque_limit),
              "per-actuator |tau| limit in N m (inf = none); 1 value or one per actuator",
              allow_inf=True),
    ParamSpec("controller.super_twisting.k1", _values(_ST.k1),
              "super-twisting: gain of -k1 |s|^(1/2) sign(s), 1 or p values"),
    ParamSpec("controller.super_twisting.k2", _values(_ST.k2),
              "super-twisting: gain of v' = -k2 sign(s), 1 or p values"),
    ParamSpec("controller.super_twisting.linear_term", _ST.linear_term,
              "super-twisting: keep -K s of (14)"),
    ParamSpec("controller.super_twisting.robust_term", _ST.robust_term,
              "super-twisting: keep the eta^2 term of (14)"),
    ParamSpec("controller.super_twisting.v_max", _values(_ST.v_max),
              "super-twisting: |v| limit per channel (inf = only the anti-windup)",
              allow_inf=True),
    ParamSpec("controller.adaptive.beta0", list(_AD.beta0),
              "eta_mode adaptive: initial estimates of bbar1..bbar4 (Remark 5)"),
    ParamSpec("controller.adaptive.gamma", list(_AD.gamma),
              "eta_mode adaptive: adaptation rates of bbar1..bbar4"),
    ParamSpec("controller.adaptive.sigma", _AD.sigma,
              "eta_mode adaptive: leakage towards beta0 in 1/s (sigma-modification)",
              min_value=0.0),
    ParamSpec("controller.adaptive.beta_max", list(_AD.beta_max),
              "eta_mode adaptive: upper limits of the estimates (projection)"),
    ParamSpec("controller.pid.kp", _values(_PID.kp), "pid: proportional gain per output"),
    ParamSpec("controller.pid.ki", _values(_PID.ki), "pid: integral gain per output"),
    ParamSpec("controller.pid.kd", _values(_PID.kd), "pid: derivative gain per output"),
    ParamSpec("controller.pid.ff_velocity_scale", _values(_PID.ff_velocity_scale),
              "pid: feed-forward of z_d' (joint_trajectory_controller's ff_velocity_scale)"),
    ParamSpec("controller.pid.i_clamp", _values(_PID.i_clamp),
              "pid: |integral term| limit per output (inf = none)", allow_inf=True),
    ParamSpec("controller.computed_torque.kp", _values(_CT.kp),
              "computed_torque: proportional gain per output"),
    ParamSpec("controller.computed_torque.kd", _values(_CT.kd),
              "computed_torque: derivative gain per output"),
    ParamSpec("controller.estimator.type", _ES.kind, "what the law takes for q and q': none "
              "(the measurements), kalman (model-aided Kalman filter per coordinate) or levant "
              "(robust exact differentiator of q) (docs/control.md)", ESTIMATOR_KINDS),
    ParamSpec("controller.estimator.q_std", list(_ES.q_std),
              "estimator: std of the measured q, 1 or n values (encoders: step / sqrt(12))"),
    ParamSpec("controller.estimator.qd_std", list(_ES.qd_std),
              "kalman: std of the measured q', 1 or n values (inf: q' not used, positions "
              "only)", allow_inf=True),
    ParamSpec("controller.estimator.bias_drift", list(_ES.bias_drift),
              "kalman: intensity of what the model does not know, a random walk of q'' in "
              "units/s^2 per s^(1/2), 1 or n values"),
    ParamSpec("controller.estimator.model", _ES.model,
              "kalman: predict with the model's acceleration at the last torque"),
    ParamSpec("controller.estimator.lipschitz", list(_ES.lipschitz),
              "levant: the bound L of |q''|, 1 or n values"),
)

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
    return tuple(ParamSpec(prefix + f.name, float(f.default),  # type: ignore[arg-type]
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
             *CONTROLLER_PARAMS, *PLANT_PARAMS, *REFERENCE_PARAMS, *RUN_PARAMS]
    return {s.name: s for s in with_presets(specs, kind)}


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, name + "."))
        else:
            out[name] = value
    return out


def node_of_section(key: str) -> str:
    """The node name of a ROS parameter-file section: `/**/smc_node`, `/robot1/smc_node` and
    `smc_node` all name smc_node (`/**` alone: every node)."""
    return key.rstrip("/").rsplit("/", 1)[-1]


@dataclass(frozen=True)
class Scenario:
    """Everything a closed-loop run needs, validated."""

    model: NonholonomicSystem
    truth: NonholonomicSystem
    gains: ControllerGains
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

    def controller(self) -> SlidingModeController:
        """Law (14) on the model."""
        return SlidingModeController(self.model, self.gains)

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


def check_value(spec: ParamSpec, value: Any) -> Any:
    """value converted to the type of spec.default, or ValueError naming the parameter."""
    default = spec.default
    name = spec.name
    if isinstance(default, list):
        if not isinstance(value, (list, tuple, np.ndarray)):
            value = [value]
        if len(value) > spec.max_len:
            raise ConfigError(f"{name} has {len(value)} entries, at most {spec.max_len}")
        if spec.item is str:
            if not all(isinstance(v, str) for v in value):
                raise ConfigError(f"{name} must be a list of strings, got {_short(value)}")
            return list(value)
        if spec.item is int:
            if not all(_is_number(v) and float(v).is_integer() for v in value):
                raise ConfigError(f"{name} must be a list of integers, got {_short(value)}")
            ints = [int(v) for v in value]
            if spec.min_value is not None and any(v < spec.min_value for v in ints):
                raise ConfigError(f"{name} entries must be >= {spec.min_value:g}, got {ints}")
            return ints
        if not all(_is_number(v) for v in value):
            raise ConfigError(f"{name} must be a list of numbers, got {_short(value)}")
        out = [float(v) for v in value]
        if any(math.isnan(v) for v in out):
            raise ConfigError(f"{name} must not contain NaN, got {_short(out)}")
        if not spec.allow_inf and not all(math.isfinite(v) for v in out):
            raise ConfigError(f"{name} must be finite, got {_short(out)}")
        return out
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{name} must be a string, got {_short(value)}")
        if spec.choices and value not in spec.choices:
            raise ConfigError(f"{name} must be one of {spec.choices}, got {value!r}")
        return value
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{name} must be true or false, got {value!r}")
        return value
    if not _is_number(value):
        raise ConfigError(f"{name} must be a number, got {_short(value)}")
    if isinstance(default, int):
        if not (isinstance(value, int) or (isinstance(value, float) and value.is_integer())):
            raise ConfigError(f"{name} must be an integer, got {value!r}")
        value = int(value)
    else:
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{name} must be finite, got {value!r}")
    if spec.min_value is not None and value < spec.min_value:
        raise ConfigError(f"{name} must be >= {spec.min_value}, got {value!r}")
    if spec.max_value is not None and value > spec.max_value:
        raise ConfigError(f"{name} must be <= {spec.max_value}, got {value!r}")
    return value


def _is_number(value: Any) -> bool:
    """An int or a float (numpy's too), never a bool, a string or bytes: YAML's `true`, "2"
    and !!binary are not numbers."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_))


def _short(value: Any, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 5] + " ...]"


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


def build_controller_gains(values: Mapping[str, Any], system: NonholonomicSystem
                           ) -> ControllerGains:
    """Validated gains for `system`; a ParameterError names the parameter (`controller.k`)."""
    try:
        gains = build_gains(values).validated(system.p, system.r)
        VelocityEstimator(gains.estimator, system)  # checks the sizes per coordinate
        return gains
    except ParameterError as exc:
        raise exc.renamed("controller.") from None


def build_gains(values: Mapping[str, Any]) -> ControllerGains:
    limit = values["controller.torque_limit"]
    c = "controller."
    return ControllerGains(
        law=values[c + "law"],
        super_twisting=SuperTwistingGains(*(values[f"{c}super_twisting.{f}"] for f in (
            "k1", "k2", "linear_term", "robust_term", "v_max"))),
        adaptive=AdaptiveGains(tuple(values[c + "adaptive.beta0"]),
                               tuple(values[c + "adaptive.gamma"]),
                               values[c + "adaptive.sigma"],
                               tuple(values[c + "adaptive.beta_max"])),
        pid=PidGains(*(values[f"{c}pid.{f}"] for f in ("kp", "ki", "kd", "ff_velocity_scale",
                                                       "i_clamp"))),
        computed_torque=ComputedTorqueGains(values[c + "computed_torque.kp"],
                                            values[c + "computed_torque.kd"]),
        estimator=EstimatorSettings(
            values[c + "estimator.type"], tuple(values[c + "estimator.q_std"]),
            tuple(values[c + "estimator.qd_std"]), tuple(values[c + "estimator.bias_drift"]),
            values[c + "estimator.model"], tuple(values[c + "estimator.lipschitz"])),
        lambda_=values["controller.lambda"], k=values["controller.k"],
        k_d=values["controller.k_d"], eta_mode=values["controller.eta_mode"],
        eta=values["controller.eta"], bbar=tuple(values["controller.bbar"]),
        eps_mode=values["controller.eps_mode"], eps0=values["controller.eps0"],
        eps_decay=values["controller.eps_decay"], switching=values["controller.switching"],
        boundary_layer=values["controller.boundary_layer"],
        torque_limit=limit if limit else INF)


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
    gains = build_controller_gains(values, model)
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


SCENARIO_NAMES = set().union(*(all_specs(kind) for kind in SYSTEMS))
"""Every scenario parameter name, of any built-in system."""
