"""The electro-hydraulic actuator: parameters, equations of motion, loads and sensors."""

from arfic.plant.dynamics import STATE_NAMES, Actuator, rhs
from arfic.plant.loads import PrescribedForce, SpringDamper, ThrottlingCylinder
from arfic.plant.params import PlantParams
from arfic.plant.sensors import SensorParams

__all__ = ["Actuator", "PlantParams", "PrescribedForce", "STATE_NAMES", "SensorParams", "SpringDamper",
           "ThrottlingCylinder", "rhs"]
