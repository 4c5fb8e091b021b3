"""The Modelica-style arm: Pinocchio rigid-body dynamics, robot catalogue, payload, friction, integrator."""

from plant.arm import ArmModel, ReadableArmModel
from plant.integrator import FixedStepRK4, substep_count

__all__ = ["ArmModel", "FixedStepRK4", "ReadableArmModel", "substep_count"]
