"""Building a run from resolved parameters (param_table.py): the system, the controller, the
plant, the disturbance, the sensor and the reference, as `Scenario` (`scenario_from_params`),
the one place the nodes and the CLI build them from.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from .controller import (ControllerSettings, TrackingController, settings_of)
from .estimator import VelocityEstimator
from .disturbances import Disturbance
from .mjcf import MujocoSettings
from .mujoco_plant import MujocoPlant
from .plant import Plant, PlantProtocol
from .metrics import SLIP_TOLERANCE
from .record import RunRecord
from .navigation import NavigationReference, NavigationSettings
from .references import Reference, make_reference
from .sensor import Sensor, SensorModel
from .simulation import simulate
from .systems import NonholonomicSystem, make_system, system_param_specs, with_output
from .errors import ConfigError, ParameterError
from .param_table import resolve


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
    (`controller.smc.k`)."""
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
