"""The Modelica-style arm: Pinocchio rigid-body dynamics, robot catalogue, payload, friction, integrator."""

from plant.arm import ArmModel
from plant.integrator import FixedStepRK4, substep_count

__all__ = ["ArmModel", "FixedStepRK4", "substep_count"]
