"""Pure core (numpy, no rclpy): systems, law (14), plant, references, simulation, metrics."""

from .controller import ControllerSettings, ControlStep, NonFiniteInput, TrackingController
from .disturbances import Disturbance
from .metrics import compute_metrics
from .plant import Plant
from .references import Reference, ReferenceSample, make_reference
from .record import RunRecord
from .simulation import simulate
from .systems import DifferentialDriveRobot, NonholonomicSystem, WheeledMobileRobot, make_system

__all__ = [
    "ControlStep", "ControllerSettings", "DifferentialDriveRobot", "Disturbance", "NonFiniteInput",
    "NonholonomicSystem", "Plant", "Reference", "ReferenceSample", "RunRecord",
    "TrackingController", "WheeledMobileRobot", "compute_metrics", "make_reference",
    "make_system", "simulate",
]
